"""Bodies of several materials: particle sets joined where their boundaries touch."""
import numpy as np
from scipy.spatial import cKDTree

from ..messages import plain
from ..particles import ParticleSet


MISS = 0.6      # dx: boundary particles of two sets this near that do not coincide miss each other


def bodies(*sets, tolerance=0.1):
    """One particle set of the given sets (each of its own material); where boundary particles of two
    materials coincide (within ``tolerance`` dx) on faces of opposite normals, the part of those faces that
    the two bodies share becomes an interface ``"a|b"``: both particles stay, one for each side (at their
    mean position), with the face's normal of their own side. Boundary particles of two sets nearer than
    MISS dx that do not coincide are an error: the sets touch there but their particles miss each other (two
    samplings of one curve at a spacing s come within s / 2).

    Face areas: where both particles lie inside their faces, each side's face becomes the interface
    whole. Where the contact ends (a particle on an edge of its body's face), each face row's piece is a
    rectangle about the particle that reaches along each tangent to the sides where its face goes on
    (:meth:`_Faces.shared`); a row's share of the interface is its extent on the sides both rows reach, and
    the rest stays a boundary face of its tag. So the face areas of every tag, and of the interface on
    each side, keep their sums: on lattices they are exact (e.g. a box on a longer box: the top of the
    longer one outside the contact keeps its tag and its area). Bodies whose particles coincide but that
    share no face (they touch along an edge or at a corner only) are refused. Where three or more materials
    meet at a point, a face row that already faces one material and also faces another is split into two
    rows of half its area, one per interface (the cells of ``laplacian="voronoi"`` recompute the areas).

    The sets must share a spacing (within 10 %; the joined set's dx is the largest, and each particle keeps its local
    spacing where a set is graded); tags of different sets that are equal name one boundary.
    """
    if len(sets) < 2 or not all(isinstance(s, ParticleSet) for s in sets):
        raise ValueError("bodies takes two or more sphbc.ParticleSet, e.g. bodies(box(..., material='copper'), "
                         "box(..., material='steel'))")
    if len({s.dim for s in sets}) > 1:
        raise ValueError("the sets of bodies must have one dimension")
    spacing = np.array([s.dx for s in sets])
    if spacing.max() > 1.1 * spacing.min():
        raise ValueError(f"the sets of bodies must share a spacing dx (within 10 %); got {spacing.tolist()}")
    dx = float(spacing.max())
    offsets = np.cumsum([0] + [s.n for s in sets])
    x = np.concatenate([s.x for s in sets])
    material = np.concatenate([s.material for s in sets])
    particle = np.concatenate([s.face_particle + o for s, o in zip(sets, offsets)])
    tag = np.concatenate([s.face_tag for s in sets]).astype(object)
    normal = np.concatenate([s.face_normal for s in sets])
    area = np.concatenate([s.face_area for s in sets])
    faces = _Faces(x.copy(), particle, tag, normal, dx)
    new_rows = []                  # (particle, tag, normal, area) of the interface parts of split rows
    pairs = [p + o for s, o in zip(sets, offsets) for p in s.interface_pairs]
    boundary = np.flatnonzero(np.concatenate([s.is_boundary for s in sets]))
    owner = np.searchsorted(offsets, boundary, side="right") - 1
    for a in range(len(sets)):
        mine, others = boundary[owner == a], boundary[owner > a]
        if not len(mine) or not len(others):
            continue
        tree = cKDTree(x[others])
        close, _ = tree.query(x[mine], distance_upper_bound=MISS * dx)
        missed = (close > tolerance * dx) & np.isfinite(close)
        if missed.any():
            k = int(np.argmax(missed))
            raise ValueError(f"boundary particles of two sets come within {MISS} dx of each other near "
                             f"{plain(np.round(x[mine[k]], 12))} but do not coincide: where the sets touch their "
                             f"particles do not coincide; choose dx and the shapes so that the particles of the "
                             f"contact faces meet (a lattice spacing that divides the offsets between the shapes), or "
                             f"keep the sets at least {MISS} dx apart")
        for i, near in zip(mine, tree.query_ball_point(x[mine], tolerance * dx)):
            for j in others[near]:
                if material[i] == material[j]:
                    continue
                name = ParticleSet.interface_name(material[i], material[j])
                shared = [((f, g), faces.shared(f, g)) for f in faces.rows_of[i] for g in faces.rows_of[int(j)]
                          if normal[f] @ normal[g] < -0.99]
                shared = [(rows, fractions) for rows, fractions in shared if min(fractions) > 1e-9]
                if not shared:
                    raise ValueError(f"particles of {material[i]!r} and {material[j]!r} coincide at "
                                     f"{plain(np.round(x[i], 12))} but their bodies share no face there (they touch "
                                     f"along an edge or at a corner only); move the bodies apart or let them share "
                                     f"a face")
                for rows, fractions in shared:
                    for row, fraction in zip(rows, fractions):
                        if ParticleSet.INTERFACE in tag[row] and tag[row] != name:   # a third material meets here
                            area[row] *= 0.5
                            new_rows.append((particle[row], name, normal[row], area[row]))
                        elif fraction > 1 - 1e-9:
                            tag[row] = name
                        else:
                            new_rows.append((particle[row], name, normal[row], fraction * area[row]))
                            area[row] *= 1 - fraction
                x[i] = x[j] = 0.5 * (x[i] + x[j])
                pairs.append((int(i), int(j)))
    if new_rows:
        extra_particle, extra_tag, extra_normal, extra_area = zip(*new_rows)
        particle = np.concatenate([particle, extra_particle])
        tag = np.concatenate([tag, np.array(extra_tag, dtype=object)])
        normal = np.concatenate([normal, np.array(extra_normal)])
        area = np.concatenate([area, extra_area])
    volume = np.concatenate([s.volume for s in sets])
    *table, merged = _one_interface_face(particle, tag, normal, area)
    return ParticleSet(x, volume, np.isin(np.arange(len(x)), boundary), dx=dx, material=material,
                       faces=table, interface_pairs=np.array(pairs, int).reshape(-1, 2),
                       spacing=np.concatenate([s.spacing for s in sets]) if any(s.graded for s in sets) else None,
                       planes=(merged, normal))


