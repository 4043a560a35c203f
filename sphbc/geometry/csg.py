"""Constructive solid geometry: primitives combined with ``|`` (union), ``&`` (intersection), ``-`` (difference).

The combination is computed on polygons (shapely, 2D) or closed triangle meshes (manifold through
trimesh, 3D); its boundary is then matched to the exact curves and surfaces of the primitives, so
boundary particles lie on them with analytic normals (a disc hole's normals are exactly radial). Where
edges of several parts coincide (2D), the edge takes the tag of a part it bounds from that part's inside,
and among those of the part named last (:func:`~sphbc.geometry.polygon.edge_owners`).
"""
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..messages import plain
from ..particles import ParticleSet
from .extras import shapely, trimesh
from .fill import assemble, spacing
from .mesh import checked_with_tags, load_mesh, patches, triangle_tags
from .surface import edge_particles, sample_surface
from . import graded
from .bodies import bodies
from .polygon import Circle, Segment, on_crossings, particles_of_region, polygon_region
from .units import check_count, metres_per

ARC_SEGMENTS = 64           # polygon segments per quarter circle of discs (matched back to the circle)
CYLINDER_SECTIONS = 256
SPHERE_SUBDIVISIONS = 5
_AXES = "xyz"


def _vector(value, name, dim=None):
    v = np.asarray(value, dtype=float)
    if v.ndim != 1 or (dim is not None and len(v) != dim) or not np.isfinite(v).all():
        raise ValueError(f"{name} must be a finite point{f' in {dim}D' if dim else ''}; got {value!r}")
    return v


def _positive(value, name):
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name}={plain(value)} must be positive and finite")
    return float(value)


