r"""Control volumes of a particle set: the particles' Voronoi cells, bounded by mirror images across the set's own
boundary faces (METHOD.md section 10), one material at a time.

Each particle i is a control volume of volume :math:`V_i`; two particles of one material whose cells share a face
of area :math:`A_{ij}` (a length in 2D, 1 in 1D) are neighbours. The face is perpendicular to :math:`x_j - x_i`
and halves it, so the two-point flux :math:`k A_{ij} (T_j - T_i) / |x_j - x_i|` is exact for linear fields, and
a cell closes, :math:`\sum_j A_{ij} e_{ij} + \sum_f A_f n_f = 0` (e the unit vector to j, f its wall faces). The
particles within ``depth`` dx of each boundary face are mirrored across the face's tangent plane, so the diagram
is symmetric about the wall there and the cells of particles on the wall end on it (images that land in the
body beside a reentrant corner, or beside a boundary particle of a curved wall, are dropped: :func:`_images`); the areas of a particle's
wall faces (one per row of the face table) follow from the closure of its cell, and its volume from the pyramids
on its shared faces, :math:`V_i = \frac{1}{d}\sum_j A_{ij} |x_j - x_i| / 2` (its walls pass through
:math:`x_i`). Interfaces are walls of each material's cells: each side has its own control volume.
"""
import weakref
from dataclasses import dataclass

import numpy as np
from scipy.spatial import QhullError, Voronoi, cKDTree

from .messages import plain


@dataclass(frozen=True)
class ControlVolumes:
    """The cells of a particle set: ``pairs`` (M, 2) of neighbours, the ``area`` (M,) of their shared face and
    their ``distance`` (M,); the ``volume`` (N,) of every cell and the ``face_area`` of every row of the face
    table (its wall face)."""
    pairs: np.ndarray
    area: np.ndarray
    distance: np.ndarray
    volume: np.ndarray
    face_area: np.ndarray


DEPTH = 2.0        # particles within DEPTH dx of a boundary face are mirrored across it
LANDED = 0.75      # an image within LANDED dx of a particle beyond its plane, or of a wall particle off it, is dropped
CLOSURE = 1e-6     # a cell whose faces do not close to this fraction of their area is an error

_cells = weakref.WeakKeyDictionary()


def control_volumes(particles):
    """The :class:`ControlVolumes` of ``particles`` (made once per set: sets are immutable)."""
    if particles not in _cells:
        ps, parts = particles, []
        for material in sorted(set(particles.material.tolist())):
            index = np.flatnonzero(ps.material == material)
            rows = np.flatnonzero(ps.material[ps.face_particle] == material)
            local = np.searchsorted(index, ps.face_particle[rows])
            make = _segments if ps.dim == 1 else _mirrored
            pairs, area, volume, face_area = make(ps.x[index], ps.dx, local, ps.face_normal[rows], ps.face_tag[rows])
            parts.append((index[pairs], area, index, volume, rows, face_area))
        pairs = np.concatenate([p[0] for p in parts])
        volume, face_area = np.empty(ps.n), np.empty(len(ps.face_particle))
        for _, _, index, v, rows, a in parts:
            volume[index], face_area[rows] = v, a
        distance = np.linalg.norm(ps.x[pairs[:, 1]] - ps.x[pairs[:, 0]], axis=1)
        cells = ControlVolumes(pairs, np.concatenate([p[1] for p in parts]), distance, volume, face_area)
        for array in (cells.pairs, cells.area, cells.distance, cells.volume, cells.face_area):
            array.flags.writeable = False
        _cells[particles] = cells
    return _cells[particles]


def _segments(x, dx, face_particle, face_normal, face_tag):
    """1D cells: from each particle half way to its neighbours; a wall face has area 1."""
    order = np.argsort(x[:, 0], kind="stable")
    pairs = np.stack([order[:-1], order[1:]], axis=1)
    half = 0.5 * np.diff(x[order, 0])
    volume = np.zeros(len(x))
    np.add.at(volume, pairs[:, 0], half)
    np.add.at(volume, pairs[:, 1], half)
    _check_volumes(x, volume)
    return pairs, np.ones(len(pairs)), volume, np.ones(len(face_particle))


