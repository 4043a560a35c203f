"""ISO 10211 validation cases 1 and 2 (sphbc.standards): the computed temperatures and heat flow against the
standard's table, with the build and solve seconds.

Run: python benchmarks/iso10211.py [--case2-dx 0.5e-3 0.25e-3] [--linear-solver direct]
"""
import argparse

import numpy as np

from sphbc import standards
from sphbc.standards import iso10211_case1 as case1, iso10211_case2 as case2, temperature_at
from sphbc.verify import solve_section


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case2-dx", type=float, nargs="+", default=[0.5e-3, 0.25e-3], help="spacings, m")
    parser.add_argument("--linear-solver", default="direct", help="case 2's linear solver (direct, amg, ...)")
    args = parser.parse_args()
    for m in (8, 16):
        ps, res, seconds = solve_section(standards.column, case1.AB / m)
        T = np.array([[temperature_at(ps, res.T[0], (x, y)) for x in case1.grid_x] for y in case1.grid_y])
        error = np.abs(T - np.array(case1.T_ref_standard)).max()
        print(f"case 1 (default operator), dx = AB/{m}: max |T - table| {error:.3f} K (tolerance "
              f"{case1.tolerance_K} K), {seconds:.2f} s")
    names = list(case2.points)
    print(f"\ncase 2 (laplacian='voronoi', linear_solver={args.linear_solver!r}; the closures refuse its points where "
          f"three materials meet)")
    print(f"{'dx mm':>6} {'N':>7} | " + " ".join(f"{n:>6}" for n in names) + f" | {'in W/m':>8} {'out W/m':>8} "
          f"{'worst K':>7} {'s':>6}")
    print(f"{'table':>6} {'':>7} | " + " ".join(f"{case2.T_ref[n]:>6.1f}" for n in names)
          + f" | {case2.heat_flow_ref_W_per_m:>8.2f}")
    for dx in args.case2_dx:
        ps, res, seconds = solve_section(standards.aluminium_profile, dx, laplacian="voronoi",
                                          linear_solver=args.linear_solver)
        T = {name: temperature_at(ps, res.T[0], point) for name, point in case2.points.items()}
        worst = max(abs(T[k] - case2.T_ref[k]) for k in names)
        print(f"{dx * 1e3:>6.3g} {ps.n:>7} | " + " ".join(f"{T[k]:>6.2f}" for k in names)
              + f" | {-res.heat_rate('inside')[0]:>8.4f} {res.heat_rate('outside')[0]:>8.4f} {worst:>7.3f} "
              f"{seconds:>6.1f}")


if __name__ == "__main__":
    main()