class Shape:
    """A region of the plane or of space; combine with ``|``, ``&`` and ``-``; ``particles(dx)`` fills it."""

    dim = None

    def __or__(self, other):
        return _Boolean("union", self, other)

    def __and__(self, other):
        return _Boolean("intersection", self, other)

    def __sub__(self, other):
        return _Boolean("difference", self, other)

    def of(self, material):
        """This shape made of ``material``: in a combination of parts of several materials, a part named
        later wins where parts overlap, and ``particles`` joins the materials at their interfaces
        (:func:`sphbc.geometry.bodies`)."""
        return _Material(self, material)

    def materials(self):
        """The parts marked with :meth:`of`, in the order they appear."""
        return [m for part in getattr(self, "parts", ()) for m in part.materials()]

    def particles(self, dx, relax=False, material=None, grading=1.3):
        """ParticleSet of the shape with spacing close to dx (:mod:`sphbc.geometry.fill`); ``material``
        for the parts not marked with :meth:`of`. dx may be graded: a table {material: spacing} (each
        growing away from its material's part by at most the factor ``grading`` between neighbours) or a function
        of the points (:mod:`sphbc.geometry.graded`). ``relax`` moves the interior particles to a more even layout
        (:func:`sphbc.geometry.relax.relax_interior`; graded: :func:`sphbc.geometry.graded.relaxed`)."""
        whole = self.region() if self.dim == 2 else self.mesh()
        measure = whole.area if self.dim == 2 else abs(whole.volume)
        marked = self.materials()
        if isinstance(dx, dict) or callable(dx):
            pieces = self._pieces(marked, material or "body") if marked else {material or "body": whole}
            grade = graded.Grading(dx, pieces, grading, curves=self._leaf_curves() if self.dim == 2 else None)
            check_count(measure, self.dim, grade.mean_spacing(), f"the shape of {('area', 'volume')[self.dim - 2]} "
                        f"{measure:.6g} at its graded spacing")
            if self.dim == 2:
                return graded.graded_particles(pieces, self._leaf_curves(), grade, relax)
            return self._solids(pieces, grade.h0, relax, grade)
        check_count(measure, self.dim, spacing(dx), f"the shape of {('area', 'volume')[self.dim - 2]} {measure:.6g}")
        if marked:
            return self._bodies(marked, dx, relax, material or "body")
        return self._particles(whole, dx, relax, material)

    def _pieces(self, marked, rest):
        """{material: its part of the shape} (the later part winning overlaps; ``rest`` the unmarked parts)."""
        whole = self.region() if self.dim == 2 else self.mesh()
        pieces, claimed = {}, None
        for part in reversed(marked):
            own = part.region() if self.dim == 2 else part.mesh()
            mine = own if claimed is None else _combine("difference", own, claimed)
            pieces[part.material] = mine if part.material not in pieces else _combine("union", pieces[part.material],
                                                                                      mine)
            claimed = own if claimed is None else _combine("union", claimed, own)
        pieces[rest] = _combine("difference", whole, claimed)
        pieces = {name: _combine("intersection", piece, whole) for name, piece in pieces.items() if not _empty(piece)}
        return {name: piece for name, piece in pieces.items() if not _empty(piece)}

    def _bodies(self, marked, dx, relax, rest):
        """The particles of each material's part of the shape (:meth:`_pieces`), joined. In 2D each part's boundary
        is cut at the corners of all parts (:func:`~sphbc.geometry.graded.corners`; where a circle crosses an
        interface, too), and each piece gets equal segments close to dx.

        In 3D the parts are sampled in turn, each taking the particles of the others that lie on its
        curved faces (the corners and sharp edges of all, the whole boundaries of those sampled before;
        :func:`~sphbc.geometry.surface.sample_surface`), so that they coincide on curved interfaces too.
        """
        pieces = self._pieces(marked, rest)
        if self.dim == 3:
            return self._solids(pieces, spacing(dx), relax)
        step, nodes = spacing(dx), graded.corners(pieces)
        exact = on_crossings(nodes, self._leaf_curves(), 0.1 * step)

        def segments(poly, closed):                  # cut at every part's corners, so that the parts' particles meet
            return graded.graded_segments(poly, closed, lambda p: np.full(len(p), step), step, nodes, exact)

        sets = [particles_of_region(piece, self._leaf_curves(), dx, relax=relax, material=name, segments=segments)
                for name, piece in pieces.items()]
        return sets[0] if len(sets) == 1 else bodies(*sets)

    def _solids(self, pieces, dx, relax, grading=None):
        """The particles of the closed trimeshes ``pieces`` {material: mesh}, sampled in turn (:meth:`_bodies`),
        joined; at the spacing dx, or that of a :class:`~sphbc.geometry.graded.Grading`."""
        owned = {name: self._owned(piece) for name, piece in pieces.items()}
        edges = {name: edge_particles(piece, *owned[name], dx, grading=grading) for name, piece in pieces.items()}
        on_edges = [edge[0].points(3) for edge in edges.values()]     # before sampling adds to the collectors
        sets, boundaries = [], []
        for k, (name, piece) in enumerate(pieces.items()):
            points = np.concatenate([np.zeros((0, 3))] + [b.x for b in boundaries] + on_edges[k + 1:])
            samples = np.concatenate([b.samples for b in boundaries]) if boundaries else None
            particles, boundary = self._filled(piece, dx, relax, name, owned[name], (points, samples), edges[name],
                                               grading)
            sets.append(particles), boundaries.append(boundary)
        if grading is not None:
            return graded.with_cells(sets)
        return sets[0] if len(sets) == 1 else bodies(*sets)

    def _leaf_curves(self):
        return [c for leaf in self.leaves() for c in leaf.curves()]

    def _owned(self, mesh):
        """(owner, surfaces): each triangle of a closed trimesh goes to the nearest surface of this shape's parts
        whose normal there is within 45 degrees of its own (so that a triangle of a sphere whose centroid lies on
        a box's face stays the sphere's), flush faces of one tag made one (:func:`_merge_flush`)."""
        if _empty(mesh):
            raise ValueError("the shape is empty; check the parts and the operations combining them")
        surfaces, distances = [], []
        for leaf in self.leaves():
            surfaces += leaf.surfaces()
            distances.append(leaf.distances(mesh.triangles_center))
        distances = np.concatenate(distances)
        c, fn = mesh.triangles_center, mesh.face_normals
        with np.errstate(invalid="ignore", divide="ignore"):          # points on a cylinder's axis have no normal
            aligned = np.stack([np.abs(np.einsum("nd,nd->n", np.broadcast_to(s.normal(c, fn), c.shape), fn)) >= 0.7
                                for s in surfaces])
        aligned[:, ~aligned.any(axis=0)] = True
        owner = np.argmin(np.where(aligned, distances, np.inf), axis=0)
        return _merge_flush(mesh, owner, surfaces), surfaces

    def _filled(self, mesh, dx, relax, material, owned=None, given=None, edges=None, grading=None):
        """(ParticleSet, its :class:`~sphbc.geometry.fill.Boundary`) of a closed trimesh whose faces lie on this
        shape's parts (:func:`~sphbc.geometry.surface.sample_surface` with ``given`` and ``edges``), on the lattice
        of the whole shape: one lattice for every material's part, so that their faces meet (a graded set's
        lattices are the origin's, :mod:`~sphbc.geometry.graded`)."""
        lower = np.zeros(3) if grading is not None else self.mesh().bounds[0]
        boundary = sample_surface(mesh, *(owned or self._owned(mesh)), dx, lower, given=given, edges=edges,
                                  grading=grading)
        if grading is not None:
            return graded.body(boundary, grading, material, *mesh.bounds, relax=relax), boundary
        return assemble(boundary, dx, lower, mesh.bounds[1], relax=relax, material=material), boundary

    def _particles(self, geometry, dx, relax, material):
        """ParticleSet of a shapely region (2D) or closed trimesh (3D) whose boundary lies on this shape's parts."""
        if self.dim == 2:
            return particles_of_region(geometry, self._leaf_curves(), dx, relax=relax, material=material)
        return self._filled(geometry, spacing(dx), relax, material)[0]