def _mirrored(x, dx, face_particle, face_normal, face_tag):
    """2D and 3D cells of one material, bounded by mirror images across its boundary faces."""
    n, d = x.shape
    if n < d + 2:
        raise ValueError(f"a material has {n} particles; control volumes need at least {d + 2} in {d}D: use a "
                         f"smaller dx")
    tree, grid = cKDTree(x), 1e-9 * dx
    images, sources = [], x
    for _ in range(d):                         # images of images close the cells at edges and corners
        sources = _images(sources, x, tree, dx, face_particle, face_normal)
        images.append(sources)
    images = np.unique(np.round(np.concatenate(images) / grid), axis=0) * grid
    try:
        pairs, area = ridges(Voronoi(np.vstack([x, images])), n)
    except QhullError as exc:
        raise ValueError(f"the particles' Voronoi diagram failed ({str(exc).splitlines()[0]}); the particles of a "
                         f"material must span {d} dimensions") from None
    tags = [set() for _ in range(n)]
    for b, tag in zip(face_particle.tolist(), face_tag.tolist()):
        tags[b].add(tag)
    walls = np.array([len(tags[a] & tags[c]) for a, c in pairs.tolist()], dtype=int)
    area = area / 2.0 ** walls                  # a face on k walls: its images hold the rest
    keep = area > 1e-12 * dx ** (d - 1)
    pairs, area = pairs[keep], area[keep]
    r = x[pairs[:, 1]] - x[pairs[:, 0]]
    distance = np.linalg.norm(r, axis=1)
    closure = np.zeros((n, d))
    np.add.at(closure, pairs[:, 0], area[:, None] * r / distance[:, None])
    np.add.at(closure, pairs[:, 1], -area[:, None] * r / distance[:, None])
    face_area = np.zeros(len(face_particle))
    for b in np.unique(face_particle):
        rows = np.flatnonzero(face_particle == b)
        face_area[rows] = np.linalg.lstsq(face_normal[rows].T, -closure[b], rcond=None)[0].clip(min=0)
    total = np.bincount(pairs.ravel(), weights=np.repeat(area, 2), minlength=n)
    inner = np.setdiff1d(np.arange(n), face_particle)
    defect = np.linalg.norm(closure[inner], axis=1) / np.maximum(total[inner], 1e-300)
    if len(inner) and defect.max() > CLOSURE:
        i = inner[np.argmax(defect)]
        raise ValueError(f"the control volume of the particle at {plain(np.round(x[i], 12))} does not close (its "
                         f"faces miss {defect.max():.2g} of their area): the boundary particles near it do not bound "
                         f"the body there; check their faces and normals, or use a smaller dx")
    volume = np.zeros(n)
    np.add.at(volume, pairs[:, 0], area * distance / (2 * d))
    np.add.at(volume, pairs[:, 1], area * distance / (2 * d))
    _check_volumes(x, volume)
    return pairs, area, volume, face_area


def _images(sources, x, tree, dx, face_particle, face_normal):
    """The mirror images of the points ``sources`` on the inner side of the boundary faces within DEPTH dx of them,
    across the faces' tangent planes, but those within LANDED dx of a particle of x (``tree``) that lies beyond
    the plane (the image landed in the body, beside a reentrant corner) or of a boundary particle off the plane
    (a curved wall: the image would cut that particle's cell)."""
    found = cKDTree(sources).query_ball_point(x[face_particle], DEPTH * dx)
    row = np.repeat(np.arange(len(face_particle)), [len(f) for f in found])
    near = np.concatenate([np.asarray(f, dtype=int) for f in found] + [np.zeros(0, int)])
    height = np.einsum("kd,kd->k", sources[near] - x[face_particle[row]], face_normal[row])    # < 0: inside
    inside = height < -1e-9 * dx
    near, row = near[inside], row[inside]
    images = sources[near] - 2 * height[inside, None] * face_normal[row]
    distance, nearest = tree.query(images)
    level = np.einsum("kd,kd->k", x[nearest] - x[face_particle[row]], face_normal[row])
    wall = np.zeros(len(x), bool)
    wall[face_particle] = True
    stray = (level > 1e-9 * dx) | (wall[nearest] & (level < -1e-9 * dx))
    return images[~(stray & (distance < LANDED * dx))]


def _check_volumes(x, volume):
    if not (volume > 0).all():
        i = int(np.argmin(volume))
        raise ValueError(f"the particle at {plain(np.round(x[i], 12))} has no control volume (no neighbour of its "
                         f"material shares a cell face with it): it is isolated; remove it or use a smaller dx")


def ridges(vor, n):
    """(pairs (M, 2), A (M,)) of the bounded Voronoi faces between the first n points: lengths in 2D, polygon
    areas in 3D (vertices ordered by angle about their centre in the face's plane)."""
    keep = np.flatnonzero((vor.ridge_points < n).all(axis=1))
    vertices = [vor.ridge_vertices[k] for k in keep]
    bounded = np.array([-1 not in r for r in vertices], dtype=bool)
    keep, vertices = keep[bounded], [r for r, ok in zip(vertices, bounded) if ok]
    pairs = vor.ridge_points[keep]
    counts = np.array([len(r) for r in vertices], dtype=int)
    points = vor.vertices[np.concatenate(vertices + [[]]).astype(int)]
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(int)
    if vor.points.shape[1] == 2:
        return pairs, np.linalg.norm(points[starts + 1] - points[starts], axis=1)
    ridge = np.repeat(np.arange(len(vertices)), counts)
    centre = np.zeros((len(vertices), 3))
    np.add.at(centre, ridge, points)
    centre /= counts[:, None]
    normal = vor.points[pairs[:, 1]] - vor.points[pairs[:, 0]]
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    e1 = np.cross(normal, np.where(np.abs(normal[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
    e1 /= np.linalg.norm(e1, axis=1)[:, None]
    e2 = np.cross(normal, e1)
    rel = points - centre[ridge]
    angle = np.arctan2(np.einsum("kd,kd->k", rel, e2[ridge]), np.einsum("kd,kd->k", rel, e1[ridge]))
    order = np.lexsort((angle, ridge))
    rel, ridge = rel[order], ridge[order]
    following = np.arange(len(rel)) + 1
    following[np.cumsum(counts) - 1] = starts
    cross = np.einsum("kd,kd->k", np.cross(rel, rel[following]), normal[ridge])
    return pairs, 0.5 * np.abs(np.bincount(ridge, weights=cross, minlength=len(vertices)))
