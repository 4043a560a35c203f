"""Solver core: Dirichlet problems against analytical solutions, sources, steady state, input checks."""
import warnings

import numpy as np
import pytest
from numpy.testing import assert_allclose

import sphbc
from sphbc import analytic


def order(errors):
    return np.log2(errors[0] / errors[-1]) / (len(errors) - 1)


def slab_dirichlet_error(n, integrator="exponential", dt=None, alpha=1.0):
    ps = sphbc.geometry.line(0.0, 1.0, 1.0 / n)
    pb = sphbc.HeatProblem(ps, conductivity=alpha, initial=1.0,
                           boundary={"xmin": sphbc.Dirichlet(0.0), "xmax": sphbc.Dirichlet(0.0)})
    res = sphbc.solve(pb, 0.1, integrator=integrator, dt=dt)
    return np.abs(res.T[-1] - analytic.slab_dirichlet(ps.x[:, 0], 0.1, alpha=alpha)).max()


def test_slab_dirichlet_converges():
    errors = [slab_dirichlet_error(n) for n in (20, 40, 80)]
    assert order(errors) >= 1.8 and errors[-1] < 1e-4


def test_square_dirichlet_converges():
    errors = []
    for n in (16, 32, 64):
        ps = sphbc.geometry.box([0, 0], [1, 1], 1.0 / n)
        pb = sphbc.HeatProblem(ps, initial=1.0, boundary={t: sphbc.Dirichlet(0.0) for t in ps.tag_names})
        res = sphbc.solve(pb, 0.1, integrator="exponential")
        errors.append(np.abs(res.T[-1] - analytic.box_dirichlet(ps.x, 0.1, [0, 0], [1, 1])).max())
    assert order(errors) >= 1.8
    assert errors[1] < 1.55e-3        # METHOD.md section 8: 1.55e-3 at N = 20; we are at N = 32


def test_material_properties_scale_time():
    """rho c dT/dt = k lap T: the solution depends on alpha = k/(rho c) only."""
    ps = sphbc.geometry.line(0.0, 1.0, 1 / 40)
    bc = {"xmin": sphbc.Dirichlet(0.0), "xmax": sphbc.Dirichlet(0.0)}
    a = sphbc.solve(sphbc.HeatProblem(ps, conductivity=2.0, density=4.0, heat_capacity=0.25, initial=1.0,
                                      boundary=bc), 0.05, integrator="exponential")
    b = sphbc.solve(sphbc.HeatProblem(ps, conductivity=2.0, initial=1.0, boundary=bc), 0.05,
                    integrator="exponential")
    assert_allclose(a.T[-1], b.T[-1], atol=1e-12)


def test_variable_conductivity_steady():
    """Steady -(k T')' = 0, T(0) = 1, T(1) = 0. Smooth k = 1 + x: the consistent operator converges
    (T = 1 - ln(1+x)/ln 2). A jump k = 1 | 4 at x = 0.5: brookshaw's harmonic mean keeps the flux continuous
    (piecewise-linear exact profile, its ~2 % lattice floor), the non-conservative forms do not: documented."""
    ps = sphbc.geometry.line(0.0, 1.0, 1 / 80)
    x = ps.x[:, 0]
    bc = {"xmin": sphbc.Dirichlet(1.0), "xmax": sphbc.Dirichlet(0.0)}

    def steady(k, laplacian):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")     # brookshaw warns about truncated supports
            return sphbc.solve_steady(sphbc.HeatProblem(ps, conductivity=k, laplacian=laplacian, boundary=bc)).T[-1]

    smooth = 1 - np.log(1 + x) / np.log(2)
    assert np.abs(steady(1 + x, "consistent") - smooth).max() < 1e-5
    assert np.abs(steady(1 + x, "fatehi_manzari") - smooth).max() < 1e-4
    jump = np.where(x < 0.5, 1.0, 4.0)
    layered = np.where(x < 0.5, 1 - 1.6 * x, 0.2 - 0.4 * (x - 0.5))
    brook = np.abs(steady(jump, "brookshaw") - layered).max()
    assert brook < 0.03 and brook < 0.5 * np.abs(steady(jump, "consistent") - layered).max()


