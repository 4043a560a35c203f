"""Properties of (x, t) and (x, t, T), and radiation, against closed forms and an independent reference."""
import numpy as np
import pytest
from scipy import sparse
from scipy.integrate import quad, solve_ivp
from scipy.optimize import brentq

import sphbc
from sphbc import case as casefile
from sphbc.conditions import STEFAN_BOLTZMANN
from sphbc.heat_flow import HeatMeter

CLOSURES = ["esmaili", "esmaili_corrected", "mls1d", "ghost", "lsq2", "lsq4"]


def kirchhoff_slab(x, k0, beta, Ta, Tb):
    """Steady k = k0 (1 + beta T) between T(0) = Ta and T(1) = Tb: U = k0 (T + beta T^2 / 2) is linear in x."""
    U = lambda T: k0 * (T + beta * T**2 / 2)
    u = U(Ta) + (U(Tb) - U(Ta)) * x
    return (np.sqrt(1 + 2 * beta * u / k0) - 1) / beta


def observed_order(errors, spacings):
    return np.polyfit(np.log(spacings), np.log(errors), 1)[0]


@pytest.mark.parametrize("closure", ["esmaili", "lsq2"])
def test_steady_slab_with_k_of_T_converges_at_second_order(closure):
    """The Kirchhoff closed form; the insulated-free slab has a Robin end solved to the same transform."""
    errors, spacings = [], [0.1, 0.05, 0.025]
    for dx in spacings:
        ps = sphbc.geometry.line(0.0, 1.0, dx)
        pb = sphbc.HeatProblem(ps, conductivity=lambda x, t, T: 1.0 * (1 + 0.8 * T), initial=0.5, closure=closure,
                               boundary={"xmin": sphbc.Dirichlet(0.0), "xmax": sphbc.Dirichlet(1.0)})
        steady = sphbc.solve_steady(pb)
        errors.append(np.abs(steady.T[-1] - kirchhoff_slab(ps.x[:, 0], 1.0, 0.8, 0.0, 1.0)).max())
    assert observed_order(errors, spacings) >= 1.8 and errors[-1] < 1e-4


@pytest.mark.parametrize("closure", CLOSURES)
def test_radiating_slab_end_is_exact(closure):
    """Steady slab, T0 at x = 0, convection and radiation at x = 1: a linear profile whose end temperature
    solves the quartic k (T0 - T1) = h (T1 - T_inf) + eps sigma (T1^4 - T_env^4); exact to round-off."""
    k, T0, eps, T_env, h = 2.0, 1000.0, 0.8, 300.0, 5.0
    ps = sphbc.geometry.line(0.0, 1.0, 0.05)
    pb = sphbc.HeatProblem(ps, conductivity=k, initial=T0, closure=closure,
                           boundary={"xmin": sphbc.Dirichlet(T0), "xmax": sphbc.Radiation(eps, T_env, h=h)})
    steady = sphbc.solve_steady(pb)
    T1 = brentq(lambda T: k * (T0 - T) - h * (T - T_env) - eps * STEFAN_BOLTZMANN * (T**4 - T_env**4), T_env, T0)
    assert np.abs(steady.T[-1] - (T0 + (T1 - T0) * ps.x[:, 0])).max() < 1e-12 * T0
    assert steady.heat_rate("xmax")[0] == pytest.approx(k * (T0 - T1), rel=1e-12)
    assert steady.heat_rate("xmin")[0] == pytest.approx(-k * (T0 - T1), rel=1e-10)


def test_radiation_in_2d_square_balances_its_steady_heat():
    """A square radiating on every face with a source: the heat radiated equals the heat released."""
    ps = sphbc.geometry.box([0, 0], [0.1, 0.1], 0.005)
    pb = sphbc.HeatProblem(ps, conductivity=1.0, source=2e5, initial=500.0, closure="lsq2",
                           boundary={t: sphbc.Radiation(0.9, 300.0) for t in ps.tag_names})
    steady = sphbc.solve_steady(pb)
    out = sum(steady.heat_rate(t)[0] for t in ps.tag_names)
    assert out == pytest.approx(2e5 * 0.01, rel=5e-3)
    assert steady.T[-1].min() > 300


