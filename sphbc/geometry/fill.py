"""From boundary particles to a particle set: lattice interior, clipped Voronoi volumes, checks.

Every shape generator (polygon, CSG, surface mesh) places its boundary particles on the boundary (with
the tools here: equal segments along curves, a collector of particles and faces) and hands them here
with dense samples of the boundary (points and outward normals). The interior is the
lattice ``lower + dx * i`` clipped to the sites at least ``dx / 2`` inside (no slivers); a particle's
volume is the part of the domain nearer to it than to any other particle (its Voronoi cell clipped
to the domain), measured on sub-cells of the lattice near the boundary and exactly ``dx^d`` away from it.
"""
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from ..messages import plain, rounded_down
from ..particles import ParticleSet
from .relax import relax_interior

MARGIN = 0.5        # interior particles keep at least MARGIN * dx from the boundary
BAND = 2.5          # sites nearer than BAND * dx to the boundary get measured volumes
SUBCELLS = {2: 4, 3: 2}
SHIFT = np.array([1e-3, 2e-3, 3e-3])   # sub-cells per lattice cell and axis for the volume measure (even: faces on the lattice split cells evenly)


@dataclass
class Boundary:
    """Boundary particles with their face table, and dense samples of the boundary.

    ``samples`` lie on the boundary at most ``spacing`` apart (well below dx), ``sample_normal`` are
    their outward normals. They give the distance to the boundary and its side, the sign of
    (p - s) . n for the nearest sample s. Sharp edges and corners carry their own samples with the
    pseudo-normal (the sum of the normals of the faces meeting there; Baerentzen & Aanaes, IEEE TVCG
    11, 2005) and no face sample lies nearer than ``spacing`` to them, so that a point beyond an
    edge, even in the plane of one of its faces, is outside.
    """
    x: np.ndarray
    face_particle: np.ndarray
    face_tag: np.ndarray
    face_normal: np.ndarray
    samples: np.ndarray
    sample_normal: np.ndarray
    spacing: float
    face_area: np.ndarray

    def __post_init__(self):
        self.tree = cKDTree(self.samples)

    def distance_and_side(self, points, upper=np.inf):
        """(distance, signed offset) of each point: offset < 0 inside, > 0 outside; (inf, nan) beyond ``upper``."""
        dist, near = self.tree.query(points, distance_upper_bound=upper, workers=-1)
        found = np.flatnonzero(np.isfinite(dist))
        side = np.full(len(points), np.nan)
        side[found] = np.einsum("nd,nd->n", points[found] - self.samples[near[found]], self.sample_normal[near[found]])
        return dist, side


class Collector:
    """Boundary particles with their faces, appended as a generator makes them."""

    def __init__(self):
        self.x, self.particle, self.tag, self.normal, self.count = [], [], [], [], 0

    def add(self, points, faces):
        """``faces`` is a list of (tag, normals (n, d)), each a face of all the n points."""
        for tag, normal in faces:
            self.particle.append(self.count + np.arange(len(points)))
            self.tag += [tag] * len(points)
            self.normal.append(normal)
        self.x.append(points)
        self.count += len(points)

    def points(self, dim):
        """The particles added so far (n, dim)."""
        return np.concatenate(self.x) if self.x else np.zeros((0, dim))

    def boundary(self, samples, sample_normal, spacing, pieces):
        """The :class:`Boundary` of the particles added, with the given dense samples; ``pieces`` (centres,
        measures, tags) tile the boundary in small pieces that give the face areas (:func:`face_areas`)."""
        x, particle, tag = np.concatenate(self.x), np.concatenate(self.particle), np.asarray(self.tag, dtype=object)
        return Boundary(x, particle, tag, np.concatenate(self.normal), samples, sample_normal, spacing,
                        face_areas(x, particle, tag, *pieces))


def face_areas(x, face_particle, face_tag, centres, measures, tags):
    """The area (length in 2D) of the face table's rows: each small piece of the boundary (its centre,
    area and tag) goes to the nearest particle with a face of that tag, so each particle gets the part of
    the face nearer to it than to the others (a Voronoi cell on the face; split evenly between its rows of
    that tag at a corner of one tag) and a face's rows sum to its area."""
    area = np.zeros(len(face_particle))
    tags = np.asarray(tags, dtype=object)
    for tag in set(face_tag.tolist()):
        rows = np.flatnonzero(face_tag == tag)
        owners, row_owner = np.unique(face_particle[rows], return_inverse=True)   # a corner may have 2 rows of a tag
        nearest = cKDTree(x[owners]).query(centres[tags == tag], workers=-1)[1]
        share = np.bincount(nearest, weights=measures[tags == tag], minlength=len(owners))
        area[rows] = (share / np.bincount(row_owner, minlength=len(owners)))[row_owner]
    return area


