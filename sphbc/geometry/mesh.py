"""3D shapes from closed triangle surfaces (STL, OBJ, PLY through trimesh; Gmsh .msh through meshio).

The surface is split into patches: triangles joined across edges where the tag stays and the normals
turn by at most the feature angle. Edges between patches are sharp; particles on them belong to both
patches, each with its own normal, and corners (where three or more patches meet or a sharp edge
turns) to all of theirs. Sharp edges get equal arc-length segments close to dx; planar patches a
lattice of spacing dx aligned with the interior one, curved patches a Poisson-disk sample; every
particle is then snapped onto its surfaces (analytic ones of CSG parts) with their exact normals.
"""
import math
from pathlib import Path

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ..messages import plain
from .extras import meshio, shapely, trimesh
from .fill import MARGIN, Collector, assemble, equal_segments, spacing
from .polygon import Segment, particles_of_region
from .units import check_count, metres_per

SAMPLES_PER_DX = 4          # dense surface samples per dx and direction
POISSON_RADIUS = 0.85       # minimum spacing of curved-patch particles, in dx (mean spacing about dx)
CANDIDATES_PER_DX = 4       # candidate points per dx and direction for the Poisson-disk sample


class MeshPatch:
    """A smooth part of a triangle surface: points stay where they are, normals are the triangles' own."""

    def __init__(self, tag):
        self.tag = tag

    def project(self, p):
        return p

    def normal(self, p, face_normal):
        return face_normal


def _points_on(triangles, spacing):
    """Points on each triangle (ntri, 3, 3) at most ``spacing`` apart; (points, triangle index).

    With a -> b the longest edge, p = (1 - v) (a + u (b - a)) + v c on a grid of u and v whose steps
    are at most ``spacing`` along a -> b and towards c.
    """
    edge = np.linalg.norm(triangles - np.roll(triangles, -1, axis=1), axis=2)   # edge k joins vertex k, k + 1
    first = np.argmax(edge, axis=1)
    a, b, c = (triangles[np.arange(len(triangles)), (first + k) % 3] for k in range(3))
    ab = b - a
    height = np.linalg.norm(np.cross(ab, c - a), axis=1) / np.linalg.norm(ab, axis=1)
    ku = np.maximum(1, np.ceil(edge.max(axis=1) / spacing)).astype(int)
    kv = np.maximum(1, np.ceil(height / spacing)).astype(int)
    points, owner = [], []
    for nu, nv in set(zip(ku.tolist(), kv.tolist())):
        rows = np.flatnonzero((ku == nu) & (kv == nv))
        u, v = (g.ravel() for g in np.meshgrid(np.arange(nu + 1) / nu, np.arange(nv + 1) / nv, indexing="ij"))
        p = (1 - v)[None, :, None] * (a[rows, None] + u[None, :, None] * ab[rows, None]) + v[None, :, None] * c[rows, None]
        points.append(p.reshape(-1, 3))
        owner.append(np.repeat(rows, len(u)))
    return np.concatenate(points), np.concatenate(owner)


def _pieces(triangles, spacing):
    """Each triangle (ntri, 3, 3) cut into k^2 equal triangles of edges at most ``spacing`` (k per
    triangle): their centroids, areas and the triangle each lies in."""
    edge = np.linalg.norm(triangles - np.roll(triangles, -1, axis=1), axis=2).max(axis=1)
    ks = np.maximum(1, np.ceil(edge / spacing)).astype(int)
    area = 0.5 * np.linalg.norm(np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]), axis=1)
    centres, measures, owner = [], [], []
    for k in np.unique(ks):
        rows = np.flatnonzero(ks == k)
        i, j = (g.ravel() for g in np.meshgrid(np.arange(k), np.arange(k), indexing="ij"))
        up = i + j <= k - 1
        down = i + j <= k - 2
        bary = np.concatenate([np.stack([i[up] + 1 / 3, j[up] + 1 / 3], axis=1),
                               np.stack([i[down] + 2 / 3, j[down] + 2 / 3], axis=1)]) / k    # k^2 centroids
        tri = triangles[rows]
        p = (tri[:, None, 0] + bary[None, :, :1] * (tri[:, None, 1] - tri[:, None, 0])
             + bary[None, :, 1:] * (tri[:, None, 2] - tri[:, None, 0]))
        centres.append(p.reshape(-1, 3))
        measures.append(np.repeat(area[rows] / k**2, len(bary)))
        owner.append(np.repeat(rows, len(bary)))
    return np.concatenate(centres), np.concatenate(measures), np.concatenate(owner)