def reference_1d(k, rho_c, t_end, T_left, n=400):
    """Independent reference: finite volumes on n cells of [0, 1] (k at the mean face temperature), T_left
    at x = 0, insulated at x = 1, T = 0 at t = 0, integrated by scipy's BDF at tight tolerances; returns
    T at the cell centres and the centres."""
    dx = 1.0 / n
    xc = (np.arange(n) + 0.5) * dx

    def rhs(t, T):
        full = np.concatenate([[2 * T_left - T[0]], T, [T[-1]]])
        kf = k(0.5 * (full[1:] + full[:-1]))
        kf[0] = k(T_left)
        flux = kf * np.diff(full) / dx
        flux[0] = 2 * kf[0] * (T[0] - T_left) / dx
        flux[-1] = 0.0
        return np.diff(flux) / dx / rho_c(T)

    tridiagonal = sparse.diags_array([np.ones(n - 1), np.ones(n), np.ones(n - 1)], offsets=[-1, 0, 1])
    sol = solve_ivp(rhs, (0, t_end), np.zeros(n), method="BDF", rtol=1e-10, atol=1e-12, jac_sparsity=tridiagonal)
    return sol.y[:, -1], xc


@pytest.mark.slow
def test_transient_k_and_rho_c_of_T_against_a_fine_reference():
    k = lambda T: 1 + T
    rho_c = lambda T: 1 + 0.5 * T
    ref, xc = reference_1d(k, rho_c, 0.1, 1.0)
    errors = []
    for dx in (0.05, 0.025):
        ps = sphbc.geometry.line(0.0, 1.0, dx)
        pb = sphbc.HeatProblem(ps, conductivity=lambda x, t, T: k(T), heat_capacity=lambda x, t, T: rho_c(T),
                               initial=0.0, closure="lsq2",
                               boundary={"xmin": sphbc.Dirichlet(1.0), "xmax": sphbc.Neumann(0.0)})
        res = sphbc.solve(pb, 0.1, "bdf2", dt=dx / 20)
        errors.append(np.abs(np.interp(ps.x[:, 0], xc, ref) - res.T[-1])[ps.x[:, 0] > 0.05].max())
    assert errors[1] < 2e-3 and errors[1] < 0.4 * errors[0]


@pytest.mark.slow
@pytest.mark.parametrize("integrator, order", [("backward_euler", 1), ("crank_nicolson", 2), ("bdf2", 2),
                                               ("rk2", 2), ("ssp_rk3", 3)])
def test_integrators_keep_their_order_on_a_nonlinear_problem(integrator, order):
    """k(T), a T-dependent source and radiation: the time error against a finer step (16x implicit, 8x
    explicit) shrinks at the nominal order."""
    ps = sphbc.geometry.line(0.0, 1.0, 0.1)
    pb = sphbc.HeatProblem(ps, conductivity=lambda x, t, T: 0.02 * T, initial=300.0,
                           source=lambda x, t, T: 50 * np.exp(-T / 300), closure="lsq2",
                           boundary={"xmin": sphbc.Dirichlet(600.0), "xmax": sphbc.Radiation(1.0, 300.0, sigma=1e-8)})
    explicit = sphbc.get("integrator", integrator, system=sphbc.assemble(pb), y0=np.zeros(1)).explicit
    t_end, base, finer = (0.01, 5e-4, 8) if explicit else (0.5, 0.05, 16)
    options = {"rannacher_steps": 0} if integrator == "crank_nicolson" else {}
    run = lambda dt: sphbc.solve(pb, t_end, integrator, dt=dt, **options).T[-1]
    fine = run(base / finer)
    errors = [np.abs(run(dt) - fine).max() for dt in (base, base / 2)]
    assert np.log2(errors[0] / errors[1]) > order - 0.25


