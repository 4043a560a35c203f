"""Graded against uniform particle spacing, and against finite elements on graded meshes, on ISO 10211 case 2 (a
1.5 mm aluminium profile in 40 mm of insulation), in the same run.

sphbc: the section of sphbc.standards.aluminium_profile, laplacian="voronoi", one spacing (0.5 mm) or a spacing per
material graded away from each part (sphbc.geometry.graded). scikit-fem P1 and P2: gmsh (OpenCASCADE) meshes of the
four materials, fragmented so that they conform, with a size field of gmsh's own kind (a Distance from the
aluminium's and the wood's curves and a Threshold from h_min there to h_max, growing by the same grading); k per
element, Robin terms on the two surfaces, a sparse LU. The reference is P2 on the finest graded mesh. Printed: per
run the unknowns, the set-up (particles or mesh), the solve and the total time, the heat flow and its error, the
largest error of the temperatures at the standard's nine points A..I against the reference; then the fewest
unknowns and the least time that reach |dQ| / Q <= 0.1 % and every |dT| <= 0.05 K.

gmsh and scikit-fem are dependencies of this benchmark only: pip install gmsh scikit-fem.
Run: OMP_NUM_THREADS=1 python benchmarks/graded.py
"""
import os
import time

os.environ.setdefault("SPHBC_NUM_THREADS", "1")

import numpy as np                                       # noqa: E402
from scipy.sparse.linalg import splu                     # noqa: E402

from sphbc import standards                              # noqa: E402
from sphbc.standards import iso10211_case2 as case       # noqa: E402
from sphbc.steady import solve_steady                    # noqa: E402
from sphbc.problem import HeatProblem                    # noqa: E402
from fem_peer import graded_mesh, heat_in, timed_solution  # noqa: E402

POINTS = np.array(list(case.points.values()))
FILMS = {"inside": (1 / 0.11, 20.0, 0.0), "outside": (1 / 0.06, 0.0, case.H)}     # h, T_inf, y of the surface
TARGET_Q, TARGET_T = 1e-3, 0.05


def gmsh_mesh(h_min, h_max, grading):
    """(MeshTri, k per element) of the four materials, conforming, graded from h_min at the aluminium's and the
    wood's curves to h_max."""
    import gmsh
    import skfem
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    try:
        occ = gmsh.model.occ
        surfaces = []
        for name, (k, corners) in case.materials.items():
            points = [occ.addPoint(x, y, 0.0) for x, y in corners]
            lines = [occ.addLine(a, b) for a, b in zip(points, points[1:] + points[:1])]
            surfaces.append((name, k, occ.addPlaneSurface([occ.addCurveLoop(lines)])))
        _, children = occ.fragment([(2, s) for _, _, s in surfaces], [])
        occ.synchronize()
        tags = {name: (k, [t for d, t in child if d == 2]) for (name, k, _), child in zip(surfaces, children)}
        fine = [c for name in ("4_aluminium", "2_wood") for s in tags[name][1]
                for _, c in gmsh.model.getBoundary([(2, s)], oriented=False)]
        p, t, k = graded_mesh(gmsh, 2, ("CurvesList", fine), h_min, h_max, grading, list(tags.values()))
    finally:
        gmsh.finalize()
    return skfem.MeshTri(p, t), k


def fem(order, h_min, h_max, grading):
    """(Q, T at the points, unknowns, set-up s, solve s) of scikit-fem P``order`` on the graded gmsh mesh."""
    import skfem
    element = skfem.ElementTriP1() if order == 1 else skfem.ElementTriP2()
    basis, T, (inside, _), setup, solve = timed_solution(
        lambda: gmsh_mesh(h_min, h_max, grading), element, skfem.ElementTriP0(),
        [(film, ambient, 1, y) for film, ambient, y in FILMS.values()], lambda A, f: splu(A.tocsc()).solve(f))
    return heat_in(inside, *FILMS["inside"][:2], T), basis.probes(POINTS.T) @ T, basis.N, setup, solve