def _snap(p, surfaces, iterations=50):
    """Alternating projections onto every surface of the list: a point on all of them."""
    for _ in range(iterations if len(surfaces) > 1 else 1):
        for s in surfaces:
            p = s.project(p)
    return p


def _oriented(mesh, owner, surfaces):
    """normal(o, p, tri): the outward normals of surfaces[o] at points p of triangles tri (a surface's own
    normal turned to agree with the triangles it owns)."""
    fn = mesh.face_normals
    sign = np.ones(len(surfaces))
    for o in np.unique(owner):
        rows = owner == o
        sign[o] = 1.0 if np.sum(surfaces[o].normal(mesh.triangles_center[rows], fn[rows]) * fn[rows]) >= 0 else -1.0

    def normal(o, p, tri):
        return sign[o] * np.asarray(surfaces[o].normal(p, fn[tri]), dtype=float).reshape(len(p), 3)
    return normal


def edge_particles(mesh, owner, surfaces, dx, feature_angle=30.0):
    """The particles of the corners and sharp edges (equal segments close to dx) in a :class:`Collector`, and
    the edges' dense samples with their pseudo-normals (the sum of the faces' normals): the start of
    :func:`sample_surface`, which takes them as ``edges``."""
    normal = _oriented(mesh, owner, surfaces)
    out = Collector()
    samples, normals = [], []
    chains, corners = _feature_chains(mesh, owner, feature_angle)
    for vertex in corners:
        tris = mesh.vertex_faces[vertex]
        tris = tris[tris >= 0]
        owners = sorted(set(owner[tris]))
        p = _snap(mesh.vertices[vertex][None], [surfaces[o] for o in owners])
        faces = []
        for o in owners:
            n = normal(o, np.repeat(p, np.sum(owner[tris] == o), axis=0), tris[owner[tris] == o]).sum(axis=0)
            faces.append((surfaces[o].tag, (n / np.linalg.norm(n))[None]))
        out.add(p, faces)
        samples.append(p), normals.append(sum(f[1] for f in faces))
    for vertices, tri_pairs, closed in chains:
        poly = mesh.vertices[vertices]
        oa, ob = owner[tri_pairs[0, 0]], owner[tri_pairs[0, 1]]
        for step, particles in ((dx, True), (dx / SAMPLES_PER_DX / 2, False)):
            p, edge = equal_segments(poly, step, closed)
            if not len(p):
                continue
            p = _snap(p, [surfaces[oa], surfaces[ob]])
            na, nb = normal(oa, p, tri_pairs[edge, 0]), normal(ob, p, tri_pairs[edge, 1])
            if particles:
                out.add(p, [(surfaces[oa].tag, na), (surfaces[ob].tag, nb)])
            else:
                samples.append(p), normals.append(na + nb)
    return out, samples, normals


def sample_surface(mesh, owner, surfaces, dx, lower, feature_angle=30.0, given=None, edges=None):
    """Boundary particles and dense samples of a closed trimesh whose triangle t lies on surfaces[owner[t]].

    ``given`` (points, samples) of the bodies this one touches (their boundary particles, and dense
    samples of the surfaces of those sampled before): a curved patch takes the points that lie on it
    as its particles and samples only what is not on those surfaces, so that the bodies' particles
    coincide on a curved interface (sharp edges and planar patches are sampled alike on both sides anyway).
    ``edges``: what :func:`edge_particles` gave for this mesh, if it was called already.
    """
    normal = _oriented(mesh, owner, surfaces)
    spacing = dx / SAMPLES_PER_DX
    out, edge_samples, edge_normals = edges or edge_particles(mesh, owner, surfaces, dx, feature_angle)
    dense, tri = _points_on(mesh.triangles, spacing)
    for o in np.unique(owner):
        rows = owner[tri] == o
        dense[rows] = surfaces[o].project(dense[rows])
    fixed = out.points(3)
    for o in np.unique(owner):
        tris = np.flatnonzero(owner == o)
        if np.abs(mesh.face_normals[tris] - mesh.face_normals[tris[0]]).max() < 1e-9:
            p, on = _planar_lattice(mesh, tris, dx, lower, fixed)
        else:
            mine = owner[tri] == o
            p, on = _given_on(given, surfaces[o], dense[mine], tri[mine], dx, fixed)
            q, on_q = _poisson(mesh, tris, dx, np.concatenate([fixed, p]), None if given is None else given[1])
            p, on = np.concatenate([p, q]), np.concatenate([on, on_q])
        if len(p):
            p = surfaces[o].project(p)
            out.add(p, [(surfaces[o].tag, normal(o, p, on))])
            fixed = np.concatenate([fixed, p])
    sample_normal = np.empty_like(dense)
    for o in np.unique(owner):
        rows = owner[tri] == o
        sample_normal[rows] = normal(o, dense[rows], tri[rows])
    if edge_samples:        # near a sharp edge only the edge's own samples speak for it
        edges = np.concatenate(edge_samples)
        keep = ~np.isfinite(cKDTree(edges).query(dense, distance_upper_bound=spacing, workers=-1)[0])
        edge_normals = np.concatenate(edge_normals)
        dense = np.concatenate([dense[keep], edges])
        sample_normal = np.concatenate([sample_normal[keep],
                                        edge_normals / np.linalg.norm(edge_normals, axis=1, keepdims=True)])
    centres, measures, tri = _pieces(mesh.triangles, dx / 2)
    tags = np.array([s.tag for s in surfaces], dtype=object)[owner[tri]]
    return out.boundary(dense, sample_normal, spacing, (centres, measures, tags))