def test_time_dependent_conductivity_is_honoured_not_frozen():
    """k = 1 + t: T = exp(-pi^2 tau) sin(pi x), tau = t + t^2 / 2, with T = 0 at both ends. The discrete
    solution is that of k = 1 at tau (the operator scales with a uniform k), so against the exponential
    integrator at tau only the time error of Crank-Nicolson remains, at its order."""
    ps = sphbc.geometry.line(0.0, 1.0, 0.02)
    bc = {"xmin": sphbc.Dirichlet(0.0), "xmax": sphbc.Dirichlet(0.0)}
    start = lambda x: np.sin(np.pi * x[:, 0])
    pb = sphbc.HeatProblem(ps, conductivity=lambda x, t: 1 + t + 0 * x[:, 0], initial=start, closure="lsq2",
                           boundary=bc)
    t = 0.2
    tau = t + t**2 / 2
    at_tau = sphbc.solve(sphbc.HeatProblem(ps, initial=start, closure="lsq2", boundary=bc), tau, "exponential").T[-1]
    errors = [np.abs(sphbc.solve(pb, t, "crank_nicolson", dt=dt).T[-1] - at_tau).max() for dt in (2e-3, 1e-3)]
    assert errors[1] < 1e-5 and np.log2(errors[0] / errors[1]) > 1.9
    exact = np.exp(-np.pi**2 * tau) * np.sin(np.pi * ps.x[:, 0])
    frozen = np.exp(-np.pi**2 * t) * np.sin(np.pi * ps.x[:, 0])
    assert np.abs(at_tau - exact).max() < 3e-4 and np.abs(frozen - exact).max() > 0.01
    assert sphbc.assemble(pb).time_dependent_matrix and not pb.nonlinear
    k_end = sphbc.HeatProblem(ps, conductivity=1 + 4 * t, initial=start, closure="lsq2", boundary=bc)
    explicit = sphbc.simulation.Simulation(pb, 4 * t, "rk2")          # k doubles: the step of k at the end
    limit = sphbc.get("integrator", "rk2", system=sphbc.assemble(k_end), y0=np.zeros(1)).stability_limit()
    assert explicit.integrator.dt <= limit


def test_case_file_properties_of_t_and_T_are_not_frozen(tmp_path):
    text = """
name = "kT"
initial = 0.5
[geometry]
type = "line"
x0 = 0.0
x1 = 1.0
dx = 0.05
[material]
conductivity = "1 + 0.8 * T"
density = 1.0
heat_capacity = "1 + t"
[boundary.xmin]
type = "dirichlet"
value = 0.0
[boundary.xmax]
type = "radiation"
emissivity = 0.5
T_env = 1.0
sigma = 1.0
h = 1.0
[time]
t_end = 0.1
"""
    case = casefile.Case(casefile.read(text=text))
    pb = case.problem
    assert pb.properties["conductivity"].temperature_dependent and pb.properties["heat_capacity"].time_dependent
    assert isinstance(pb.boundary["xmax"], sphbc.Radiation) and pb.nonlinear
    T = np.full(pb.particles.n, 2.0)
    assert np.allclose(pb.properties["conductivity"](0.0, T), 2.6)
    assert np.allclose(pb.properties["heat_capacity"](0.5, T), 1.5)
    with pytest.raises(casefile.CaseError, match="unknown name 'T'"):
        casefile.Case(casefile.read(text=text.replace('value = 0.0', 'value = "T"')))


@pytest.mark.parametrize("arguments, message", [
    (dict(emissivity=1.5, T_env=300.0), "emissivity must lie in"),
    (dict(emissivity=0.5, T_env=-3.0), "T_env must be >= 0"),
    (dict(emissivity=0.5, T_env=300.0, h=-1.0), "h must be >= 0"),
])
def test_radiation_refuses_bad_data(arguments, message):
    with pytest.raises(ValueError, match=message):
        sphbc.Radiation(**arguments)


