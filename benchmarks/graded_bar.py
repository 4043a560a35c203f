"""Graded against uniform particle spacing, and against finite elements on graded meshes, on a 3D thermal bridge: a
40 x 40 mm steel bar (k = 50) through a 200 mm insulation layer (k = 0.035) in the middle of a 1 m x 1 m wall, in
the same run.

The quarter of the wall (0.5 x 0.5 x 0.2 m, the bar's quarter in the corner; the cut planes adiabatic by symmetry),
inside z = 0 at 20 C (R_si = 0.13), outside z = 0.2 m at 0 C (R_se = 0.04). Quantities of the whole wall: the heat
flow Q (W), the point thermal transmittance chi = Q / 20 K - U A (W/K, U of the insulation alone, A = 1 m2) and the
lowest inside surface temperature. sphbc: laplacian="voronoi", one spacing, or 1.25-5 mm in the steel and 40-80 mm
in the insulation graded away from the bar (sphbc.geometry.graded); conjugate gradients with smoothed aggregation
(linear_solver="amg"). scikit-fem P1 and P2: gmsh (OpenCASCADE) meshes of the two materials, fragmented so that
they conform, with a Distance from the bar's faces and a Threshold from h_min to h_max, conjugate gradients with
smoothed aggregation (pyamg). The reference is P2 on the finest mesh. Printed: unknowns, set-up, solve and total
time, Q, chi, the lowest surface temperature and their errors; then the fewest unknowns that reach
|d chi| <= 2 % of chi and |dT| <= 0.05 K.

gmsh, scikit-fem and pyamg are dependencies of this benchmark only: pip install gmsh scikit-fem pyamg.
Run: OMP_NUM_THREADS=1 python benchmarks/graded_bar.py
"""
import os
import time

os.environ.setdefault("SPHBC_NUM_THREADS", "1")

import numpy as np                                       # noqa: E402

import sphbc                                             # noqa: E402
from sphbc.geometry import csg                           # noqa: E402
from fem_peer import graded_mesh, heat_in, timed_solution  # noqa: E402

L, THICK, BAR = 0.5, 0.2, 0.02              # quarter: half the 1 m wall, its thickness, half the 40 mm bar
K = {"insulation": 0.035, "steel": 50.0}
H_IN, H_OUT, T_IN, T_OUT = 1 / 0.13, 1 / 0.04, 20.0, 0.0
U = 1 / (0.13 + THICK / K["insulation"] + 0.04)
TARGET_CHI, TARGET_T = 0.02, 0.05


def quantities(Q_quarter, T_min):
    """(Q, chi, T_min) of the whole wall from its quarter's heat flow."""
    Q = 4 * Q_quarter
    return Q, Q / (T_IN - T_OUT) - U * (2 * L) ** 2, T_min


def particles(dx, grading=1.3):
    """(Q, chi, T_min, particles, set-up s, solve s) of sphbc at the spacing dx (a number or per material)."""
    start = time.perf_counter()
    shape = csg.Box([0, 0, 0], [L, L, THICK]).of("insulation") | csg.Box([0, 0, 0], [BAR, BAR, THICK]).of("steel")
    ps = shape.particles(dx, grading=grading) if isinstance(dx, dict) else shape.particles(dx)
    setup = time.perf_counter() - start
    start = time.perf_counter()
    boundary = {tag: sphbc.Neumann(q=0.0) for tag in ps.tag_names}
    boundary.update(zmin=sphbc.Robin(h=H_IN, T_inf=T_IN), zmax=sphbc.Robin(h=H_OUT, T_inf=T_OUT))
    res = sphbc.solve_steady(sphbc.HeatProblem(ps, conductivity=K, boundary=boundary, laplacian="voronoi",
                                               linear_solver="amg"))
    inside = np.flatnonzero(np.char.find(ps.tag.astype(str), "zmin") >= 0)
    out = quantities(-float(res.heat_rate("zmin")[0]), float(res.T[0][inside].min()))
    return (*out, ps.n, setup, time.perf_counter() - start)


