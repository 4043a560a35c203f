r"""Graded particle spacing in 2D: a size field, boundary particles along it, interior particles on nested lattices.

The size field :math:`h(x)` is a function of the position, or from a spacing per material,

.. math:: h(x) = \min_m \big(h_m + (g - 1)\, d_m(x)\big),

with :math:`d_m(x)` the distance to material m's part (0 inside it) and g the grading: neighbouring spacings
differ by at most the factor g (the size fields of gmsh's "Distance" and "Threshold" work so). The boundary of each
material's part is cut at its corners and at every corner of the other parts that lies on it (so that the parts'
particles coincide on their interfaces), and each piece gets :math:`N = \mathrm{round}(\int ds / h)` segments of
equal :math:`\int ds / h`. Interior particles are the sites of the lattices of spacing :math:`2^k h_0` (each
holding the sites of the coarser ones; :math:`h_0` the smallest spacing) where :math:`2^k h_0 \le h < 2^{k+1} h_0`,
at least MARGIN h from the boundary. A particle's volume is its control volume (:func:`sphbc.voronoi.
control_volumes`): the volumes sum to the shape's area, as its cells tile it.

Graded sets are solved with ``laplacian="voronoi"``; the kernel Laplacians take one smoothing length and refuse them.
"""
import math

import numpy as np

from .. import voronoi
from ..messages import plain
from ..particles import ParticleSet
from .bodies import bodies
from .extras import shapely
from .fill import BAND, MARGIN, check_spacing, spacing
from .units import check_count

DENSE = 4           # integration points of int ds / h per smallest spacing along a boundary piece


def size_field(dx, pieces, grading=1.3):
    """(h, h0): the size field h(points (n, 2)) -> (n,) of ``dx`` (a function of the points, or {material: spacing}
    graded away from each material's part of ``pieces`` {material: shapely region}) and its smallest value h0."""
    if not (isinstance(grading, (int, float)) and not isinstance(grading, bool) and 1 < grading <= 3):
        raise ValueError(f"grading={plain(grading)} must be a number in (1, 3]: the largest ratio of neighbouring "
                         f"spacings (1.3: each spacing at most 30 % larger than the one beside it)")
    if callable(dx):
        def h(points):
            values = np.broadcast_to(np.asarray(dx(np.asarray(points, float)), dtype=float), (len(points),))
            if not (np.isfinite(values).all() and values.min(initial=1.0) > 0):
                k = int(np.argmin(np.where(np.isfinite(values), values, -np.inf)))
                raise ValueError(f"the spacing function gives {plain(values[k])} at {plain(np.asarray(points)[k])}: "
                                 f"it must be positive and finite in the whole shape")
            return values

        corners = np.concatenate([np.asarray(ring.coords) for piece in pieces.values()
                                  for part in shapely.get_parts(piece) for ring in [part.exterior, *part.interiors]])
        box = np.array(shapely.MultiPolygon([p for piece in pieces.values() for p in shapely.get_parts(piece)]).bounds)
        probe = np.stack([g.ravel() for g in np.meshgrid(*[np.linspace(box[a], box[a + 2], 65) for a in (0, 1)])], 1)
        return h, float(min(h(corners).min(), h(probe).min()))
    if not isinstance(dx, dict) or not dx:
        raise ValueError(f"a graded dx is a function of the points or a table {{material: spacing}}; got {plain(dx)}")
    unknown = sorted(set(dx) - set(pieces))
    missing = sorted(set(pieces) - set(dx))
    if unknown or missing:
        raise ValueError(f"dx names the materials {sorted(dx)}; the shape has {sorted(pieces)}: give one spacing "
                         f"for each material" + (f" (no material {unknown[0]!r})" if unknown else ""))
    sizes = {m: spacing(v) for m, v in dx.items()}
    for piece in pieces.values():
        shapely.prepare(piece)

    def h(points):
        where = shapely.points(np.asarray(points, float))
        return np.min([sizes[m] + (grading - 1) * shapely.distance(piece, where) for m, piece in pieces.items()],
                      axis=0)

    return h, min(sizes.values())


