"""Bodies of several materials: particle sets joined where their boundaries touch."""
import numpy as np
from scipy.spatial import cKDTree

from ..particles import ParticleSet


def bodies(*sets, tolerance=0.1):
    """One particle set of the given sets (each of its own material); where boundary particles of two
    materials coincide (within ``tolerance`` dx) on faces of opposite normals, those faces become an
    interface ``"a|b"``: both particles stay, one for each side (at their mean position), with the face's
    normal and area of their own side. Their other faces stay boundary faces with their tags. Boundary
    particles of two sets nearer than dx / 2 that do not coincide are an error: the sets touch there but
    their particles miss each other.

    The sets must share a spacing (within 10 %); tags of different sets that are equal name one boundary.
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
    pairs = [p + o for s, o in zip(sets, offsets) for p in s.interface_pairs]
    boundary = np.flatnonzero(np.concatenate([s.is_boundary for s in sets]))
    owner = np.searchsorted(offsets, boundary, side="right") - 1
    rows_of = {}
    for row, i in enumerate(particle.tolist()):
        rows_of.setdefault(i, []).append(row)
    for a in range(len(sets)):
        mine, others = boundary[owner == a], boundary[owner > a]
        if not len(mine) or not len(others):
            continue
        tree = cKDTree(x[others])
        close, _ = tree.query(x[mine], distance_upper_bound=0.5 * dx)
        missed = (close > tolerance * dx) & np.isfinite(close)
        if missed.any():
            k = int(np.argmax(missed))
            raise ValueError(f"the boundaries of two sets touch near {np.round(x[mine[k]], 12).tolist()} but their "
                             f"particles do not coincide there; choose dx and the shapes so that the particles of the "
                             f"contact faces meet (a lattice spacing that divides the offsets between the shapes)")
        for i, near in zip(mine, tree.query_ball_point(x[mine], tolerance * dx)):
            for j in others[near]:
                if material[i] == material[j]:
                    continue
                opposite = [(f, g) for f in rows_of[i] for g in rows_of[int(j)] if normal[f] @ normal[g] < -0.99]
                if not opposite:
                    continue
                name = ParticleSet.interface_name(material[i], material[j])
                for f, g in opposite:
                    tag[f] = tag[g] = name
                x[i] = x[j] = 0.5 * (x[i] + x[j])
                pairs.append((int(i), int(j)))
    volume = np.concatenate([s.volume for s in sets])
    faces = _one_interface_face(particle, tag, normal, area)
    return ParticleSet(x, volume, np.isin(np.arange(len(x)), boundary), dx=dx, material=material,
                       faces=faces, interface_pairs=np.array(pairs, int).reshape(-1, 2))


def _one_interface_face(particle, tag, normal, area):
    """The face table with the faces of one interface at a particle (on a sharp edge of the interface) made
    one, along their mean normal (the sum of the normals, normalised) and with their summed area."""
    interface = np.flatnonzero(np.char.find(tag.astype(str), ParticleSet.INTERFACE) >= 0)
    names, code = np.unique(tag[interface].astype(str), return_inverse=True)
    keys, first, group, count = np.unique(particle[interface] * len(names) + code, return_index=True,
                                          return_inverse=True, return_counts=True)
    if (count == 1).all():
        return particle, tag, normal, area
    keep = np.ones(len(particle), bool)
    keep[interface] = False
    keep[interface[first]] = True
    normal, area = normal.copy(), area.copy()
    summed = np.zeros((len(keys), normal.shape[1]))
    np.add.at(summed, group, normal[interface])
    normal[interface[first]] = summed / np.linalg.norm(summed, axis=1, keepdims=True)
    area[interface[first]] = np.bincount(group, weights=area[interface], minlength=len(keys))
    return particle[keep], tag[keep], normal[keep], area[keep]