def _feature_chains(mesh, owner, feature_angle):
    """Sharp edges (between triangles of different owners) as chains between corners, and the corners.

    Returns (chains, corners): each chain is (vertex list, (edges, 2) triangle pairs, closed).
    """
    pairs = mesh.face_adjacency
    sharp = owner[pairs[:, 0]] != owner[pairs[:, 1]]
    edges, tri_pairs = mesh.face_adjacency_edges[sharp], pairs[sharp]
    incident = {}
    for k, (a, b) in enumerate(edges):
        incident.setdefault(a, []).append(k)
        incident.setdefault(b, []).append(k)
    cos_turn = math.cos(math.radians(feature_angle))

    def is_corner(v):
        ks = incident[v]
        if len(ks) != 2:
            return True
        if {*owner[tri_pairs[ks[0]]]} != {*owner[tri_pairs[ks[1]]]}:
            return True
        d = [mesh.vertices[edges[k][1] if edges[k][0] == v else edges[k][0]] - mesh.vertices[v] for k in ks]
        return -np.dot(d[0], d[1]) / (np.linalg.norm(d[0]) * np.linalg.norm(d[1])) < cos_turn

    corners = sorted(v for v in incident if is_corner(v))
    used = np.zeros(len(edges), bool)
    chains = []

    def walk(v, k):
        vertices, ks = [v], []
        while True:
            used[k] = True
            ks.append(k)
            v = edges[k][1] if edges[k][0] == v else edges[k][0]
            vertices.append(v)
            nxt = [j for j in incident[v] if not used[j]]
            if v in corner_set or not nxt:
                break
            k = nxt[0]
        t = tri_pairs[ks]
        # keep the triangle of one owner in the first column all along the chain
        flip = owner[t[:, 0]] != owner[t[0, 0]]
        t[flip] = t[flip][:, ::-1]
        return np.array(vertices), t

    corner_set = set(corners)
    for v in corners:
        for k in incident[v]:
            if not used[k]:
                vertices, t = walk(v, k)
                chains.append((vertices, t, False))
    for k in range(len(edges)):
        if not used[k]:
            vertices, t = walk(edges[k][0], k)
            # a loop starts at its lowest vertex, so that two bodies sharing it sample it alike
            start = np.lexsort(np.round(mesh.vertices[vertices[:-1]] / mesh.scale, 9).T[::-1])[0]
            chains.append((np.concatenate([vertices[start:-1], vertices[:start + 1]]), np.roll(t, -start, axis=0),
                           True))
    return chains, corners


def _plane_basis(normal):
    axis = np.argmax(np.abs(normal))
    if abs(normal[axis]) > 1 - 1e-12:
        return [np.eye(3)[a] for a in range(3) if a != axis]
    e1 = np.cross(normal, np.eye(3)[np.argmin(np.abs(normal))])
    e1 /= np.linalg.norm(e1)
    return [e1, np.cross(normal, e1)]