def _combine(operation, a, b):
    """A boolean of two shapely regions or two trimeshes."""
    if hasattr(a, "geom_type"):
        return getattr(a, operation)(b)
    return getattr(trimesh.boolean, operation)([a, b], engine="manifold")


def _empty(geometry):
    return geometry.is_empty if hasattr(geometry, "geom_type") else (geometry.is_empty or not len(geometry.faces))


def _merge_flush(mesh, owner, surfaces):
    """Owners of neighbouring coplanar triangles (flush faces of two parts) made one; refused if their tags differ.

    Where the faces of two parts are flush, which part a triangle of the result belongs to is not
    defined by the geometry, so the seam between them would be arbitrary.
    """
    pairs = mesh.face_adjacency
    flush = (owner[pairs[:, 0]] != owner[pairs[:, 1]]) & (mesh.face_adjacency_angles < 1e-9)
    if not flush.any():
        return owner
    a, b = owner[pairs[flush, 0]], owner[pairs[flush, 1]]
    clash = np.flatnonzero([surfaces[i].tag != surfaces[j].tag for i, j in zip(a, b)])
    if len(clash):
        i, j = a[clash[0]], b[clash[0]]
        where = mesh.triangles_center[pairs[flush][clash[0], 0]]
        raise ValueError(f"parts tagged {surfaces[i].tag!r} and {surfaces[j].tag!r} have flush faces (coplanar where "
                         f"they meet, near {plain(np.round(where, 12))}), so where one tag "
                         f"ends is not defined; give them the same tag or keep their faces apart")
    graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(len(surfaces),) * 2)
    label = connected_components(graph, directed=False)[1]
    first = np.full(label.max() + 1, -1)
    for k in range(len(surfaces)):
        first[label[k]] = k if first[label[k]] < 0 else first[label[k]]
    return first[label[owner]]


class _Boolean(Shape):
    def __init__(self, operation, a, b):
        if not (isinstance(a, Shape) and isinstance(b, Shape)):
            raise TypeError(f"{operation} combines two shapes of sphbc.geometry; got {type(b).__name__}")
        if a.dim != b.dim:
            raise ValueError(f"cannot take the {operation} of a {a.dim}D and a {b.dim}D shape")
        self.operation, self.parts, self.dim = operation, (a, b), a.dim
        self._result = None

    def leaves(self):
        return [leaf for part in self.parts for leaf in part.leaves()]

    def region(self):
        """The combined shapely region, computed once (a shape does not change)."""
        if self._result is None:
            a, b = (p.region() for p in self.parts)
            self._result = getattr(a, self.operation)(b)
        return self._result

    def mesh(self):
        """The combined closed surface (manifold's boolean), computed once."""
        if self._result is None:
            self._result = getattr(trimesh.boolean, self.operation)([p.mesh() for p in self.parts], engine="manifold")
        return self._result


