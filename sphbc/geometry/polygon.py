"""2D shapes: polygons with holes, and any region bounded by segments and circular arcs.

A region is a shapely polygon (or multipolygon) together with the exact curves its boundary lies on
(:class:`Segment`, :class:`Circle`). Each boundary ring is cut where the curve it follows changes (at
corners), every piece gets an integer number of equal arc-length segments close to dx, and corner
particles lie on both pieces with the normal of each (as ``geometry.box`` does).
"""
import math

import numpy as np

from ..messages import plain
from .extras import shapely
from .fill import Collector, along, assemble, equal_segments, spacing
from .units import check_count

SAMPLES_PER_DX = 8          # dense boundary samples per dx (distance and side of lattice sites)


class Segment:
    """Straight edge from ``a`` to ``b`` with a tag; its normal is the right-hand one of a -> b."""

    def __init__(self, a, b, tag):
        self.a, self.b, self.tag = np.asarray(a, float), np.asarray(b, float), tag
        t = self.b - self.a
        self.unit = t / np.linalg.norm(t)

    def distance(self, p):
        s = np.clip((p - self.a) @ (self.b - self.a) / np.dot(self.b - self.a, self.b - self.a), 0.0, 1.0)
        return np.linalg.norm(p - (self.a + s[:, None] * (self.b - self.a)), axis=1)

    def project(self, p):
        return self.a + np.outer((p - self.a) @ self.unit, self.unit)

    def normal(self, p):
        return np.broadcast_to([self.unit[1], -self.unit[0]], p.shape)


class Circle:
    """Circle of ``radius`` about ``center`` with a tag; its normal points away from the centre."""

    def __init__(self, center, radius, tag):
        self.center, self.radius, self.tag = np.asarray(center, float), float(radius), tag

    def distance(self, p):
        return np.abs(np.linalg.norm(p - self.center, axis=1) - self.radius)

    def project(self, p):
        return self.center + self.radius * self.normal(p)

    def normal(self, p):
        rel = p - self.center
        return rel / np.linalg.norm(rel, axis=1, keepdims=True)


def ring_curves(ring, tags, name):
    """Segments of a closed vertex ring with one tag or one tag per edge (edge k joins vertex k and k + 1)."""
    ring = np.asarray(ring, dtype=float)
    if ring.ndim != 2 or ring.shape[1] != 2 or len(ring) < 3 or not np.isfinite(ring).all():
        raise ValueError(f"{name} must be a list of at least 3 finite (x, y) vertices; got shape {ring.shape}")
    if np.allclose(ring[0], ring[-1]) and len(ring) > 3:
        ring = ring[:-1]
    edge_tags = [tags] * len(ring) if isinstance(tags, str) else list(tags)
    if len(edge_tags) != len(ring) or not all(isinstance(t, str) and t for t in edge_tags):
        raise ValueError(f"the tags of {name} must be one string or a list of {len(ring)} non-empty strings "
                         f"(one per edge); got {tags!r}")
    nxt = np.roll(ring, -1, axis=0)
    short = np.linalg.norm(nxt - ring, axis=1)
    if short.min() <= 1e-12 * np.abs(ring).max():
        k = int(np.argmin(short))
        raise ValueError(f"{name} repeats vertex {k} at {plain(ring[k])}; remove the duplicate")
    return ring, [Segment(a, b, t) for a, b, t in zip(ring, nxt, edge_tags)]


