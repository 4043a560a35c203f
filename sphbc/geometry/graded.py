r"""Graded particle spacing in 2D and 3D: a size field, boundary particles along it, interior particles on nested
lattices.

The size field :math:`h(x)` is a function of the position, or from a spacing per material,

.. math:: h(x) = \min_m \big(h_m + (g - 1)\, d_m(x)\big),

with :math:`d_m(x)` the distance to material m's part (0 inside it) and g the grading: neighbouring spacings
differ by at most the factor g (the size fields of gmsh's "Distance" and "Threshold" work so). Interior particles
are the sites of the lattices of spacing :math:`2^k h_0` (each holding the sites of the coarser ones; :math:`h_0`
the smallest spacing) where :math:`2^k h_0 \le h < 2^{k+1} h_0`, at least MARGIN h from the boundary. In 2D the
boundary of each material's part is cut at its corners and at every corner of the other parts that lies on it (so
that the parts' particles coincide on their interfaces), and each piece gets :math:`N = \mathrm{round}(\int ds / h)`
segments of equal :math:`\int ds / h`. In 3D planar patches and sharp edges along the axes take the nested
lattices' sites at h / g, other edges equal segments of int ds / (h / g), curved patches a Poisson-disk sample of
radius 0.85 h (:func:`sphbc.geometry.surface.sample_surface`). A particle's volume is its control volume
(:func:`sphbc.voronoi.control_volumes`), so that the volumes sum to the shape's, as its cells tile it.

A function of the points is taken as it is: it should grow by at most g - 1 per unit length, as the nested
lattices are built from the coarsest down on that assumption (a function that varies faster may get coarser
sites than it asks for where it dips).

With ``relax=True`` the interior particles move so that the spacing follows the size field smoothly
(:func:`relaxed`). Graded sets are solved with the conservative ``laplacian="voronoi"`` or a kernel Laplacian whose
pair terms take :math:`h_{ij} = (h_i + h_j)/2` (:attr:`sphbc.operators.Laplacian.graded`).
"""
import copy
import math

import numpy as np
from scipy.spatial import cKDTree

from .. import voronoi
from ..messages import plain
from ..particles import ParticleSet
from .bodies import bodies
from .extras import shapely
from .fill import MARGIN, SHIFT, SUBCELLS, along, check_spacing, on_polyline, spacing
from .relax import relax_interior

DENSE = 4           # integration points of int ds / h per smallest spacing along a boundary piece


