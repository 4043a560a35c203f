"""Functions given as data follow one rule (parameter names x, t, T), and problems and conditions are immutable."""
import numpy as np
import pytest

import sphbc
from sphbc.callables import Function

SLAB = sphbc.geometry.line(0.0, 1.0, 0.05)


def insulated(source, **kw):
    return sphbc.HeatProblem(SLAB, source=source, closure="lsq2",
                             boundary={t: sphbc.Neumann(0.0) for t in SLAB.tag_names}, **kw)


def test_a_default_argument_named_t_keeps_the_time_dependence():
    """Insulated slab, uniform Q = 1 + 10 t from T = 0: T(t) = t + 5 t^2 everywhere (6 at t = 1); a source
    taken as a function of x alone would give 1."""
    res = sphbc.solve(insulated(lambda x, t=0.0: 1 + 10 * t), 1.0, integrator="crank_nicolson", dt=0.01,
                     rannacher_steps=0)                 # the trapezoidal rule is exact for a linear Q(t)
    np.testing.assert_allclose(res.T[-1], 6.0, rtol=1e-8)


@pytest.mark.parametrize("source", [lambda x, T: 1.0 + 0 * T, lambda T, x: np.ones(len(x)) + 0 * T])
def test_parameters_are_matched_by_name_not_position(source):
    """A source of (x, T): T is passed as the temperature whatever the parameters' order (not as the time)."""
    pb = insulated(source)
    assert pb.nonlinear and not pb.source.time_dependent


def test_a_condition_of_x_alone_is_accepted_and_constant_in_time():
    pb = sphbc.HeatProblem(SLAB, closure="lsq2", boundary={"xmin": sphbc.Dirichlet(lambda x: 2 * x[:, 0]),
                                                           "xmax": sphbc.Dirichlet(lambda x: 2 * x[:, 0])})
    assert not pb.boundary["xmin"].time_dependent_data
    np.testing.assert_allclose(sphbc.solve_steady(pb).T[-1], 2 * SLAB.x[:, 0], atol=1e-12)


def test_an_initial_field_of_x_and_t_is_taken_at_t_zero():
    pb = insulated(None, initial=lambda x, t: np.cos(x[:, 0]) + t)
    np.testing.assert_allclose(pb.initial, np.cos(SLAB.x[:, 0]))


@pytest.mark.parametrize("make, argument", [
    (lambda: sphbc.Dirichlet(lambda pos, time: pos[:, 0]), "value"),
    (lambda: sphbc.Robin(h=1.0, T_inf=lambda x, T: T), "T_inf"),
    (lambda: sphbc.Neumann(q=lambda *args: 0.0), "q"),
    (lambda: insulated(None, conductivity=lambda x, time: 1 + time), "conductivity"),
    (lambda: insulated(lambda position: 1.0), "source"),
    (lambda: insulated(None, initial=lambda x, T: T), "initial"),
])
def test_a_parameter_that_is_not_allowed_is_refused_when_made_naming_the_argument(make, argument):
    with pytest.raises(ValueError, match=argument):
        make()


def test_parameters_with_other_names_and_defaults_are_ignored():
    f = Function(lambda x, t, scale=2.0: scale * t, "h")
    assert f.variables == ("x", "t") and f(np.zeros((3, 1)), 1.5) == 3.0


def test_per_particle_condition_data_must_match_the_particle_count():
    with pytest.raises(ValueError, match=r"h has 22 values.*\(21\)"):
        sphbc.HeatProblem(SLAB, boundary={"xmin": sphbc.Dirichlet(0.0),
                                          "xmax": sphbc.Robin(h=np.ones(SLAB.n + 1), T_inf=0.0)})


def slab(h):
    """Steady slab T(0) = 1, -dT/dn = h T at x = 1 (k = 1): T = 1 - h x / (1 + h)."""
    return sphbc.HeatProblem(SLAB, closure="lsq2", boundary={"xmin": sphbc.Dirichlet(1.0),
                                                             "xmax": sphbc.Robin(h=h, T_inf=0.0)})


def test_conditions_and_problems_cannot_change_after_they_are_made():
    pb = slab(1.0)
    with pytest.raises(AttributeError, match="immutable"):
        pb.boundary["xmax"].h = 10.0
    with pytest.raises(AttributeError, match="replace"):
        pb.hdx = 1.5
    with pytest.raises(ValueError, match="read-only"):
        sphbc.Robin(h=np.ones(SLAB.n), T_inf=0.0).h[0] = 5.0
    with pytest.raises(TypeError):
        pb.boundary["xmax"] = sphbc.Robin(h=10.0, T_inf=0.0)
    for array in (pb.initial, pb.conductivity, pb.particles.x, pb.particles.volume, pb.particles.face_normal):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 10.0
    with pytest.raises(AttributeError, match="immutable"):
        pb.boundary["xmin"].value = 2.0
    given = np.ones(SLAB.n)
    sphbc.HeatProblem(SLAB, initial=given, conductivity=given, boundary=pb.boundary)
    given[0] = 2.0                                        # the caller's arrays stay theirs


def test_a_variant_solved_after_the_original_gives_its_own_answer():
    pb = slab(1.0)
    first = sphbc.solve_steady(pb).T[-1]
    variant = pb.replace(boundary={**pb.boundary, "xmax": sphbc.Robin(h=10.0, T_inf=0.0)})
    x = SLAB.x[:, 0]
    np.testing.assert_allclose(first, 1 - x / 2, atol=1e-12)
    np.testing.assert_allclose(sphbc.solve_steady(variant).T[-1], 1 - 10 * x / 11, atol=1e-12)
    with pytest.raises(ValueError, match="arguments of HeatProblem"):
        pb.replace(h=10.0)


def test_a_misspelt_closure_is_refused_when_the_problem_is_made():
    with pytest.raises(ValueError, match="lsq2"):
        sphbc.HeatProblem(SLAB, closure="lsq_2", boundary={t: sphbc.Neumann(0.0) for t in SLAB.tag_names})
    with pytest.raises(ValueError, match="lsq2"):
        sphbc.HeatProblem(SLAB, boundary={"xmin": sphbc.Neumann(0.0, closure="lsq_2"), "xmax": sphbc.Dirichlet(0)})
