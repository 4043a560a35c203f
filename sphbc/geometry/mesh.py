"""3D shapes from closed triangle surfaces (STL, OBJ, PLY through trimesh; Gmsh .msh through meshio): reading,
checking and tagging them, and their particles (the surface's by :mod:`sphbc.geometry.surface`).
"""
import math
from pathlib import Path

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order, connected_components
from scipy.spatial import cKDTree

from ..messages import plain
from .extras import meshio, shapely, trimesh
from .fill import assemble, spacing
from .polygon import Segment, particles_of_region
from .surface import MeshPatch, sample_surface
from .units import check_count, metres_per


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


PROBES = 5      # points of each shell that decide which shells it lies in


def checked(mesh):
    """The mesh with merged vertices, refused unless closed; wound consistently and outward (:func:`_oriented`)."""
    mesh = mesh.copy()
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces())
    if not mesh.is_watertight:
        single = np.flatnonzero(np.bincount(mesh.edges_unique_inverse) == 1)
        where = f" (one at {plain(np.round(mesh.vertices[mesh.edges_unique[single[0]]].mean(axis=0), 12))})" \
            if len(single) else ""
        raise ValueError(f"the mesh is not closed (watertight): {len(single)} edges belong to one triangle "
                         f"only{where}; close the surface (e.g. trimesh's fill_holes or your CAD tool) before meshing")
    return _oriented(mesh)


def _oriented(mesh):
    r"""A closed mesh wound consistently and outward from the body (a CAD kernel's surface mesh winds each face by
    its own parametrisation): each triangle's turn is passed over its edges from one triangle of each shell (its
    parity along the breadth-first tree, by pointer jumping); a shell inside an odd number of others bounds a
    cavity, so its signed volume must be negative, else positive (inside: by the :func:`_winding` number of the
    other shells at PROBES of its triangles' centroids, which must agree). A one-sided surface, and shells that
    touch or cross, are refused."""
    faces, n = mesh.faces.copy(), len(mesh.faces)
    pairs, edges = mesh.face_adjacency, mesh.face_adjacency_edges

    def along(t):                                       # whether triangle t runs along its shared edge's order
        f = faces[t]
        return ((f == edges[:, :1]) & (np.roll(f, -1, axis=1) == edges[:, 1:])).any(axis=1)

    def graph(a, b, size):
        return coo_matrix((np.ones(len(a)), (a, b)), shape=(size, size)).tocsr()

    turn = along(pairs[:, 0]) == along(pairs[:, 1])     # both the same way: one of them must turn
    count, shell = connected_components(graph(pairs[:, 0], pairs[:, 1], n), directed=False)
    roots = np.unique(shell, return_index=True)[1]
    hub = graph(np.r_[pairs[:, 0], np.full(count, n)], np.r_[pairs[:, 1], roots], n + 1)   # node n: one tree for all
    _, parent = breadth_first_order(hub, n, directed=False, return_predecessors=True)
    parent[n] = n
    key = np.sort(pairs, axis=1) @ [n, 1]               # each adjacent pair's number
    by_key = np.argsort(key)
    child = np.flatnonzero(parent[:n] != n)
    edge = by_key[np.searchsorted(key[by_key], np.sort(np.stack([parent[child], child], 1), axis=1) @ [n, 1])]
    flip = np.zeros(n + 1, bool)
    flip[child] = turn[edge]                            # whether a triangle turns against its parent
    while (parent != parent[parent]).any():             # flip: the parity of the turns on the way to the root
        flip, parent = flip ^ flip[parent], parent[parent]
    faces[flip[:n]] = faces[flip[:n], ::-1]
    if (along(pairs[:, 0]) == along(pairs[:, 1])).any():
        raise ValueError("the mesh is one-sided (it cannot be wound consistently, like a Moebius strip); sphbc "
                         "needs the closed boundary of a solid")
    corner = mesh.vertices[faces]                                          # (n, 3, 3)
    volume = np.bincount(shell, weights=np.linalg.det(corner) / 6)
    by_shell = np.split(np.argsort(shell, kind="stable"), np.cumsum(np.bincount(shell))[:-1])
    low, high = (np.array([f(corner[t], axis=(0, 1)) for t in by_shell]) for f in (np.min, np.max))
    depth = np.zeros(count, int)
    for s, mine in enumerate(by_shell):
        probes = corner[mine[np.linspace(0, len(mine) - 1, min(PROBES, len(mine))).astype(int)]].mean(axis=1)
        near = np.flatnonzero((low <= probes.max(axis=0)).all(axis=1) & (high >= probes.min(axis=0)).all(axis=1))
        others = np.concatenate([by_shell[r] for r in near if r != s] + [np.zeros(0, int)])   # boxes that may hold it
        w = np.abs([_winding(corner[others], shell[others], p, count) for p in probes])   # (probes, shells)
        clear, inside = (w < 0.1) | (w > 0.9), w > 0.5
        if not clear.any(axis=0).all() or ((clear & inside).any(axis=0) & (clear & ~inside).any(axis=0)).any():
            raise ValueError(f"the mesh's closed surfaces touch or cross each other (near "
                             f"{plain(np.round(probes[np.argmin(clear.all(axis=1))], 12))}): sphbc needs one body's "
                             f"boundary, its shells apart; join the touching solids in your CAD tool (a boolean "
                             f"union), or give each its own part")
        depth[s] = np.count_nonzero((clear & inside).any(axis=0))
    wrong = (volume < 0) != (depth % 2 == 1)
    faces[wrong[shell]] = faces[wrong[shell], ::-1]
    return trimesh.Trimesh(mesh.vertices, faces, process=False)


def _winding(corner, shell, point, count):
    r"""The generalised winding number :math:`\frac{1}{4\pi}\sum \Omega` (count,) of each shell of the triangles
    ``corner`` (m, 3, 3) at ``point``: 1 inside a shell wound outward, 0 outside, 1/2 on it (Van Oosterom and
    Strackee's solid angle :math:`\tan\frac{\Omega}{2} = \frac{a\cdot(b\times c)}{|a||b||c| + (a\cdot b)|c|
    + (a\cdot c)|b| + (b\cdot c)|a|}`, a, b, c the corners from the point)."""
    a, b, c = np.moveaxis(corner - point, 1, 0)
    la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
    omega = 2 * np.arctan2(np.einsum("kd,kd->k", a, np.cross(b, c)),
                           la * lb * lc + np.einsum("kd,kd->k", a, b) * lc + np.einsum("kd,kd->k", a, c) * lb
                           + np.einsum("kd,kd->k", b, c) * la)
    return np.bincount(shell, weights=omega, minlength=count) / (4 * np.pi)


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
