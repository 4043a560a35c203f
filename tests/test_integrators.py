import numpy as np
import pytest
from scipy import sparse
from scipy.linalg import expm

import sphbc
from sphbc import analytic, registry


class SmallSystem(sphbc.ode.LinearODE):
    """dy/dt = K y + f(t) with a non-symmetric K (complex eigenvalues, like the corrected operators)."""

    time_dependent_matrix = False
    time_dependent_forcing = True
    interior = np.arange(6)          # the particle of each unknown (messages)

    def __init__(self):
        rng = np.random.default_rng(0)
        A = rng.normal(size=(6, 6))
        self.K = sparse.csr_matrix(-(A @ A.T) / 3 - 1.5 * np.eye(6) + (A - A.T) / 2)

    def matrix(self, t):
        return self.K

    def forcing(self, t):
        return np.cos(3 * t) * np.arange(1.0, 7.0)


def reference(y0, t_end):
    """y(t) = e^{Kt} y0 + Re (K - 3i)^-1 (e^{Kt} - e^{3it}) f by the matrix exponential: the Duhamel integral
    of the forcing f cos(3t) in closed form (it equals a 2400-point Gauss-Legendre quadrature to 6e-15)."""
    K = SmallSystem().K.toarray()
    E = expm(K * t_end)
    f = np.arange(1.0, 7.0)
    return E @ y0 + np.linalg.solve(K - 3j * np.eye(6), (E - np.exp(3j * t_end) * np.eye(6)) @ f).real


Y0 = np.linspace(1, 2, 6)
T_END = 0.5


@pytest.fixture(scope="module")
def exact():
    return reference(Y0, T_END)


def run(name, steps):
    integ = sphbc.get("integrator", name, system=SmallSystem(), y0=Y0, dt=T_END / steps)
    for _ in range(steps):
        integ.step()
    assert np.isclose(integ.t, T_END) and integ.n_steps == steps
    return integ.y


