"""Insulated unit square with a cos-cos mode (METHOD.md case 5): Neumann q = 0 with tangential variation.

Run: python examples/insulated_square.py
"""
import numpy as np

import sphbc


def main(quick=False, t_end=0.05):
    print(f"insulated unit square, T = exp(-2 pi^2 t) cos(pi x) cos(pi y), t = {t_end}")
    print(f"{'dx':>7} {'closure':<18} {'max error':>10}")
    errors = {}
    for n in (20,) if quick else (20, 40):
        ps = sphbc.geometry.box([0.0, 0.0], [1.0, 1.0], 1.0 / n)
        initial = lambda x: sphbc.analytic.insulated_square(x[:, 0], x[:, 1], 0.0)   # noqa: E731
        for closure in ("esmaili", "lsq2"):
            problem = sphbc.HeatProblem(ps, initial=initial, closure=closure,
                                        boundary={tag: sphbc.Neumann(q=0.0) for tag in ps.tag_names})
            res = sphbc.solve(problem, t_end, integrator="exponential")
            exact = sphbc.analytic.insulated_square(ps.x[:, 0], ps.x[:, 1], t_end)
            errors[n, closure] = np.abs(res.T[-1] - exact).max()
            print(f"1/{n:<5} {closure:<18} {errors[n, closure]:>10.3e}")
    return errors


if __name__ == "__main__":
    main()
