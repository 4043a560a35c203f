"""sphbc against finite elements (scikit-fem P1 and P2) on the Robin square and cube: time to a given accuracy.

The unit square (``--dim 2``) or cube (``--dim 3``), k = rho c = 1, Robin h = 2 on every face, T0 = 1,
t = 0.1, max error over all nodes or particles against ``sphbc.analytic.box_robin``. Both sides integrate
in time with BDF2 (started by one backward-Euler step), one thread, and solve with the same rule: a sparse
LU in 2D and below 3000 unknowns in 3D, algebraic multigrid above (sphbc's ``auto``; for the symmetric FEM
matrices pyamg's smoothed aggregation inside conjugate gradients, to a relative residual of 1e-10). At
each resolution the number of steps is doubled until the error changes by less than 10 %, so the
time-step error stays below the space error. The time of a resolution is its last run: set-up (geometry
or mesh, assembly, closures; FEM: and its two matrices' solvers) plus the solve (the steps; sphbc
prepares its solvers in its first steps). For each method it prints error, unknowns, set-up, solve and
total time per resolution, then the time to reach max errors of 1e-3 and 1e-4 (the fastest run that reaches it) and the
ratio to scikit-fem P2.

scikit-fem is a dependency of this benchmark only: pip install scikit-fem.
Run: OMP_NUM_THREADS=1 python benchmarks/vs_fem.py [--dim 3] [--quick]
"""
import argparse
import os
import time

os.environ.setdefault("SPHBC_NUM_THREADS", "1")

import numpy as np                                       # noqa: E402
from scipy.sparse.linalg import splu                     # noqa: E402

import sphbc                                             # noqa: E402

H, T_END = 2.0, 0.1
AMG_FROM = {2: np.inf, 3: 3000}                 # unknowns from which both sides solve with multigrid


def exact(x):
    dim = x.shape[1]
    return sphbc.analytic.box_robin(x, T_END, [0.0] * dim, [1.0] * dim, h=H)


def fem_solver(A, dim):
    """solve(b) for the symmetric positive definite FEM matrix A: LU, or CG with smoothed aggregation."""
    if A.shape[0] < AMG_FROM[dim]:
        return splu(A.tocsc()).solve
    import pyamg
    hierarchy = pyamg.smoothed_aggregation_solver(A.tocsr())
    return lambda b: hierarchy.solve(b, tol=1e-10, accel="cg")


def fem_run(dim, order, n, steps):
    """(max error, unknowns, set-up seconds) of scikit-fem P``order`` on an n^dim grid of triangles or
    tetrahedra, BDF2 with ``steps``; the set-up is the mesh, the assembly and the two matrices' solvers."""
    start = time.perf_counter()
    import skfem
    from skfem.helpers import dot, grad
    mesh = (skfem.MeshTri if dim == 2 else skfem.MeshTet).init_tensor(*[np.linspace(0, 1, n + 1)] * dim)
    element = {(2, 1): skfem.ElementTriP1, (2, 2): skfem.ElementTriP2, (3, 1): skfem.ElementTetP1,
               (3, 2): skfem.ElementTetP2}[dim, order]()
    basis = skfem.Basis(mesh, element)
    facets = skfem.FacetBasis(mesh, element)
    stiffness = skfem.BilinearForm(lambda u, v, w: dot(grad(u), grad(v))).assemble(basis)
    mass = skfem.BilinearForm(lambda u, v, w: u * v).assemble(basis)
    robin = skfem.BilinearForm(lambda u, v, w: H * u * v).assemble(facets)
    A = stiffness + robin
    dt = T_END / steps
    first = fem_solver(mass + dt * A, dim)
    bdf2 = fem_solver(3 * mass + 2 * dt * A, dim)
    setup = time.perf_counter() - start
    previous = np.ones(basis.N)
    current = first(mass @ previous)
    for _ in range(steps - 1):
        previous, current = current, bdf2(mass @ (4 * current - previous))
    return np.abs(current - exact(basis.doflocs.T)).max(), basis.N, setup


