"""Results do not depend on the unit or the offset of T: T -> a theta + b with the data changed alike gives the
same theta to round-off, steady (Newton) and with adaptive steps (as test_units does for lengths). Round-off: the
iterations stop at a few hundred eps of |T| (NonlinearSystem.settled), so theta is known to about 256 eps |b| / a;
a span of 1e-3 K at 293.15 K did not converge before that floor ("the boundary temperatures did not converge")."""
import numpy as np
import pytest

import sphbc

PS = sphbc.geometry.box([0.0, 0.0], [1.0, 0.5], 0.1).perturbed(0.15, seed=2)
STEADY_CASES = [(1.0, 0.0), (1.0, 273.15), (1000.0, 0.0), (1e-3, -40.0), (1e-3, 293.15)]


def problem(a, b):
    """k = 1 + 0.5 theta, Q = a (1 + 0.2 theta), theta = (T - b) / a: Dirichlet theta = 1, Robin to theta = 0,
    a prescribed flux, theta = 0.2 at t = 0."""
    theta = lambda T: (T - b) / a
    return sphbc.HeatProblem(
        PS, conductivity=lambda x, T: 1 + 0.5 * theta(T), source=lambda x, T: a * (1 + 0.2 * theta(T)),
        initial=a * 0.2 + b, closure="lsq2",
        boundary={"xmin": sphbc.Dirichlet(a + b), "xmax": sphbc.Robin(h=2.0, T_inf=b),
                  "ymin": sphbc.Neumann(q=0.5 * a), "ymax": sphbc.Neumann(q=0.0)})


def roundoff(a, b):
    """The accuracy in theta that the round-off of T = a theta + b allows."""
    return sphbc.newton.NonlinearSystem.roundoff * np.finfo(float).eps * abs(b) / a


@pytest.fixture(scope="module")
def reference():
    pb = problem(1.0, 0.0)
    return sphbc.solve_steady(pb).T[-1], sphbc.solve(pb, 0.1, "bdf2", dt=None, rtol=1e-3)


@pytest.mark.parametrize("a, b", STEADY_CASES[1:])
def test_a_steady_nonlinear_solve_is_the_same_in_any_unit_and_offset_of_T(reference, a, b):
    steady = sphbc.solve_steady(problem(a, b)).T[-1]
    np.testing.assert_allclose((steady - b) / a, reference[0], rtol=0, atol=1e-9 + roundoff(a, b))


@pytest.mark.parametrize("a, b", STEADY_CASES[1:])
def test_adaptive_steps_are_the_same_in_any_unit_and_offset_of_T(reference, a, b):
    pb = problem(a, b)
    assert pb.temperature_scale == pytest.approx(a * problem(1.0, 0.0).temperature_scale, rel=1e-12)
    res = sphbc.solve(pb, 0.1, "bdf2", dt=None, rtol=1e-3)
    base = reference[1]
    assert res.stats["steps"] == base.stats["steps"] and res.stats["rejected_steps"] == base.stats["rejected_steps"]
    np.testing.assert_allclose((res.T[-1] - b) / a, base.T[-1], rtol=0, atol=1e-8 + roundoff(a, b))