def test_a_temperature_below_absolute_zero_is_an_error():
    ps = sphbc.geometry.line(0.0, 1.0, 0.1)
    with pytest.raises(ValueError, match="radiation needs absolute temperatures"):
        sphbc.HeatProblem(ps, initial=-10.0, boundary={"xmin": sphbc.Neumann(0.0),
                                                       "xmax": sphbc.Radiation(0.5, 300.0)})


def test_properties_are_told_apart_by_their_parameters():
    ps = sphbc.geometry.line(0.0, 1.0, 0.1)
    bc = {"xmin": sphbc.Dirichlet(0.0), "xmax": sphbc.Dirichlet(1.0)}
    of_x = sphbc.HeatProblem(ps, conductivity=lambda x: 1 + x[:, 0], boundary=bc)
    assert not of_x.nonlinear and not of_x.time_dependent_properties
    assert np.allclose(of_x.conductivity, 1 + ps.x[:, 0])
    with pytest.raises(ValueError, match=r"conductivity: parameter 'extra' .* is not one of x, t and T"):
        sphbc.HeatProblem(ps, conductivity=lambda x, t, T, extra: 1.0, boundary=bc)
    with pytest.raises(ValueError, match=r"finite and positive; got -1.0 at particle 0 at t = 0.0, T = 1.0"):
        sphbc.HeatProblem(ps, conductivity=lambda x, t, T: 1 - 2 * T, initial=1.0, boundary=bc)
    with pytest.raises(ValueError, match="needs a Laplacian of the form k lap T"):
        sphbc.HeatProblem(ps, conductivity=lambda x, t, T: 1 + T, laplacian="brookshaw", boundary=bc)
    with pytest.raises(ValueError, match="exponential integrator needs a linear problem"):
        sphbc.solve(sphbc.HeatProblem(ps, conductivity=lambda x, t, T: 1 + T, boundary=bc), 0.1, "exponential")


def test_a_nonlinear_run_restarts_bit_for_bit():
    ps = sphbc.geometry.line(0.0, 1.0, 0.1)

    def run():
        pb = sphbc.HeatProblem(ps, conductivity=lambda x, t, T: 1 + T / 300, initial=300.0,
                               boundary={"xmin": sphbc.Dirichlet(600.0),
                                         "xmax": sphbc.Radiation(1.0, 300.0, sigma=1e-8)})
        return sphbc.simulation.Simulation(pb, 0.1, "bdf2", dt=0.01)

    full, part, again = run(), run(), run()
    full.advance()
    part.advance(max_steps=4)
    again.restore(part.state())
    again.advance()
    assert np.array_equal(full.result().T, again.result().T)


UNIFORM = {"density": lambda T: 1 + 0.3 * T, "heat_capacity": lambda T: 2 + np.sin(T),
           "source": lambda T: 1 + 0.5 * T, "conductivity": lambda T: 1 + T}


@pytest.mark.parametrize("names", [("density",), ("heat_capacity",), ("source",), ("density", "heat_capacity"),
                                   ("density", "source"), ("heat_capacity", "source"), ("conductivity", "source"),
                                   ("conductivity", "heat_capacity")])
def test_each_property_of_T_alone_and_in_pairs_on_a_uniform_field(names):
    """Insulated slab from a uniform T0 = 0.5: T stays uniform, rho(T) c(T) dT/dt = Q(T) (k plays no part),
    against scipy's solve_ivp at tight tolerances."""
    of_T = {name: (lambda f: lambda x, t, T: f(T))(UNIFORM[name]) for name in names}
    of_T.setdefault("source", 1.0)
    pb = sphbc.HeatProblem(SLAB, initial=0.5, closure="lsq2", boundary={t: sphbc.Neumann(0.0) for t in SLAB.tag_names},
                           **of_T)
    value = {name: UNIFORM[name] if name in names else (lambda T: 1.0 + 0 * T) for name in UNIFORM}
    ode = solve_ivp(lambda t, T: value["source"](T) / (value["density"](T) * value["heat_capacity"](T)), (0, 0.5),
                    [0.5], rtol=1e-12, atol=1e-12)
    res = sphbc.solve(pb, 0.5, "bdf2", dt=1e-2)
    np.testing.assert_allclose(res.T[-1], ode.y[0, -1], rtol=2e-4)          # BDF2's time error at dt = 0.01


