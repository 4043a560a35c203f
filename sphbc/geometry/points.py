"""Particle clouds from other SPH codes: find the boundary particles and their normals from the cloud alone.

A particle is on the boundary when it lies on (or within 0.3 dx of) the boundary of the convex hull
of its neighbours within 2 dx: an interior particle has neighbours on every side, about dx deep.
The normal is first minus the kernel-gradient sum sum_j V_j grad_i W_ij (it points to where
neighbours are missing), then refined by a local fit: the least-variance direction of the boundary
neighbours within 1.3 dx (a plane or line through them), turned to the side of the first estimate.
Volumes, unless given, are the Voronoi cells of the cloud clipped at the boundary particles' tangent
planes (measured on sub-cells, as :mod:`sphbc.geometry.fill` does).
"""
import numpy as np
from scipy.spatial import ConvexHull, QhullError, cKDTree

from ..kernels import WendlandC2
from ..messages import plain
from ..neighbours import as_positions
from ..particles import ParticleSet
from .fill import Boundary, inside_subcells, lattice, measured_volumes

HULL_RADIUS = 2.0       # neighbours whose convex hull is tested, in dx
DEPTH = 0.3             # a particle deeper than this inside that hull is interior, in dx
FIT_RADIUS = 1.3        # boundary neighbours of the normal fit, in dx
SUPPORT = 2.0           # kernel support of the first normal, in dx


def _directions(d):
    """Unit directions covering the circle (every 7.5 degrees) or the sphere (150 Fibonacci points)."""
    if d == 2:
        angle = np.arange(48) * 2 * np.pi / 48
        return np.stack([np.cos(angle), np.sin(angle)], axis=1)
    k = np.arange(150) + 0.5
    z = 1 - 2 * k / 150
    phi = np.pi * (3 - np.sqrt(5)) * k
    return np.stack([np.sqrt(1 - z**2) * np.cos(phi), np.sqrt(1 - z**2) * np.sin(phi), z], axis=1)


