"""Second against fourth order on METHOD.md's Robin cases: max error, particles and non-zeros per row.

order=2 is the consistent Laplacian with lsq2, order=4 the consistent4 Laplacian with lsq4
(``HeatProblem(order=4)``); exact time integration, so the errors are the space discretisation's.

Run: python examples/fourth_order.py
"""
import time

import numpy as np

import sphbc


def cases(quick):
    """(name, particles of each resolution, exact solution) of the 2D Robin square and the disc."""
    square = [sphbc.geometry.box([0, 0], [1, 1], 1.0 / n) for n in ((10, 20) if quick else (10, 20, 40))]
    disc = [sphbc.geometry.disc([0, 0], 1.0, dx) for dx in ((0.1, 0.05) if quick else (0.1, 0.05, 0.025))]
    return [("square, h = 2", square, 2.0, lambda x, t: sphbc.analytic.box_robin(x, t, [0, 0], [1, 1], h=2.0)),
            ("disc, Bi = 1", disc, 1.0,
             lambda x, t: sphbc.analytic.disc_robin(np.linalg.norm(x, axis=1), t, Bi=1.0))]


def main(quick=False, eps=0.2):
    print("Robin cases at t = 0.1, 20 % disorder, exact time integration")
    print(f"{'case':<14} {'order':>5} {'N':>6} {'nnz/row':>8} {'max error':>10} {'observed':>8} {'setup s':>8}")
    errors = {}
    for name, sets, h, exact in cases(quick):
        for order in (2, 4):
            previous = None
            for ps in sets:
                ps = ps.perturbed(eps, seed=1)
                start = time.perf_counter()
                pb = sphbc.HeatProblem(ps, initial=1.0, order=order, closure="lsq2" if order == 2 else None,
                                       boundary={t: sphbc.Robin(h=h, T_inf=0.0) for t in ps.tag_names})
                system = sphbc.assemble(pb)
                K = system.matrix(0.0)
                setup = time.perf_counter() - start
                T = sphbc.solve(pb, 0.1, integrator="exponential", system=system).T[-1]
                error = np.abs(T - exact(ps.x, 0.1)).max()
                observed = "" if previous is None else f"{np.log2(previous / error):.2f}"
                errors[name, order, ps.n] = error
                print(f"{name:<14} {order:>5} {ps.n:>6} {K.nnz / K.shape[0]:>8.1f} {error:>10.3e} {observed:>8} "
                      f"{setup:>8.2f}")
                previous = error
    return errors


if __name__ == "__main__":
    main()