class Grading:
    """A graded spacing over the parts ``pieces`` {material: shapely region (2D) or closed trimesh (3D)}: the size
    field ``h(points, material=None)`` (``material``: the points lie in that material's part), its smallest value
    ``h0``, and the ``nodes`` (the parts' corners) where boundary pieces are cut.

    ``dx`` is a function of the points (n, d) -> (n,) or {material: spacing}, graded away from each material's
    part by ``grading`` (distances exact in 2D; in 3D to samples of the parts' surfaces at most h0 apart). In 2D
    the parts' boundary ``curves``, if given, give the nodes' ``exact`` places, where the curves cross
    (:func:`sphbc.geometry.polygon.on_crossings`; ``nodes`` are the polygons' corners, found on the pieces).
    """

    def __init__(self, dx, pieces, grading=1.3, curves=None):
        if not (isinstance(grading, (int, float)) and not isinstance(grading, bool) and 1 < grading <= 3):
            raise ValueError(f"grading={plain(grading)} must be a number in (1, 3]: the largest ratio of neighbouring "
                             f"spacings (1.3: each spacing at most 30 % larger than the one beside it)")
        self.pieces, self.grading, self.factor = pieces, float(grading), 1.0
        self.dim = 2 if all(isinstance(p, shapely.Geometry) for p in pieces.values()) else 3
        vertices = np.concatenate([_vertices(piece) for piece in pieces.values()])
        self.box = np.array([vertices.min(axis=0), vertices.max(axis=0)])
        if callable(dx):
            self.function = dx
            self.h0 = float(min(self.h(vertices).min(), self.h(_grid(*self.box, 33)).min()))
        elif isinstance(dx, dict) and dx:
            unknown, missing = sorted(set(dx) - set(pieces)), sorted(set(pieces) - set(dx))
            if unknown or missing:
                raise ValueError(f"dx names the materials {sorted(dx)}; the shape has {sorted(pieces)} (parts not "
                                 f"marked with .of(material) are 'body'): give one spacing for each material"
                                 + (f"; no material {unknown[0]!r}" if unknown else "")
                                 + (f"; none given for {missing[0]!r}" if missing else ""))
            self.function, self.sizes = None, {m: spacing(v) for m, v in dx.items()}
            self.h0 = min(self.sizes.values())
            self._distance = self._distances()
        else:
            raise ValueError(f"a graded dx is a function of the points or a table {{material: spacing}}; got "
                             f"{plain(dx)}")
        self.nodes = self.exact = corners(pieces)
        if curves:
            from .polygon import on_crossings
            self.exact = on_crossings(self.nodes, curves, 0.1 * self.h0)

    def _distances(self):
        """distance(material, points): to that material's part, 0 inside it (2D: shapely; 3D: its surface's
        samples, the points outside it unless they are its own)."""
        if self.dim == 2:
            for piece in self.pieces.values():
                shapely.prepare(piece)
            return lambda m, where: shapely.distance(self.pieces[m], where)
        from .surface import surface_points
        trees = {m: cKDTree(surface_points(piece, self.h0)) for m, piece in self.pieces.items()}
        return lambda m, where: trees[m].query(where, workers=-1)[0]

    def h(self, points, material=None):
        """The spacing at ``points`` (n, d), lying in ``material``'s part if given."""
        points = np.asarray(points, float)
        if self.function is not None:
            values = np.broadcast_to(np.asarray(self.function(points), dtype=float), (len(points),))
            if not (np.isfinite(values).all() and values.min(initial=1.0) > 0):
                k = int(np.argmin(np.where(np.isfinite(values), values, -np.inf)))
                raise ValueError(f"the spacing function gives {plain(values[k])} at {plain(points[k])}: it must be "
                                 f"positive and finite in the shape's bounding box")
            return self.factor * values
        where = shapely.points(points) if self.dim == 2 else points
        return self.factor * np.min([self.sizes[m] + (self.grading - 1) * (np.zeros(len(points)) if m == material
                                                                           else self._distance(m, where))
                                     for m in self.pieces], axis=0)

    def scaled(self, factor):
        """The same grading at ``factor`` times the spacing (the quadrature of :func:`relaxed`)."""
        out = copy.copy(self)
        out.factor, out.h0 = self.factor * factor, self.h0 * factor
        return out

    def mean_spacing(self):
        """The spacing of a uniform set of as many particles, mean(h^-d)^(-1/d) over a grid of the parts' bounding
        box (for the estimate of :func:`sphbc.geometry.units.check_count`)."""
        return float(np.mean(self.h(_grid(*self.box, 33)) ** -self.dim) ** (-1 / self.dim))

    def segments(self, poly, closed):
        """The boundary particles of a piece of boundary: in 2D :func:`graded_segments`; in 3D (sharp edges,
        between the patches' lattices) the sites of the nested lattices along an edge that runs along an axis
        through lattice sites (:func:`lattice_segments`), else :func:`graded_segments`, both at h / g so as not to
        be coarser than the patches' lattices beside them."""
        if self.dim == 2:
            return graded_segments(poly, closed, self.h, self.h0, self.nodes, self.exact)
        finer = (lambda p: self.h(p) / self.grading)
        return lattice_segments(poly, finer, self) if _on_lattice(poly, self.h0) else \
            graded_segments(poly, closed, finer, self.h0, self.nodes)

    def level(self, local):
        """k of the lattice of spacing 2^k h0 with 2^k h0 <= h < 2^(k+1) h0 at the spacings ``local``."""
        return np.clip(np.floor(np.log2(local / self.h0 * (1 + 1e-9))), 0, 30).astype(np.int64)

    def nested(self, index, local):
        """Which lattice sites (integer coordinates ``index`` (n, d) of spacing h0, spacing ``local`` there) are
        sites of the lattice of spacing 2^k h0 of their :meth:`level`."""
        return ((index % (2 ** self.level(local))[:, None]) == 0).all(axis=1)


