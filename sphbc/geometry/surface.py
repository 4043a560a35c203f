"""Particles on triangle surfaces: the surface is split into patches, triangles joined across edges where the
tag stays and the normals turn by at most the feature angle. Edges between patches are sharp; particles on them
belong to both patches, each with its own normal, and corners (where three or more patches meet or a sharp edge
turns) to all of theirs. Sharp edges get equal arc-length segments close to dx; planar patches a lattice of
spacing dx aligned with the interior one, curved patches a Poisson-disk sample; every particle is then snapped
onto its surfaces (analytic ones of CSG parts) with their exact normals.
"""
import math

import numpy as np
from scipy.spatial import cKDTree

from .extras import shapely, trimesh
from .fill import MARGIN, Collector, equal_segments, on_polyline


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
    """Points on each triangle (ntri, 3, 3) at most ``spacing`` (a number, or one a triangle) apart; (points,
    triangle index).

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
    """Each triangle (ntri, 3, 3) cut into k^2 equal triangles of edges at most ``spacing`` (a number, or one a
    triangle; k per triangle): their centroids, areas and the triangle each lies in."""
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


def edge_particles(mesh, owner, surfaces, dx, feature_angle=30.0, grading=None):
    """The particles of the corners and sharp edges (equal segments close to dx, or those of a
    :class:`~sphbc.geometry.graded.Grading`) in a :class:`Collector`, and the edges' dense samples with their
    pseudo-normals (the sum of the faces' normals): the start of :func:`sample_surface`, which takes them as
    ``edges``."""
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
            if grading is None or not particles:
                p, edge = equal_segments(poly, step, closed)
            else:
                p = grading.segments(poly, closed)
                edge = on_polyline(poly, p)[0]
            if not len(p):
                continue
            p = _snap(p, [surfaces[oa], surfaces[ob]])
            na, nb = normal(oa, p, tri_pairs[edge, 0]), normal(ob, p, tri_pairs[edge, 1])
            if particles:
                out.add(p, [(surfaces[oa].tag, na), (surfaces[ob].tag, nb)])
            else:
                samples.append(p), normals.append(na + nb)
    return out, samples, normals


def surface_points(mesh, spacing):
    """Points on a closed trimesh at most ``spacing`` apart."""
    return _points_on(mesh.triangles, spacing)[0]


def sample_surface(mesh, owner, surfaces, dx, lower, feature_angle=30.0, given=None, edges=None, grading=None):
    """Boundary particles and dense samples of a closed trimesh whose triangle t lies on surfaces[owner[t]].

    ``given`` (points, samples) of the bodies this one touches (their boundary particles, and dense
    samples of the surfaces of those sampled before): a curved patch takes the points that lie on it
    as its particles and samples only what is not on those surfaces, so that the bodies' particles
    coincide on a curved interface (sharp edges and planar patches are sampled alike on both sides anyway).
    ``edges``: what :func:`edge_particles` gave for this mesh, if it was called already. With a
    :class:`~sphbc.geometry.graded.Grading` the spacing varies (dx is then its smallest).
    """
    normal = _oriented(mesh, owner, surfaces)
    spacing = dx / SAMPLES_PER_DX
    out, edge_samples, edge_normals = edges or edge_particles(mesh, owner, surfaces, dx, feature_angle, grading)
    if grading is None:
        dense, tri = _points_on(mesh.triangles, spacing)
        centres, measures, piece_tri = _pieces(mesh.triangles, dx / 2)
    else:                               # on the triangles cut to 8 h0 at most, each at its own local spacing
        vertices, faces, parent = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, 8 * dx,
                                                                   return_index=True)
        triangles = vertices[faces]
        local = grading.h(vertices)[faces].min(axis=1)
        lattice = dx * 2.0 ** grading.level(local)
        dense, sub = _points_on(triangles, lattice / SAMPLES_PER_DX)
        centres, measures, sub_pieces = _pieces(triangles, lattice / 2)
        tri, piece_tri = parent[sub], parent[sub_pieces]
    for o in np.unique(owner):
        rows = owner[tri] == o
        dense[rows] = surfaces[o].project(dense[rows])
    fixed = out.points(3)
    for o in np.unique(owner):
        tris = np.flatnonzero(owner == o)
        if np.abs(mesh.face_normals[tris] - mesh.face_normals[tris[0]]).max() < 1e-9:
            p, on = _planar_lattice(mesh, tris, dx, lower, fixed, grading)
        else:
            mine = owner[tri] == o
            p, on = _given_on(given, surfaces[o], dense[mine], tri[mine], dx, fixed)
            q, on_q = _poisson(mesh, tris, dx, np.concatenate([fixed, p]), None if given is None else given[1],
                               grading)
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
    tags = np.array([s.tag for s in surfaces], dtype=object)[owner[piece_tri]]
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


def _planar_lattice(mesh, tris, dx, lower, fixed, grading=None):
    """Lattice points of spacing dx (aligned with the interior lattice) on a planar patch, >= MARGIN dx from its edges
    (graded: the sites of the nested lattices :meth:`~sphbc.geometry.graded.Grading.nested` keeps, >= MARGIN h)."""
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
    p = origin + np.outer(u, e1) + np.outer(v, e2)
    local = np.full(len(p), dx) if grading is None else grading.h(p)
    keep = shapely.distance(patch.boundary, shapely.points(u, v)) >= MARGIN * local
    if grading is not None:
        keep &= grading.nested(np.round(np.stack([u, v], axis=1) / dx).astype(np.int64), local / grading.grading)
    p, local = p[keep], local[keep]
    if len(fixed) and len(p):
        gap = cKDTree(fixed).query(p, distance_upper_bound=MARGIN * local.max())[0]
        p = p[gap >= MARGIN * local]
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


def _poisson(mesh, tris, dx, fixed, taken=None, grading=None):
    """Poisson-disk sample of a curved patch: seeded uniform candidates (CANDIDATES_PER_DX^2 per dx^2 of area),
    each kept if no kept point (or fixed particle) lies within POISSON_RADIUS * dx (graded: POISSON_RADIUS times
    the spacing at the candidate); none within a dense sample's spacing of the samples ``taken`` (surfaces that
    other particles cover)."""
    patch = mesh.submesh([tris], append=True)
    count = int(np.ceil(patch.area / dx**2 * CANDIDATES_PER_DX**2))
    cand, index = trimesh.sample.sample_surface(patch, count, seed=0)
    if taken is not None and len(taken):
        free = ~np.isfinite(cKDTree(taken).query(cand, distance_upper_bound=dx / SAMPLES_PER_DX)[0])
        cand, index = cand[free], index[free]
    r = POISSON_RADIUS * (np.full(len(cand), dx) if grading is None else grading.h(cand))
    blocked = cKDTree(fixed).query(cand)[0] < r if len(fixed) else np.zeros(len(cand), bool)
    tree = cKDTree(cand)
    kept = []
    for i in range(len(cand)):
        if not blocked[i]:
            kept.append(i)
            blocked[tree.query_ball_point(cand[i], r[i])] = True
    kept = np.array(kept, dtype=int)
    return cand[kept], tris[index[kept]]