def along(poly, fractions):
    """Points at the given fractions of the arc length of a polyline (n, d), and the segment of each."""
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.asarray(fractions) * cum[-1]
    edge = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
    w = ((s - cum[edge]) / seg[edge])[:, None]
    return poly[edge] * (1 - w) + poly[edge + 1] * w, edge


def on_polyline(poly, points):
    """(segment, t, gap) of each point (m, d) nearest a polyline (n, d): the segment k of the polyline nearest it,
    the fraction t along it of the foot and the distance to the foot."""
    step = np.diff(poly, axis=0)
    t = np.clip(np.einsum("nkd,kd->nk", points[:, None] - poly[None, :-1], step)
                / np.maximum(np.einsum("kd,kd->k", step, step), 1e-300), 0, 1)
    gap = np.linalg.norm(poly[None, :-1] + t[..., None] * step[None] - points[:, None], axis=2)
    k = np.argmin(gap, axis=1) if len(points) else np.zeros(0, int)
    rows = np.arange(len(points))
    return k, t[rows, k], gap[rows, k]


def equal_segments(poly, step, closed):
    """The points of an integer number (>= 1, closed: >= 3) of equal arc-length segments close to ``step``
    along a polyline, without its ends (they are corners; a closed one has none), and the segment of each."""
    n = max(3 if closed else 1, int(round(np.sum(np.linalg.norm(np.diff(poly, axis=0), axis=1)) / step)))
    fractions = np.arange(n + 1) / n
    return along(poly, fractions[:-1] if closed else fractions[1:-1])


def spacing(dx):
    """dx as a float, refused unless a positive finite number."""
    if isinstance(dx, bool) or not isinstance(dx, (int, float, np.number)) or not (np.isfinite(dx) and dx > 0):
        raise ValueError(f"dx={plain(dx)} must be a positive finite spacing")
    return float(dx)


def check_spacing(boundary, dx):
    """Refuse boundary particles closer than 0.4 dx: dx is larger than the thinnest feature there."""
    pairs = cKDTree(boundary.x).query_pairs(0.4 * dx, output_type="ndarray")
    if len(pairs):
        gap = np.linalg.norm(boundary.x[pairs[:, 0]] - boundary.x[pairs[:, 1]], axis=1)
        i, j = pairs[np.argmin(gap)]
        raise ValueError(f"dx = {plain(dx)} m is larger than the thinnest feature near "
                         f"{plain(np.round(boundary.x[i], 12))} m: boundary particles of {_tags_of(boundary, i)} and "
                         f"{_tags_of(boundary, j)} come within {gap.min():.3g} m of each other there; use dx <= "
                         f"{largest_dx(gap.min(), boundary.x.shape[1])} m (sphbc's lengths are in metres: dx too, "
                         f"whatever unit the shape was drawn in)")


def largest_dx(thickness, d):
    """A dx that leaves interior particles in a part ``thickness`` thick, rounded down: they keep MARGIN dx from
    both walls, and a lattice of spacing dx has a site in every slab at least sqrt(d) dx wide, so
    dx <= thickness / (2 MARGIN + sqrt(d)) does."""
    return plain(rounded_down(thickness / (2 * MARGIN + np.sqrt(d))))


def thickness(boundary):
    """About how thick the shape is where it is thickest: the largest distance from a boundary face to the nearest
    face (of its 24 nearest) that looks the other way (normals more than 120 degrees apart); 0 if none does."""
    p, n = boundary.x[boundary.face_particle], boundary.face_normal
    dist, near = cKDTree(p).query(p, k=min(24, len(p)))
    facing = np.einsum("fd,fkd->fk", n, n[near]) < -0.5
    across = np.where(facing, dist, np.inf).min(axis=1)
    return float(across[np.isfinite(across)].max(initial=0.0))


def _tags_of(boundary, i):
    return "'" + "+".join(sorted(set(boundary.face_tag[boundary.face_particle == i]))) + "'"


def lattice(lower, upper, dx):
    """Sites ``lower + dx * i`` (i from -2) covering [lower, upper] padded by two cells; (sites, shape)."""
    start = np.asarray(lower, float) - 2 * dx
    shape = tuple(int(c) for c in np.ceil((np.asarray(upper) - start) / dx + 1e-9).astype(int) + 3)
    axes = [start[a] + dx * np.arange(n) for a, n in enumerate(shape)]
    return np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=1), shape


