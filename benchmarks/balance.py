"""Heat in against heat out on a CAD-like part, the default (consistent + lsq2) against laplacian="voronoi" in the
same run: an L of 5 mm steel plates with a 10 mm hole through the base held at 100 C, Robin (h = 10, 20 C)
elsewhere, a steady solve; the sum of the heat rates over the largest one, and the seconds.

Run: python benchmarks/balance.py [--dx-mm 1 0.7]
"""
import argparse
import time

import sphbc
from sphbc.geometry import csg

MM = 1e-3


def bracket(dx):
    shape = ((csg.Box([0, 0, 0], [40 * MM, 30 * MM, 5 * MM]) | csg.Box([0, 0, 0], [5 * MM, 30 * MM, 40 * MM]))
             - csg.Cylinder([25 * MM, 15 * MM, -MM], [25 * MM, 15 * MM, 6 * MM], 5 * MM, tag="hole"))
    ps = shape.particles(dx)
    boundary = {tag: sphbc.Robin(h=10.0, T_inf=20.0) for tag in ps.tag_names}
    boundary["hole"] = sphbc.Dirichlet(100.0)
    return ps, boundary


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dx-mm", type=float, nargs="+", default=[1.0, 0.7], help="spacings in mm")
    args = parser.parse_args()
    print(f"{'dx mm':>6} {'N':>7} | {'discretisation':>16} {'heat in W':>10} {'(out - in) / in':>15} {'s':>6}")
    for dx in args.dx_mm:
        ps, boundary = bracket(dx * MM)
        for laplacian in ("consistent", "voronoi"):
            start = time.perf_counter()
            res = sphbc.solve_steady(sphbc.HeatProblem(ps, conductivity=50.0, boundary=boundary,
                                                       laplacian=laplacian))
            rates = {tag: float(r[0]) for tag, r in res.heat_rates().items()}
            heat_in = -rates["hole"]
            print(f"{dx:>6.3g} {ps.n:>7} | {laplacian:>16} {heat_in:>10.5f} {sum(rates.values()) / heat_in:>15.2e} "
                  f"{time.perf_counter() - start:>6.2f}", flush=True)


if __name__ == "__main__":
    main()