class _Material(Shape):
    """A shape made of a material (:meth:`Shape.of`)."""

    def __init__(self, shape, material):
        if not isinstance(shape, Shape):
            raise TypeError(f"of() marks a shape of sphbc.geometry; got {type(shape).__name__}")
        if not (isinstance(material, str) and material and ParticleSet.INTERFACE not in material):
            raise ValueError(f"material must be a material name (a non-empty string without "
                             f"{ParticleSet.INTERFACE!r}); got {material!r}")
        self.shape, self.material, self.dim = shape, material, shape.dim

    def materials(self):
        return [self] + self.shape.materials()

    def leaves(self):
        return self.shape.leaves()

    def region(self):
        return self.shape.region()

    def mesh(self):
        return self.shape.mesh()


class _Primitive(Shape):
    def leaves(self):
        return [self]

    def distances(self, points):
        """(surfaces, n) distance of each point to each of this part's surfaces."""
        return np.stack([s.distance(points) for s in self.surfaces()])


class _Rectangle:
    """Planar face {x : x[axis] = at, lower <= x <= upper elsewhere} of a box, outward normal side * e_axis."""

    def __init__(self, axis, at, side, lower, upper, tag):
        self.axis, self.at, self.lower, self.upper, self.tag = axis, at, lower, upper, tag
        self.n = np.eye(3)[axis] * side

    def project(self, p):
        p = p.copy()
        p[:, self.axis] = self.at
        return p

    def normal(self, p, face_normal=None):
        return np.broadcast_to(self.n, p.shape)

    def distance(self, p):
        excess = np.maximum(self.lower - p, 0) + np.maximum(p - self.upper, 0)
        excess[:, self.axis] = p[:, self.axis] - self.at
        return np.linalg.norm(excess, axis=1)


class Box(_Primitive):
    """Box [lower, upper] in 2D or 3D; faces "xmin", "xmax", ... unless ``tag`` names them all."""

    def __init__(self, lower, upper, tag=None):
        self.lower, self.upper = _vector(lower, "lower"), _vector(upper, "upper")
        if self.lower.shape != self.upper.shape or len(self.lower) not in (2, 3) or np.any(self.upper <= self.lower):
            raise ValueError(f"Box needs lower < upper in 2D or 3D; got {lower!r} and {upper!r}")
        self.dim, self.tag = len(self.lower), tag

    def _face_tag(self, axis, side):
        return self.tag or _AXES[axis] + ("min" if side < 0 else "max")

    def region(self):
        return shapely.box(*self.lower, *self.upper)

    def curves(self):
        (x0, y0), (x1, y1) = self.lower, self.upper
        return [Segment([x0, y1], [x0, y0], self._face_tag(0, -1)), Segment([x1, y0], [x1, y1], self._face_tag(0, 1)),
                Segment([x0, y0], [x1, y0], self._face_tag(1, -1)), Segment([x1, y1], [x0, y1], self._face_tag(1, 1))]

    def mesh(self):
        return trimesh.creation.box(bounds=[self.lower, self.upper])

    def surfaces(self):
        return [_Rectangle(a, (self.lower if s < 0 else self.upper)[a], s, self.lower, self.upper, self._face_tag(a, s))
                for a in range(3) for s in (-1, 1)]


class Disc(_Primitive):
    """Disc of ``radius`` about ``center`` (2D), tag "disc"."""

    dim = 2

    def __init__(self, center, radius, tag="disc"):
        self.center, self.radius, self.tag = _vector(center, "center", 2), _positive(radius, "radius"), tag

    def region(self):
        return shapely.Point(self.center).buffer(self.radius, quad_segs=ARC_SEGMENTS)

    def curves(self):
        return [Circle(self.center, self.radius, self.tag)]


class Polygon(_Primitive):
    """Polygon with holes (2D); ``tag`` a string for all edges, or as :func:`polygon`'s ``tags``: a list with
    one entry per ring (outer first), each a string or a list of one string per edge (edge k joins vertex k
    and k + 1 as given). Where its edges coincide with other parts', see
    :func:`~sphbc.geometry.polygon.edge_owners`."""

    dim = 2

    def __init__(self, outer, holes=(), tag="polygon"):
        tags = [tag] * (1 + len(holes)) if isinstance(tag, str) else tag
        self._region, self._curves = polygon_region(outer, holes, tags)

    def region(self):
        return self._region

    def curves(self):
        return self._curves