def _planar_lattice(mesh, tris, dx, lower, fixed):
    """Lattice points of spacing dx (aligned with the interior lattice) on a planar patch, >= MARGIN dx from its edges."""
    n = mesh.face_normals[tris[0]]
    e1, e2 = _plane_basis(n)
    origin = lower + np.dot(mesh.triangles[tris[0], 0] - lower, n) * n
    tri2 = np.stack([(mesh.triangles[tris] - origin) @ e1, (mesh.triangles[tris] - origin) @ e2], axis=2)
    patch = shapely.union_all(shapely.polygons(tri2)).buffer(0)
    lo, hi = np.floor(np.array(patch.bounds[:2]) / dx), np.ceil(np.array(patch.bounds[2:]) / dx)
    u, v = np.meshgrid(np.arange(lo[0], hi[0] + 1) * dx, np.arange(lo[1], hi[1] + 1) * dx, indexing="ij")
    u, v = u.ravel(), v.ravel()
    shapely.prepare(patch)
    keep = shapely.contains_xy(patch, u, v)
    u, v = u[keep], v[keep]
    keep = shapely.distance(patch.boundary, shapely.points(u, v)) >= MARGIN * dx
    p = origin + np.outer(u[keep], e1) + np.outer(v[keep], e2)
    if len(fixed) and len(p):
        p = p[~np.isfinite(cKDTree(fixed).query(p, distance_upper_bound=MARGIN * dx)[0])]
    return p, np.full(len(p), tris[0])


def _given_on(given, surface, dense, dense_tri, dx, fixed):
    """The given points that lie on a patch (on its exact surface, within a dense sample's spacing of the
    patch) and keep MARGIN dx from the fixed particles, with the triangle of each; none without ``given``."""
    points = np.zeros((0, 3)) if given is None else given[0]
    if not len(points) or not len(dense):
        return np.zeros((0, 3)), np.zeros(0, int)
    with np.errstate(invalid="ignore", divide="ignore"):      # points on a cylinder's axis have no projection
        on_surface = np.linalg.norm(surface.project(points) - points, axis=1) <= 1e-9 * dx
    near, sample = cKDTree(dense).query(points, distance_upper_bound=dx / SAMPLES_PER_DX)
    keep = on_surface & np.isfinite(near)
    if len(fixed):
        keep &= ~np.isfinite(cKDTree(fixed).query(points, distance_upper_bound=MARGIN * dx)[0])
    return points[keep], dense_tri[sample[keep]]


def _poisson(mesh, tris, dx, fixed, taken=None):
    """Poisson-disk sample of a curved patch: seeded uniform candidates (CANDIDATES_PER_DX^2 per dx^2 of area),
    each kept if no kept point (or fixed particle) lies within POISSON_RADIUS * dx; none within a dense
    sample's spacing of the samples ``taken`` (surfaces that other particles cover)."""
    patch = mesh.submesh([tris], append=True)
    count = int(np.ceil(patch.area / dx**2 * CANDIDATES_PER_DX**2))
    cand, index = trimesh.sample.sample_surface(patch, count, seed=0)
    if taken is not None and len(taken):
        free = ~np.isfinite(cKDTree(taken).query(cand, distance_upper_bound=dx / SAMPLES_PER_DX)[0])
        cand, index = cand[free], index[free]
    r = POISSON_RADIUS * dx
    blocked = cKDTree(fixed).query(cand)[0] < r if len(fixed) else np.zeros(len(cand), bool)
    tree = cKDTree(cand)
    kept = []
    for i in range(len(cand)):
        if not blocked[i]:
            kept.append(i)
            blocked[tree.query_ball_point(cand[i], r)] = True
    kept = np.array(kept, dtype=int)
    return cand[kept], tris[index[kept]]


def read_mesh(mesh):
    """A mesh file read once (.msh through meshio, the others through trimesh); mesh objects pass through."""
    if not isinstance(mesh, (str, Path)):
        return mesh
    path = Path(mesh)
    if not path.is_file():
        raise ValueError(f"mesh file {str(path)!r} does not exist")
    if path.suffix.lower() == ".msh":
        return meshio.read(path)
    try:
        return trimesh.load(path, force="mesh", process=True)
    except Exception as exc:
        raise ValueError(f"cannot read the mesh {path.name}: {exc}") from None


def load_mesh(mesh, scale=1.0):
    """(trimesh.Trimesh, physical-group name per triangle or None) of a path, trimesh or meshio mesh, its
    coordinates multiplied by ``scale`` (a copy; a mesh given is not changed)."""
    mesh, groups = read_mesh(mesh), None
    if not isinstance(mesh, trimesh.Trimesh):
        mesh, groups = _from_meshio(mesh)
    if not len(mesh.faces):
        raise ValueError("the mesh has no triangles")
    if scale != 1.0:
        mesh = mesh.copy()
        mesh.apply_scale(scale)
    return mesh, groups


