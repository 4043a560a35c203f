r"""Control volumes of a particle set: the particles' Voronoi cells, bounded by mirror images across the set's own
boundary faces (METHOD.md section 10), one material at a time.

Each particle i is a control volume of volume :math:`V_i`; two particles of one material whose cells share a face
of area :math:`A_{ij}` (a length in 2D, 1 in 1D) are neighbours. The face is perpendicular to :math:`x_j - x_i`
and halves it, so the two-point flux :math:`k A_{ij} (T_j - T_i) / |x_j - x_i|` is exact for linear fields, and
a cell closes, :math:`\sum_j A_{ij} e_{ij} + \sum_f A_f n_f = 0` (e the unit vector to j, f its wall faces).
The particles within DEPTH h (h the larger of the boundary particle's local spacing and that of its nearest inner
particle; dx on uniform sets) of each boundary face are mirrored across the face's tangent plane, so the diagram is
symmetric about the wall there and the cells of particles on the wall end on it; images that land in the body,
or nearer another wall, by the faces of their nearest boundary particle, are dropped (:func:`_images`). The areas
of a particle's wall faces (one per row of the face table) follow from the closure of its cell, and its volume
from the pyramids on its shared faces, :math:`V_i = \frac{1}{d}\sum_j A_{ij} |x_j - x_i| / 2` (its walls pass
through :math:`x_i`). Where an interior particle's cell reaches a coarsely sampled curved wall, that piece of wall
is a contact (:func:`_wall_contacts`). Interfaces are walls of each material's cells: each side has its own
control volume.
"""
import weakref
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from scipy.spatial import Delaunay, QhullError, cKDTree

from .messages import plain
from .parallel import resolve_threads


@dataclass(frozen=True)
class ControlVolumes:
    """The cells of a particle set: ``pairs`` (M, 2) of neighbours, the ``area`` (M,) of their shared face and
    their ``distance`` (M,); the ``volume`` (N,) of every cell and the ``face_area`` of every row of the face
    table (its wall face); and the ``contacts`` (C, 2) (interior particle, face-table row) of the cells of
    interior particles that reach a wall between its boundary particles (a coarsely sampled curved wall), with
    the ``contact_area`` (C,) of that piece of wall and the particle's ``contact_depth`` (C,) below its plane:
    the piece carries the row's condition."""
    pairs: np.ndarray
    area: np.ndarray
    distance: np.ndarray
    volume: np.ndarray
    face_area: np.ndarray
    contacts: np.ndarray
    contact_area: np.ndarray
    contact_depth: np.ndarray


DEPTH = 2.0        # particles within DEPTH h (their local spacing) of a boundary face are mirrored across it
CLOSURE = 1e-6     # a cell of an interior particle whose faces do not close to this fraction of their area reaches
CONTACT = 0.2      # the wall: up to CONTACT of its area that piece is a contact (:func:`_wall_contacts`), else an error
TILE = 250_000     # particles a Delaunay triangulation takes at most: more are triangulated in slabs, in threads

_cells = weakref.WeakKeyDictionary()


def control_volumes(particles):
    """The :class:`ControlVolumes` of ``particles`` (made once per set: sets are immutable)."""
    if particles not in _cells:
        ps, parts = particles, []
        for material in sorted(set(particles.material.tolist())):
            index = np.flatnonzero(ps.material == material)
            rows = np.flatnonzero(ps.material[ps.face_particle] == material)
            local = np.searchsorted(index, ps.face_particle[rows])
            planes = np.flatnonzero(ps.material[ps.face_particle[ps.plane_row]] == material)
            plane_row = np.searchsorted(rows, ps.plane_row[planes])
            if ps.dim == 1:
                cells = _segments(ps.x[index], local, ps.face_normal[rows])
            else:
                cells = _mirrored(ps.x[index], ps.spacing[index], local, ps.face_tag[rows],
                                  (plane_row, ps.plane_normal[planes]))
            pairs, area, volume, face_area, (contacts, contact_area, depth) = cells
            contacts = np.stack([index[contacts[:, 0]], rows[contacts[:, 1]]], axis=1)
            parts.append((index[pairs], area, index, volume, rows, face_area, contacts, contact_area, depth))
        volume, face_area = np.empty(ps.n), np.empty(len(ps.face_particle))
        for _, _, index, v, rows, a, *_ in parts:
            volume[index], face_area[rows] = v, a
        pairs, area, contacts, contact_area, depth = (np.concatenate([p[k] for p in parts]) for k in (0, 1, 6, 7, 8))
        distance = np.linalg.norm(ps.x[pairs[:, 1]] - ps.x[pairs[:, 0]], axis=1)
        cells = ControlVolumes(pairs, area, distance, volume, face_area, contacts, contact_area, depth)
        for array in vars(cells).values():
            array.flags.writeable = False
        _cells[particles] = cells
    return _cells[particles]