SLAB = sphbc.geometry.line(0.0, 1.0, 0.05)


def test_rho_c_of_T_alone_against_a_fine_reference():
    """T = 1 at x = 0, insulated at x = 1, rho c = 1 + 0.5 T (k = 1): the boundary particle at x = 1 moves with
    the field (this failed with 'the boundary temperatures did not converge')."""
    rho_c = lambda T: 1 + 0.5 * T
    ref, xc = reference_1d(lambda T: 1.0 + 0 * T, rho_c, 0.1, 1.0)
    pb = sphbc.HeatProblem(SLAB, heat_capacity=lambda x, t, T: rho_c(T), initial=0.0, closure="lsq2",
                           boundary={"xmin": sphbc.Dirichlet(1.0), "xmax": sphbc.Neumann(0.0)})
    res = sphbc.solve(pb, 0.1, "bdf2", dt=2.5e-3)
    inner = SLAB.x[:, 0] > 0.05
    assert np.abs(np.interp(SLAB.x[:, 0], xc, ref) - res.T[-1])[inner].max() < 3e-3


@pytest.mark.parametrize("conductivity", [1.0, lambda x, t, T: 1 + T])
def test_steady_source_of_T_is_exact_for_a_quadratic(conductivity):
    """T = x^2 between T(0) = 0 and T(1) = 1 solves div(k grad T) + Q(T) = 0 with Q = T - x^2 - 2 for k = 1 and
    Q = -(2 + 6 T) for k = 1 + T; consistent + lsq2 are exact for quadratics, so the solve is exact to round-off."""
    source = (lambda x, T: T - x[:, 0] ** 2 - 2) if conductivity == 1.0 else (lambda x, T: -(2 + 6 * T))
    ps = SLAB.perturbed(0.2, seed=3)
    pb = sphbc.HeatProblem(ps, conductivity=conductivity, source=source, initial=0.5, closure="lsq2",
                           boundary={"xmin": sphbc.Dirichlet(0.0), "xmax": sphbc.Dirichlet(1.0)})
    np.testing.assert_allclose(sphbc.solve_steady(pb).T[-1], ps.x[:, 0] ** 2, atol=1e-11)


def test_stored_heat_is_the_enthalpy():
    """Insulated slab, c = 1 + T, Q = 1 from T = 0: T + T^2 / 2 = t, and the stored heat equals the heat
    released, 1 per unit volume at t = 1 (sum V rho c T gave 1.268); for c = 2 + sin T the stored heat of a
    field is sum V int_0^T c, against scipy's quad."""
    pb = sphbc.HeatProblem(SLAB, heat_capacity=lambda x, t, T: 1 + T, source=1.0, closure="lsq2",
                           boundary={t: sphbc.Neumann(0.0) for t in SLAB.tag_names})
    res = sphbc.solve(pb, 1.0, "bdf2", dt=1e-2, output_times=[0.5, 1.0])
    np.testing.assert_allclose(res.T[-1], np.sqrt(3.0) - 1, rtol=1e-4)      # BDF2's time error at dt = 0.01
    np.testing.assert_allclose(res.energy(), [0.5, 1.0], rtol=1e-4)
    wavy = pb.replace(heat_capacity=lambda x, t, T: 2 + np.sin(T), initial=1.0)
    T = np.linspace(0.0, 3.0, SLAB.n)
    stored = sum(V * (2 + np.sin(1.0) + quad(lambda s: 2 + np.sin(s), 1.0, Ti)[0]) for V, Ti in zip(SLAB.volume, T))
    assert HeatMeter(wavy, wavy.discretisation).energy(T, 0.0) == pytest.approx(stored, rel=1e-12)