def _from_meshio(mesh):
    if not hasattr(mesh, "cells"):
        raise ValueError(f"mesh must be a path, a trimesh.Trimesh or a meshio.Mesh; got {type(mesh).__name__}")
    triangles, groups = _cells(mesh, "triangle")
    if triangles is None:
        raise ValueError("the meshio mesh has no triangle cells; give a surface mesh of the body's boundary")
    return trimesh.Trimesh(np.asarray(mesh.points, float)[:, :3], triangles, process=False), groups


def _cells(mesh, kind):
    """(cells, physical-group name of each or None) of the meshio cell blocks of ``kind``; (None, None) if none."""
    names = {int(v[0]): k for k, v in getattr(mesh, "field_data", {}).items()}
    physical = mesh.cell_data.get("gmsh:physical")
    cells, groups = [], []
    for k, block in enumerate(mesh.cells):
        if block.type == kind:
            cells.append(block.data)
            ids = physical[k] if physical is not None else np.full(len(block.data), -1)
            groups += [names.get(int(i)) for i in ids]
    return (np.concatenate(cells), np.asarray(groups, dtype=object)) if cells else (None, None)


def triangle_tags(mesh, groups, tags):
    """One tag per triangle: "surface", a physical-group mapping, or a callable of (centroids, normals)."""
    n = len(mesh.faces)
    if tags is None:
        return np.full(n, "surface", dtype=object)
    if callable(tags):
        out = np.asarray(tags(mesh.triangles_center, mesh.face_normals), dtype=object)
        if out.shape != (n,):
            raise ValueError(f"the tags callable must return one tag per triangle ({n}); got shape {out.shape}")
    elif isinstance(tags, dict):
        if groups is None:
            raise ValueError("a tag mapping names physical groups; give a Gmsh .msh with physical groups, "
                             "or tags as a callable of (centroids, normals)")
        known = sorted({g for g in groups if g is not None})
        unknown = sorted(set(tags) - set(known))
        if unknown:
            raise ValueError(f"tags names the physical groups {unknown}, which the mesh lacks; it has {known}")
        out = np.array([tags.get(g) for g in groups], dtype=object)
    else:
        raise ValueError(f"tags must be None, a mapping of physical group to tag or a callable; got {tags!r}")
    bad = [i for i, t in enumerate(out) if not (isinstance(t, str) and t)]
    if bad:
        raise ValueError(f"{len(bad)} triangles get no tag (triangle {bad[0]} at "
                         f"{plain(np.round(mesh.triangles_center[bad[0]], 12))}); give every triangle a tag")
    return out


def checked(mesh):
    """The mesh with merged vertices, refused unless closed and consistently oriented; oriented outward."""
    mesh = mesh.copy()
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces())
    if not mesh.is_watertight:
        single = np.flatnonzero(np.bincount(mesh.edges_unique_inverse) == 1)
        where = f" (one at {plain(np.round(mesh.vertices[mesh.edges_unique[single[0]]].mean(axis=0), 12))})" \
            if len(single) else ""
        raise ValueError(f"the mesh is not closed (watertight): {len(single)} edges belong to one triangle "
                         f"only{where}; close the surface (e.g. trimesh's fill_holes or your CAD tool) before meshing")
    if not mesh.is_winding_consistent:
        raise ValueError("the mesh has inconsistent orientation (neighbouring triangles wind opposite ways); "
                         "fix the winding (e.g. trimesh.repair.fix_winding) before meshing")
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def patches(mesh, tags, feature_angle):
    """Owner of each triangle: connected triangles of one tag whose normals turn by <= feature_angle."""
    pairs = mesh.face_adjacency
    smooth = (tags[pairs[:, 0]] == tags[pairs[:, 1]]) & (mesh.face_adjacency_angles <= math.radians(feature_angle))
    graph = coo_matrix((np.ones(smooth.sum()), (pairs[smooth, 0], pairs[smooth, 1])), shape=(len(tags),) * 2)
    _, owner = connected_components(graph, directed=False)
    first = np.unique(owner, return_index=True)[1]
    return owner, [MeshPatch(tags[t]) for t in first]