class _SphereSurface:
    def __init__(self, center, radius, tag):
        self.center, self.radius, self.tag = center, radius, tag

    def project(self, p):
        return self.center + self.radius * self.normal(p)

    def normal(self, p, face_normal=None):
        rel = p - self.center
        return rel / np.linalg.norm(rel, axis=1, keepdims=True)

    def distance(self, p):
        return np.abs(np.linalg.norm(p - self.center, axis=1) - self.radius)


class Sphere(_Primitive):
    """Ball of ``radius`` about ``center`` (3D), tag "sphere"."""

    dim = 3

    def __init__(self, center, radius, tag="sphere"):
        self.center, self.radius, self.tag = _vector(center, "center", 3), _positive(radius, "radius"), tag

    def mesh(self):
        m = trimesh.creation.icosphere(subdivisions=SPHERE_SUBDIVISIONS, radius=self.radius)
        m.apply_translation(self.center)
        return m

    def surfaces(self):
        return [_SphereSurface(self.center, self.radius, self.tag)]


class _CylinderSide:
    def __init__(self, p0, axis, length, radius, tag):
        self.p0, self.axis, self.length, self.radius, self.tag = p0, axis, length, radius, tag

    def _split(self, p):
        s = (p - self.p0) @ self.axis
        return s, p - self.p0 - np.outer(s, self.axis)

    def project(self, p):
        s, radial = self._split(p)
        return self.p0 + np.outer(s, self.axis) + self.radius * radial / np.linalg.norm(radial, axis=1, keepdims=True)

    def normal(self, p, face_normal=None):
        radial = self._split(p)[1]
        return radial / np.linalg.norm(radial, axis=1, keepdims=True)

    def distance(self, p):
        s, radial = self._split(p)
        return np.hypot(np.linalg.norm(radial, axis=1) - self.radius, np.maximum(-s, 0) + np.maximum(s - self.length, 0))


class _Cap:
    def __init__(self, center, n, radius, tag):
        self.center, self.n, self.radius, self.tag = center, n, radius, tag

    def project(self, p):
        return p - np.outer((p - self.center) @ self.n, self.n)

    def normal(self, p, face_normal=None):
        return np.broadcast_to(self.n, p.shape)

    def distance(self, p):
        axial = (p - self.center) @ self.n
        radial = np.linalg.norm(p - self.center - np.outer(axial, self.n), axis=1)
        return np.hypot(axial, np.maximum(radial - self.radius, 0))


class Cylinder(_Primitive):
    """Solid cylinder of ``radius`` with axis from p0 to p1 (3D), tag "cylinder" on the side and both caps."""

    dim = 3

    def __init__(self, p0, p1, radius, tag="cylinder"):
        self.p0, self.p1 = _vector(p0, "p0", 3), _vector(p1, "p1", 3)
        self.radius, self.tag = _positive(radius, "radius"), tag
        self.length = float(np.linalg.norm(self.p1 - self.p0))
        if self.length == 0:
            raise ValueError("Cylinder needs p0 != p1 (the ends of its axis)")

    def mesh(self):
        return trimesh.creation.cylinder(radius=self.radius, segment=[self.p0, self.p1], sections=CYLINDER_SECTIONS)

    def surfaces(self):
        axis = (self.p1 - self.p0) / self.length
        return [_CylinderSide(self.p0, axis, self.length, self.radius, self.tag),
                _Cap(self.p0, -axis, self.radius, self.tag), _Cap(self.p1, axis, self.radius, self.tag)]


class Mesh(_Primitive):
    """Body of a closed triangle surface (path, trimesh or meshio mesh), tags as in :func:`from_mesh`;
    ``unit`` the unit of length of its coordinates, scaled to metres as :func:`from_mesh` does."""

    dim = 3

    def __init__(self, mesh, tag="surface", feature_angle=30.0, unit="m"):
        tm, groups = load_mesh(mesh, metres_per(unit))
        tags = (lambda c, n: np.full(len(c), tag, dtype=object)) if isinstance(tag, str) else tag
        self._mesh, raw = checked_with_tags(tm, triangle_tags(tm, groups, tags))
        self._owner, self._patches = patches(self._mesh, raw, feature_angle)

    def mesh(self):
        return self._mesh.copy()

    def surfaces(self):
        return list(self._patches)

    def distances(self, points):
        _, distance, triangle = trimesh.proximity.closest_point(self._mesh, points)
        out = np.full((len(self._patches), len(points)), np.inf)
        out[self._owner[triangle], np.arange(len(points))] = distance
        return out