def graded_segments(poly, closed, h, h0, nodes, exact=None):
    """The boundary particles of a piece of boundary (a polyline from corner to corner, without them; a ``closed``
    ring with its first point): the ``nodes`` (m, 2) that lie on it (placed at ``exact``, default the nodes
    themselves), and between them N = round(int ds / h)
    segments (at least 3 on a closed ring) of equal int ds / h each; each stretch computed from its end that sorts
    first, so that a stretch shared by two parts gets the same points in both. A closed ring with nodes on it starts
    at one of them."""
    exact = nodes if exact is None else exact
    cuts, seg, cum = _cuts(poly, nodes, h0)
    if closed and len(cuts) > 2:
        first = min(at for at in cuts if 0 < at < cum[-1])
        k = int(np.searchsorted(cum, first, side="right"))       # the node lies on segment k - 1
        poly = np.concatenate([[nodes[cuts[first]]], poly[k:], poly[1:k], [nodes[cuts[first]]]])
        poly = poly[np.concatenate([[True], np.linalg.norm(np.diff(poly, axis=0), axis=1) > 1e-9 * h0])]
        node = cuts[first]
        cuts, seg, cum = _cuts(poly, nodes, h0)
        cuts[0.0] = cuts[cum[-1]] = node                 # the ring starts and ends at that node
    point = {at: poly[0] if k == -1 else poly[-1] if k == -2 else exact[k] for at, k in cuts.items()}
    ends = sorted(cuts)
    out = [point[at] for at in ends[1:-1]] + ([point[0.0]] if closed else [])
    for a, b in zip(ends[:-1], ends[1:]):
        m = max(8, int(math.ceil((b - a) / h0 * DENSE)))
        s = np.linspace(a, b, m + 1)
        if tuple(point[b]) < tuple(point[a]):          # from the end that sorts first
            s = s[::-1]
        inverse = 1 / h(along(poly, s / cum[-1])[0])
        integral = np.concatenate([[0.0], np.cumsum(0.5 * (inverse[1:] + inverse[:-1]) * np.abs(np.diff(s)))])
        n = max(3 if closed and len(ends) == 2 else 1, int(round(integral[-1])))
        out += list(along(poly, np.interp(integral[-1] * np.arange(1, n) / n, integral, s) / cum[-1])[0])
    return np.array(out).reshape(-1, poly.shape[1])


def _cuts(poly, nodes, h0):
    """({arc length: which} of the polyline's ends (-1 its first point, -2 its last) and of the ``nodes`` on it
    (their index), its segments' lengths, their cumulative sum)."""
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    scale = 1e-4 * h0                                  # a node this near the polyline lies on it (mesh round-off)
    cuts = {0.0: -1, cum[-1]: -2}
    lower, upper = poly.min(axis=0) - scale, poly.max(axis=0) + scale
    near = np.flatnonzero(((nodes >= lower) & (nodes <= upper)).all(axis=1))
    for k, kp, tp, g in zip(near, *on_polyline(poly, nodes[near])):   # the nodes on the polyline, at their arc length
        at = cum[kp] + tp * seg[kp]
        if g <= scale and min(abs(at - c) for c in cuts) > 1e-2 * h0:
            cuts[at] = k
    return cuts, seg, cum


CORNER = 10.0       # degrees: a boundary that turns by more turns at a corner (a node); a circle's polygon does not


def corners(pieces):
    """The corners (m, d) of the parts ``pieces`` {material: shapely region (2D) or closed trimesh (3D)}, where
    each part's boundary pieces are cut so that the particles of two parts coincide on their interfaces (a
    point where three materials meet is a corner of two of them)."""
    found = [_ring_corners(p) if isinstance(p, shapely.Geometry) else _mesh_corners(p) for p in pieces.values()]
    dim = 2 if all(isinstance(p, shapely.Geometry) for p in pieces.values()) else 3
    return np.unique(np.concatenate(found + [np.zeros((0, dim))]), axis=0)


def _vertices(piece):
    """The vertices of a shapely region's rings or of a trimesh."""
    if isinstance(piece, shapely.Geometry):
        return np.concatenate([np.asarray(ring.coords) for part in shapely.get_parts(piece)
                               for ring in [part.exterior, *part.interiors]])
    return np.asarray(piece.vertices)


def _ring_corners(region):
    """The vertices of a region's rings where the ring turns by more than CORNER degrees."""
    out = []
    for part in shapely.get_parts(region):
        for ring in [part.exterior, *part.interiors]:
            v = np.asarray(ring.coords)[:-1]
            a, b = v - np.roll(v, 1, axis=0), np.roll(v, -1, axis=0) - v
            cosine = np.einsum("nd,nd->n", a, b) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
            out.append(v[cosine < np.cos(np.radians(CORNER))])
    return np.concatenate(out)


def _mesh_corners(mesh, feature_angle=30.0):
    """The vertices of a trimesh where three or more directions of its faces meet (its normals there fall in three
    or more groups more than ``feature_angle`` apart): the corners where sharp edges end."""
    normals, cos = mesh.face_normals, np.cos(np.radians(feature_angle))
    corners = []
    for vertex, faces in enumerate(mesh.vertex_faces):
        groups = []
        for n in normals[faces[faces >= 0]]:
            if all(n @ g < cos for g in groups):
                groups.append(n)
        if len(groups) >= 3:
            corners.append(vertex)
    return np.asarray(mesh.vertices)[corners]


