"""Large implicit runs: the Robin box (lsq2, consistent, the default linear solver; or ``--laplacian voronoi`` with
conjugate gradients and AMG, whose iterations a solve are shown), 10 steps (dt = 0.005), or with ``--steady`` its
steady state with a unit source (solve_steady).

Each size runs in a fresh process, which reports the seconds of each stage (particles, discrete system, the
10 steps) and its peak resident memory. The smallest size of each dimension is the baseline of the cost
exponent: total time ~ N^p between it and each larger size, measured in the same run.

Run: python benchmarks/bench_scale.py [--sizes 3:47,100 2:1001,3163] [--integrator bdf2] [--dt 0.005] [--steady]
                                      [--laplacian voronoi]
"""
import argparse
import json
import math
import resource
import subprocess
import sys
import time

DEFAULT = "3:47,100"


def child(dim, n, integrator, dt, steady, laplacian):
    """One run in this process; prints a JSON line."""
    import sphbc
    from sphbc.linear_solvers import AMG
    start = time.perf_counter()
    ps = sphbc.geometry.box([0.0] * dim, [1.0] * dim, 1.0 / (n - 1))
    made = time.perf_counter()
    solver = AMG(dim=dim) if laplacian == "voronoi" else None         # (pyamg only where it is asked for)
    numerics = (dict(laplacian=laplacian, linear_solver=solver) if solver else
                dict(laplacian=laplacian, closure="lsq2"))
    problem = sphbc.HeatProblem(ps, initial=0.0 if steady else 1.0, source=1.0 if steady else None, **numerics,
                                boundary={t: sphbc.Robin(h=2.0, T_inf=0.0) for t in ps.tag_names})
    system = sphbc.assemble(problem)
    built = time.perf_counter()
    res = (sphbc.solve_steady(problem, system=system) if steady else
           sphbc.solve(problem, 10 * dt, integrator=integrator, dt=dt, system=system))
    done = time.perf_counter()
    print(json.dumps(dict(N=ps.n, particles=made - start, system=built - made, steps=done - built,
                          total=done - start, peak_gb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6,
                          steps_taken=res.stats.get("steps", 0), T_min=float(res.T[-1].min()),
                          iterations=solver.iterations / solver.solves if solver and solver.solves else None)))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", nargs="+", default=[DEFAULT],
                        help="dim:n,n,... (n particles a side), e.g. 3:47,100 2:1000,3163")
    parser.add_argument("--integrator", default="bdf2", help="an implicit integrator (default bdf2)")
    parser.add_argument("--dt", type=float, default=0.005, help="the step (default 0.005)")
    parser.add_argument("--steady", action="store_true", help="the steady state with a unit source instead")
    parser.add_argument("--laplacian", default="consistent", help="the Laplacian (default consistent; voronoi)")
    parser.add_argument("--child", nargs=2, type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(*args.child, args.integrator, args.dt, args.steady, args.laplacian)
        return
    print(("steady state, unit source" if args.steady else f"10 {args.integrator} steps of dt = {args.dt:g}")
          + f", laplacian {args.laplacian}")
    solve = "solve s" if args.steady else "10 steps s"
    print(f"{'dim':>3} {'N':>9} {'particles s':>11} {'system s':>9} {solve:>10} {'total s':>8} "
          f"{'peak GB':>8} {'B/particle':>10} {'exponent':>8} {'CG it/solve':>11}")
    for spec in args.sizes:
        dim, sides = spec.split(":")
        base = None
        for n in map(int, sides.split(",")):
            command = [sys.executable, __file__, "--child", dim, str(n), "--integrator", args.integrator,
                       "--dt", str(args.dt), "--laplacian", args.laplacian] + ["--steady"] * args.steady
            out = subprocess.run(command, capture_output=True, text=True)
            if out.returncode:
                sys.exit(f"the run of dim {dim}, n {n} failed:\n{out.stderr}")
            r = json.loads(out.stdout.strip().splitlines()[-1])
            exponent = ("" if base is None else
                        f"{math.log(r['total'] / base['total']) / math.log(r['N'] / base['N']):.2f}")
            base = base or r
            print(f"{dim:>3} {r['N']:>9} {r['particles']:>11.2f} {r['system']:>9.2f} {r['steps']:>10.2f} "
                  f"{r['total']:>8.2f} {r['peak_gb']:>8.2f} {r['peak_gb'] * 1e9 / r['N']:>10.0f} {exponent:>8} "
                  f"{'-' if r['iterations'] is None else format(r['iterations'], '.1f'):>11}", flush=True)


if __name__ == "__main__":
    main()
