"""Disc cooled by convection at its rim (METHOD.md case 6): a curved boundary with body-conforming rings.

Run: python examples/disc_robin.py
"""
import numpy as np

import sphbc


def main(quick=False, Bi=1.0, t_end=0.1):
    print(f"disc R = 1, Robin Bi = {Bi}, T0 = 1, T_inf = 0, t = {t_end}")
    print(f"{'dx':>7} {'closure':<18} {'max error':>10}")
    errors = {}
    for n in (10,) if quick else (10, 20, 40):
        ps = sphbc.geometry.disc([0.0, 0.0], 1.0, 1.0 / n)
        for closure in ("esmaili", "lsq2"):
            problem = sphbc.HeatProblem(ps, initial=1.0, closure=closure,
                                        boundary={"outer": sphbc.Robin(h=Bi, T_inf=0.0)})
            res = sphbc.solve(problem, t_end, integrator="exponential")
            exact = sphbc.analytic.disc_robin(np.linalg.norm(ps.x, axis=1), t_end, Bi=Bi)
            errors[n, closure] = np.abs(res.T[-1] - exact).max()
            print(f"1/{n:<5} {closure:<18} {errors[n, closure]:>10.3e}")
    return errors


if __name__ == "__main__":
    main()
