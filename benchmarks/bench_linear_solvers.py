"""Linear solvers on the backward-Euler matrices of a Robin box (lsq2, consistent, default dt): where AMG beats LU.

For each size it times, in the same run, the sparse LU (the baseline) and GMRES with each preconditioner:
the set-up (factorisation or preconditioner, once per matrix) and one solve (every step), then the
total for the run's default number of steps and for 10 steps, as a ratio to the LU, and the non-zeros a
row of the matrix a preconditioner starts from (amg: without its weak entries; drop=0.0 keeps them). ``auto`` switches
from direct to amg at the crossover these figures show (``sphbc.linear_solvers.Auto.CROSSOVER``).
With ``--cube`` it also times ``sphbc.solve`` (5 backward-Euler steps, dt = 0.005) on a 3D Robin cube
with linear_solver='direct' and 'auto'.

Run: python benchmarks/bench_linear_solvers.py [--quick] [--cube 33]
"""
import argparse
import time

import numpy as np
from scipy import sparse

import sphbc
from sphbc.linear_solvers import lumped
from sphbc.simulation import default_dt

SIZES = {2: (50, 100, 200, 300), 3: (12, 16, 20, 25)}
QUICK = {2: (50, 100), 3: (12, 16)}
SOLVERS = (("direct", {}), ("amg", {}), ("amg", {"drop": 0.0}), ("krylov", {"preconditioner": "jacobi"}),
           ("krylov", {"preconditioner": "ilu"}))


def robin_box(dim, n, linear_solver="direct"):
    ps = sphbc.geometry.box([0.0] * dim, [1.0] * dim, 1.0 / n)
    return sphbc.HeatProblem(ps, initial=1.0, closure="lsq2", linear_solver=linear_solver,
                             boundary={t: sphbc.Robin(h=2.0, T_inf=0.0) for t in ps.tag_names})


def timed(solver, A, b):
    """(set-up seconds, seconds a solve, the solution)."""
    start = time.perf_counter()
    solve = solver.prepare(A)
    middle = time.perf_counter()
    x = solve(b)
    return middle - start, time.perf_counter() - middle, x


def table(sizes):
    print(f"{'dim':>3} {'unknowns':>9} {'steps':>6} {'solver':<14} {'set-up s':>9} {'solve s':>8} "
          f"{'total s':>8} {'vs LU':>6} {'10 steps vs LU':>15} {'max rel diff':>12} {'nnz/row':>8}")
    for dim, ns in sizes.items():
        for n in ns:
            problem = robin_box(dim, n)
            K = sphbc.assemble(problem).matrix(0.0)
            dt = default_dt(problem, 0.1)
            steps = round(0.1 / dt)
            A = sparse.identity(K.shape[0], format="csr") - dt * K
            b = np.random.default_rng(0).random(K.shape[0])
            base = None
            for name, options in SOLVERS:
                solver = sphbc.get("linear_solver", name, dim=dim, **options)
                setup, solve, x = timed(solver, A, b)
                total, ten = setup + steps * solve, setup + 10 * solve
                if base is None:
                    base = (total, ten, x)
                label = name + "".join(f"/{v}" if k == "preconditioner" else f"/{k}={v:g}" for k, v in options.items())
                diff = np.abs(x - base[2]).max() / np.abs(base[2]).max()
                fine = lumped(A, solver.drop) if name == "amg" else A          # the matrix its hierarchy starts from
                print(f"{dim:>3} {K.shape[0]:>9} {steps:>6} {label:<14} {setup:>9.3f} {solve:>8.4f} {total:>8.2f} "
                      f"{total / base[0]:>6.2f} {ten / base[1]:>15.2f} {diff:>12.1e} {fine.nnz / A.shape[0]:>8.1f}",
                      flush=True)


def cube(n):
    print(f"\n3D Robin cube, {n}^3 lattice, 5 backward-Euler steps of dt = 0.005 (sphbc.solve, set-up excluded)")
    for name in ("direct", "auto"):
        problem = robin_box(3, n - 1, name)
        system = sphbc.assemble(problem)
        start = time.perf_counter()
        res = sphbc.solve(problem, 0.025, dt=0.005, system=system)
        print(f"  linear_solver={name:<7} N = {problem.particles.n}: {time.perf_counter() - start:.2f} s, "
              f"T max {res.T[-1].max():.6f}", flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="two sizes a dimension")
    parser.add_argument("--cube", type=int, default=0, help="also the 3D cube of this many particles a side")
    args = parser.parse_args()
    table(QUICK if args.quick else SIZES)
    if args.cube:
        cube(args.cube)


if __name__ == "__main__":
    main()