def _grid(lower, upper, n):
    """The n^d points of the grid over the box [lower, upper]."""
    return np.stack([g.ravel() for g in np.meshgrid(*[np.linspace(a, b, n) for a, b in zip(lower, upper)])], 1)


def _on_lattice(poly, h0):
    """Whether a polyline is one straight segment along an axis whose other coordinates are multiples of h0."""
    if len(poly) != 2:
        return False
    moves = np.abs(poly[1] - poly[0]) > 1e-9 * h0
    fixed = poly[0, ~moves] / h0
    return moves.sum() == 1 and np.allclose(fixed, np.round(fixed), atol=1e-6)


def lattice_segments(poly, h, grading):
    """The sites of the nested lattices (:meth:`Grading.nested`) on an edge along an axis (``poly``: its two
    ends, which are corners), with the nodes on it, none nearer an end or a node than MARGIN h."""
    h0 = grading.h0
    axis = int(np.argmax(np.abs(poly[1] - poly[0])))
    a, b = sorted((poly[0, axis], poly[1, axis]))
    index = np.arange(np.floor(a / h0) + 1, np.ceil(b / h0)).astype(np.int64)
    sites = np.repeat(poly[:1], len(index), axis=0)
    sites[:, axis] = index * h0
    on = (np.abs(grading.nodes[:, None, :] - poly[None]).max(axis=2).min(axis=1) > 1e-4 * h0) & \
        (np.linalg.norm(np.cross(grading.nodes - poly[0], poly[1] - poly[0]), axis=1) <= 1e-4 * h0 * (b - a)) & \
        (grading.nodes[:, axis] > a) & (grading.nodes[:, axis] < b)
    nodes = grading.nodes[on]
    local = h(sites)
    keep = grading.nested(index[:, None], local) & (np.minimum(sites[:, axis] - a, b - sites[:, axis])
                                                    >= MARGIN * local * (1 - 1e-9))
    if len(nodes):
        keep &= np.abs(sites[:, axis][:, None] - nodes[None, :, axis]).min(axis=1) >= MARGIN * local * (1 - 1e-9)
    return np.concatenate([nodes, sites[keep]])