def from_mesh(mesh, dx, tags=None, feature_angle=30.0, material=None, relax=False, unit="m"):
    """Particles of the body bounded by a closed triangle surface (3D) or closed line loops (2D .msh).

    sphbc works in SI units, lengths in metres: the mesh's coordinates are scaled from ``unit`` to
    metres when it is read, and dx, the centroids the ``tags`` callable gets and the particles are in
    metres. A set of more than :data:`~sphbc.geometry.units.MAX_PARTICLES` particles is refused before
    it is made (a CAD file in mm read as metres would be one).

    Parameters
    ----------
    mesh : path (.stl, .obj, .ply, .msh), trimesh.Trimesh or meshio.Mesh
    dx : float
        Spacing in metres.
    tags : None, mapping or callable
        None gives "surface"; a mapping of Gmsh physical-group name to tag; or a callable of (face
        centroids, face normals) returning one tag per triangle.
    feature_angle : float
        Degrees; an edge where the normals of its triangles differ by more is sharp.
    unit : str
        Unit of length of the mesh's coordinates: "m" (default), "dm", "cm", "mm", "um", "in" or "ft"
        (:func:`~sphbc.geometry.units.metres_per`); e.g. ``unit="mm"`` for most CAD exports.

    Examples
    --------
    >>> ps = from_mesh("bracket.stl", dx=1e-3, unit="mm")   # doctest: +SKIP
    """
    dx = spacing(dx)
    scale = metres_per(unit)
    if not (0 < feature_angle < 180):
        raise ValueError(f"feature_angle={plain(feature_angle)} must lie between 0 and 180 degrees")
    mesh = read_mesh(mesh)
    line_mesh = _line_mesh(mesh)
    if line_mesh is not None:
        points, lines, groups = line_mesh
        region, curves = _line_region(points * scale, lines, groups, tags)
        return particles_of_region(region, curves, dx, relax=relax, material=material)
    tm, groups = load_mesh(mesh, scale)
    raw_tags = triangle_tags(tm, groups, tags)
    tm, raw_tags = checked_with_tags(tm, raw_tags)
    check_count(tm.volume, 3, dx, f"the body of volume {tm.volume:.6g} m^3 (unit={unit!r})")
    owner, surfaces = patches(tm, raw_tags, feature_angle)
    boundary = sample_surface(tm, owner, surfaces, dx, tm.bounds[0], feature_angle)
    return assemble(boundary, dx, tm.bounds[0], tm.bounds[1], relax=relax, material=material)


def checked_with_tags(tm, tags):
    """:func:`checked`, keeping the triangle tags (faces are matched by their centroids)."""
    fixed = checked(tm)
    if len(fixed.faces) == len(tm.faces) and np.allclose(fixed.triangles_center, tm.triangles_center):
        return fixed, tags
    _, index = cKDTree(tm.triangles_center).query(fixed.triangles_center)
    return fixed, tags[index]


def _line_mesh(mesh):
    """(points (n, 2), lines (m, 2), groups) of a 2D meshio line mesh (as :func:`read_mesh` gives), else None."""
    if not hasattr(mesh, "cells") or any(b.type == "triangle" for b in mesh.cells):
        return None
    points = np.asarray(mesh.points, float)
    if points.shape[1] == 3 and np.ptp(points[:, 2]) > 0:
        return None
    lines, groups = _cells(mesh, "line")
    return None if lines is None else (points[:, :2], lines, groups)


def _line_region(points, lines, groups, tags):
    """(shapely region, segments) of closed line loops; tags map physical groups (None: "surface")."""
    if tags is None:
        line_tags = np.full(len(lines), "surface", dtype=object)
    elif isinstance(tags, dict):
        known = sorted({g for g in groups if g is not None})
        unknown = sorted(set(tags) - set(known))
        if unknown:
            raise ValueError(f"tags names the physical groups {unknown}, which the mesh lacks; it has {known}")
        line_tags = np.array([tags.get(g) for g in groups], dtype=object)
        if any(t is None for t in line_tags):
            raise ValueError(f"{sum(t is None for t in line_tags)} lines get no tag; give every line a tag")
    else:
        raise ValueError("tags of a 2D line mesh must be None or a mapping of physical group to tag")
    ends = np.bincount(lines.ravel())
    ends = ends[ends > 0]
    if ends.min() < 2:
        raise ValueError("the line mesh is not closed: some points end a single line; close every loop")
    region = shapely.build_area(shapely.union_all(shapely.linestrings(points[lines])))
    return region, [Segment(points[a], points[b], t) for (a, b), t in zip(lines, line_tags)]
