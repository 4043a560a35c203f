"""The conservative discretisation (laplacian="voronoi") against today's default (consistent + lsq2) in the same
run: system build and steady solve seconds, conjugate-gradient iterations (smoothed-aggregation AMG), the peak
resident memory of the process when the system is built (particles and system; each run in a fresh process), and
the heat balance |in - out| / released, on a unit square or cube with 20 % disorder or another (0: the lattice;
xmin Dirichlet, xmax Robin, the other walls Neumann, a uniform source).

Run: python benchmarks/bench_voronoi.py [--sizes2 100 316] [--sizes3 20 46] [--lsq2-limit 2e5] [--disorder 0.2]
"""
import argparse
import json
import math
import resource
import subprocess
import sys
import time


def child(n, dim, disorder, laplacian):
    """One steady solve in this process (``laplacian`` "voronoi" or "default"); prints a JSON line (N, build s,
    build GB, solve s, CG iterations or None, balance)."""
    import sphbc
    from sphbc.linear_solvers import AMG
    solver = AMG(dim=dim)
    numerics = {} if laplacian == "default" else dict(laplacian=laplacian)
    ps = sphbc.geometry.box([0.0] * dim, [1.0] * dim, 1.0 / n).perturbed(eps=disorder, seed=1)
    boundary = {tag: sphbc.Neumann(q=0.0) for tag in ps.tag_names}
    boundary.update(xmin=sphbc.Dirichlet(0.0), xmax=sphbc.Robin(h=2.0, T_inf=1.0))
    pb = sphbc.HeatProblem(ps, boundary=boundary, source=1.0,
                           discretisation=sphbc.Discretisation(linear_solver=solver, **numerics))
    start = time.perf_counter()
    system = sphbc.assemble(pb)
    built = time.perf_counter() - start
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
    start = time.perf_counter()
    res = sphbc.solve_steady(pb, system=system)
    solved = time.perf_counter() - start
    balance = res.stats["heat_balance"]
    print(json.dumps([ps.n, built, peak, solved, solver.iterations if solver.solves else None,
                      abs(balance["imbalance"]) / abs(balance["source"])]))


def run(n, dim, disorder, laplacian):
    out = subprocess.run([sys.executable, __file__, "--child", str(n), str(dim), str(disorder), laplacian],
                         capture_output=True, text=True)
    if out.returncode:
        sys.exit(f"the run of {laplacian}, dim {dim}, n {n} failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes2", type=int, nargs="*", default=[100, 316], help="n a side, 2D")
    parser.add_argument("--sizes3", type=int, nargs="*", default=[20, 46], help="n a side, 3D")
    parser.add_argument("--lsq2-limit", type=float, default=2e5, help="largest N the default is run at")
    parser.add_argument("--disorder", type=float, default=0.2, help="particle disorder (0: the lattice)")
    parser.add_argument("--child", nargs=4, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        n, dim, disorder, laplacian = args.child
        child(int(n), int(dim), float(disorder), laplacian)
        return
    print(f"{'dim':>3} {'N':>8} | {'voronoi build s':>15} {'GB':>5} {'solve s':>8} {'CG it':>5} {'balance':>8} | "
          f"{'lsq2 build s':>12} {'GB':>5} {'solve s':>8} {'balance':>8} | {'build ratio':>11} {'GB ratio':>8}")
    for dim, sizes in ((2, args.sizes2), (3, args.sizes3)):
        base = None
        for n in sizes:
            N, built, gb, solved, iterations, balance = run(n, dim, args.disorder, "voronoi")
            growth = "" if base is None else f"  build N^{math.log(built / base[1], N / base[0]):.2f}"
            base = base or (N, built)
            line = (f"{dim:>3} {N:>8} | {built:>15.2f} {gb:>5.2f} {solved:>8.2f} {iterations or '-':>5} "
                    f"{balance:>8.1e} | ")
            if N <= args.lsq2_limit:
                _, built_l, gb_l, solved_l, _, balance_l = run(n, dim, args.disorder, "default")
                line += (f"{built_l:>12.2f} {gb_l:>5.2f} {solved_l:>8.2f} {balance_l:>8.1e} | "
                         f"{built / built_l:>11.2f} {gb / gb_l:>8.2f}")
            else:
                line += f"{'-':>12} {'-':>5} {'-':>8} {'-':>8} | {'-':>11} {'-':>8}"
            print(line + growth, flush=True)


if __name__ == "__main__":
    main()
