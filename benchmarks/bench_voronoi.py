"""The conservative discretisation (laplacian="voronoi") against today's default (consistent + lsq2) in the same
run: system build and steady solve seconds, conjugate-gradient iterations (smoothed-aggregation AMG), peak memory
of a second build (Python's allocations, tracemalloc), and the heat balance |in - out| / released, on a unit
square or cube with 20 % disorder or another (0: the lattice; xmin Dirichlet, xmax Robin, the other walls Neumann,
a uniform source).

Run: python benchmarks/bench_voronoi.py [--sizes2 100 316] [--sizes3 20 46] [--lsq2-limit 2e5] [--disorder 0.2]
"""
import argparse
import math
import time
import tracemalloc

import sphbc
from sphbc.linear_solvers import AMG


def problem(n, dim, discretisation, disorder):
    ps = sphbc.geometry.box([0.0] * dim, [1.0] * dim, 1.0 / n).perturbed(eps=disorder, seed=1)
    boundary = {tag: sphbc.Neumann(q=0.0) for tag in ps.tag_names}
    boundary.update(xmin=sphbc.Dirichlet(0.0), xmax=sphbc.Robin(h=2.0, T_inf=1.0))
    return sphbc.HeatProblem(ps, boundary=boundary, source=1.0, discretisation=discretisation)


def run(n, dim, disorder, **numerics):
    """(N, build s, build MiB, solve s, CG iterations or None, balance) of one steady solve."""
    solver = AMG(dim=dim)
    pb = problem(n, dim, sphbc.Discretisation(linear_solver=solver, **numerics), disorder)
    start = time.perf_counter()
    system = sphbc.assemble(pb)
    built = time.perf_counter() - start
    tracemalloc.start()                        # a second build for the memory: tracing slows Python code down
    sphbc.assemble(problem(n, dim, pb.discretisation, disorder))     # new particles: no cells kept
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    start = time.perf_counter()
    res = sphbc.solve_steady(pb, system=system)
    solved = time.perf_counter() - start
    balance = res.stats["heat_balance"]
    return (pb.particles.n, built, peak, solved, solver.iterations if solver.solves else None,
            abs(balance["imbalance"]) / abs(balance["source"]))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes2", type=int, nargs="+", default=[100, 316], help="n a side, 2D")
    parser.add_argument("--sizes3", type=int, nargs="+", default=[20, 46], help="n a side, 3D")
    parser.add_argument("--lsq2-limit", type=float, default=2e5, help="largest N the default is run at")
    parser.add_argument("--disorder", type=float, default=0.2, help="particle disorder (0: the lattice)")
    args = parser.parse_args()
    print(f"{'dim':>3} {'N':>8} | {'voronoi build s':>15} {'MiB':>6} {'solve s':>8} {'CG it':>5} {'balance':>8} | "
          f"{'lsq2 build s':>12} {'MiB':>6} {'solve s':>8} {'balance':>8} | {'build ratio':>11} {'MiB ratio':>9}")
    for dim, sizes in ((2, args.sizes2), (3, args.sizes3)):
        base = None
        for n in sizes:
            N, built, mib, solved, iterations, balance = run(n, dim, args.disorder, laplacian="voronoi")
            growth = "" if base is None else f"  build N^{math.log(built / base[1], N / base[0]):.2f}"
            base = base or (N, built)
            line = f"{dim:>3} {N:>8} | {built:>15.2f} {mib:>6.0f} {solved:>8.2f} {iterations:>5} {balance:>8.1e} | "
            if N <= args.lsq2_limit:
                _, built_l, mib_l, solved_l, _, balance_l = run(n, dim, args.disorder)
                line += (f"{built_l:>12.2f} {mib_l:>6.0f} {solved_l:>8.2f} {balance_l:>8.1e} | "
                         f"{built / built_l:>11.2f} {mib / mib_l:>9.2f}")
            else:
                line += f"{'-':>12} {'-':>6} {'-':>8} {'-':>8} | {'-':>11} {'-':>9}"
            print(line + growth, flush=True)


if __name__ == "__main__":
    main()