def inside_sites(boundary, sites, shape, dx, contains=None):
    """(inside, distance) of lattice sites; distance is inf beyond BAND * dx.

    ``contains`` (exact, e.g. shapely's) decides if given; else, near the boundary, the side of the
    nearest sample, and the connected far regions of the lattice take the side of one of their sites.
    """
    dist, side = boundary.distance_and_side(sites, BAND * dx)
    if contains is not None:
        return contains(sites), dist
    band = np.isfinite(dist)
    inside = np.zeros(len(sites), bool)
    inside[band] = side[band] < 0
    far = ~band
    if far.any():
        labels = ndimage.label(far.reshape(shape))[0].ravel()
        ids, picks = np.unique(labels, return_index=True)
        verdict = np.zeros(ids.max() + 1, bool)
        verdict[ids] = boundary.distance_and_side(sites[picks])[1] < 0
        inside[far] = verdict[labels[far]]
    return inside, dist


def assemble(boundary, dx, lower, upper, contains=None, relax=False, material=None):
    """ParticleSet of the boundary particles and the lattice sites inside at >= MARGIN * dx from the boundary.

    With ``relax`` the interior particles are moved to a more uniform distribution first
    (:func:`sphbc.geometry.relax.relax_interior`), and every volume is then measured.
    """
    check_spacing(boundary, dx)
    d = boundary.x.shape[1]
    sites, shape = lattice(lower, upper, dx)
    inside, dist = inside_sites(boundary, sites, shape, dx, contains)
    keep = inside & (dist >= MARGIN * dx * (1 - 1e-9))      # a site exactly MARGIN dx away stays, at any scale
    interior = sites[keep]
    if not len(interior):
        width = thickness(boundary)
        raise ValueError(f"dx={plain(dx)} leaves no interior particle: the shape is thinner than about dx "
                         f"everywhere" + (f" (at most about {plain(rounded_down(width, 3))} thick); use dx <= "
                                          f"{largest_dx(width, d)}" if width > 0 else "; use a smaller dx"))
    measured = np.isfinite(dist) | (inside if relax else False)
    sub = inside_subcells(boundary, sites[measured], dx, contains, inside[measured], dist[measured])
    if relax:
        interior = relax_interior(boundary, interior, sub, dx, MARGIN)
    x = np.concatenate([boundary.x, interior])
    nb = len(boundary.x)
    unmeasured = np.concatenate([np.zeros(nb), np.where(measured[keep], 0.0, dx**d)])
    volume = measured_volumes(cKDTree(x), len(x), sub, dx, unmeasured)
    return ParticleSet(x, volume, np.arange(len(x)) < nb, dx=dx, material=material,
                       faces=(boundary.face_particle, boundary.face_tag, boundary.face_normal, boundary.face_area))


def measured_volumes(tree, n, sub, dx, extra=0.0):
    """Volume of the domain nearest to each of the n particles of ``tree``, counted on the inside sub-cell
    centres ``sub``, plus ``extra``; a particle whose clipped cell holds no sub-cell centre (at a sharp
    corner) keeps half a sub-cell."""
    cell = (dx / SUBCELLS[sub.shape[1]]) ** sub.shape[1]
    volume = np.bincount(tree.query(sub, workers=-1)[1], minlength=n) * cell + extra
    return np.maximum(volume, 0.5 * cell)


def inside_subcells(boundary, cells, dx, contains, cell_inside=None, cell_distance=None):
    """Centres of the sub-cells of the given lattice cells that lie inside the domain.

    A cell whose centre is farther from the boundary than its sub-cell centres are from it
    (``cell_distance``) takes its centre's side (``cell_inside``) without a search.
    """
    d = cells.shape[1]
    m = SUBCELLS[d]
    offsets = np.stack([g.ravel() for g in np.meshgrid(*[(np.arange(m) + 0.5) / m - 0.5] * d,
                                                       indexing="ij")], axis=1) * dx
    # a shift of 1e-3 sub-cell (other per axis) keeps sub-cell centres off the bisectors of lattice particles,
    # so that no centre is equally near two particles and the volumes do not hang on round-off
    offsets += SHIFT[:d] * dx / m
    sub = (cells[:, None, :] + offsets[None]).reshape(-1, d)
    if contains is not None:
        return sub[contains(sub)]
    inside = np.zeros((len(cells), m**d), bool)
    unsure = np.ones(len(cells), bool)
    if cell_distance is not None:
        unsure = cell_distance <= np.linalg.norm(offsets, axis=1).max()
        inside[~unsure] = cell_inside[~unsure, None]
    inside[unsure] = (boundary.distance_and_side(sub.reshape(len(cells), m**d, d)[unsure].reshape(-1, d))[1]
                      < 0).reshape(-1, m**d)
    return sub[inside.ravel()]
