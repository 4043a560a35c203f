"""The exponential integrator's range: its cost against 100 BDF2 steps as the 2D Robin square is refined.

``exponential`` (scipy's expm_multiply on the augmented matrix) needs a number of matrix-vector products
that grows with t ||K||, i.e. with 1/dx^2, so its cost grows like N^2 in 2D; BDF2 with a fixed number
of steps grows like its LU. Both in the same run, one thread, t = 0.1, lsq2, direct solver.

Run: python benchmarks/bench_exponential.py
"""
import os
import time

os.environ.setdefault("SPHBC_NUM_THREADS", "1")

import sphbc       # noqa: E402


def main():
    print(f"{'N':>7} {'exponential s':>14} {'bdf2, 100 steps s':>18} {'ratio':>6}")
    for n in (40, 80, 160):
        ps = sphbc.geometry.box([0, 0], [1, 1], 1.0 / n)
        pb = sphbc.HeatProblem(ps, initial=1.0, closure="lsq2", linear_solver="direct",
                               boundary={t: sphbc.Robin(h=2.0, T_inf=0.0) for t in ps.tag_names})
        system = sphbc.assemble(pb)
        start = time.perf_counter()
        sphbc.solve(pb, 0.1, integrator="exponential", system=system)
        middle = time.perf_counter()
        sphbc.solve(pb, 0.1, integrator="bdf2", dt=0.001, system=system)
        end = time.perf_counter()
        print(f"{ps.n:>7} {middle - start:>14.2f} {end - middle:>18.2f} {(middle - start) / (end - middle):>6.2f}",
              flush=True)


if __name__ == "__main__":
    main()
