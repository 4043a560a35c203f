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


def test_a_solve_leaves_nothing_behind_for_the_next():
    """A nonlinear transient gives the same bits whether or not a steady solve of the problem ran before (the
    system was once cached on the problem with the boundary temperatures of its last Newton iterate)."""
    ps = sphbc.geometry.box([0, 0], [1, 1], dx=0.1).perturbed(eps=0.2, seed=1)
    hot = sphbc.HeatProblem(ps, conductivity=lambda T: 1 + 1e-3 * T, initial=300.0, source=1e3,
                            boundary={t: sphbc.Radiation(emissivity=0.8, T_env=300.0) for t in ps.tag_names})
    alone = sphbc.solve(hot, 0.05, dt=0.01).T
    sphbc.solve_steady(hot)
    np.testing.assert_array_equal(sphbc.solve(hot, 0.05, dt=0.01).T, alone)


def test_the_problem_keeps_its_own_copies_and_they_cannot_change():
    ps = sphbc.geometry.line(0.0, 1.0, 0.1)
    start, k = np.zeros(ps.n), np.ones(ps.n)
    problem = sphbc.HeatProblem(ps, initial=start, conductivity=k, source=np.ones(ps.n), closure="esmaili",
                                boundary={"xmin": sphbc.Dirichlet(0.0), "xmax": sphbc.Robin(h=1.0, T_inf=0.0)})
    start[:], k[:] = 9.0, 5.0                                        # the caller's arrays stay theirs
    variant = problem.replace(density=2.0)
    assert variant.initial.max() == 0.0 and variant.conductivity.max() == 1.0
    assert sphbc.registry.plugin_name(variant.discretisation.closure) == "esmaili"
    for change in (lambda: problem.properties["conductivity"].value.__setitem__(0, 3.0),
                   lambda: problem.source.value.__setitem__(0, 3.0),
                   lambda: problem.particles.index.__setitem__(0, 3)):
        with pytest.raises(ValueError, match="read-only"):
            change()
    for obj, name in ((problem.properties["conductivity"], "value"), (problem.particles, "dx"),
                      (sphbc.solve_steady(problem), "T")):
        with pytest.raises(AttributeError):
            setattr(obj, name, 3.0)


def test_replace_varies_the_numerical_method_apart_from_the_data():
    problem, exact = slab(closure="esmaili", hdx=1.5)
    assert problem.replace(hdx=1.3).discretisation.closure == "esmaili"            # the others as they were
    fourth = sphbc.Discretisation(order=4)
    assert problem.replace(discretisation=fourth).discretisation is fourth
    np.testing.assert_allclose(sphbc.solve_steady(problem.replace(closure="lsq2")).T[0], exact, atol=1e-11)
    with pytest.raises(ValueError, match="give the numerical method once: discretisation= or the keywords closure"):
        sphbc.HeatProblem(problem.particles, boundary=problem.boundary, closure="lsq2", discretisation=fourth)


@pytest.mark.parametrize("option, value, message", [
    ("kernel", sphbc.get("closure", "lsq2"), "the kernel must be a name .* sphbc.Kernel .*; got LSQ2"),
    ("closure", 42, "the closure must be a name .* sphbc.Closure .*; got int"),
    ("linear_solver", object(), "the linear_solver must be a name .* sphbc.LinearSolver .*; got object"),
    ("n_threads", "x", "n_threads='x' must be a positive whole number of threads"),
])
def test_plugins_of_the_wrong_kind_are_refused_when_made(option, value, message):
    with pytest.raises(ValueError, match=message):
        sphbc.Discretisation(**{option: value})


def test_numbers_of_numpy_are_numbers():
    assert sphbc.Discretisation(hdx=np.float64(1.5), order=np.int64(4)).hdx == 1.5
    assert type(sphbc.Discretisation(order=4.0).order) is int


def test_arguments_in_the_wrong_place_are_refused_with_the_fix():
    problem, _ = slab()
    paper = sphbc.Discretisation(closure="esmaili")
    for call, message in ((lambda: sphbc.solve_steady(problem, paper), "a Discretisation goes in discretisation="),
                          (lambda: sphbc.solve(problem, paper), "a Discretisation goes in discretisation="),
                          (lambda: sphbc.solve(problem, 0.1, paper), "the integrator must be a name"),
                          (lambda: sphbc.assemble(problem, "esmaili"), "discretisation must be a sphbc.Discretisation"),
                          (lambda: sphbc.assemble(paper, problem), "problem must be a sphbc.HeatProblem"),
                          (lambda: sphbc.solve(problem, 0.1, closure="esmaili"),
                           r"closure belongs to the numerical method.*Discretisation\(closure='esmaili'\)")):
        with pytest.raises(ValueError, match=message):
            call()


def test_two_different_closures_of_one_name_are_refused():
    problem, _ = slab()
    mine = sphbc.closures.LSQ2()
    clash = problem.replace(boundary={"xmin": sphbc.Dirichlet(0.0),
                                      "xmax": sphbc.Robin(h=1.0, T_inf=0.0, closure="lsq2")})
    with pytest.raises(ValueError, match="two different closures are named 'lsq2'"):
        sphbc.assemble(clash, sphbc.Discretisation(closure=mine))


def test_a_warning_names_the_line_of_the_caller():
    problem, _ = slab()
    with pytest.warns(UserWarning, match="brookshaw") as caught:
        sphbc.solve_steady(problem, discretisation=sphbc.Discretisation(laplacian="brookshaw"))
    assert caught[0].filename == __file__


def test_a_system_built_once_is_run_without_building_it_again(monkeypatch):
    problem, exact = slab()
    system = sphbc.assemble(problem)
    built = []
    original = sphbc.system.LinearSystem.__init__
    monkeypatch.setattr(sphbc.system.LinearSystem, "__init__", lambda self, *a, **k: built.append(1) or
                        original(self, *a, **k))
    steady = sphbc.solve_steady(problem, system=system)
    run = sphbc.solve(problem, 0.1, dt=0.01, system=system)
    assert not built
    np.testing.assert_allclose(steady.T[0], exact, atol=1e-11)
    np.testing.assert_array_equal(run.T, sphbc.solve(problem, 0.1, dt=0.01).T)
    with pytest.raises(ValueError, match="system= must be sphbc.assemble"):
        sphbc.solve_steady(slab()[0], system=system)
    with pytest.raises(ValueError, match="system= must be sphbc.assemble"):
        sphbc.solve(problem, 0.1, system=system, discretisation=sphbc.Discretisation(closure="esmaili"))
