"""Slab insulated at x = 0, convective (Robin) at x = 1 (METHOD.md case 1), against the analytical series.

Run: python examples/slab_robin.py
"""
import numpy as np

import sphbc


def main(quick=False, Bi=1.0, t_end=0.1):
    print(f"slab, insulated at 0, Robin Bi = {Bi} at 1, T0 = 1, T_inf = 0, t = {t_end}")
    print(f"{'dx':>7} {'closure':<18} {'max error':>10}")
    errors = {}
    for n in (20, 40) if quick else (20, 40, 80):
        ps = sphbc.geometry.line(0.0, 1.0, 1.0 / n)
        for closure in ("esmaili", "mls1d", "ghost", "lsq2"):
            problem = sphbc.HeatProblem(ps, conductivity=1.0, initial=1.0, closure=closure,
                                        boundary={"xmin": sphbc.Neumann(q=0.0), "xmax": sphbc.Robin(h=Bi, T_inf=0.0)})
            res = sphbc.solve(problem, t_end, integrator="exponential")
            exact = sphbc.analytic.slab_robin(ps.x[:, 0], t_end, Bi=Bi)
            errors[n, closure] = np.abs(res.T[-1] - exact).max()
            print(f"1/{n:<5} {closure:<18} {errors[n, closure]:>10.3e}")
    return errors


if __name__ == "__main__":
    main()
