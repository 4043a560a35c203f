"""The finite-element peer of the graded benchmarks: gmsh (OpenCASCADE) meshes with a size field, and scikit-fem
assembling k grad u . grad v with Robin terms on planar surfaces.

gmsh and scikit-fem are dependencies of these benchmarks only: pip install gmsh scikit-fem.
"""
import time

import numpy as np


def graded_mesh(gmsh, dim, fine, h_min, h_max, grading, groups):
    """Mesh the synchronised gmsh model in ``dim`` D with a Distance from the entities ``fine`` ("CurvesList" or
    "SurfacesList", tags) and a Threshold from h_min there to h_max, growing by ``grading``; returns (points
    (dim, N), cells (dim + 1, M), k (M,)) of the entities of each ``groups`` entry (k, entity tags)."""
    field = gmsh.model.mesh.field
    distance = field.add("Distance")
    field.setNumbers(distance, *fine)
    if dim == 2:
        field.setNumber(distance, "Sampling", 400)
    threshold = field.add("Threshold")
    field.setNumber(threshold, "InField", distance)
    field.setNumber(threshold, "SizeMin", h_min)
    field.setNumber(threshold, "SizeMax", h_max)
    field.setNumber(threshold, "DistMin", 0.0)
    field.setNumber(threshold, "DistMax", (h_max - h_min) / (grading - 1))
    field.setAsBackgroundMesh(threshold)
    for option in ("MeshSizeExtendFromBoundary", "MeshSizeFromPoints", "MeshSizeFromCurvature"):
        gmsh.option.setNumber(f"Mesh.{option}", 0)
    gmsh.model.mesh.generate(dim)
    node_tags, coords, _ = gmsh.model.mesh.getNodes()
    index = np.zeros(int(node_tags.max()) + 1, int)
    index[node_tags] = np.arange(len(node_tags))
    cells, k = [], []
    for value, tags in groups:
        for t in tags:
            _, _, nodes = gmsh.model.mesh.getElements(dim, t)
            cells.append(index[nodes[0].astype(int)].reshape(-1, dim + 1))
            k.append(np.full(len(cells[-1]), value))
    points = np.ascontiguousarray(coords.reshape(-1, 3)[:, :dim].T)
    return points, np.ascontiguousarray(np.concatenate(cells).T), np.concatenate(k)


def timed_solution(make_mesh, element, constant, films, solve):
    """(basis, T, facet bases of the films, set-up s, solve s): the mesh and k of ``make_mesh()`` (the set-up),
    then :func:`robin_system` and T = ``solve(A, f)``."""
    start = time.perf_counter()
    mesh, k = make_mesh()
    setup = time.perf_counter() - start
    start = time.perf_counter()
    basis, A, f, bases = robin_system(mesh, element, constant, k, films)
    T = solve(A, f)
    return basis, T, bases, setup, time.perf_counter() - start


def robin_system(mesh, element, constant, k, films):
    """(A, f, facet bases) of -div(k grad T) = 0 with k per element (``constant``: the P0 element) and
    -k dT/dn = h (T - T_inf) on the planar boundary facets at x_axis = value of each film (h, T_inf, axis, value)."""
    import skfem
    from skfem.helpers import dot, grad
    basis = skfem.Basis(mesh, element)
    A = skfem.BilinearForm(lambda u, v, w: w["k"] * dot(grad(u), grad(v))).assemble(
        basis, k=basis.with_element(constant).interpolate(k))
    f = np.zeros(basis.N)
    facets = mesh.boundary_facets()
    middle = mesh.p[:, mesh.facets[:, facets]].mean(axis=1)
    bases = []
    for film, ambient, axis, value in films:
        fb = skfem.FacetBasis(mesh, element, facets=facets[np.abs(middle[axis] - value) < 1e-12])
        A = A + skfem.BilinearForm(lambda u, v, w, c=film: c * u * v).assemble(fb)
        f = f + skfem.LinearForm(lambda v, w, c=film, a=ambient: c * a * v).assemble(fb)
        bases.append(fb)
    return basis, A, f, bases


def heat_in(fb, film, ambient, T):
    """The heat entering through the facets of ``fb``: the integral of h (T_inf - T)."""
    import skfem
    return float(skfem.Functional(lambda w: film * (ambient - w["T"])).assemble(fb, T=fb.interpolate(T)))
