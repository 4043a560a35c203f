"""Setting up a 2D Robin square of N = 1e6 particles: geometry, operator assembly, closure rows.

For each closure it times the construction of the semi-discrete system (neighbour search, consistent
Laplacian assembly, closure rows for the ~4000 boundary particles, K = L P), and, as the baseline
measured in the same run, the same setup with every edge Dirichlet (no closure rows to build).

Run: python benchmarks/bench_setup.py [--n-side 1000]
"""
import argparse
import time

import sphbc


def setup_seconds(ps, boundary, closure):
    start = time.perf_counter()
    sphbc.assemble(sphbc.HeatProblem(ps, initial=1.0, boundary=boundary, closure=closure))
    return time.perf_counter() - start


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-side", type=int, default=1000)
    args = parser.parse_args()
    start = time.perf_counter()
    ps = sphbc.geometry.box([0, 0], [1, 1], 1.0 / args.n_side)
    print(f"geometry: N = {ps.n}, {ps.is_boundary.sum()} boundary particles, {time.perf_counter() - start:.2f} s")
    dirichlet = setup_seconds(ps, {t: sphbc.Dirichlet(0.0) for t in ps.tag_names}, "esmaili")
    print(f"{'closure':<18} {'setup s':>8} {'vs Dirichlet':>12}")
    print(f"{'(dirichlet)':<18} {dirichlet:>8.2f} {1.0:>12.2f}")
    for closure in ("esmaili", "esmaili_corrected", "mls1d", "ghost", "lsq2"):
        seconds = setup_seconds(ps, {t: sphbc.Robin(h=2.0, T_inf=0.0) for t in ps.tag_names}, closure)
        print(f"{closure:<18} {seconds:>8.2f} {seconds / dirichlet:>12.2f}")


if __name__ == "__main__":
    main()
