"""sphbc (laplacian="voronoi") against finite elements (scikit-fem P1 and P2) on two sections of several materials,
in the same run: ISO 10211 case 2 (a 1.5 mm aluminium profile in insulation) and ISO 10077-2 D.4 (a wooden window
frame with gaskets, a panel and air cavities), as sphbc.standards holds them. Printed: the heat flow through the
section per resolution, and the time to reach it within 1 % and 0.1 % of a converged reference.

The finite elements use triangles of a tensor grid whose lines include every material boundary (each interval cut
into pieces of at most h), k per element from the material polygons, Robin terms on the surfaces, a sparse LU;
their heat flow is the Robin integral over the internal surface. The reference is P2 at the finest h (its change
from the next coarser h is printed). sphbc builds each section with sphbc.standards (geometry.polygon per
material, joined by geometry.bodies) and solves it directly; its heat flow is the heat into the internal surface.
Times: everything from the mesh or particles to the heat flow, one thread.

scikit-fem is a dependency of this benchmark only: pip install scikit-fem.
Run: OMP_NUM_THREADS=1 python benchmarks/vs_fem_sections.py [--case iso10211_2 iso10077_d4] [--fem-h 4 2 1 0.5]
"""
import argparse
import os
import time

os.environ.setdefault("SPHBC_NUM_THREADS", "1")

import numpy as np                                       # noqa: E402
import shapely                                           # noqa: E402
from scipy.sparse.linalg import splu                     # noqa: E402

from sphbc import standards                              # noqa: E402
from sphbc.standards import iso10077_d4 as d4, iso10211_case2 as case2    # noqa: E402
from sphbc.verify import solve_section                   # noqa: E402


def iso10211_2():
    """(parts {name: (k, polygon)}, surfaces [(polyline, h(x, y), T_inf)], the internal surface first, build(dx) ->
    (particles, boundary, conductivity), the internal tag)."""
    surfaces = [([(0.0, 0.0), (case2.W, 0.0)], lambda x, y: np.full(x.shape, 1 / 0.11), 20.0),
                ([(0.0, case2.H), (case2.W, case2.H)], lambda x, y: np.full(x.shape, 1 / 0.06), 0.0)]
    return case2.materials, surfaces, standards.aluminium_profile, "inside"


def iso10077_d4():
    surfaces = [(d4.internal, standards.window_frame_film, d4.T_internal),
                (d4.external, lambda x, y: np.full(x.shape, 1 / d4.R_external), d4.T_external)]
    return d4.parts, surfaces, standards.window_frame, "internal"


CASES = {"iso10211_2": (iso10211_2, (0.5, 0.25)), "iso10077_d4": (iso10077_d4, (1.0, 0.5, 0.25))}


def grid_lines(breaks, h):
    """The points of the intervals between ``breaks``, each cut into equal pieces of at most h."""
    out = [breaks[0]]
    for a, b in zip(breaks, breaks[1:]):
        out += list(np.linspace(a, b, int(np.ceil((b - a) / h - 1e-9)) + 1)[1:])
    return np.array(out)