def test_steady_manufactured_with_source():
    """-lap T = Q with T_e = sin(pi x) sin(pi y) + x y^2, Dirichlet data from T_e: second order."""
    errors = []
    for n in (16, 32, 64):
        ps = sphbc.geometry.box([0, 0], [1, 1], 1 / n).perturbed(0.1, seed=4)
        exact = lambda x, t=0.0: np.sin(np.pi * x[:, 0]) * np.sin(np.pi * x[:, 1]) + x[:, 0] * x[:, 1] ** 2  # noqa: E731
        source = lambda x, t: 2 * np.pi**2 * np.sin(np.pi * x[:, 0]) * np.sin(np.pi * x[:, 1]) - 2 * x[:, 0]  # noqa: E731
        pb = sphbc.HeatProblem(ps, source=source, boundary={t: sphbc.Dirichlet(exact) for t in ps.tag_names})
        errors.append(np.abs(sphbc.solve_steady(pb).T[-1] - exact(ps.x)).max())
    assert order(errors) >= 1.8 and errors[-1] < 1e-3


def test_time_dependent_dirichlet_and_source():
    """Manufactured T_e = exp(-t) (1 + x^2): source and boundary values depend on time."""
    ps = sphbc.geometry.line(0.0, 1.0, 1 / 40)
    exact = lambda x, t: np.exp(-t) * (1 + x[:, 0] ** 2)            # noqa: E731
    source = lambda x, t: -np.exp(-t) * (1 + x[:, 0] ** 2) - 2 * np.exp(-t)   # noqa: E731
    pb = sphbc.HeatProblem(ps, initial=exact(ps.x, 0.0), source=source,
                           boundary={"xmin": sphbc.Dirichlet(exact), "xmax": sphbc.Dirichlet(exact)})
    errors = [np.abs(sphbc.solve(pb, 0.5, integrator="bdf2", dt=dt).T[-1] - exact(ps.x, 0.5)).max()
              for dt in (0.05, 0.025)]
    assert errors[1] < errors[0] / 3.5 and errors[1] < 1e-4   # quadratic in space is exact: the error is in time


@pytest.mark.parametrize("integrator", ["forward_euler", "rk2", "ssp_rk3", "rk4", "backward_euler", "bdf2",
                                        "crank_nicolson"])
def test_every_integrator_solves_the_slab(integrator):
    """Explicit schemes at their stable step (dt=None), implicit ones at dt = 1e-4; forward Euler's
    first-order time error at the stability limit dominates its error."""
    dt = None if integrator in ("forward_euler", "rk2", "ssp_rk3", "rk4") else 1e-4
    assert slab_dirichlet_error(40, integrator, dt) < (2e-3 if integrator == "forward_euler" else 3e-4)


def test_explicit_dt_above_limit_raises():
    ps = sphbc.geometry.line(0.0, 1.0, 1 / 40)
    pb = sphbc.HeatProblem(ps, initial=1.0, boundary={"xmin": sphbc.Dirichlet(0.0), "xmax": sphbc.Dirichlet(0.0)})
    limit = sphbc.get("integrator", "forward_euler", system=sphbc.assemble(pb), y0=np.zeros(39)).stability_limit()
    assert 0.5 < limit * 40**2 < 0.9            # alpha dt / dx^2 near the measured 0.86 (times the safety factor)
    with pytest.raises(ValueError, match="exceeds the stability limit"):
        sphbc.solve(pb, 0.1, integrator="forward_euler", dt=2 * limit)


def test_output_times():
    ps = sphbc.geometry.line(0.0, 1.0, 1 / 20)
    pb = sphbc.HeatProblem(ps, initial=1.0, boundary={"xmin": sphbc.Dirichlet(0.0), "xmax": sphbc.Dirichlet(0.0)})
    res = sphbc.solve(pb, 0.1, integrator="exponential", output_times=[0.0, 0.05, 0.1])
    assert res.T.shape == (3, ps.n) and list(res.times) == [0.0, 0.05, 0.1]
    assert_allclose(res.T[0][ps.interior], 1.0)
    assert res.particles is ps
    with pytest.raises(ValueError, match="output_times"):
        sphbc.solve(pb, 0.1, output_times=[0.2])


