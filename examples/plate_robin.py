"""Square plate cooled by convection on all four edges (METHOD.md case 4), with 20 % particle disorder.

Run: python examples/plate_robin.py
"""
import numpy as np

import sphbc


def main(quick=False, t_end=0.1):
    print(f"unit square, Robin h = 2 (Bi = 1 on the half-width) on every edge, 20 % disorder, t = {t_end}")
    print(f"{'dx':>7} {'closure':<18} {'max error':>10}")
    errors = {}
    for n in (16,) if quick else (20, 40):
        ps = sphbc.geometry.box([0.0, 0.0], [1.0, 1.0], 1.0 / n).perturbed(eps=0.2, seed=1)
        for closure in ("esmaili", "lsq2"):
            problem = sphbc.HeatProblem(ps, initial=1.0, closure=closure,
                                        boundary={tag: sphbc.Robin(h=2.0, T_inf=0.0) for tag in ps.tag_names})
            res = sphbc.solve(problem, t_end, integrator="bdf2", dt=t_end / 100)
            exact = sphbc.analytic.box_robin(ps.x, t_end, [0, 0], [1, 1], h=2.0)
            errors[n, closure] = np.abs(res.T[-1] - exact).max()
            print(f"1/{n:<5} {closure:<18} {errors[n, closure]:>10.3e}")
    return errors


if __name__ == "__main__":
    main()