def nested_interior(boundary, grading, material, lower, upper, contains=None, margin=MARGIN):
    """Interior particles of one material's part and their spacings: the sites of the lattice of spacing 2^k h0
    (origin-aligned, so that each holds the coarser ones' sites) where 2^k h0 <= h < 2^(k+1) h0, inside the part
    (:func:`_inside`) and at least ``margin`` h from the boundary.

    Built from the coarsest lattice down: the sites of the lattice 2^k h0 are looked at only within 2^(k+1) h0
    of the coarser sites whose spacing asks for finer ones (the size field grows by at most g - 1 per unit length,
    so none is missed), so that the fine lattice is never made where the spacing is coarse.
    """
    h0, d = grading.h0, boundary.x.shape[1]
    largest = min(grading.h(_grid(lower, upper, 9), material).max(), np.max(np.subtract(upper, lower)))   # no lattice
    #                                                                                          beyond the part
    top = max(0, int(np.floor(np.log2(largest / h0 * (1 + 1e-9)))))
    step = 2 ** top
    start = np.floor(np.asarray(lower) / h0 * (1 - 1e-12) - 1e-9).astype(np.int64)      # the sites in the part's box
    stop = np.ceil(np.asarray(upper) / h0 * (1 + 1e-12) + 1e-9).astype(np.int64)
    index = np.stack([g.ravel() for g in np.meshgrid(*[np.arange(-(-a // step) * step, b + 1, step)
                                                       for a, b in zip(start, stop)], indexing="ij")], axis=1)
    offsets = np.stack([g.ravel() for g in np.meshgrid(*[np.arange(-2, 3)] * d, indexing="ij")], axis=1)
    reach = 1 + 2 * (grading.grading - 1) * np.sqrt(d)
    kept = []
    for level in range(top, -1, -1):
        local = grading.h(index * h0, material)
        keep = grading.nested(index, local)
        kept.append((index[keep], local[keep]))
        if level == 0:
            break
        finer = index[local < reach * 2.0 ** level * h0]            # spacing near them finer than this lattice
        index = _unique((finer[:, None, :] + offsets[None] * 2 ** (level - 1)).reshape(-1, d), start, stop)
        index = index[(index % 2 ** level != 0).any(axis=1)]        # not on the coarser lattices (done)
    index, local = (np.concatenate(part) for part in zip(*kept))
    sites = index * h0
    inside = _inside(boundary, sites, contains)
    sites, local = sites[inside], local[inside]
    keep = np.ones(len(sites), bool)
    if len(sites) and margin > 0:
        keep = boundary.distance_and_side(sites, margin * local.max() + h0)[0] >= margin * local * (1 - 1e-9)
    if not keep.any():
        raise ValueError(f"the spacing leaves no interior particle in {material!r}: use a smaller spacing there")
    return sites[keep], local[keep]


def _inside(boundary, points, contains=None):
    """Whether ``points`` lie in the part: ``contains`` (exact) if given, else by the side of the boundary's nearest
    sample."""
    return contains(points) if contains is not None else boundary.distance_and_side(points)[1] < 0


def _unique(index, start, stop):
    """The distinct integer points of ``index`` (n, d) within [start, stop], sorted (one integer key a point)."""
    index = index[((index >= start) & (index <= stop)).all(axis=1)]
    size = stop - start + 1
    key = np.ravel_multi_index(tuple((index - start).T), tuple(size))
    return np.stack(np.unravel_index(np.unique(key), tuple(size)), axis=1) + start


def body(boundary, grading, material, lower, upper, contains=None, relax=False):
    """The ParticleSet of one material's part at the graded spacing, from its boundary particles (``relax``: the
    interior ones :func:`relaxed`); volumes h^d until :func:`with_cells` gives the joined set its control
    volumes."""
    check_spacing(boundary, grading.h0)
    interior, local = nested_interior(boundary, grading, material, lower, upper, contains)
    if relax:
        interior = relaxed(boundary, interior, grading, material, lower, upper, contains)
        local = grading.h(interior, material)
    x = np.concatenate([boundary.x, interior])
    local = np.concatenate([grading.h(boundary.x, material), local])
    return ParticleSet(x, local ** boundary.x.shape[1], np.arange(len(x)) < len(boundary.x), dx=grading.h0,
                       material=material, spacing=local, faces=(boundary.face_particle, boundary.face_tag,
                                                                boundary.face_normal, boundary.face_area))


def relaxed(boundary, interior, grading, material, lower, upper, contains=None):
    r"""Interior particles moved by Lloyd's iteration with the density :math:`\rho = h^{-(d+2)}`
    (:func:`sphbc.geometry.relax.relax_interior`), whose centroidal Voronoi cells have the size h (Du, Faber &
    Gunzburger, SIAM Review 41, 1999, section 2.3): the spacing follows the size field smoothly where the nested
    lattices step by 2. The cells' integrals are sums over the part's points on the nested lattices of spacing
    h / SUBCELLS (each at its lattice cell's centre, weighted by the cell's volume)."""
    d = boundary.x.shape[1]
    fine = grading.scaled(1 / SUBCELLS[d])
    sites, local = nested_interior(boundary, fine, material, lower, upper, contains, margin=0.0)
    cell = fine.h0 * 2.0 ** fine.level(local)
    sub = sites + (0.5 + SHIFT[:d]) * cell[:, None]
    inside = _inside(boundary, sub, contains)
    sub, cell = sub[inside], cell[inside]
    density = grading.h(sub, material) ** -(d + 2)
    return relax_interior(boundary, interior, sub, lambda p: grading.h(p, material), MARGIN,
                          weight=cell ** d * density)


def with_cells(sets):
    """The graded sets joined (:func:`sphbc.geometry.bodies`), each particle's volume its control volume."""
    ps = sets[0] if len(sets) == 1 else bodies(*sets)
    out = ParticleSet(ps.x, voronoi.control_volumes(ps).volume, ps.is_boundary, dx=ps.dx, faces=ps.faces,
                      material=ps.material, interface_pairs=ps.interface_pairs, spacing=ps.spacing, planes=ps.planes)
    voronoi.same_cells(out, ps)
    return out


def graded_particles(pieces, curves, grading, relax=False):
    """ParticleSet of the 2D regions ``pieces`` {material: shapely region} bounded by ``curves`` at the spacing of
    the :class:`Grading` ``grading`` (``relax``: :func:`relaxed`), joined where the materials touch."""
    from .polygon import sample_region
    sets = []
    for material, region in pieces.items():
        shapely.prepare(region)
        boundary = sample_region(region, curves, grading.h0, segments=grading.segments)
        sets.append(body(boundary, grading, material, region.bounds[:2], region.bounds[2:],
                         contains=lambda p, r=region: shapely.contains_xy(r, p[:, 0], p[:, 1]), relax=relax))
    return with_cells(sets)