def sphbc_run(dim, order, n, steps):
    """(max error, unknowns, set-up seconds) of sphbc at ``order`` (2: consistent + lsq2, 4: consistent4 +
    lsq4), n across; the set-up is the particles and the discrete system (neighbours, operator, closures)."""
    start = time.perf_counter()
    ps = sphbc.geometry.box([0.0] * dim, [1.0] * dim, 1.0 / n)
    pb = sphbc.HeatProblem(ps, initial=1.0, order=order, closure="lsq2" if order == 2 else None,
                           linear_solver="auto", boundary={t: sphbc.Robin(h=H, T_inf=0.0) for t in ps.tag_names})
    system = sphbc.assemble(pb)
    setup = time.perf_counter() - start
    T = sphbc.solve(pb, T_END, integrator="bdf2", dt=T_END / steps, system=system).T[-1]
    return np.abs(T - exact(ps.x)).max(), len(ps.interior), setup


def converged_in_time(run, n):
    """(error, unknowns, set-up and total seconds of the last run, steps): steps doubled until the error
    changes < 10 %."""
    steps, previous = 10, None
    while True:
        start = time.perf_counter()
        error, unknowns, setup = run(n, steps)
        seconds = time.perf_counter() - start
        if previous is not None and abs(error - previous) < 0.1 * error:
            return error, unknowns, setup, seconds, steps
        previous, steps = error, 2 * steps


SIZES = {2: {"scikit-fem P2": (4, 6, 8, 10, 12, 14, 16, 24, 32), "scikit-fem P1": (8, 16, 32, 48, 64, 96, 128),
             "sphbc order 2 (lsq2)": (10, 20, 30, 40, 60, 80), "sphbc order 4": (8, 10, 12, 14, 16, 20, 24, 32)},
         3: {"scikit-fem P2": (2, 3, 4, 6, 8, 10, 12, 14, 16), "scikit-fem P1": (4, 8, 12, 16, 24, 32),
             "sphbc order 2 (lsq2)": (8, 12, 16, 24, 32), "sphbc order 4": (6, 8, 10, 12, 14, 16, 18, 20)}}
RUNS = {"scikit-fem P2": lambda dim, n, s: fem_run(dim, 2, n, s),
        "scikit-fem P1": lambda dim, n, s: fem_run(dim, 1, n, s),
        "sphbc order 2 (lsq2)": lambda dim, n, s: sphbc_run(dim, 2, n, s),
        "sphbc order 4": lambda dim, n, s: sphbc_run(dim, 4, n, s)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dim", type=int, choices=(2, 3), default=2, help="the square (2) or the cube (3)")
    parser.add_argument("--quick", action="store_true", help="the two coarsest resolutions of each method")
    args = parser.parse_args()
    print(f"Robin {'square' if args.dim == 2 else 'cube'}, h = {H}, t = {T_END}")
    print(f"{'method':<22} {'n':>4} {'unknowns':>9} {'steps':>6} {'max error':>10} {'set-up s':>9} {'solve s':>8} "
          f"{'seconds':>8}")
    reached = {}
    for name, sizes in SIZES[args.dim].items():
        for n in sizes[:2] if args.quick else sizes:
            error, unknowns, setup, seconds, steps = converged_in_time(lambda n, s: RUNS[name](args.dim, n, s), n)
            print(f"{name:<22} {n:>4} {unknowns:>9} {steps:>6} {error:>10.3e} {setup:>9.3f} {seconds - setup:>8.3f} "
                  f"{seconds:>8.3f}", flush=True)
            for target in (1e-3, 1e-4):
                if error <= target and seconds < reached.get((name, target), (np.inf,))[0]:
                    reached[name, target] = (seconds, unknowns)
    print(f"\n{'method':<22} {'time to 1e-3':>13} {'vs P2':>6} {'time to 1e-4':>13} {'vs P2':>6}")
    for name in SIZES[args.dim]:
        cells = []
        for target in (1e-3, 1e-4):
            if (name, target) in reached:
                seconds, base = reached[name, target][0], reached.get(("scikit-fem P2", target), (np.nan,))[0]
                cells.append(f"{seconds:>12.3f}s {seconds / base:>6.2f}")
            else:
                cells.append(f"{'not reached':>13} {'':>6}")
        print(f"{name:<22} {cells[0]} {cells[1]}")


if __name__ == "__main__":
    main()
