"""A problem and its discretisation apart: one problem solved under several discretisations, each validated when
made and checked against the problem when the system is built."""
import numpy as np
import pytest

import sphbc


def slab(**numerics):
    """-T'' = 2 on a disordered line, T(0) = 0, -T'(1) = T(1): T = 1.5 x - x^2 (a quadratic)."""
    ps = sphbc.geometry.line(0.0, 1.0, 0.05).perturbed(eps=0.2, seed=3)
    problem = sphbc.HeatProblem(ps, source=2.0, boundary={"xmin": sphbc.Dirichlet(0.0),
                                                          "xmax": sphbc.Robin(h=1.0, T_inf=0.0)}, **numerics)
    return problem, 1.5 * ps.x[:, 0] - ps.x[:, 0] ** 2


def test_one_problem_under_two_discretisations_gives_each_its_own_answer():
    problem, exact = slab()
    paper = sphbc.Discretisation(closure="esmaili")
    second = sphbc.solve_steady(problem)                       # the problem's own: consistent + lsq2
    first = sphbc.solve_steady(problem, discretisation=paper)
    again = sphbc.solve_steady(problem)
    np.testing.assert_allclose(second.T[0], exact, atol=1e-11)          # exact for a quadratic
    assert np.abs(first.T[0] - exact).max() > 1e-4                      # the paper's first-order closure is not
    np.testing.assert_array_equal(again.T[0], second.T[0])              # nothing of the other solve stayed behind
    shortcut = sphbc.solve_steady(slab(closure="esmaili")[0])
    np.testing.assert_allclose(first.T[0], shortcut.T[0], rtol=0, atol=1e-13)
    assert first.discretisation is paper and second.discretisation is problem.discretisation
    rates = second.heat_rates()                                          # -k dT/dn: T'(0) = 1.5, T(1) = 0.5
    assert (rates["xmin"][0], rates["xmax"][0]) == pytest.approx((1.5, 0.5), abs=1e-10)
    wall = np.argmax(problem.particles.x[:, 0])
    assert first.heat_rate("xmax")[0] == pytest.approx(first.T[0, wall], abs=1e-13)     # h (T - T_inf), its own T


def test_a_transient_takes_the_discretisation_given():
    problem, _ = slab()
    paper = sphbc.Discretisation(closure="esmaili")
    run = sphbc.solve(problem, 0.1, dt=0.01, discretisation=paper)
    shortcut = sphbc.solve(slab(closure="esmaili")[0], 0.1, dt=0.01)
    np.testing.assert_allclose(run.T, shortcut.T, rtol=0, atol=1e-13)
    assert np.abs(run.T - sphbc.solve(problem, 0.1, dt=0.01).T).max() > 1e-6


@pytest.mark.parametrize("option, value, message", [
    ("closure", "lsq3", "unknown closure 'lsq3'; available: .*lsq2"),
    ("laplacian", "laplace", "unknown laplacian 'laplace'; available: .*consistent"),
    ("kernel", "gauss", "unknown kernel 'gauss'; available: .*cubic_spline"),
    ("linear_solver", "cholesky", "unknown linear_solver 'cholesky'; available: .*direct"),
    ("hdx", 0.1, "hdx=0.1 must be a number between 0.5 and 5"),
    ("order", 3, "order=3 is not available; use 2 or 4"),
])
def test_unknown_names_are_refused_when_made(option, value, message):
    with pytest.raises(ValueError, match=message):
        sphbc.Discretisation(**{option: value})


def test_a_discretisation_is_immutable_and_checked_against_the_problem():
    problem, _ = slab()
    with pytest.raises(AttributeError, match="immutable"):
        sphbc.Discretisation().hdx = 2.0
    planar = sphbc.Discretisation(kernel=sphbc.get("kernel", "cubic_spline", dim=2))
    with pytest.raises(ValueError, match="made for 2D, but the particles are 1D"):
        sphbc.solve_steady(problem, discretisation=planar)
    nonlinear = problem.replace(conductivity=lambda T: 1.0 + 0.1 * T)
    with pytest.raises(ValueError, match="needs a Laplacian of the form"):
        sphbc.assemble(nonlinear, sphbc.Discretisation(laplacian="brookshaw"))