def gmsh_mesh(h_min, h_max, grading):
    """(MeshTet, k per element) of the quarter wall with its bar, conforming, graded from h_min at the bar's
    faces to h_max."""
    import gmsh
    import skfem
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    try:
        occ = gmsh.model.occ
        wall, bar = occ.addBox(0, 0, 0, L, L, THICK), occ.addBox(0, 0, 0, BAR, BAR, THICK)
        _, children = occ.fragment([(3, wall)], [(3, bar)])
        occ.synchronize()
        steel = {t for _, t in children[1]}
        insulation = {t for _, t in children[0]} - steel
        faces = [f for _, f in gmsh.model.getBoundary([(3, t) for t in steel], oriented=False)]
        p, t, k = graded_mesh(gmsh, 3, ("SurfacesList", faces), h_min, h_max, grading,
                              [(K["steel"], steel), (K["insulation"], insulation)])
    finally:
        gmsh.finalize()
    return skfem.MeshTet(p, t), k


def fem(order, h_min, h_max, grading):
    """(Q, chi, T_min, unknowns, set-up s, solve s) of scikit-fem P``order`` on the graded gmsh mesh, solved by
    conjugate gradients with smoothed aggregation."""
    import skfem
    element = skfem.ElementTetP1() if order == 1 else skfem.ElementTetP2()
    basis, T, (inside, _), setup, solve = timed_solution(
        lambda: gmsh_mesh(h_min, h_max, grading), element, skfem.ElementTetP0(),
        [(H_IN, T_IN, 2, 0.0), (H_OUT, T_OUT, 2, THICK)], amg_cg)
    T_min = float(T[np.abs(basis.doflocs[2]) < 1e-12].min())            # the nodes of the inside surface
    return (*quantities(heat_in(inside, H_IN, T_IN, T), T_min), basis.N, setup, solve)


def amg_cg(A, f):
    """Conjugate gradients with smoothed aggregation to 1e-11."""
    import pyamg
    from scipy.sparse.linalg import cg
    A = A.tocsr()
    T, info = cg(A, f, rtol=1e-11, M=pyamg.smoothed_aggregation_solver(A, symmetry="symmetric").aspreconditioner(),
                 maxiter=500)
    if info != 0:
        raise RuntimeError(f"CG did not converge ({info})")
    return T


def main():
    runs = [("sphbc uniform", f"dx {dx * 1e3:.3g} mm", particles, (dx,)) for dx in (0.01, 0.02 / 3)]
    runs += [("sphbc graded", f"{s * 1e3:g}-{i * 1e3:g} mm, g {g}", particles, ({"steel": s, "insulation": i}, g))
             for s, i, g in [(0.005, 0.08, 1.3), (0.0025, 0.04, 1.3), (0.00125, 0.04, 1.3)]]
    for order in (1, 2):
        runs += [(f"scikit-fem P{order}", f"{a * 1e3:g}-{b * 1e3:g} mm, g {g}", fem, (order, a, b, g))
                 for a, b, g in [(0.01, 0.08, 1.3), (0.005, 0.05, 1.3), (0.0025, 0.04, 1.3)]]
    reference = fem(2, 0.00125, 0.03, 1.2)
    print(f"3D bar: reference P2 on a graded mesh 1.25-30 mm (grading 1.2), {reference[3]} unknowns: Q = "
          f"{reference[0]:.6f} W, chi = {reference[1]:.6f} W/K, lowest inside surface T = {reference[2]:.4f} C")
    print(f"{'method':<16} {'resolution':<22} {'unknowns':>9} {'set-up s':>8} {'solve s':>8} {'total s':>8} "
          f"{'Q W':>9} {'chi W/K':>9} {'d chi':>8} {'T_min C':>8} {'dT K':>6}")
    done = []
    for method, resolution, run, arguments in runs:
        Q, chi, T_min, unknowns, setup, solve = run(*arguments)
        d_chi, dT = (chi - reference[1]) / reference[1], T_min - reference[2]
        done.append((method, unknowns, setup + solve, abs(d_chi) <= TARGET_CHI and abs(dT) <= TARGET_T))
        print(f"{method:<16} {resolution:<22} {unknowns:>9} {setup:>8.2f} {solve:>8.2f} {setup + solve:>8.2f} "
              f"{Q:>9.5f} {chi:>9.5f} {d_chi:>+8.1%} {T_min:>8.4f} {dT:>+6.3f}", flush=True)
    print(f"\nfewest unknowns and least time with |d chi| <= {TARGET_CHI:.0%} and |dT| <= {TARGET_T} K:")
    for method in dict.fromkeys(m for m, *_ in done):
        reached = [(n, s) for m, n, s, ok in done if m == method and ok]
        print(f"  {method:<16} " + (f"{min(n for n, _ in reached):>9} unknowns, {min(s for _, s in reached):.2f} s"
                                     if reached else "not reached"))


if __name__ == "__main__":
    main()