def test_stored_heat_asks_rho_c_only_between_the_temperatures_a_run_reaches():
    """c = 0.5 + 0.002 (T - 300) is negative below 50: from T = 300 the stored heat is fine (it was refused when
    integrated from T = 0); an insulated slab with Q = 1 stores exactly what its source releases."""
    pb = sphbc.HeatProblem(SLAB, heat_capacity=lambda x, T: 0.5 + 0.002 * (T - 300), source=1.0, initial=300.0,
                           boundary={t: sphbc.Neumann(0.0) for t in SLAB.tag_names})
    res = sphbc.solve(pb, 1.0, "bdf2", dt=1e-2, output_times=[0.5, 1.0])
    np.testing.assert_allclose(np.diff(res.energy()), 0.5, rtol=1e-4)


@pytest.mark.parametrize("dim", [1, 2])
def test_steady_radiation_needs_no_initial_guess(dim):
    """T = 1000 K at x = 0, radiation to 300 K at x = 0.1, no initial field given (T = 0): Newton starts there
    (its derivatives never ask the condition below the temperatures it is linearised at) and reaches the
    linear profile whose end solves k (1000 - T1) / L = eps sigma (T1^4 - 300^4)."""
    ps = sphbc.geometry.line(0, 0.1, 0.005) if dim == 1 else sphbc.geometry.box([0, 0], [0.1, 0.05], 0.005)
    bc = {t: sphbc.Neumann(0.0) for t in ps.tag_names}
    bc.update({"xmin": sphbc.Dirichlet(1000.0), "xmax": sphbc.Radiation(0.8, T_env=300.0)})
    steady = sphbc.solve_steady(sphbc.HeatProblem(ps, conductivity=20.0, closure="lsq2", boundary=bc))
    T1 = brentq(lambda T: 20 * (1000 - T) / 0.1 - 0.8 * STEFAN_BOLTZMANN * (T**4 - 300**4), 300, 1000)
    np.testing.assert_allclose(steady.T[-1], 1000 + (T1 - 1000) * ps.x[:, 0] / 0.1, rtol=1e-12)


def test_steady_radiating_body_with_a_source_needs_no_initial_guess():
    """A square with Q = 1e5 W/m^3 radiating to 300 K on every face, no initial field (T = 0): Newton's method
    from there asks radiation below 0 K (it raised that error); the continuation reaches the steady state, whose
    radiated heat equals the heat released (to the operator's imbalance, 5.5e-4 at dx = 1 cm) and which is the
    one Newton's method finds from T = 300 K alone."""
    ps = sphbc.geometry.box([0, 0], [0.1, 0.1], 0.01)
    pb = sphbc.HeatProblem(ps, conductivity=15.0, source=1e5, closure="lsq2",
                           boundary={t: sphbc.Radiation(0.8, T_env=300.0) for t in ps.tag_names})
    steady, guessed = sphbc.solve_steady(pb), sphbc.solve_steady(pb.replace(initial=300.0))
    assert steady.stats["continuation_steps"] > 0 and guessed.stats["continuation_steps"] == 0
    out = sum(steady.heat_rate(t)[0] for t in ps.tag_names)
    assert out == pytest.approx(1e5 * 0.1 * 0.1, rel=1e-3)
    np.testing.assert_allclose(steady.T[-1], guessed.T[-1], rtol=1e-8)
    assert 450.0 < steady.T[-1].min()


def test_steady_solve_says_when_no_steady_state_is_found():
    """A heat sink in a body that can only radiate: no steady state above 0 K, so both Newton's method and the
    continuation fail, and the error says so and what to check."""
    ps = sphbc.geometry.box([0, 0], [0.1, 0.1], 0.01)
    pb = sphbc.HeatProblem(ps, conductivity=15.0, source=-1e5, initial=300.0, closure="lsq2",
                           boundary={t: sphbc.Radiation(0.8, T_env=300.0) for t in ps.tag_names})
    with pytest.raises(sphbc.StabilityError, match="no steady state found.*continuation.*check that a steady state"):
        sphbc.solve_steady(pb)