def polygon_region(outer, holes=(), tags=None):
    """(shapely polygon, segments) of an outer ring with holes, checked: simple rings, holes inside, apart."""
    names = ["outer"] + [f"hole{k}" for k in range(len(holes))]
    if tags is None:
        tags = names
    elif isinstance(tags, str) or len(tags) != len(names):
        raise ValueError(f"tags must be None or a list with one entry per ring ({len(names)}: outer first, "
                         f"then each hole); got {tags!r}")
    rings, curves = [], []
    for ring, tag, name in zip([outer, *holes], tags, names):
        ring, segments = ring_curves(ring, tag, name)
        shape = shapely.Polygon(ring)
        if not shape.is_valid:
            raise ValueError(f"{name} is not a simple ring ({shapely.is_valid_reason(shape)}); "
                             f"give its vertices in order around the boundary without crossing edges")
        rings.append(shape)
        if shape.exterior.is_ccw != (name == "outer"):    # normals out of the region: outer ring counter-clockwise
            segments = [Segment(c.b, c.a, c.tag) for c in segments]
        curves += segments
    for k, hole in enumerate(rings[1:]):
        if not rings[0].contains(hole):
            raise ValueError(f"hole{k} is not inside the outer ring; every hole must lie within it")
        for j, other in enumerate(rings[1:k + 1]):
            if hole.intersects(other):
                raise ValueError(f"hole{j} and hole{k} overlap or touch; join them into one hole")
    region = shapely.Polygon(rings[0].exterior.coords, [r.exterior.coords for r in rings[1:]])
    return region, curves


def _walk(coords, start, stop, closed):
    """Vertices from index start to stop along a ring of len(coords) vertices (all of them if closed)."""
    m = len(coords)
    count = m if closed else (stop - start) % m or m
    return coords[(start + np.arange(count + 1)) % m]


def edge_owners(curves, midpoints, outward, tolerance):
    """The curve each edge of a region's ring lies on (its midpoint, outward normal): the nearest one.

    Where curves of several parts lie within ``tolerance`` of the nearest (their edges coincide), the rule
    is, first, a curve whose normal points out of the region (the edge bounds that part from its inside,
    e.g. A's edge in A - B where an edge of B coincides with it) and then the curve named last in
    ``curves`` (the part named last in the expression, as for materials). Curves' normals point out of
    their parts (:func:`polygon_region` orients the rings so).
    """
    distance = np.array([c.distance(midpoints) for c in curves])
    with np.errstate(invalid="ignore", divide="ignore"):             # a midpoint at a circle's centre
        facing = np.array([np.einsum("nd,nd->n", c.normal(midpoints), outward) > 0 for c in curves])
    rank = 2.0 * facing + np.arange(len(curves))[:, None] / len(curves)
    return np.argmax(np.where(distance <= distance.min(axis=0) + tolerance, rank, -1.0), axis=0)


def intersection(a, b, p):
    """The point (1, 2) where the curves a and b cross, nearest p: alternating projections from p."""
    for _ in range(50):
        p = b.project(a.project(p))
    return p


def on_crossings(points, curves, tolerance):
    """The points (m, 2) moved to where the two nearest curves that cross there meet (curves within ``tolerance``;
    the second one not parallel to the first), or onto the one curve near them: a corner of a part, taken from
    its polygon (a circle's is a chord near it), where it lies exactly (:func:`intersection`)."""
    out = np.array(points, float)
    if not len(out) or not curves:
        return out
    distance = np.array([c.distance(out) for c in curves])
    for k in range(len(out)):
        near = [curves[c] for c in np.argsort(distance[:, k]) if distance[c, k] <= tolerance]
        if not near:
            continue
        p = out[k:k + 1]
        n0 = near[0].normal(near[0].project(p))[0]
        crossing = [c for c in near[1:] if abs(c.normal(c.project(p))[0] @ n0) < 1 - 1e-9]
        out[k] = (intersection(near[0], crossing[0], p) if crossing else near[0].project(p))[0]
    return out


