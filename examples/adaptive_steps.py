"""Adaptive time steps on the 2D Robin square: the time error against the tolerance, the steps and the
factorisations they take, beside uniform steps.

The time error is measured against the exponential integrator (exact in time for the same particles), so
it is the stepping's alone; the space error of this set (lsq2, dx = 1/20) is printed for scale.

Run: python examples/adaptive_steps.py
"""
import time

import numpy as np

import sphbc


def main(quick=False):
    ps = sphbc.geometry.box([0, 0], [1, 1], 1.0 / 20)
    pb = sphbc.HeatProblem(ps, initial=1.0, closure="lsq2", boundary={t: sphbc.Robin(h=2.0, T_inf=0.0)
                                                                      for t in ps.tag_names})
    exact_in_time = sphbc.solve(pb, 0.1, integrator="exponential").T[-1]
    space = np.abs(exact_in_time - sphbc.analytic.box_robin(ps.x, 0.1, [0, 0], [1, 1], h=2.0)).max()
    print(f"2D Robin square h = 2, N = {ps.n}, t = 0.1; space error {space:.2e}")
    print(f"{'integrator':<15} {'steps':<14} {'time error':>10} {'steps':>6} {'rejected':>8} {'factorised':>10} "
          f"{'dt min':>9} {'dt max':>9} {'run s':>6}")
    rows = {}
    for name in ("backward_euler", "bdf2", "crank_nicolson"):
        for rtol in ((1e-3, 1e-5) if quick else (1e-2, 1e-3, 1e-4, 1e-5, 1e-6)):
            start = time.perf_counter()
            res = sphbc.solve(pb, 0.1, name, rtol=rtol, atol=1e-2 * rtol)
            rows[name, rtol] = error = np.abs(res.T[-1] - exact_in_time).max()
            s = res.stats
            print(f"{name:<15} {f'rtol = {rtol:.0e}':<14} {error:>10.2e} {s['steps']:>6} {s['rejected_steps']:>8} "
                  f"{s['prepared']:>10} {s['dt_min']:>9.2e} {s['dt_max']:>9.2e} {time.perf_counter() - start:>6.2f}")
        for dt in ((1e-3,) if quick else (1e-2, 1e-3, 1e-4)):
            start = time.perf_counter()
            res = sphbc.solve(pb, 0.1, name, dt=dt)
            error = np.abs(res.T[-1] - exact_in_time).max()
            print(f"{name:<15} {f'dt = {dt:.0e}':<14} {error:>10.2e} {res.stats['steps']:>6} {'':>8} "
                  f"{res.stats['prepared']:>10} {dt:>9.2e} {dt:>9.2e} {time.perf_counter() - start:>6.2f}")
    return rows


if __name__ == "__main__":
    main()