def same_cells(particles, source):
    """Give ``particles`` the control volumes of ``source``, a set of the same positions, faces and materials (that
    differs in its volumes only: :func:`sphbc.geometry.graded.with_cells` makes its volumes the cells')."""
    if not (np.array_equal(particles.x, source.x) and np.array_equal(particles.face_particle, source.face_particle)
            and np.allclose(particles.face_normal, source.face_normal, rtol=0, atol=1e-12)
            and np.array_equal(particles.material, source.material)):
        raise ValueError("same_cells takes two sets of the same positions, faces and materials")
    _cells[particles] = control_volumes(source)


def _segments(x, face_particle, face_normal):
    """1D cells: from each particle half way to its neighbours (not across the end of a piece of the material);
    a wall face has area 1."""
    order = np.argsort(x[:, 0], kind="stable")
    pairs = np.stack([order[:-1], order[1:]], axis=1)
    right = np.zeros(len(x), bool)                    # a face on its right (its piece of the material ends there)
    right[face_particle[face_normal[:, 0] > 0]] = True
    left = np.zeros(len(x), bool)
    left[face_particle[face_normal[:, 0] < 0]] = True
    pairs = pairs[~(right[pairs[:, 0]] | left[pairs[:, 1]])]     # not across a gap between two pieces
    half = 0.5 * (x[pairs[:, 1], 0] - x[pairs[:, 0], 0])
    volume = np.zeros(len(x))
    np.add.at(volume, pairs[:, 0], half)
    np.add.at(volume, pairs[:, 1], half)
    _check_volumes(x, volume)
    return pairs, np.ones(len(pairs)), volume, np.ones(len(face_particle)), (np.zeros((0, 2), int), np.zeros(0),
                                                                             np.zeros(0))


def _mirrored(x, h, face_particle, face_tag, planes):
    """2D and 3D cells of one material, bounded by mirror images across the wall planes of its boundary faces
    (``planes`` (row, normal): :attr:`sphbc.ParticleSet.planes`); ``h`` (n,) the particles' local spacing (its
    smallest, dx, scales the tolerances)."""
    n, d = x.shape
    dx = h.min()
    if n < d + 2:
        raise ValueError(f"a material has {n} particles; control volumes need at least {d + 2} in {d}D: use a "
                         f"smaller dx")
    plane_row, plane_normal = planes
    plane_tag = face_tag[plane_row]
    walls, grid = _Walls(x, h, face_particle[plane_row], plane_normal), 1e-9 * dx
    images, sources, lineage = [], x, np.zeros((n, 0, d))
    for _ in range(d):                         # images of images close the cells at edges and corners
        sources, lineage = _images(sources, lineage, x, h, walls)
        images.append(sources)
    images = np.unique(np.round(np.concatenate(images) / grid), axis=0) * grid
    pairs, area = _diagram(np.vstack([x, images]), n)
    area = area * walls.inside_share(pairs, plane_tag)      # a face on walls: the body holds that share of it
    keep = area > 1e-12 * dx ** (d - 1)
    pairs, area = pairs[keep], area[keep]
    pairs, area, contacts = _wall_contacts(x, h, pairs, area, walls, plane_tag)
    contacts = (np.stack([contacts[0][:, 0], plane_row[contacts[0][:, 1]]], axis=1).reshape(-1, 2), *contacts[1:])
    closure = _closure(x, pairs, area)
    plane_area = np.zeros(len(plane_row))
    for b in np.unique(walls.particle):
        mine = np.flatnonzero(walls.particle == b)
        plane_area[mine] = np.linalg.lstsq(plane_normal[mine].T, -closure[b], rcond=None)[0].clip(min=0)
    face_area = np.bincount(plane_row, weights=plane_area, minlength=len(face_particle))
    distance = np.linalg.norm(x[pairs[:, 1]] - x[pairs[:, 0]], axis=1)
    volume = np.zeros(n)
    np.add.at(volume, pairs[:, 0], area * distance / (2 * d))
    np.add.at(volume, pairs[:, 1], area * distance / (2 * d))
    np.add.at(volume, contacts[0][:, 0], contacts[1] * contacts[2] / d)      # the pyramids on the contacts
    _check_volumes(x, volume)
    return pairs, area, volume, face_area, contacts