def graded_segments(poly, closed, h, h0, nodes):
    """The boundary particles of a piece of boundary (a polyline from corner to corner, without them; a ``closed``
    ring with its first point): the ``nodes`` (m, 2) that lie on it, and between them N = round(int ds / h)
    segments (at least 3 on a closed ring) of equal int ds / h each; each stretch computed from its end that sorts
    first, so that a stretch shared by two parts gets the same points in both."""
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    scale = 1e-9 * max(cum[-1], np.abs(poly).max())
    cuts = {0.0: poly[0], cum[-1]: poly[-1]}
    for p in nodes:                                    # the nodes on the polyline, at their arc length
        t = np.clip(np.einsum("kd,kd->k", p - poly[:-1], np.diff(poly, axis=0)) / np.maximum(seg**2, 1e-300), 0, 1)
        gap = np.linalg.norm(poly[:-1] + t[:, None] * np.diff(poly, axis=0) - p, axis=1)
        k = int(np.argmin(gap))
        at = cum[k] + t[k] * seg[k]
        if gap[k] <= scale and min(abs(at - c) for c in cuts) > scale:
            cuts[at] = p
    ends = sorted(cuts)
    out = [cuts[at] for at in ends[1:-1]] + ([poly[0]] if closed else [])
    for a, b in zip(ends[:-1], ends[1:]):
        m = max(8, int(math.ceil((b - a) / h0 * DENSE)))
        s = np.linspace(a, b, m + 1)
        if tuple(cuts[b]) < tuple(cuts[a]):            # from the end that sorts first
            s = s[::-1]
        inverse = 1 / h(_at(poly, cum, s))
        integral = np.concatenate([[0.0], np.cumsum(0.5 * (inverse[1:] + inverse[:-1]) * np.abs(np.diff(s)))])
        n = max(3 if closed and len(ends) == 2 else 1, int(round(integral[-1])))
        out += list(_at(poly, cum, np.interp(integral[-1] * np.arange(1, n) / n, integral, s)))
    return np.array(out).reshape(-1, poly.shape[1])


def _at(poly, cum, s):
    """Points at arc lengths ``s`` along a polyline with cumulative lengths ``cum``."""
    k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(poly) - 2)
    w = ((s - cum[k]) / np.maximum(cum[k + 1] - cum[k], 1e-300))[:, None]
    return poly[k] * (1 - w) + poly[k + 1] * w


def nested_interior(boundary, region, h, h0):
    """Interior particles: the sites of the lattice of spacing 2^k h0 (origin-aligned, so each holds the coarser
    ones' sites) where 2^k h0 <= h < 2^(k+1) h0, inside ``region`` and at least MARGIN h from the boundary."""
    lower, upper = np.array(region.bounds[:2]), np.array(region.bounds[2:])
    start, stop = np.floor(lower / h0).astype(int) - 1, np.ceil(upper / h0).astype(int) + 1
    index = np.stack([g.ravel() for g in np.meshgrid(*[np.arange(a, b + 1) for a, b in zip(start, stop)],
                                                     indexing="ij")], axis=1)
    sites = index * h0
    inside = shapely.contains_xy(region, sites[:, 0], sites[:, 1])
    index, sites = index[inside], sites[inside]
    local = h(sites)
    level = np.clip(np.floor(np.log2(local / h0 * (1 + 1e-9))), 0, 30).astype(int)
    on = ((index % (2 ** level)[:, None]) == 0).all(axis=1)
    index, sites, local = index[on], sites[on], local[on]
    distance, _ = boundary.distance_and_side(sites, BAND * local.max())
    keep = distance >= MARGIN * local * (1 - 1e-9)
    return sites[keep], local[keep]


def graded_particles(pieces, curves, dx, grading=1.3, relax=False):
    """ParticleSet of the 2D regions ``pieces`` {material: shapely region} bounded by ``curves``, at the graded
    spacing ``dx`` (see :func:`size_field`), joined where the materials touch (:func:`sphbc.geometry.bodies`)."""
    from .polygon import sample_region
    if relax:
        raise ValueError("relax=True is not available on graded spacing (the relaxation moves particles towards one "
                         "spacing); give a number dx to relax, or relax=False")
    h, h0 = size_field(dx, pieces, grading)
    area = sum(piece.area for piece in pieces.values())
    check_count(area, 2, h0, f"the shape of area {area:.6g} (its lattice of the smallest spacing)")
    nodes = np.unique(np.concatenate([np.asarray(ring.coords) for piece in pieces.values()
                                      for part in shapely.get_parts(piece)
                                      for ring in [part.exterior, *part.interiors]]), axis=0)
    sets = []
    for material, region in pieces.items():
        shapely.prepare(region)
        boundary = sample_region(region, curves, h0,
                                 segments=lambda poly, closed: graded_segments(poly, closed, h, h0, nodes))
        check_spacing(boundary, h0)
        interior, local = nested_interior(boundary, region, h, h0)
        if not len(interior):
            raise ValueError(f"the spacing leaves no interior particle in {material!r}: use a smaller spacing there")
        x = np.concatenate([boundary.x, interior])
        local = np.concatenate([h(boundary.x), local])
        nb = len(boundary.x)
        sets.append(ParticleSet(x, local**2, np.arange(len(x)) < nb, dx=h0, material=material, spacing=local,
                                faces=(boundary.face_particle, boundary.face_tag, boundary.face_normal,
                                       boundary.face_area)))
    ps = sets[0] if len(sets) == 1 else bodies(*sets)
    out = ParticleSet(ps.x, voronoi.control_volumes(ps).volume, ps.is_boundary, dx=h0, faces=ps.faces,
                      material=ps.material, interface_pairs=ps.interface_pairs, spacing=ps.spacing)
    voronoi.same_cells(out, ps)
    return out