def sample_region(region, curves, dx, segments=None):
    """Boundary particles and dense samples of a shapely (multi)polygon whose edges lie on ``curves``; each piece
    from corner to corner gets equal segments close to dx, or the points ``segments(polyline, closed)`` gives
    (:func:`sphbc.geometry.graded.graded_segments`)."""
    if segments is None:
        def segments(poly, closed):
            return equal_segments(poly, dx, closed)[0]
    out, samples, sample_normal, pieces = Collector(), [], [], []
    tolerance = 1e-9 * max(np.ptp(np.reshape(region.bounds, (2, 2)), axis=0))
    for poly in shapely.get_parts(region):
        poly = shapely.geometry.polygon.orient(poly, 1.0)        # exterior counter-clockwise, holes clockwise
        for ring in [poly.exterior, *poly.interiors]:
            coords = np.asarray(ring.coords)[:-1]
            coords = np.roll(coords, -np.lexsort(coords.T[::-1])[0], axis=0)   # a ring starts where it starts in
            #                                                  any region that shares it (materials meet there)
            nxt = np.roll(coords, -1, axis=0)
            t = (nxt - coords) / np.linalg.norm(nxt - coords, axis=1, keepdims=True)
            outward = np.stack([t[:, 1], -t[:, 0]], axis=1)
            owner = edge_owners(curves, (coords + nxt) / 2, outward, tolerance)
            corners = np.flatnonzero(owner != np.roll(owner, 1))
            closed = not len(corners)
            starts = [0] if closed else corners
            sign = {}
            for k, start in enumerate(starts):
                stop = start if closed else corners[(k + 1) % len(corners)]
                curve = curves[owner[start]]
                run = (start + np.arange((stop - start) % len(coords) or len(coords))) % len(coords)
                sign[start] = 1.0 if np.sum(curve.normal((coords[run] + nxt[run]) / 2) * outward[run]) >= 0 else -1.0
                vertices = _walk(coords, start, stop, closed)
                inner = curve.project(segments(vertices, closed))
                out.add(inner, [(curve.tag, sign[start] * curve.normal(inner))])
                length = np.sum(np.linalg.norm(np.diff(vertices, axis=0), axis=1))
                nd = max(3, int(math.ceil(length / dx * SAMPLES_PER_DX)))
                dense = curve.project(along(vertices, np.arange(nd + 1) / nd)[0])
                samples.append(dense)
                sample_normal.append(sign[start] * np.asarray(curve.normal(dense)))
                pieces.append((0.5 * (dense[1:] + dense[:-1]), np.linalg.norm(np.diff(dense, axis=0), axis=1),
                               [curve.tag] * nd))
            if closed:
                continue
            for k, c in enumerate(corners):
                before, after = curves[owner[c - 1]], curves[owner[c]]
                prev_start = corners[k - 1]
                p = intersection(before, after, coords[c:c + 1])
                faces = [(before.tag, sign[prev_start] * before.normal(p)[0]), (after.tag, sign[c] * after.normal(p)[0])]
                if faces[0][0] == faces[1][0] and np.abs(faces[0][1] - faces[1][1]).max() < 1e-9:
                    faces = faces[:1]
                out.add(p, [(t, n[None]) for t, n in faces])
    centres, lengths, tags = zip(*pieces)
    return out.boundary(np.concatenate(samples), np.concatenate(sample_normal), dx / SAMPLES_PER_DX,
                        (np.concatenate(centres), np.concatenate(lengths), sum(tags, [])))


def particles_of_region(region, curves, dx, relax=False, material=None, segments=None):
    """ParticleSet of a 2D region bounded by ``curves`` (see :func:`sample_region`, with ``segments``)."""
    dx = spacing(dx)
    if region.is_empty or region.area <= 0:
        raise ValueError("the shape is empty; check the parts and the operations combining them")
    check_count(region.area, 2, dx, f"the shape of area {region.area:.6g}")
    boundary = sample_region(region, curves, dx, segments)
    lower, upper = np.array(region.bounds[:2]), np.array(region.bounds[2:])
    shapely.prepare(region)
    return assemble(boundary, dx, lower, upper, relax=relax, material=material,
                    contains=lambda p: shapely.contains_xy(region, p[:, 0], p[:, 1]))


def polygon(outer, dx, holes=(), tags=None, material=None, relax=False):
    """Particles of a polygon with holes; vertices are particles, each edge has equal segments close to dx.

    Parameters
    ----------
    outer, holes : sequences of (x, y) vertices, either orientation
    dx : float
    tags : None or list
        None gives "outer", "hole0", "hole1", ...; otherwise one entry per ring (outer first), each a
        string or a list with one string per edge (edge k joins vertex k and k + 1 as given).
    """
    region, curves = polygon_region(outer, holes, tags)
    return particles_of_region(region, curves, dx, relax=relax, material=material)