@pytest.mark.parametrize("kwargs,match", [
    (dict(conductivity=-1.0), "conductivity"),
    (dict(density=np.zeros(21)), "density"),
    (dict(heat_capacity=np.ones(3)), "heat_capacity"),
    (dict(initial=np.nan), "initial"),
    (dict(hdx=0.1), "hdx"),
    (dict(kernel="nope"), "unknown kernel"),
    (dict(laplacian="nope"), "unknown laplacian"),
    (dict(boundary={"xmin": sphbc.Dirichlet(0.0)}), "missing for tags \\['xmax'\\]"),
    (dict(boundary={"xmin": sphbc.Dirichlet(0.0), "xmax": sphbc.Dirichlet(0.0), "top": sphbc.Dirichlet(0.0)}),
     "does not have"),
    (dict(boundary={"xmin": sphbc.Dirichlet(0.0), "xmax": 0.0}), "BoundaryCondition"),
])
def test_bad_problem(kwargs, match):
    ps = sphbc.geometry.line(0.0, 1.0, 1 / 20)
    args = dict(boundary={"xmin": sphbc.Dirichlet(0.0), "xmax": sphbc.Dirichlet(0.0)})
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        sphbc.HeatProblem(ps, **args)


def test_bad_solve_arguments():
    ps = sphbc.geometry.line(0.0, 1.0, 1 / 20)
    pb = sphbc.HeatProblem(ps, boundary={"xmin": sphbc.Dirichlet(0.0), "xmax": sphbc.Dirichlet(0.0)})
    for t_end in (0.0, -1.0, np.inf):
        with pytest.raises(ValueError, match="t_end"):
            sphbc.solve(pb, t_end)
    with pytest.raises(ValueError, match="unknown integrator"):
        sphbc.solve(pb, 0.1, integrator="leapfrog")
    with pytest.raises(ValueError, match="dt"):
        sphbc.solve(pb, 0.1, dt=-1.0)


@pytest.mark.parametrize("argument", ["conductivity", "density", "heat_capacity", "initial", "source"])
@pytest.mark.parametrize("value", ["one", [1.0, "a"], object()])
def test_non_numeric_properties_name_the_argument(argument, value):
    ps = sphbc.geometry.line(0.0, 1.0, 0.1)
    with pytest.raises(ValueError, match=f"^{argument} must be a number or an array of numbers"):
        sphbc.HeatProblem(ps, boundary={t: sphbc.Neumann(q=0.0) for t in ps.tag_names}, **{argument: value})


def test_constant_forcing_is_computed_once(monkeypatch):
    """Constant data: f and p are evaluated once for the whole run; time-dependent data every step."""
    from sphbc.system import LinearSystem
    calls = []
    original = LinearSystem._forcing
    monkeypatch.setattr(LinearSystem, "_forcing", lambda self, t: calls.append(t) or original(self, t))
    ps = sphbc.geometry.line(0.0, 1.0, 0.05)
    for T_inf, expected in ((0.5, 1), (lambda x, t: 0.5 + t + 0 * x[:, 0], 50)):
        calls.clear()
        pb = sphbc.HeatProblem(ps, initial=1.0, boundary={"xmin": sphbc.Neumann(q=0.0),
                                                          "xmax": sphbc.Robin(h=1.0, T_inf=T_inf)})
        res = sphbc.solve(pb, 0.5, dt=0.01)
        assert len(calls) == expected and np.isfinite(res.T).all()
    with pytest.raises(ValueError, match="read-only"):
        pb = sphbc.HeatProblem(ps, initial=1.0, boundary={"xmin": sphbc.Neumann(q=0.0),
                                                          "xmax": sphbc.Robin(h=1.0, T_inf=0.5)})
        sphbc.assemble(pb).forcing(0.0)[0] = 1.0            # the cached value cannot be changed by accident