def fem_heat_flow(case, order, h):
    """(heat flow W/m, unknowns) of scikit-fem P``order`` on the aligned tensor grid of spacing at most h."""
    import skfem
    from skfem.helpers import dot, grad
    parts, surfaces, _, _ = case
    corners = [np.array(c) for _, c in parts.values()]
    region = shapely.union_all([shapely.Polygon(c) for c in corners])
    xs = grid_lines(sorted({float(v) for c in corners for v in c[:, 0]}), h)
    ys = grid_lines(sorted({float(v) for c in corners for v in c[:, 1]}), h)
    mesh = skfem.MeshTri.init_tensor(xs, ys)
    inside = shapely.contains_xy(region, *mesh.p[:, mesh.t].mean(axis=1))
    mesh = mesh.remove_elements(np.flatnonzero(~inside))
    polygons = [(k, shapely.Polygon(c)) for k, c in parts.values()]

    def conductivity(x, y):
        k = np.zeros(x.shape)
        for value, polygon in polygons:
            k[shapely.contains_xy(polygon, x, y)] = value
        return k

    element = skfem.ElementTriP1() if order == 1 else skfem.ElementTriP2()
    basis = skfem.Basis(mesh, element)
    K = skfem.BilinearForm(lambda u, v, w: conductivity(w.x[0], w.x[1]) * dot(grad(u), grad(v))).assemble(basis)
    f, internal = np.zeros(basis.N), None
    for polyline, film, ambient in surfaces:
        line = shapely.LineString(polyline).buffer(1e-9)
        facets = mesh.boundary_facets()
        middle = mesh.p[:, mesh.facets[:, facets]].mean(axis=1)
        chosen = facets[shapely.contains_xy(line, middle[0], middle[1])]
        fb = skfem.FacetBasis(mesh, element, facets=chosen)
        K = K + skfem.BilinearForm(lambda u, v, w, c=film: c(w.x[0], w.x[1]) * u * v).assemble(fb)
        f = f + skfem.LinearForm(lambda v, w, c=film, a=ambient: c(w.x[0], w.x[1]) * a * v).assemble(fb)
        internal = internal or (fb, film, ambient)
    T = splu(K.tocsc()).solve(f)
    fb, film, ambient = internal
    flow = skfem.Functional(lambda w: film(w.x[0], w.x[1]) * (ambient - w["T"])).assemble(fb, T=fb.interpolate(T))
    return float(flow), basis.N


def sphbc_heat_flow(case, dx):
    """(heat flow W/m, particles) of sphbc under laplacian="voronoi" at spacing dx."""
    _, _, build, internal = case
    ps, res, _ = solve_section(build, dx, laplacian="voronoi", linear_solver="direct")
    return -float(res.heat_rate(internal)[0]), ps.n


def timed(run, *args):
    start = time.perf_counter()
    flow, unknowns = run(*args)
    return flow, unknowns, time.perf_counter() - start


def compare(name, fem_h):
    make, spacings = CASES[name]
    case = make()
    rows = [("scikit-fem P1", h, *timed(fem_heat_flow, case, 1, h * 1e-3)) for h in fem_h]
    rows += [("scikit-fem P2", h, *timed(fem_heat_flow, case, 2, h * 1e-3)) for h in fem_h]
    rows += [("sphbc voronoi", dx, *timed(sphbc_heat_flow, case, dx * 1e-3)) for dx in spacings]
    p2 = [r for r in rows if r[0] == "scikit-fem P2"]
    reference = p2[-1][2]
    print(f"\n{name}: reference P2 at h = {p2[-1][1]} mm, {reference:.6f} W/m (P2 at h = {p2[-2][1]} mm "
          f"{p2[-2][2]:.6f})")
    print(f"{'method':<15} {'h or dx mm':>10} {'unknowns':>9} {'heat flow W/m':>14} {'rel. error':>10} {'s':>7}")
    for method, size, flow, unknowns, seconds in rows:
        print(f"{method:<15} {size:>10.3g} {unknowns:>9} {flow:>14.6f} {abs(flow - reference) / reference:>10.2e} "
              f"{seconds:>7.2f}")
    print(f"{'method':<15} {'time to 1 %':>12} {'time to 0.1 %':>14}")
    for method in ("scikit-fem P1", "scikit-fem P2", "sphbc voronoi"):
        cells = []
        for target in (1e-2, 1e-3):
            times = [s for m, size, flow, _, s in rows if m == method and abs(flow - reference) <= target * reference
                     and not (m == "scikit-fem P2" and size == p2[-1][1])]
            cells.append(f"{min(times):.2f} s" if times else "not reached")
        print(f"{method:<15} {cells[0]:>12} {cells[1]:>14}", flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", nargs="+", choices=list(CASES), default=list(CASES))
    parser.add_argument("--fem-h", type=float, nargs="+", default=[4, 2, 1, 0.5], help="FEM grid h, mm")
    args = parser.parse_args()
    for name in args.case:
        compare(name, args.fem_h)


if __name__ == "__main__":
    main()