class _Faces:
    """The face rows of the joined sets, with what :meth:`shared` needs: each particle's rows, and the rows
    of each tag near a point (positions as the sets gave them)."""

    CONE = 0.7              # a neighbour within 45 degrees of a tangent direction: the piece reaches that way
    REACH = 1.6             # neighbours searched within REACH dx

    def __init__(self, x, particle, tag, normal, dx):
        self.x, self.particle, self.tag, self.normal, self.dx = x, particle, tag.copy(), normal, dx
        self.rows_of = {}
        for row, i in enumerate(particle.tolist()):
            self.rows_of.setdefault(i, []).append(row)
        self.tree = cKDTree(x[particle])

    def shared(self, f, g):
        """(fraction of row f, fraction of row g) that the two rows (opposite normals, one point) share.

        Both are 1 where both particles lie inside their faces (no other row). Otherwise each row's piece
        is a rectangle about its particle along the tangents of f (in 3D along and across the edge of the
        other row, :func:`_tangents`; :meth:`_piece`), reaching out on the sides where its face goes on; the
        shared part of each is its extent on the sides both reach, per tangent.
        """
        others = [r for r in self.rows_of[self.particle[f]] + self.rows_of[self.particle[g]] if r not in (f, g)]
        if not others:
            return 1.0, 1.0
        basis = _tangents(self.normal[f], self.normal[others[0]])
        reach_f, reach_g = self._piece(f, basis), self._piece(g, basis)       # (d - 1, 2): -, + side
        both = (reach_f > 0) & (reach_g > 0)
        known = (reach_f.sum(axis=1) > 0) & (reach_g.sum(axis=1) > 0)   # else no neighbour that way: all of it
        fractions = []
        for reach in (reach_f, reach_g):
            per_tangent = np.sum(reach * both, axis=1) / np.maximum(reach.sum(axis=1), 1e-300)
            fractions.append(float(np.prod(np.where(known, per_tangent, 1.0))))
        return tuple(fractions)

    def _piece(self, f, basis):
        """(d - 1, 2): how far the piece of face row f reaches along minus and plus each tangent of ``basis``:
        half way to the nearest neighbour of its face (same tag, normal within 25 degrees) within 45 degrees
        of that direction; 0 where there is none (the face ends at the particle: an edge of the body, or
        a face too curved or too sparse there to tell, if no neighbour lies on either side)."""
        i = self.particle[f]
        near = np.asarray(self.tree.query_ball_point(self.x[i], self.REACH * self.dx), int)
        near = near[(self.particle[near] != i) & (self.tag[near] == self.tag[f])
                    & (self.normal[near] @ self.normal[f] > 0.9)]
        u = (self.x[self.particle[near]] - self.x[i]) @ basis.T
        length = np.linalg.norm(u, axis=1)
        reach = np.zeros((len(basis), 2))
        for k in range(len(basis)):
            for s, side in enumerate((-1.0, 1.0)):
                along = side * u[:, k]
                ahead = along > self.CONE * length
                reach[k, s] = 0.5 * along[ahead].min() if ahead.any() else 0.0
        return reach


def _tangents(n, edge_normal):
    """(d - 1, d) orthonormal tangents of the unit normal n (none in 1D); in 3D the first along the edge
    where the face of ``edge_normal`` meets it, the second across it."""
    d = len(n)
    if d == 1:
        return np.zeros((0, 1))
    if d == 2:
        return np.array([[-n[1], n[0]]])
    along = np.cross(n, edge_normal)
    if np.linalg.norm(along) < 1e-6:            # two faces of one normal: any tangent
        along = np.cross(n, np.eye(3)[np.argmin(np.abs(n))])
    along /= np.linalg.norm(along)
    return np.array([along, np.cross(n, along)])


def _one_interface_face(particle, tag, normal, area):
    """(particle, tag, normal, area, row): the face table with the faces of one interface at a particle (on a sharp
    edge of the interface) made one, along their mean normal (the sum of the normals, normalised) and with their
    summed area; ``row`` the new row of each old one (the planes the rows stand for)."""
    interface = np.flatnonzero(np.char.find(tag.astype(str), ParticleSet.INTERFACE) >= 0)
    names, code = np.unique(tag[interface].astype(str), return_inverse=True)
    keys, first, group, count = np.unique(particle[interface] * len(names) + code, return_index=True,
                                          return_inverse=True, return_counts=True)
    if (count == 1).all():
        return particle, tag, normal, area, np.arange(len(particle))
    keep = np.ones(len(particle), bool)
    keep[interface] = False
    keep[interface[first]] = True
    normal, area = normal.copy(), area.copy()
    summed = np.zeros((len(keys), normal.shape[1]))
    np.add.at(summed, group, normal[interface])
    normal[interface[first]] = summed / np.linalg.norm(summed, axis=1, keepdims=True)
    area[interface[first]] = np.bincount(group, weights=area[interface], minlength=len(keys))
    row = np.arange(len(particle))
    row[interface] = interface[first][group]                   # an interface face to its particle's first row
    new = np.cumsum(keep) - 1
    return particle[keep], tag[keep], normal[keep], area[keep], new[row]