def _surely_interior(x, i, j, dx):
    """Particles with a neighbour at least 0.3 dx + 2 dx sin(theta) out along every direction of a set whose
    directions are within theta of any direction: their hull depth is >= 0.3 dx without computing the hull."""
    u = _directions(x.shape[1])
    theta = {2: np.pi / 48, 3: 0.24}[x.shape[1]]   # covering radius of the directions (3D: 0.222 sampled)
    order = np.argsort(i, kind="stable")
    i, j = i[order], j[order]
    starts = np.flatnonzero(np.concatenate([[True], np.diff(i) > 0]))
    reach = np.full((len(x), len(u)), -np.inf)
    for chunk in np.array_split(np.arange(len(starts)), max(1, len(i) * len(u) // 20_000_000)):
        lo, hi = starts[chunk[0]], (starts[chunk[-1] + 1] if chunk[-1] + 1 < len(starts) else len(i))
        projection = (x[j[lo:hi]] - x[i[lo:hi]]) @ u.T
        reach[i[starts[chunk]]] = np.maximum.reduceat(projection, starts[chunk] - lo, axis=0)
    return reach.min(axis=1) >= (DEPTH + HULL_RADIUS * 2 * np.sin(theta / 2)) * dx


def _hull_depth(x, tree, dx, skip):
    """Signed depth of each particle inside the convex hull of its neighbours (< 0: outside it); inf where skipped."""
    depth = np.full(len(x), np.inf)
    todo = np.flatnonzero(~skip)
    for i, near in zip(todo, tree.query_ball_point(x[todo], HULL_RADIUS * dx)):
        near = [j for j in near if j != i]
        try:
            planes = ConvexHull(x[near]).equations
        except (QhullError, ValueError):          # too few or flat neighbours: an edge of the cloud
            depth[i] = -np.inf
            continue
        depth[i] = np.min(-(planes[:, :-1] @ x[i] + planes[:, -1]))
    return depth


def _fitted_normals(x, rough, boundary, dx):
    """Least-variance direction of each boundary particle's boundary neighbours, on the side of ``rough``."""
    b = np.flatnonzero(boundary)
    tree = cKDTree(x[b])
    normal = rough.copy()
    for i, near in zip(b, tree.query_ball_point(x[b], FIT_RADIUS * dx)):
        if len(near) < x.shape[1]:
            continue
        points = x[b[near]]
        n = np.linalg.svd(points - points.mean(axis=0))[2][-1]
        normal[i] = n if n @ rough[i] >= 0 else -n
    return normal


def _clipped_voronoi(x, tree, boundary, normal, dx):
    """Volumes of the cloud's Voronoi cells inside the tangent planes of the boundary particles."""
    clip = Boundary(x[boundary], None, None, None, x[boundary], normal[boundary], spacing=0.0, face_area=None)
    cells, _ = lattice(x.min(axis=0), x.max(axis=0), dx)
    cells = cells[np.isfinite(tree.query(cells, distance_upper_bound=dx)[0])]
    return measured_volumes(tree, len(x), inside_subcells(clip, cells, dx, None), dx)


def from_points(x, dx=None, volumes=None, tags=None, material=None):
    """ParticleSet of a cloud with no boundary flags or normals (e.g. exported by another SPH code).

    Parameters
    ----------
    x : (N, d) array, d = 2 or 3
    dx : float, optional
        Mean spacing; default the median distance to the nearest particle.
    volumes : float or (N,) array, optional
        Default the Voronoi cells clipped at the boundary (see the module notes).
    tags : None or callable
        None gives "surface"; a callable of (positions, normals) of the boundary particles returns
        their tags.
    """
    x = as_positions(x, "x")
    n, d = x.shape
    if d not in (2, 3):
        raise ValueError(f"x must hold 2D or 3D positions; got {d} coordinates")
    if n < 2 * 3**d:
        raise ValueError(f"x has {n} particles; a cloud needs at least {2 * 3**d} to tell its boundary")
    tree = cKDTree(x)
    nearest, which = tree.query(x, 2)
    if nearest[:, 1].min() <= 0:
        k = int(np.argmin(nearest[:, 1]))
        raise ValueError(f"particles {k} and {int(which[k, 1])} of x coincide at {plain(np.round(x[k], 12))}; "
                         f"remove the duplicates")
    if dx is None:
        dx = float(np.median(nearest[:, 1]))
    if not (np.isfinite(dx) and dx > 0):
        raise ValueError(f"dx={plain(dx)} must be a positive finite spacing")
    kernel = WendlandC2(dim=d)
    h = SUPPORT * dx / kernel.radius_scale
    pairs = tree.query_pairs(max(SUPPORT, HULL_RADIUS) * dx, output_type="ndarray")
    i, j = np.concatenate([pairs[:, 0], pairs[:, 1]]), np.concatenate([pairs[:, 1], pairs[:, 0]])
    xij = x[i] - x[j]
    grad = kernel.grad_W(xij, np.linalg.norm(xij, axis=1), h)
    rough = -np.stack([np.bincount(i, grad[:, a], n) for a in range(d)], axis=1)
    length = np.linalg.norm(rough, axis=1)
    rough /= np.where(length > 0, length, 1.0)[:, None]
    boundary = _hull_depth(x, tree, dx, _surely_interior(x, i, j, dx)) < DEPTH * dx
    if boundary.all():
        raise ValueError("every particle of x looks like a boundary particle; is dx close to the cloud's spacing?")
    normal = _fitted_normals(x, rough, boundary, dx)
    if volumes is None:
        volumes = _clipped_voronoi(x, tree, boundary, normal, dx)
    names = np.full(n, "", dtype=object)
    if tags is None:
        names[boundary] = "surface"
    elif callable(tags):
        given = np.asarray(tags(x[boundary], normal[boundary]), dtype=object)
        if given.shape != (boundary.sum(),):
            raise ValueError(f"the tags callable must return one tag per boundary particle ({boundary.sum()}); "
                             f"got shape {given.shape}")
        names[boundary] = given
    else:
        raise ValueError(f"tags must be None or a callable of (positions, normals); got {tags!r}")
    return ParticleSet(x, volumes, boundary, normals=normal, tags=names, dx=dx, material=material)