def _lattice_cells(points, n):
    """The step s (n,) of the first n of ``points`` (the particles, then the images) whose cell is a cube (a square
    in 2D) of side s, NaN for the others: their 3^d - 1 nearest points are the sites of an axis-aligned lattice of
    step s about them, and no other point lies within sqrt(d) s (a point farther away cannot cut the cube). Near a
    wall on a lattice plane the images continue the lattice, so its particles' cells are cubes too."""
    d = points.shape[1]
    step = np.full(n, np.nan)
    shell = 3 ** d - 1
    if len(points) < shell + 2:
        return step
    x = points[:n]
    dist, neighbour = cKDTree(points).query(x, k=shell + 2)
    s = np.where(dist[:, 1] > 0, dist[:, 1], np.inf)           # (a point twice is no lattice)
    offset = (points[neighbour[:, 1:shell + 1]] - x[:, None]) / s[:, None, None]
    sites = np.round(offset)
    on_sites = (np.abs(offset - sites).max(axis=(1, 2)) < 1e-9) & (np.abs(sites).max(axis=(1, 2)) <= 1)
    codes = np.sort(((sites + 1) * 3 ** np.arange(d)).sum(axis=2), axis=1)
    complete = (codes == np.delete(np.arange(3 ** d), 3 ** d // 2)).all(axis=1)
    alone = dist[:, -1] > np.sqrt(d) * s * (1 + 1e-9)
    keep = on_sites & complete & alone
    step[keep] = s[keep]
    return step


def _diagram(points, n):
    """(pairs, area) of the cells of the first n of ``points`` (the particles, then the images that bound them):
    the lattice cells (:func:`_lattice_cells`) share faces of area s^(d-1) with their 2 d nearest particles; the
    diagram (qhull) of the other particles, the lattice particles within 2 s of them and all images gives every
    other face (a non-lattice cell's neighbours are non-lattice particles, images, or lattice particles at s)."""
    d = points.shape[1]
    step = _lattice_cells(points, n)
    lattice = np.isfinite(step)
    i, other = np.flatnonzero(lattice), np.flatnonzero(~lattice)
    pairs, area = [np.zeros((0, 2), int)], [np.zeros(0)]
    if len(i):
        j = cKDTree(points).query(points[i], k=2 * d + 1)[1][:, 1:]
        both = (j < n) & lattice[np.minimum(j, n - 1)]              # face neighbours that are lattice particles
        found = np.sort(np.stack([np.repeat(i, 2 * d), j.ravel()], axis=1)[both.ravel()], axis=1)
        found, first = np.unique(found, axis=0, return_index=True)   # each pair once
        pairs.append(found), area.append(np.repeat(step[i] ** (d - 1), 2 * d)[both.ravel()][first])
    if len(other):
        rim = np.zeros(n, bool)
        if len(i):
            rim[i] = cKDTree(points[other]).query(points[i], distance_upper_bound=2 * step[i].max())[0] <= 2 * step[i]
        context = np.concatenate([np.flatnonzero(~lattice | rim), np.arange(n, len(points))])    # and every image
        real = len(context) - (len(points) - n)
        try:
            found, face = cell_faces(points[context] - points[:n].mean(axis=0), real)   # qhull near the origin
        except QhullError as exc:
            raise ValueError(f"the particles' Voronoi diagram failed ({str(exc).splitlines()[0]}); the particles of "
                             f"a material must span {d} dimensions") from None
        found = context[found]
        mine = ~(lattice[found[:, 0]] & lattice[found[:, 1]])          # a face of a cell not a lattice cell's
        pairs.append(found[mine]), area.append(face[mine])
    pairs, area = np.concatenate(pairs), np.concatenate(area)
    order = np.lexsort(pairs.T[::-1])
    return pairs[order], area[order]


def _closure(x, pairs, area):
    """(N, d): sum_j A_ij e_ij of every cell (minus the vector area of its walls, for a closed cell)."""
    r = x[pairs[:, 1]] - x[pairs[:, 0]]
    r /= np.linalg.norm(r, axis=1)[:, None]
    closure = np.zeros(x.shape)
    np.add.at(closure, pairs[:, 0], area[:, None] * r)
    np.add.at(closure, pairs[:, 1], -area[:, None] * r)
    return closure


def _wall_contacts(x, h, pairs, area, walls, face_tag):
    """(pairs, area, (contacts, contact_area, contact_depth)) for the cells of interior particles that reach the
    wall between boundary particles (a curved wall sampled coarsely): the missing piece of the cell (its vector
    area, from the closure) lies on the wall of the boundary particle b within 1.5 h most nearly in its direction,
    and of b's face rows the one most nearly along it; the piece carries that row's condition (a contact), or, on
    an interface, is a face to b, so that the heat through it passes through b's interface face. A cell missing
    more than CONTACT of its area, or with no boundary particle within 1.5 h on that side, does not close:
    ValueError."""
    n = len(x)
    inner = np.setdiff1d(np.arange(n), walls.particle)
    total = np.bincount(pairs.ravel(), weights=np.repeat(area, 2), minlength=n)[inner]
    missing = -_closure(x, pairs, area)[inner]            # the vector area of the cell's wall piece
    size = np.linalg.norm(missing, axis=1)
    open_ = np.flatnonzero(size > CLOSURE * total)
    b, row = np.full(len(open_), -1), np.full(len(open_), -1)
    for k, near in enumerate(walls.tree.query_ball_point(x[inner[open_]], 1.5 * h[inner[open_]])):
        direction = missing[open_[k]] / size[open_[k]]
        offset = x[walls.owner[near]] - x[inner[open_[k]]]
        cosine = offset @ direction / np.maximum(np.linalg.norm(offset, axis=1), 1e-300)
        if len(near) and cosine.max() > 0:
            b[k] = walls.owner[near[int(np.argmax(cosine))]]
            rows = np.flatnonzero(walls.particle == b[k])
            row[k] = rows[int(np.argmax(walls.normal[rows] @ direction))]
    bad = (size[open_] > CONTACT * total[open_]) | (b < 0)
    if bad.any():
        k = open_[np.argmax(np.where(bad, size[open_] / total[open_], -1.0))]
        raise ValueError(f"the control volume of the particle at {plain(np.round(x[inner[k]], 12))} does not close "
                         f"(its faces miss {size[k] / total[k]:.2g} of their area): the boundary particles near it "
                         f"do not bound the body there; check their faces and normals, or use a smaller dx")
    on_interface = np.array(["|" in str(face_tag[r]) for r in row], dtype=bool)
    joined = np.stack([inner[open_[on_interface]], b[on_interface]], axis=1)
    wall = ~on_interface
    depth = np.einsum("kd,kd->k", x[b[wall]] - x[inner[open_[wall]]], walls.normal[row[wall]]).clip(min=0.0)
    contacts = (np.stack([inner[open_[wall]], row[wall]], axis=1).reshape(-1, 2), size[open_[wall]], depth)
    return np.concatenate([pairs, joined]), np.concatenate([area, size[open_[on_interface]]]), contacts


def _images(sources, lineage, x, h, walls):
    """(images, lineage) of the points ``sources`` on the inner side of the boundary faces within DEPTH h of them,
    mirrored across the faces' tangent planes (``lineage`` (m, k, d): the normals of the planes a source was
    mirrored across already), but those :meth:`_Walls.stray` refuses."""
    found = cKDTree(sources).query_ball_point(x[walls.particle], walls.depth[walls.slot[walls.particle]])
    row = np.repeat(np.arange(len(walls.particle)), [len(f) for f in found])
    near = np.concatenate([np.asarray(f, dtype=int) for f in found] + [np.zeros(0, int)])
    height = np.einsum("kd,kd->k", sources[near] - x[walls.particle[row]], walls.normal[row])    # < 0: inside
    inside = height < -1e-9 * walls.dx
    near, row, height = near[inside], row[inside], -height[inside]
    images = sources[near] + 2 * height[:, None] * walls.normal[row]
    lineage = np.concatenate([lineage[near], walls.normal[row][:, None, :]], axis=1)
    keep = ~walls.stray(images, height, lineage, near if sources is x else None)
    return images[keep], lineage[keep]


class _Walls:
    """The boundary particles of one material with their faces, and which points lie in the body by them."""

    REENTRANT = 0.25        # a particle within 1.5 h and this many h beyond a face makes its corner reentrant
    BESIDE = 0.75           # an image this many h near a boundary particle must lie on one of its planes
    ALONG = 0.9             # cosine: the nearest boundary particle to an image's foot has a face along its plane
    SAME = 0.5              # cosine: two particles' planes of one tag within 60 degrees are one wall

    def __init__(self, x, h, particle, normal):
        self.x, self.h, self.dx, self.particle, self.normal = x, h, h.min(), particle, normal
        self.owner, slot = np.unique(particle, return_inverse=True)
        order = np.argsort(slot, kind="stable")
        rank = np.empty(len(slot), int)
        rank[order] = np.arange(len(slot)) - np.searchsorted(slot[order], slot[order])
        self.normals = np.full((len(self.owner), rank.max(initial=0) + 1, x.shape[1]), np.nan)
        self.normals[slot, rank] = normal                       # (owners, rows, d), NaN where a particle has fewer
        self.rows = slot, rank                                  # each plane's (owner, row) there
        self.slot = np.full(len(x), -1)                          # each particle's owner number, -1 inside
        self.slot[self.owner] = np.arange(len(self.owner))
        self.tree, self.particles = cKDTree(x[self.owner]), cKDTree(x)
        inner, spacing = np.setdiff1d(np.arange(len(x)), self.owner), h[self.owner]
        if len(inner):          # a grading above 2 leaves the nearest inner particle farther than DEPTH h away
            spacing = np.maximum(spacing, h[inner[cKDTree(x[inner]).query(x[self.owner])[1]]])
        self.depth = DEPTH * spacing * (1 + 1e-9)       # the sources within it are mirrored across the owner's planes
        found = self.particles.query_ball_point(x[self.owner], 1.5 * h[self.owner])
        o = np.repeat(np.arange(len(self.owner)), [len(f) for f in found])
        q = np.concatenate([np.asarray(f, dtype=int) for f in found] + [np.zeros(0, int)])
        level = np.einsum("kd,krd->kr", x[q] - x[self.owner[o]], self.normals[o])
        self.reentrant = np.zeros(len(self.owner), bool)
        np.logical_or.at(self.reentrant, o, np.nan_to_num(level, nan=-np.inf).max(axis=1)
                         > self.REENTRANT * h[self.owner[o]])

    def inside_share(self, pairs, tag):
        r"""The share of each pair's face in the body: :math:`2^{-k}` for a pair on k common walls (the planes of
        one with a plane of the other of the same ``tag`` (per plane) and a normal within 60 degrees: a curved
        wall's neighbours share it, the two faces of an edge are two walls), but 3/4 on two walls that meet at a
        reentrant edge (beside each of the two particles, the body's particles lie beyond one wall beside the other:
        the union of the two sides)."""
        count, slot = np.zeros(len(pairs), int), self.slot
        both = np.flatnonzero((slot[pairs[:, 0]] >= 0) & (slot[pairs[:, 1]] >= 0))
        if not len(both):
            return np.ones(len(pairs))
        codes = np.unique(tag, return_inverse=True)[1]
        tags = np.full(self.normals.shape[:2], -1)
        tags[self.rows] = codes
        a, c = slot[pairs[both, 0]], slot[pairs[both, 1]]
        same = (tags[a][:, :, None] == tags[c][:, None, :]) & (tags[a][:, :, None] >= 0) & \
            (np.einsum("krd,kld->krl", np.nan_to_num(self.normals[a]), np.nan_to_num(self.normals[c])) > self.SAME)
        matched = same.any(axis=2)
        n = np.nan_to_num(self.normals[a])                      # a plane twice (rows of two interfaces on it) once
        twin = np.einsum("krd,kld->krl", n, n) > 1 - 1e-9
        earlier = np.tril(np.ones(twin.shape[1:], bool), k=-1)
        matched &= ~(twin & earlier[None] & matched[:, None, :]).any(axis=2)
        count[both] = matched.sum(axis=1)
        share = 0.5 ** count
        edge = np.flatnonzero(count[both] == 2)
        if len(edge):
            k = both[edge]
            first = np.argmax(matched[edge], axis=1)
            second = matched.shape[1] - 1 - np.argmax(matched[edge][:, ::-1], axis=1)
            n1, n2 = self.normals[a[edge], first], self.normals[a[edge], second]
            unit = (n1 - n2) / np.linalg.norm(n1 - n2, axis=1, keepdims=True)
            beside = [np.any([self.particles.query(self.x[pairs[k, e]] + sign * self.h[pairs[k, e], None] * unit)[0]
                              < 0.5 * self.h[pairs[k, e]] for sign in (1, -1)], axis=0) for e in (0, 1)]
            share[k[beside[0] & beside[1]]] = 0.75          # both on the reentrant edge (either way round)
        return share

    def stray(self, images, height, lineage, source=None):
        r"""Whether each image (``height`` beyond the last plane of its ``lineage``) is not the mirror image its
        planes make, by the faces of its nearest boundary particle b: it lies in the body (behind all of b's faces,
        :math:`(p - x_b)\cdot n_f < 0`, or behind any where b is a reentrant corner or edge), or beyond a face of
        b not in its lineage by less than its height (nearer that face's wall, beside a reentrant corner or on a
        curved wall: that wall's own images bound the cells there), or within BESIDE h of b and b off its own plane
        (a curved wall: the image would cut b's cell); or whose foot on its plane is nearest a boundary
        particle with no face along that plane (within ALONG of its normal: the plane runs on past its wall); or
        nearer a particle (not its ``source``, (m,) or None) than its plane: no particle lies beyond a wall's
        plane but beside a reentrant corner."""
        _, b = self.tree.query(images)
        normals = self.normals[b]
        level = np.einsum("kd,krd->kr", images - self.x[self.owner[b]], normals)
        valid = ~np.isnan(level)
        behind = valid & (level < -1e-9 * self.dx)
        inside = np.where(self.reentrant[b], behind.any(axis=1), (behind | ~valid).all(axis=1))
        own = (np.einsum("krd,kld->krl", np.nan_to_num(normals), lineage) > 1 - 1e-9).any(axis=2)
        nearer = valid & ~own & (level > 1e-9 * self.dx) & (level < height[:, None] * (1 - 1e-9))
        plane = lineage[:, -1]                                 # the image's own plane, ``height`` behind it
        _, f = self.tree.query(images - height[:, None] * plane)
        unwalled = ~(np.einsum("krd,kd->kr", np.nan_to_num(self.normals[f]), plane) > self.ALONG).any(axis=1)
        gap, q = self.particles.query(images, k=2)                # the nearest particle but the image's own
        mine = np.zeros(len(images), bool) if source is None else q[:, 0] == source
        crowded = np.where(mine, gap[:, 1], gap[:, 0]) < height * (1 - 1e-9)
        beside = self.x[self.owner[b]]
        off_plane = np.abs(np.einsum("kd,kd->k", images - beside, plane) - height) > 1e-9 * self.dx
        off = off_plane & (np.linalg.norm(images - beside, axis=1) < self.BESIDE * self.h[self.owner[b]])
        return inside | nearer.any(axis=1) | off | unwalled | crowded


def _check_volumes(x, volume):
    if not (volume > 0).all():
        i = int(np.argmin(volume))
        raise ValueError(f"the particle at {plain(np.round(x[i], 12))} has no control volume (no neighbour of its "
                         f"material shares a cell face with it): it is isolated; remove it or use a smaller dx")


def cell_faces(points, n, chunk=2 ** 20, tile=TILE):
    r"""(pairs (M, 2), A (M,)) of the bounded Voronoi faces between the first n of ``points``, from their Delaunay
    triangulation (qhull; numpy arrays throughout, ``chunk`` Delaunay facets at a time; more than ``tile`` of the
    first n in slabs, :func:`_slab_faces`).

    The face of a Delaunay edge (a, b) joins the circumcentres :math:`c_t` of the simplices about it: in 2D the
    segment between the two simplices of the edge; in 3D a polygon, whose area sums, over the Delaunay triangles
    (a, b, o) shared by simplices t and u, the signed triangles
    :math:`\tfrac12 \sigma\, e \cdot ((c_u - m) \times (c_t - m))` (m the edge's midpoint, e its unit vector,
    :math:`\sigma` the sign of the turn from u to t about e: of :math:`\det(b - a, o - a, p_t - p_u)`, p the
    simplices' apices). The circumcentres (:func:`_circumcentres`) of cospherical points (a lattice, triangulated
    by qhull's option Qt) agree to round-off, so the faces between them vanish. A face of an edge on the hull is
    unbounded and left out."""
    if n > tile:
        return _slab_faces(points, n, chunk, tile)
    pairs, area, hull, _ = _faces(points, n, chunk)
    return pairs[~hull], area[~hull]


def _slab_faces(points, n, chunk, tile):
    """:func:`cell_faces` in slabs across the widest extent of the first n points, ``tile`` of them each, made in
    threads (qhull lets go of the GIL). A slab's triangulation takes every point within a margin of it and gives the
    faces whose lower-numbered particle lies in the slab. It is exact when no particle of the slab is a vertex of a
    simplex whose circumsphere leaves the margin, nor of the triangulation's hull: then every simplex about such a
    particle is one of the whole set's (no point beyond the margin lies in its circumsphere) and they close around
    it, so its cell is the whole set's. Else, or where qhull fails, the slab is made again with twice the margin, up
    to every point."""
    x = points[:n]
    axis = int(np.argmax(np.ptp(x, axis=0)))
    spacing = (np.prod(np.ptp(x, axis=0)) / n) ** (1 / x.shape[1])
    if not spacing > 0:                                        # flat: one triangulation
        return cell_faces(points, n, chunk, tile=n)
    count = -(-n // tile)
    cuts = np.quantile(x[:, axis], np.arange(1, count) / count)
    slab = np.searchsorted(cuts, x[:, axis], side="right")
    coordinate = points[:, axis]

    def one(j):
        if not (slab == j).any():
            return np.zeros((0, 2), int), np.zeros(0)
        lo, hi = (cuts[j - 1] if j else -np.inf), (cuts[j] if j < count - 1 else np.inf)
        margin = 2.5 * spacing
        while True:
            low, high = lo - margin, hi + margin
            whole = low <= coordinate.min() and high > coordinate.max()
            near = np.arange(len(points)) if whole else np.flatnonzero((coordinate >= low) & (coordinate < high))
            real = np.count_nonzero(near < n)
            try:
                pairs, area, hull, touched = _faces(points[near], real, chunk, (axis, -np.inf if whole else low,
                                                                                np.inf if whole else high))
            except QhullError:
                if whole:
                    raise
            else:
                if whole or not touched[:real][slab[near[:real]] == j].any():
                    pairs = near[pairs]
                    keep = (slab[pairs[:, 0]] == j) & ~hull
                    return pairs[keep], area[keep]
            margin *= 2

    with ThreadPoolExecutor(max_workers=resolve_threads()) as pool:
        parts = list(pool.map(one, range(count)))
    return np.concatenate([p for p, _ in parts]), np.concatenate([a for _, a in parts])


def _faces(points, n, chunk, bounds=(0, -np.inf, np.inf)):
    """(pairs (M, 2), A (M,), hull (M,), touched (P,)) of the Delaunay edges between the first n of ``points``
    (:func:`cell_faces`): whether an edge is on the hull, and whether a point is a vertex of the hull or of a simplex
    whose circumsphere leaves ``bounds`` (axis, low, high)."""
    d = points.shape[1]
    tri = Delaunay(points)
    centre, radius = _circumcentres(tri, chunk)
    simplex, neighbour = tri.simplices, tri.neighbors
    axis, low, high = bounds
    others = np.array([[c for c in range(d + 1) if c != k] for k in range(d + 1)])    # a facet's columns
    size = len(points)

    def facets(t, k):
        """The vertices (m, d) of the facet of simplex t opposite its vertex k."""
        return np.take_along_axis(simplex[t], others[k], axis=1)

    edges = [(0, 1, 1.0)] if d == 2 else [(0, 1, 1.0), (1, 2, 1.0), (0, 2, -1.0)]   # (a, b, the turn's sign)
    keys, parts = [], []
    for lo in range(0, len(simplex), chunk):
        t, k = np.nonzero(neighbour[lo:lo + chunk] > np.arange(lo, min(lo + chunk, len(simplex)))[:, None])
        t += lo                                                        # each inner facet once, from its t < u
        u = neighbour[t, k]
        facet = facets(t, k)
        if d == 3:
            apex_t, apex_u = simplex[t, k], simplex[u, np.argmax(neighbour[u] == t[:, None], axis=1)]
            x0 = points[facet[:, 0]]
            turn = np.sign(np.einsum("kd,kd->k", np.cross(points[facet[:, 1]] - x0, points[facet[:, 2]] - x0),
                                     points[apex_t] - points[apex_u]))
        for a, b, sign in edges:
            a, b = facet[:, a], facet[:, b]
            real = np.maximum(a, b) < n
            if d == 2:
                keys.append(_edge_key(a[real], b[real], size))
                parts.append(np.linalg.norm(centre[u[real]] - centre[t[real]], axis=1))
                continue
            a, b, ct, cu = a[real], b[real], centre[t[real]], centre[u[real]]
            e = points[b] - points[a]                                     # the turn is about b - a
            m = points[a] + 0.5 * e
            keys.append(_edge_key(a, b, size))
            parts.append(0.5 * sign * turn[real] * np.einsum("kd,kd->k", e, np.cross(cu - m, ct - m))
                         / np.linalg.norm(e, axis=1))
    edge, which = np.unique(np.concatenate(keys), return_inverse=True)
    area = np.abs(np.bincount(which, weights=np.concatenate(parts), minlength=len(edge)))
    hull = facets(*np.nonzero(neighbour < 0))
    on_hull = np.isin(edge, np.concatenate([_edge_key(hull[:, a], hull[:, b], size) for a, b, _ in edges]))
    touched = np.zeros(size, bool)
    touched[hull.ravel()] = True
    touched[simplex[(centre[:, axis] - radius <= low) | (centre[:, axis] + radius >= high)].ravel()] = True
    return np.stack([edge // size, edge % size], axis=1), area, on_hull, touched


def _circumcentres(tri, chunk):
    r"""(T, d) the circumcentres and (T,) circumradii of the simplices of the Delaunay triangulation ``tri``:
    relative to a vertex x_0,
    :math:`c - x_0 = \frac{|a|^2\, b^\perp - |b|^2\, a^\perp}{2\, a \times b}` in 2D and
    :math:`\frac{|a|^2\, b \times c + |b|^2\, c \times a + |c|^2\, a \times b}{2\, a \cdot (b \times c)}` in 3D
    (a, b, c the edges from x_0), precise to round-off of the simplex's size; those of flat simplices (qhull's
    option Qt makes them between cospherical points) from their lifted hyperplanes, which they share with their
    cospherical neighbours."""
    points, simplex, lifted = tri.points, tri.simplices, tri.equations
    d = points.shape[1]
    centre = -lifted[:, :d] / (2 * tri.paraboloid_scale * lifted[:, d:d + 1])
    for lo in range(0, len(simplex), chunk):
        x0 = points[simplex[lo:lo + chunk, 0]]
        e = [points[simplex[lo:lo + chunk, k]] - x0 for k in range(1, d + 1)]
        square = [np.einsum("kd,kd->k", v, v) for v in e]
        if d == 2:
            (a, b), (aa, bb) = e, square
            det = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
            numerator = np.stack([aa * b[:, 1] - bb * a[:, 1], bb * a[:, 0] - aa * b[:, 0]], axis=1)
        else:
            (a, b, c), (aa, bb, cc) = e, square
            bc = np.cross(b, c)
            det = np.einsum("kd,kd->k", a, bc)
            numerator = aa[:, None] * bc + bb[:, None] * np.cross(c, a) + cc[:, None] * np.cross(a, b)
        solid = np.abs(det) > 1e-9 * np.max(square, axis=0) ** (d / 2)
        centre[lo:lo + chunk][solid] = x0[solid] + numerator[solid] / (2 * det[solid, None])
    return centre, np.linalg.norm(centre - points[simplex[:, 0]], axis=1)


def _edge_key(a, b, size):
    """A number for each edge (a, b) of a set of ``size`` points, the same either way round."""
    return np.minimum(a, b).astype(np.int64) * size + np.maximum(a, b)