def particles(dx, grading):
    """(Q, T at the points, particles, set-up s, solve s) of sphbc at the spacing dx (a number or per material)."""
    start = time.perf_counter()
    ps, boundary, conductivity = standards.aluminium_profile(dx, grading=grading)
    setup = time.perf_counter() - start
    start = time.perf_counter()
    res = solve_steady(HeatProblem(ps, conductivity=conductivity, boundary=boundary, laplacian="voronoi",
                                   linear_solver="direct"))
    at = np.array([standards.temperature_at(ps, res.T[0], p) for p in POINTS])
    return -float(res.heat_rate("inside")[0]), at, ps.n, setup, time.perf_counter() - start


def graded_sizes(fine, coarse):
    """Spacings per material from the finest (the aluminium's) and the coarsest (the insulation's), as
    sphbc.standards.GRADED (0.5 and 6 mm) has them."""
    return {"1_concrete": coarse / 2, "2_wood": 2 * fine, "3_insulation": coarse, "4_aluminium": fine}


def main():
    runs = [("sphbc uniform", "dx 0.5 mm", particles, (0.5e-3, 1.3))]
    runs += [("sphbc graded", f"{fine:g}-{coarse:g} mm, g {g}", particles,
              (graded_sizes(fine * 1e-3, coarse * 1e-3), g)) for fine, coarse, g in [(0.5, 8, 2.0), (0.5, 6, 1.5),
                                                                                      (0.5, 4, 1.3), (0.25, 4, 1.3)]]
    for order in (1, 2):
        runs += [(f"scikit-fem P{order}", f"{h_min:g}-{h_max:g} mm, g {g}", fem,
                  (order, h_min * 1e-3, h_max * 1e-3, g)) for h_min, h_max, g in [(2.0, 16, 1.5), (1.0, 8, 1.3),
                                                                                   (0.5, 6, 1.3), (0.25, 4, 1.3)]]
    reference = fem(2, 0.0625e-3, 2e-3, 1.15)
    print(f"ISO 10211 case 2; reference: P2 on a graded mesh 0.0625-2 mm (grading 1.15), {reference[2]} unknowns: "
          f"Q = {reference[0]:.6f} W/m (the standard: {case.heat_flow_ref_W_per_m} W/m)")
    print(f"{'method':<16} {'resolution':<22} {'unknowns':>9} {'set-up s':>8} {'solve s':>8} {'total s':>8} "
          f"{'Q W/m':>10} {'|dQ|/Q':>9} {'max |dT| K':>10}")
    done = []
    for method, resolution, run, arguments in runs:
        Q, at, unknowns, setup, solve = run(*arguments)
        dQ, dT = abs(Q - reference[0]) / reference[0], float(np.abs(at - reference[1]).max())
        done.append((method, unknowns, setup + solve, dQ <= TARGET_Q and dT <= TARGET_T))
        print(f"{method:<16} {resolution:<22} {unknowns:>9} {setup:>8.2f} {solve:>8.2f} {setup + solve:>8.2f} "
              f"{Q:>10.5f} {dQ:>9.2e} {dT:>10.3f}", flush=True)
    print(f"\nfewest unknowns and least time with |dQ|/Q <= {TARGET_Q:g} and every |dT| <= {TARGET_T} K:")
    baseline = min((s for m, _, s, ok in done if m == "sphbc uniform" and ok), default=None)
    for method in dict.fromkeys(m for m, *_ in done):
        reached = [(n, s) for m, n, s, ok in done if m == method and ok]
        if not reached:
            print(f"  {method:<16} not reached")
            continue
        n, s = min(n for n, _ in reached), min(s for _, s in reached)
        ratio = f" ({s / baseline:.2f} x uniform sphbc)" if baseline else ""
        print(f"  {method:<16} {n:>9} unknowns, {s:.2f} s{ratio}")


if __name__ == "__main__":
    main()
