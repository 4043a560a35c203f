"""ISO 10211 validation cases 1 and 2 (data in tests/iso10211_case*.py): the computed temperatures and heat flow
against the standard's table, with the build and solve seconds, as tests/test_standards.py builds them.

Run: python benchmarks/iso10211.py [--case2-dx 0.5e-3 0.25e-3]
"""
import argparse
import pathlib
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests"))
import iso10211_case1 as case1                  # noqa: E402
import iso10211_case2 as case2                  # noqa: E402
import test_standards                           # noqa: E402

import sphbc                                    # noqa: E402


def case2_row(dx, laplacian):
    start = time.perf_counter()
    ps = test_standards.case2_section(dx)
    boundary = {"inside": sphbc.Robin(h=1 / 0.11, T_inf=20.0), "outside": sphbc.Robin(h=1 / 0.06, T_inf=0.0),
                "cut": sphbc.Neumann(q=0.0)}
    res = sphbc.solve_steady(sphbc.HeatProblem(ps, conductivity={m: k for m, (k, _) in case2.materials.items()},
                                               boundary=boundary, laplacian=laplacian, linear_solver="direct"))
    seconds = time.perf_counter() - start
    T = {name: float(res.T[0, np.linalg.norm(ps.x - p, axis=1) < 1e-9 * dx].mean()) for name, p in case2.points.items()}
    return ps.n, T, -res.heat_rate("inside")[0], res.heat_rate("outside")[0], seconds


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case2-dx", type=float, nargs="+", default=[0.5e-3, 0.25e-3], help="spacings, m")
    args = parser.parse_args()
    for m in (8, 16):
        start = time.perf_counter()
        T = test_standards.case1_temperatures(case1.AB / m)
        error = np.abs(T - np.array(case1.T_ref_standard)).max()
        print(f"case 1 (default operator), dx = AB/{m}: max |T - table| {error:.3f} K (tolerance "
              f"{case1.tolerance_K} K), {time.perf_counter() - start:.2f} s")
    names = list(case2.points)
    print("\ncase 2 (laplacian='voronoi'; the closures refuse its points where three materials meet)")
    print(f"{'dx mm':>6} {'N':>7} | " + " ".join(f"{n:>6}" for n in names) + f" | {'in W/m':>8} {'out W/m':>8} "
          f"{'worst K':>7} {'s':>6}")
    print(f"{'table':>6} {'':>7} | " + " ".join(f"{case2.T_ref[n]:>6.1f}" for n in names)
          + f" | {case2.heat_flow_ref_W_per_m:>8.2f}")
    for dx in args.case2_dx:
        n, T, heat_in, heat_out, seconds = case2_row(dx, "voronoi")
        worst = max(abs(T[k] - case2.T_ref[k]) for k in names)
        print(f"{dx * 1e3:>6.3g} {n:>7} | " + " ".join(f"{T[k]:>6.2f}" for k in names)
              + f" | {heat_in:>8.4f} {heat_out:>8.4f} {worst:>7.3f} {seconds:>6.1f}")


if __name__ == "__main__":
    main()
