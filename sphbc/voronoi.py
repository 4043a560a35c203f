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
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ._core._voronoi import clip_cells
from .messages import plain
from .neighbours import as_positions, as_radius, query_neighbours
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
NEIGHBOURS = {2: 12, 3: 32}     # the nearest points a cell is clipped by first (:func:`cell_faces`)
LAST = 2048        # a cell not safe with this many candidates keeps the faces no farther point can cut
UNBOUNDED = 1e3    # a face is left out where it reaches this many times the farthest point's distance away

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
    pairs, area = cell_faces(np.vstack([x, images]), n)
    area = area * walls.inside_share(pairs, plane_tag)      # a face on walls: the body holds that share of it
    keep = area > 1e-12 * dx ** (d - 1)
    pairs, area = pairs[keep], area[keep]
    pairs, area, contacts = _wall_contacts(x, h, pairs, area, walls, plane_tag)
    contacts = (np.stack([contacts[0][:, 0], plane_row[contacts[0][:, 1]]], axis=1).reshape(-1, 2), *contacts[1:])
    closure = _closure(x, pairs, area)
    normals = np.nan_to_num(walls.normals).transpose(0, 2, 1)         # (owners, d, planes): least squares, min norm
    inverse = np.linalg.pinv(normals, rcond=np.finfo(float).eps * max(normals.shape[1:]))
    plane_area = np.einsum("opd,od->op", inverse, -closure[walls.owner])[walls.rows].clip(min=0)
    face_area = np.bincount(plane_row, weights=plane_area, minlength=len(face_particle))
    distance = np.linalg.norm(x[pairs[:, 1]] - x[pairs[:, 0]], axis=1)
    pyramid = np.repeat(area * distance / (2 * d), 2)
    volume = np.bincount(pairs.ravel(), weights=pyramid, minlength=n) + \
        np.bincount(contacts[0][:, 0], weights=contacts[1] * contacts[2] / d, minlength=n)   # and on the contacts
    _check_volumes(x, volume)
    return pairs, area, volume, face_area, contacts


def _closure(x, pairs, area):
    """(N, d): sum_j A_ij e_ij of every cell (minus the vector area of its walls, for a closed cell)."""
    r = x[pairs[:, 1]] - x[pairs[:, 0]]
    r /= np.linalg.norm(r, axis=1)[:, None]
    flux = area[:, None] * r
    return np.stack([np.bincount(pairs[:, 0], weights=flux[:, c], minlength=len(x))
                     - np.bincount(pairs[:, 1], weights=flux[:, c], minlength=len(x)) for c in range(x.shape[1])],
                    axis=1)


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
    row, near = _within(x[walls.particle], walls.depth[walls.slot[walls.particle]], sources)
    height = np.einsum("kd,kd->k", sources[near] - x[walls.particle[row]], walls.normal[row])    # < 0: inside
    inside = height < -1e-9 * walls.dx
    near, row, height = near[inside], row[inside], -height[inside]
    images = sources[near] + 2 * height[:, None] * walls.normal[row]
    once = np.unique(np.column_stack([near, np.round(images / (1e-9 * walls.dx))]), axis=0, return_index=True)[1]
    near, row, height, images = near[once], row[once], height[once], images[once]   # the planes of a flat wall: once
    lineage = np.concatenate([lineage[near], walls.normal[row][:, None, :]], axis=1)
    keep = ~walls.stray(images, height, lineage, near if sources is x else None)
    return images[keep], lineage[keep]


def _within(centres, radius, points):
    """(row, index) of the ``points`` within ``radius`` (one a centre; to 1e-9 of it, inclusive) of each of the
    ``centres``: from the cell-list search, one octave of radii at a time (its cells are as large as the largest
    radius it is asked for)."""
    rows, found = [np.zeros(0, int)], [np.zeros(0, int)]
    points, radius = as_positions(points), radius * (1 + 1e-9)
    octave = np.floor(np.log2(radius / radius.min())) if len(centres) else np.zeros(0)
    for level in np.unique(octave):
        mine = np.flatnonzero(octave == level)
        indptr, index = query_neighbours(as_positions(centres[mine]), as_radius(radius[mine], len(mine)), points,
                                         np.full(len(points), 0.5 * radius[mine].min()))   # max(radius, that)
        rows.append(np.repeat(mine, np.diff(indptr))), found.append(index.astype(int))
    return np.concatenate(rows), np.concatenate(found)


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
        o, q = _within(x[self.owner], 1.5 * h[self.owner], x)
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


def cell_faces(points, n, threads=None):
    """(pairs (M, 2), A (M,)) of the Voronoi faces between the first n of ``points`` (2D or 3D), each pair (i, j)
    once with i < j, in order; a face that reaches UNBOUNDED times the farthest point's distance away from its
    cell's point (a cell on the points' hull is not bounded) is left out, and so is a face of a cell that LAST
    candidates do not make safe that reaches beyond half the farthest one's distance.

    Each cell is clipped (:mod:`sphbc._core._voronoi`, in ``threads``) by the bisector planes of its NEIGHBOURS
    nearest points, and again by four times as many where they do not make it safe (the next point farther than
    twice its farthest vertex), up to LAST or every point; ``2 ** 22`` candidates at a time. Two points at one
    place are refused."""
    points = np.ascontiguousarray(points, dtype=float)
    threads = resolve_threads(threads)
    tree = cKDTree(points)
    todo, count = np.arange(n, dtype=np.int64), NEIGHBOURS[points.shape[1]]
    pairs, area = [np.zeros((0, 2), np.int64)], [np.zeros(0)]
    while len(todo):
        count = min(count, len(points))
        everything, left, step = count == len(points), [], max(1, 2 ** 22 // count)
        for lo in range(0, len(todo), step):
            sites = todo[lo:lo + step]
            distance, candidate = tree.query(points[sites], k=[count] if count == 1 else count, workers=threads)
            box = distance.max(axis=1) * (UNBOUNDED if everything else 1.0)
            face, status = clip_cells(points, sites, np.asarray(candidate, np.int64), box,
                                      2 if everything else int(count >= LAST), threads)
            if (status < 0).any():
                raise MemoryError("no memory left for the scratch of the particles' cells")
            for code, problem in ((3, "another point lies at the same place"),
                                  (2, "its cell has more faces or corners than cells are made with (256, 128 a face)")):
                if (status == code).any():
                    raise ValueError(f"the point at {plain(np.round(points[sites[status == code][0]], 12))}: "
                                     f"{problem}; check the particles for repeated or stray points")
            done = status == 0
            if not done.all():
                left.append(sites[~done])
                sites, face, candidate = sites[done], face[done], candidate[done]
            keep = (face > 0) & (candidate < n) & (candidate > sites[:, None])
            pairs.append(np.stack([sites[np.nonzero(keep)[0]], candidate[keep]], axis=1)), area.append(face[keep])
        todo, count = np.concatenate(left + [np.zeros(0, np.int64)]), 4 * count
    pairs, area = np.concatenate(pairs), np.concatenate(area)
    order = np.lexsort(pairs.T[::-1])
    return pairs[order], area[order]