@pytest.mark.parametrize("name", [n for n in sphbc.available("integrator") if n != "exponential"])
def test_observed_order(name, exact):
    cls = registry.lookup("integrator", name)
    base = 40 if cls.explicit else 20
    errors = [np.abs(run(name, base * 2**k) - exact).max() for k in range(3)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert abs(orders[-1] - cls.order) < 0.2, (name, errors, orders)


@pytest.mark.parametrize("name", sphbc.available("integrator"))
def test_contract(name):
    cls = registry.lookup("integrator", name)
    assert cls.name == name and isinstance(cls.explicit, bool) and cls.order >= 1
    if cls.explicit:
        assert np.isclose(sum(cls.b), 1.0)
        assert np.allclose([sum(row) for row in cls.A], cls.c)


def test_exponential_is_exact_for_constant_data():
    class Constant(SmallSystem):
        time_dependent_forcing = False

        def forcing(self, t):
            return np.arange(1.0, 7.0)

    system = Constant()
    K = system.K.toarray()
    f = system.forcing(0.0)
    exact = expm(K * 0.7) @ Y0 + np.linalg.solve(K, (expm(K * 0.7) - np.eye(6)) @ f)
    integ = sphbc.get("integrator", "exponential", system=system, y0=Y0, dt=0.7)
    integ.step()
    np.testing.assert_allclose(integ.y, exact, rtol=1e-9)
    with pytest.raises(ValueError, match="time-independent"):
        sphbc.get("integrator", "exponential", system=SmallSystem(), y0=Y0, dt=0.1)


def test_stability_limit_is_sharp():
    """Forward Euler is stable just below the estimated limit and blows up well above it."""
    integ = sphbc.get("integrator", "forward_euler", system=SmallSystem(), y0=Y0, dt=None)
    limit = integ.stability_limit() / integ.safety
    for factor, grows in ((0.98, False), (1.3, True)):
        integ = sphbc.get("integrator", "forward_euler", system=SmallSystem(), y0=Y0, dt=factor * limit)
        for _ in range(400):
            integ.step()
        assert (np.abs(integ.y).max() > 1e6) == grows


def test_non_finite_step_is_reported():
    integ = sphbc.get("integrator", "forward_euler", system=SmallSystem(), y0=Y0, dt=10.0)
    with pytest.raises(FloatingPointError, match="non-finite temperature at step .* dt=10"):
        for _ in range(2000):
            integ.step()


def dirichlet_slab():
    """The review's case: 1D slab at 1 between walls at 0 (the initial data violate the boundary values)."""
    ps = sphbc.geometry.line(0.0, 1.0, 0.02)
    return ps, sphbc.HeatProblem(ps, initial=1.0, boundary={"xmin": sphbc.Dirichlet(value=0.0),
                                                            "xmax": sphbc.Dirichlet(value=0.0)})


def test_crank_nicolson_with_a_rannacher_start_runs_with_second_order():
    ps, pb = dirichlet_slab()
    exact_in_time = sphbc.solve(pb, 0.1, integrator="exponential").T[-1]
    errors = [np.abs(sphbc.solve(pb, 0.1, integrator="crank_nicolson", dt=dt).T[-1] - exact_in_time).max()
              for dt in (0.01, 0.005, 0.0025)]
    orders = np.log2(np.array(errors[:-1]) / errors[1:])
    assert (np.abs(orders - 2) < 0.2).all(), (errors, orders)
    total = np.abs(sphbc.solve(pb, 0.1, integrator="crank_nicolson", dt=0.01).T[-1]
                   - analytic.slab_dirichlet(ps.x[:, 0], 0.1)).max()
    assert total < 2.5e-3, total                                  # 1.9e-3: the time error of dt = 0.01
    ringing = sphbc.solve(pb, 0.1, integrator="crank_nicolson", dt=0.01, rannacher_steps=0).T[-1]
    assert np.abs(ringing - exact_in_time).max() > 30 * errors[0]    # what the start removes


def test_crank_nicolson_checks_the_maximum_principle_on_the_steps_that_keep_it():
    _, pb = dirichlet_slab()
    integ = sphbc.simulation.Simulation(pb, 0.1, integrator="crank_nicolson", dt=0.01).integrator
    diagonal = np.abs(sphbc.assemble(pb).matrix(0.0).diagonal()).max()
    assert integ.keeps_bounds(0.01)                               # Rannacher half steps: backward Euler
    integ.n_steps = 2
    assert not integ.keeps_bounds(0.01) and integ.keeps_bounds(1.0 / diagonal)
    with pytest.raises(ValueError, match="rannacher_steps"):
        sphbc.solve(pb, 0.1, integrator="crank_nicolson", rannacher_steps=-1)


@pytest.mark.parametrize("name", ["backward_euler", "bdf2", "crank_nicolson"])
def test_output_times_do_not_change_the_steps(name):
    """40 log-spaced outputs: the same steps and final field as one output, at most two factorisations kept."""
    _, pb = dirichlet_slab()
    times = np.geomspace(1e-3, 0.1, 40)
    run = sphbc.simulation.Simulation(pb, 0.1, integrator=name, dt=0.004, output_times=times)
    run.advance()
    single = sphbc.solve(pb, 0.1, integrator=name, dt=0.004)
    assert run.integrator.n_steps == single.stats["steps"] == 25
    assert len(run.system._prepared) <= 2
    np.testing.assert_array_equal(run.result().T[-1], single.T[-1])
    exact_in_time = sphbc.solve(pb, 0.1, integrator="exponential", output_times=times).T
    order = {"backward_euler": 1, "bdf2": 2, "crank_nicolson": 2}[name]
    error = np.abs(run.result().T - exact_in_time).max(axis=1)
    assert error[-1] < (0.02 if order == 1 else 2e-3), error      # side steps add no larger error than steps


def test_bdf2_with_variable_steps_keeps_second_order(exact):
    """Steps alternating h and 2h (ratios 2 and 1/2, the variable-step formula): order 2; a ratio above
    1 + sqrt 2 restarts with backward Euler."""
    def alternating(pairs):
        integ = sphbc.get("integrator", "bdf2", system=SmallSystem(), y0=Y0, dt=None)
        h = T_END / (3 * pairs)
        for dt in [h, 2 * h] * pairs:
            integ.step(dt)
        assert np.isclose(integ.t, T_END)
        return integ.y

    errors = [np.abs(alternating(10 * 2**k) - exact).max() for k in range(3)]
    orders = np.log2(np.array(errors[:-1]) / errors[1:])
    assert (np.abs(orders - 2) < 0.15).all(), (errors, orders)
    calls = []
    integ = sphbc.get("integrator", "bdf2", system=SmallSystem(), y0=Y0, dt=0.01)
    original = integ.backward_euler
    integ.backward_euler = lambda *args: calls.append(args[2]) or original(*args)
    for dt in (0.01, 0.01, 0.02, 0.01, 0.03):
        integ.step(dt)
    assert calls == [0.01, 0.03]
    integ.peek(0.005)
    assert calls == [0.01, 0.03, 0.005] and integ._previous[1] == 0.03 and len(integ.system._prepared) == 2


@pytest.mark.parametrize("name", ["backward_euler", "bdf2", "crank_nicolson"])
def test_adaptive_steps_meet_the_tolerance(name):
    """dt=None: the time error (against the exact-in-time solution) is what a local error control gives,
    C tol^(p/(p+1)) (tol = rtol times the temperature scale, 1 here): it falls with rtol at that rate, and C
    is at most twice the largest C measured at rtol = 1e-3, 1e-4 and 1e-5 (0.16-0.21 backward Euler,
    0.055-0.10 bdf2, 0.025-0.037 Crank-Nicolson), so that a control 10 times too lax fails (the error grows
    10^(p/(p+1)) = 3.2-4.6 times); steps grow once the start's transient decays."""
    ps, pb = dirichlet_slab()
    exact_in_time = sphbc.solve(pb, 0.1, integrator="exponential").T[-1]
    rtols = np.array([1e-3, 1e-5])
    runs = [sphbc.solve(pb, 0.1, integrator=name, rtol=rtol, atol=1e-2 * rtol) for rtol in rtols]
    errors = np.array([np.abs(r.T[-1] - exact_in_time).max() for r in runs])
    order = registry.lookup("integrator", name).order
    assert errors[0] / errors[1] > 0.5 * 100 ** (order / (order + 1)), errors
    C = {"backward_euler": 0.4, "bdf2": 0.2, "crank_nicolson": 0.08}[name]
    assert (errors < C * rtols ** (order / (order + 1))).all(), errors
    assert all(r.stats["dt_max"] >= 4 * r.stats["dt_min"] for r in runs)
    assert runs[1].stats["steps"] > runs[0].stats["steps"]


def test_adaptive_steps_grow_on_a_steady_state():
    """Started at the steady state the error estimate is round-off: the step doubles at every aligned step."""
    ps = sphbc.geometry.box([0, 0], [1, 1], 0.1)
    bc = {t: sphbc.Robin(h=2.0, T_inf=1.0 + ps.x[:, 0]) for t in ps.tag_names}
    steady = sphbc.solve_steady(sphbc.HeatProblem(ps, initial=0.0, closure="lsq2", boundary=bc)).T[0]
    res = sphbc.solve(sphbc.HeatProblem(ps, initial=steady, closure="lsq2", boundary=bc), 10.0, "bdf2")
    np.testing.assert_allclose(res.T[-1], steady, atol=1e-10)
    assert res.stats["steps"] < 30 and res.stats["dt_max"] >= 1.0, res.stats


@pytest.mark.parametrize("name", ["backward_euler", "bdf2"])
def test_adaptive_output_times_are_interpolated_without_solves(name):
    """40 outputs, from within the first steps on: the same steps, final field and factorisations as one
    output; each output within 25 rtol of the exact-in-time solution (21 rtol measured for backward Euler, 7
    for bdf2); the cache stays at two."""
    _, pb = dirichlet_slab()
    times = np.geomspace(1e-6, 0.1, 40)
    run = sphbc.simulation.Simulation(pb, 0.1, integrator=name, output_times=times, rtol=1e-4)
    run.advance()
    single = sphbc.solve(pb, 0.1, integrator=name, rtol=1e-4)
    assert run.integrator.n_steps == single.stats["steps"] and run.system.n_prepared == single.stats["prepared"]
    assert len(run.system._prepared) <= 2
    np.testing.assert_array_equal(run.result().T[-1], single.T[-1])
    exact_in_time = sphbc.solve(pb, 0.1, integrator="exponential", output_times=times).T
    error = np.abs(run.result().T - exact_in_time).max(axis=1)
    assert error.max() < 25 * 1e-4, error


def test_adaptive_run_restarts_bit_for_bit():
    _, pb = dirichlet_slab()
    full = sphbc.solve(pb, 0.1, integrator="bdf2", output_times=[0.02, 0.1])
    part = sphbc.simulation.Simulation(pb, 0.1, integrator="bdf2", output_times=[0.02, 0.1])
    part.advance(max_steps=7)
    again = sphbc.simulation.Simulation(pb, 0.1, integrator="bdf2", output_times=[0.02, 0.1])
    again.restore(part.state())
    again.advance()
    np.testing.assert_array_equal(again.result().T, full.T)
    assert again.result().stats["steps"] == full.stats["steps"]
    with pytest.raises(ValueError, match="another run"):
        sphbc.simulation.Simulation(pb, 0.1, integrator="bdf2", output_times=[0.02, 0.1], rtol=1e-6).restore(
            part.state())


def test_adaptive_tolerances_are_checked():
    _, pb = dirichlet_slab()
    with pytest.raises(ValueError, match="rtol and atol choose the step"):
        sphbc.solve(pb, 0.1, dt=0.01, rtol=1e-3)
    with pytest.raises(ValueError, match="rtol and atol choose the step"):
        sphbc.solve(pb, 0.1, integrator="rk2", rtol=1e-3)
    with pytest.raises(ValueError, match=r"rtol=-1 must be a number in \[0, 1\)"):
        sphbc.solve(pb, 0.1, rtol=-1)
    with pytest.raises(ValueError, match="cannot both be 0"):
        sphbc.solve(pb, 0.1, rtol=0, atol=0)
