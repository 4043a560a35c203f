"""Neumann and Robin conditions: every closure against the analytical solutions (METHOD.md sections 5, 7, 8)."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

import sphbc
from sphbc import analytic

LINEAR = ["esmaili", "esmaili_corrected", "mls1d", "ghost"]
CLOSURES = LINEAR + ["lsq2"]
# METHOD.md section 8 (prototype, max abs error at dx = 1/20, 1/40, 1/80): figures to beat
PROTOTYPE_1D = {(1.0, "esmaili"): [1.44e-2, 7.28e-3, 3.66e-3], (1.0, "mls1d"): [1.31e-2, 6.61e-3, 3.32e-3],
                (1.0, "lsq2"): [3.95e-4, 1.00e-4, 2.52e-5], (10.0, "esmaili"): [9.55e-3, 4.24e-3, 1.99e-3],
                (10.0, "mls1d"): [8.69e-3, 3.86e-3, 1.81e-3], (10.0, "lsq2"): [1.06e-3, 2.78e-4, 7.08e-5]}
PROTOTYPE_2D = {"esmaili": [2.46e-2, 1.24e-2, 6.21e-3], "esmaili_corrected": [2.67e-2, 1.34e-2, 6.73e-3],
                "mls1d": [2.29e-2, 1.15e-2, 5.77e-3], "lsq2": [1.83e-3, 4.75e-4, 1.21e-4]}


def order(errors):
    return np.log2(errors[0] / errors[-1]) / (len(errors) - 1)


def slab_robin_error(closure, n, Bi, eps=0.0, seed=0):
    ps = sphbc.geometry.line(0.0, 1.0, 1.0 / n)
    ps = ps.perturbed(eps, seed) if eps else ps
    pb = sphbc.HeatProblem(ps, initial=1.0, closure=closure,
                           boundary={"xmin": sphbc.Neumann(q=0.0), "xmax": sphbc.Robin(h=Bi, T_inf=0.0)})
    res = sphbc.solve(pb, 0.1, integrator="exponential")
    return np.abs(res.T[-1] - analytic.slab_robin(ps.x[:, 0], 0.1, Bi=Bi)).max()


@pytest.mark.parametrize("Bi", [0.1, 1.0, 10.0])
@pytest.mark.parametrize("closure", CLOSURES)
def test_slab_robin_converges(closure, Bi):
    errors = [slab_robin_error(closure, n, Bi) for n in (20, 40, 80)]
    assert order(errors) >= (1.8 if closure == "lsq2" else 0.9)
    beat = PROTOTYPE_1D.get((Bi, closure))
    if beat:
        assert all(e <= 1.005 * b for e, b in zip(errors, beat)), (errors, beat)


def heat(res):
    return res.T @ (res.particles.volume * res.problem.density * res.problem.heat_capacity)


@pytest.mark.parametrize("closure", CLOSURES)
def test_constant_flux_and_heat_balance(closure):
    """Case 3 (q = 1 leaving at x = 1): error and the heat balance H(t) - H(0) = -q t, both shrinking with dx.

    No closure conserves heat exactly: boundary particles carry heat but are not evolved by the
    (pairwise) fluxes; the imbalance is a discretisation error of the same order as the closure."""
    errors, imbalance = [], []
    for n in (20, 40, 80):
        ps = sphbc.geometry.line(0.0, 1.0, 1.0 / n)
        pb = sphbc.HeatProblem(ps, initial=0.0, closure=closure,
                               boundary={"xmin": sphbc.Neumann(q=0.0), "xmax": sphbc.Neumann(q=1.0)})
        res = sphbc.solve(pb, 0.1, integrator="exponential", output_times=[0.0, 0.1])
        errors.append(np.abs(res.T[-1] - analytic.slab_flux(ps.x[:, 0], 0.1, q=1.0)).max())
        H = heat(res)
        imbalance.append(abs(H[1] - H[0] + 0.1 * 1.0))
    assert order(errors) >= (1.8 if closure == "lsq2" else 0.9)
    assert order(imbalance) >= (1.8 if closure == "lsq2" else 0.9)
    assert imbalance[-1] < (1e-5 if closure == "lsq2" else 3e-3)


@pytest.mark.parametrize("closure", CLOSURES)
def test_insulated_heat_balance(closure):
    """Insulated 2D plate: the total heat stays constant up to an error that shrinks with dx
    (first order for the linear closures, second for lsq2; the initial field violates the condition)."""
    drift = []
    for n in (20, 40, 80):
        ps = sphbc.geometry.box([0, 0], [1, 1], 1.0 / n)
        initial = lambda x: 1 + x[:, 0] ** 2 * x[:, 1] ** 3 + x[:, 0]   # noqa: E731  (no symmetry)
        pb = sphbc.HeatProblem(ps, initial=initial, closure=closure,
                               boundary={t: sphbc.Neumann(0.0) for t in ps.tag_names})
        H = heat(sphbc.solve(pb, 0.05, integrator="exponential", output_times=[0.0, 0.05]))
        drift.append(abs(H[1] - H[0]) / H[0])
    assert order(drift) >= (1.8 if closure == "lsq2" else 0.7) and drift[-1] < 1e-3


@pytest.mark.parametrize("closure", CLOSURES)
def test_square_robin(closure):
    """Case 4: unit square, Robin on all four edges, Bi on the half-width = 1 (h = 2)."""
    errors = []
    for n in (20, 40, 80):
        ps = sphbc.geometry.box([0, 0], [1, 1], 1.0 / n)
        pb = sphbc.HeatProblem(ps, initial=1.0, closure=closure,
                               boundary={t: sphbc.Robin(h=2.0, T_inf=0.0) for t in ps.tag_names})
        res = sphbc.solve(pb, 0.1, integrator="exponential")
        errors.append(np.abs(res.T[-1] - analytic.box_robin(ps.x, 0.1, [0, 0], [1, 1], h=2.0)).max())
    assert order(errors) >= (1.8 if closure == "lsq2" else 0.9)
    beat = PROTOTYPE_2D.get(closure)
    if beat:
        assert all(e <= 1.005 * b for e, b in zip(errors, beat)), (errors, beat)


@pytest.mark.parametrize("closure", CLOSURES)
def test_insulated_square_mode(closure):
    """Case 5: insulated unit square, T = exp(-2 pi^2 t) cos(pi x) cos(pi y) (tangential variation)."""
    errors = []
    for n in (20, 40):
        ps = sphbc.geometry.box([0, 0], [1, 1], 1.0 / n)
        pb = sphbc.HeatProblem(ps, initial=lambda x: analytic.insulated_square(x[:, 0], x[:, 1], 0.0),
                               closure=closure, boundary={t: sphbc.Neumann(q=0.0) for t in ps.tag_names})
        res = sphbc.solve(pb, 0.05, integrator="exponential")
        errors.append(np.abs(res.T[-1] - analytic.insulated_square(ps.x[:, 0], ps.x[:, 1], 0.05)).max())
    assert order(errors) >= (1.8 if closure == "lsq2" else 0.9)


@pytest.mark.parametrize("closure", ["esmaili", "esmaili_corrected", "mls1d", "lsq2"])
def test_disc_robin(closure):
    """Case 6: disc of radius 1 with Robin Bi = 1, body-conforming rings (curved boundary)."""
    errors = []
    for n in (10, 20, 40):
        ps = sphbc.geometry.disc([0.0, 0.0], 1.0, 1.0 / n)
        pb = sphbc.HeatProblem(ps, initial=1.0, closure=closure, boundary={"outer": sphbc.Robin(h=1.0, T_inf=0.0)})
        res = sphbc.solve(pb, 0.1, integrator="exponential")
        errors.append(np.abs(res.T[-1] - analytic.disc_robin(np.linalg.norm(ps.x, axis=1), 0.1, Bi=1.0)).max())
    assert order(errors) >= (1.8 if closure == "lsq2" else 0.9)


def test_ghost_rejects_curved_walls():
    ps = sphbc.geometry.disc([0.0, 0.0], 1.0, 0.1)
    pb = sphbc.HeatProblem(ps, initial=1.0, closure="ghost", boundary={"outer": sphbc.Robin(h=1.0, T_inf=0.0)})
    with pytest.raises(ValueError, match="planar walls.*'outer' is curved"):
        sphbc.assemble(pb)


@pytest.mark.parametrize("closure", ["esmaili", "lsq2"])
def test_cube_robin(closure):
    """3D cube with Robin on all six faces: product of three slab solutions."""
    errors = []
    for n in (8, 16):
        ps = sphbc.geometry.box([0, 0, 0], [1, 1, 1], 1.0 / n)
        pb = sphbc.HeatProblem(ps, initial=1.0, closure=closure,
                               boundary={t: sphbc.Robin(h=2.0, T_inf=0.0) for t in ps.tag_names})
        res = sphbc.solve(pb, 0.05, integrator="exponential")
        errors.append(np.abs(res.T[-1] - analytic.box_robin(ps.x, 0.05, [0] * 3, [1] * 3, h=2.0)).max())
    assert order(errors) >= (1.7 if closure == "lsq2" else 0.9)


@pytest.mark.parametrize("dim", [1, 2])
def test_lsq2_insensitive_to_disorder(dim):
    """lsq2's error with 20 % disorder stays within 3x of its error on the lattice (fixed seeds)."""
    for n in (20, 40):
        ps = sphbc.geometry.box([0.0] * dim, [1.0] * dim, 1.0 / n)
        errors = []
        for eps in (0.0, 0.2):
            p = ps.perturbed(eps, seed=11) if eps else ps
            pb = sphbc.HeatProblem(p, initial=1.0, closure="lsq2",
                                   boundary={t: sphbc.Robin(h=2.0, T_inf=0.0) for t in p.tag_names})
            res = sphbc.solve(pb, 0.1, integrator="exponential")
            errors.append(np.abs(res.T[-1] - analytic.box_robin(p.x, 0.1, [0] * dim, [1] * dim, h=2.0)).max())
        assert errors[1] < 3 * errors[0], errors


@pytest.mark.parametrize("closure", ["esmaili_corrected", "mls1d", "lsq2", "ghost"])
def test_closures_exact_for_fields_they_are_consistent_for(closure):
    """A closure returns the exact wall value of a field that satisfies the condition and that it is
    consistent for: linear fields for all of these in 1D, and quadratics for lsq2 in 2D."""
    ps = sphbc.geometry.line(0.0, 1.0, 0.05).perturbed(0.2, seed=3)
    T = 2.0 + 3.0 * ps.x[:, 0]                               # T' = 3: at x = 1, -k T' = h (T - T_inf)
    h = 2.0
    pb = sphbc.HeatProblem(ps, closure=closure, boundary={"xmin": sphbc.Neumann(q=3.0),
                                                          "xmax": sphbc.Robin(h=h, T_inf=5.0 + 3.0 / h)})
    system = sphbc.assemble(pb)
    assert_allclose(system.expand(T[system.interior], 0.0), T, atol=1e-12)
    if closure == "lsq2":
        ps2 = sphbc.geometry.box([0, 0], [1, 1], 0.1).perturbed(0.2, seed=5)
        x, y = ps2.x[:, 0], ps2.x[:, 1]
        T2 = x**2 - y**2 + x * y + x
        # outward normal derivatives: xmin -(2x + y + 1), xmax 2x + y + 1, ymin -(-2y + x), ymax -2y + x
        q = {"xmin": lambda x, t: 2 * x[:, 0] + x[:, 1] + 1, "xmax": lambda x, t: -(2 * x[:, 0] + x[:, 1] + 1),
             "ymin": lambda x, t: -2 * x[:, 1] + x[:, 0], "ymax": lambda x, t: -(-2 * x[:, 1] + x[:, 0])}
        pb2 = sphbc.HeatProblem(ps2, closure="lsq2", boundary={t: sphbc.Neumann(q=f) for t, f in q.items()})
        s2 = sphbc.assemble(pb2)
        assert_allclose(s2.expand(T2[s2.interior], 0.0), T2, atol=1e-11)


def test_robin_tends_to_dirichlet():
    ps = sphbc.geometry.line(0.0, 1.0, 0.05)
    for closure in CLOSURES:
        dirichlet = sphbc.HeatProblem(ps, initial=1.0, closure=closure,
                                      boundary={"xmin": sphbc.Neumann(0.0), "xmax": sphbc.Dirichlet(0.5)})
        a = sphbc.solve(dirichlet, 0.1, integrator="exponential").T[-1]
        robin = sphbc.HeatProblem(ps, initial=1.0, closure=closure,
                                  boundary={"xmin": sphbc.Neumann(0.0), "xmax": sphbc.Robin(h=1e9, T_inf=0.5)})
        assert_allclose(sphbc.solve(robin, 0.1, integrator="exponential").T[-1], a, atol=1e-6)


def test_dirichlet_wins_at_corners_and_per_condition_closure():
    ps = sphbc.geometry.box([0, 0], [1, 1], 0.1)
    bc = {"xmin": sphbc.Dirichlet(3.0), "xmax": sphbc.Robin(h=1.0, T_inf=0.0, closure="lsq2"),
          "ymin": sphbc.Robin(h=1.0, T_inf=0.0, closure="lsq2"), "ymax": sphbc.Robin(h=1.0, T_inf=0.0, closure="lsq2")}
    res = sphbc.solve(sphbc.HeatProblem(ps, initial=1.0, boundary=bc, closure="esmaili"), 0.01,
                      integrator="exponential")
    on_xmin = ps.x[:, 0] == 0
    assert_allclose(res.T[-1][on_xmin], 3.0)                   # corners (0,0) and (0,1) included
    every = {t: (sphbc.Dirichlet(3.0) if t == "xmin" else sphbc.Robin(h=1.0, T_inf=0.0)) for t in ps.tag_names}
    ref = sphbc.solve(sphbc.HeatProblem(ps, initial=1.0, boundary=every, closure="lsq2"), 0.01,
                      integrator="exponential")
    assert_allclose(res.T[-1], ref.T[-1], atol=1e-13)


def test_time_dependent_data():
    """Manufactured T_e = exp(-t) (1 + x^2) with a time-dependent flux at 0 and a time-dependent h at 1."""
    ps = sphbc.geometry.line(0.0, 1.0, 1.0 / 40)
    exact = lambda x, t: np.exp(-t) * (1 + x[:, 0] ** 2)                     # noqa: E731
    source = lambda x, t: -np.exp(-t) * (1 + x[:, 0] ** 2) - 2 * np.exp(-t)  # noqa: E731
    h = lambda x, t: 1.0 + t                                                 # noqa: E731
    # at x = 1: -T' = h (T - T_inf) -> T_inf = T + T'/h ; at x = 0: q = -k (-T') = T'(0) = 0
    T_inf = lambda x, t: exact(x, t) + 2 * np.exp(-t) / h(x, t)               # noqa: E731
    pb = sphbc.HeatProblem(ps, initial=exact(ps.x, 0.0), source=source, closure="lsq2",
                           boundary={"xmin": sphbc.Neumann(q=lambda x, t: 0.0 * x[:, 0]),
                                     "xmax": sphbc.Robin(h=h, T_inf=T_inf)})
    assert sphbc.assemble(pb).time_dependent_matrix
    errors = [np.abs(sphbc.solve(pb, 0.5, integrator="bdf2", dt=dt).T[-1] - exact(ps.x, 0.5)).max()
              for dt in (0.05, 0.025)]
    assert errors[1] < errors[0] / 3.5 and errors[1] < 6e-4    # quadratic in x: the error is bdf2's, in time
    with pytest.raises(ValueError, match="time-independent"):
        sphbc.solve(pb, 0.5, integrator="exponential")


@pytest.mark.parametrize("make,match", [
    (lambda: sphbc.Robin(h=-1.0, T_inf=0.0), "h must be >= 0"),
    (lambda: sphbc.Robin(h=np.nan, T_inf=0.0), "finite"),
    (lambda: sphbc.Neumann(q=np.inf), "finite"),
    (lambda: sphbc.Dirichlet(value="hot"), "finite number"),
])
def test_bad_condition_data(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_per_particle_arrays():
    ps = sphbc.geometry.line(0.0, 1.0, 0.05)
    h = np.full(ps.n, 2.0)
    a = sphbc.solve(sphbc.HeatProblem(ps, initial=1.0, boundary={"xmin": sphbc.Neumann(np.zeros(ps.n)),
                                                                 "xmax": sphbc.Robin(h=h, T_inf=0.0)}), 0.1).T[-1]
    b = sphbc.solve(sphbc.HeatProblem(ps, initial=1.0, boundary={"xmin": sphbc.Neumann(0.0),
                                                                 "xmax": sphbc.Robin(h=2.0, T_inf=0.0)}), 0.1).T[-1]
    assert np.array_equal(a, b)
    with pytest.raises(ValueError, match="one value per particle"):
        sphbc.assemble(sphbc.HeatProblem(ps, boundary={"xmin": sphbc.Neumann(0.0),
                                                       "xmax": sphbc.Robin(h=h[:3], T_inf=0.0)}))


def test_bad_data_at_run_time():
    ps = sphbc.geometry.line(0.0, 1.0, 0.1)
    """Data that are bad at t = 0 are refused when the problem is made, later times when they are reached."""
    boundary = {"xmin": sphbc.Neumann(q=lambda x, t: np.nan + x[:, 0]),
                "xmax": sphbc.Robin(h=lambda x, t: -1.0 + 0 * x[:, 0], T_inf=0.0)}
    with pytest.raises(ValueError, match="not finite|h must be >= 0"):
        sphbc.HeatProblem(ps, boundary=boundary)
    later = sphbc.HeatProblem(ps, boundary={"xmin": sphbc.Neumann(q=0.0),
                                            "xmax": sphbc.Robin(h=lambda x, t: 1.0 - 20 * t + 0 * x[:, 0], T_inf=0.0)})
    with pytest.raises(ValueError, match="h must be >= 0"):
        sphbc.solve(later, 0.1, dt=0.01)


def test_too_few_neighbours():
    """A boundary particle that no interior particle reaches, even with a 2x wider support: a clear error.
    (Particles with a few neighbours too few get a wider support instead: see the 3D corner tests.)"""
    x = np.concatenate([[0.0], np.arange(0.5, 1.0001, 0.05)])
    boundary = np.zeros(len(x), bool)
    boundary[[0, -1]] = True
    ps = sphbc.ParticleSet(x[:, None], 0.05, boundary=boundary, normals=np.where(x < 0.5, -1.0, 1.0)[:, None],
                           tags=np.where(x < 0.5, "xmin", "xmax"), dx=0.05)
    for closure in CLOSURES:
        pb = sphbc.HeatProblem(ps, closure=closure, boundary={"xmin": sphbc.Robin(h=1.0, T_inf=0.0), "xmax": sphbc.Robin(h=1.0, T_inf=0.0)})
        with pytest.raises(ValueError, match=r"boundary particle 0 at \[0.0\] has too few interior neighbours.*"
                                             r"increase hdx"):
            sphbc.assemble(pb)


def test_sparse_corners_get_a_wider_support():
    """At hdx = 1.2 a cube corner sees one interior particle: esmaili_corrected needs three, so it widens."""
    ps = sphbc.geometry.box([0, 0, 0], [1, 1, 1], 0.25)
    rng = np.random.default_rng(0)
    g = rng.normal(size=3)
    T = ps.x @ g + 1.0
    conditions = {}
    for tag in ps.tag_names:
        normal = ps.face_normal[ps.face_tag == tag][0]
        conditions[tag] = sphbc.Neumann(q=-(g @ normal))
    system = sphbc.assemble(sphbc.HeatProblem(ps, closure="esmaili_corrected", boundary=conditions))
    assert_allclose(system.expand(T[system.interior], 0.0), T, atol=1e-12)


def test_a_named_closure_wins_at_corners_and_two_named_ones_may_not_meet():
    ps = sphbc.geometry.box([0, 0], [1, 1], 0.1)
    bc = {t: sphbc.Robin(h=1.0, T_inf=0.0) for t in ps.tag_names}
    bc["xmin"] = sphbc.Robin(h=1.0, T_inf=0.0, closure="lsq2")
    system = sphbc.assemble(sphbc.HeatProblem(ps, boundary=bc, closure="esmaili"))
    corner = int(np.flatnonzero(np.all(ps.x == 0, axis=1))[0])
    on = {name: set(system.faces.flux[rows].tolist()) for name, rows in system.faces.groups.items()}
    assert corner in on["lsq2"] and corner not in on["esmaili"]
    assert {int(i) for i in np.flatnonzero(ps.x[:, 0] == 0)} == on["lsq2"]
    bc["ymin"] = sphbc.Robin(h=1.0, T_inf=0.0, closure="mls1d")
    with pytest.raises(ValueError, match="name different closures"):
        sphbc.assemble(sphbc.HeatProblem(ps, boundary=bc))


def test_unknown_closure():
    ps = sphbc.geometry.line(0.0, 1.0, 0.1)
    with pytest.raises(ValueError, match="unknown closure 'nope'; available: esmaili"):
        sphbc.HeatProblem(ps, closure="nope", boundary={"xmin": sphbc.Neumann(q=0.0),
                                                        "xmax": sphbc.Robin(h=1.0, T_inf=0.0)})


@pytest.mark.parametrize("make,missing", [(lambda: sphbc.Robin(), "h"), (lambda: sphbc.Robin(h=1.0), "T_inf"),
                                          (lambda: sphbc.Robin(T_inf=0.0), "h"), (lambda: sphbc.Dirichlet(), "value"),
                                          (lambda: sphbc.Neumann(), "q")])
def test_condition_data_are_required(make, missing):
    """No silent defaults: a condition without its data is refused, naming what is missing."""
    with pytest.raises(TypeError, match=f"missing [12] required .*'{missing}'"):
        make()


class GrowingConvection(sphbc.BoundaryCondition):
    """A plug-in Robin condition with h = 1 + 4 t that does not declare anything about time."""

    name = "growing_convection"

    def coefficients(self, x, t, conductivity, index):
        h = 1.0 + 4.0 * t
        return h, conductivity, h * 0.5


def test_plug_in_coefficients_that_change_in_time_are_honoured():
    """The safe default: a plug-in's alpha and beta are re-evaluated every step unless it says they are constant."""
    ps = sphbc.geometry.line(0.0, 1.0, 0.05)
    assert GrowingConvection().time_dependent and GrowingConvection().time_dependent_data
    builtin = sphbc.Robin(h=lambda x, t: 1.0 + 4.0 * t + 0 * x[:, 0], T_inf=0.5)
    runs = [sphbc.solve(sphbc.HeatProblem(ps, initial=1.0, closure="lsq2",
                                          boundary={"xmin": sphbc.Neumann(q=0.0), "xmax": bc}), 0.5, dt=0.01).T[-1]
            for bc in (GrowingConvection(), builtin)]
    assert_allclose(runs[0], runs[1], rtol=1e-13)
    frozen = sphbc.solve(sphbc.HeatProblem(ps, initial=1.0, closure="lsq2", boundary={
        "xmin": sphbc.Neumann(q=0.0), "xmax": sphbc.Robin(h=1.0, T_inf=0.5)}), 0.5, dt=0.01).T[-1]
    assert np.abs(runs[0] - frozen).max() > 1e-2


def test_built_in_conditions_declare_what_is_constant():
    varying = lambda x, t: t + 0 * x[:, 0]          # noqa: E731
    assert not any(bc.time_dependent for bc in (sphbc.Dirichlet(value=varying), sphbc.Neumann(q=varying),
                                                sphbc.Robin(h=2.0, T_inf=varying)))
    assert sphbc.Robin(h=varying, T_inf=0.0).time_dependent
    assert not sphbc.Robin(h=2.0, T_inf=1.0).time_dependent_data and sphbc.Robin(h=2.0, T_inf=varying).time_dependent_data


def esmaili_weights(ps):
    """Per tag: the smallest closure weight over the interior values and the largest row sum."""
    pb = sphbc.HeatProblem(ps, initial=1.0, boundary={t: sphbc.Robin(h=1.0, T_inf=0.0) for t in ps.tag_names},
                           closure="esmaili")
    P = sphbc.assemble(pb).faces.rows(0.0)[0].tocsr()
    rows = {tag: np.unique(ps.face_particle[ps.face_tag == tag]) for tag in ps.tag_names}
    return {tag: (P[r].data.min(), np.asarray(P[r].sum(axis=1)).max()) for tag, r in rows.items()}


def test_esmaili_weights_are_convex_on_planar_and_convex_walls_only():
    """What its docstring says: non-negative weights summing below 1 (the rest goes to T_inf) on a disordered
    box and on a disc; slightly negative ones on the concave inner wall of an annulus."""
    for ps in (sphbc.geometry.box([0, 0], [1, 1], 0.05).perturbed(0.2, seed=1), sphbc.geometry.disc([0, 0], 1.0, 0.05)):
        for smallest, row_sum in esmaili_weights(ps).values():
            assert smallest >= 0 and row_sum < 1
    annulus = esmaili_weights(sphbc.geometry.annulus([0, 0], 0.1, 1.0, 0.05))
    assert -1e-4 < annulus["inner"][0] < -1e-5 and annulus["outer"][0] >= 0


def test_lsq2_takes_faces_that_share_one_normal():
    """Tags "xmin+ymin" with one normal (what a CSV particle file gives) state the same constraint twice;
    lsq2 counts it once and stays exact for quadratics that satisfy it (it refused such corners before)."""
    box = sphbc.geometry.box([0, 0], [1, 1], 0.1).perturbed(0.2, seed=4)
    ps = sphbc.ParticleSet(box.x, box.volume, boundary=box.is_boundary, normals=box.normal,
                           tags=np.array(list(box.tag), dtype=object), dx=box.dx)
    corner = int(np.flatnonzero((ps.x == 0).all(axis=1))[0])
    assert len(ps.faces_of(corner)[0]) == 2 and np.ptp(ps.faces_of(corner)[1], axis=0).max() == 0
    field = lambda x: 1 + x[:, 0] ** 2 - 2 * x[:, 0] * x[:, 1] + 0.5 * x[:, 1]   # noqa: E731
    gradient = np.stack([2 * ps.x[:, 0] - 2 * ps.x[:, 1], -2 * ps.x[:, 0] + 0.5], axis=1)
    h, k = 3.0, 1.5
    T_inf = field(ps.x) + k * np.einsum("nd,nd->n", gradient, ps.normal) / h
    pb = sphbc.HeatProblem(ps, conductivity=k, closure="lsq2",
                           boundary={t: sphbc.Robin(h=h, T_inf=T_inf) for t in ps.tag_names})
    system = sphbc.assemble(pb)
    T = field(ps.x)
    assert_allclose(system.expand(T[system.interior], 0.0), T, atol=1e-10)


def test_interface_messages_give_positions():
    """An interface pair without its face row is refused with the particle's position; so are three materials meeting
    at a point (two interface pairs on one particle) under the closures, which take one interface each."""
    from sphbc import geometry as G
    a, b = G.box([0, 0], [1, 1], 0.25, material="a"), G.box([1, 0], [2, 1], 0.25, material="b")
    joined = G.bodies(a, b)
    i, j = joined.interface_pairs[0]
    keep = (joined.face_particle != i) | (joined.face_tag != "a|b")
    with pytest.raises(ValueError, match=rf"interface particle {i} at \[1.0, {joined.x[i, 1]}\] needs a face row "
                                         r"tagged 'a\|b'"):
        sphbc.ParticleSet(joined.x, joined.volume, joined.is_boundary, dx=joined.dx, material=joined.material,
                          faces=(joined.face_particle[keep], joined.face_tag[keep], joined.face_normal[keep]),
                          interface_pairs=joined.interface_pairs)
    three = G.bodies(a, b, G.box([0, 1], [2, 2], 0.25, material="c"))
    with pytest.raises(ValueError, match=r"three or more materials meet at \[1.0, 1.0\]: .*needs "
                                         r"laplacian='voronoi'"):
        sphbc.assemble(sphbc.HeatProblem(three, boundary=dict.fromkeys(three.tag_names, sphbc.Dirichlet(0.0))))


def test_a_condition_shows_itself_as_it_would_be_made():
    """Error messages name conditions by their repr: the constructor's arguments, plain numbers (no numpy reprs, no
    internal attributes)."""
    assert repr(sphbc.Robin(h=2.0, T_inf=0.0)) == "Robin(h=2.0, T_inf=0.0)"
    assert repr(sphbc.Robin(h=np.ones(2), T_inf=1.0, closure="esmaili")) == \
        "Robin(h=[1.0, 1.0], T_inf=1.0, closure='esmaili')"
    assert repr(sphbc.ContactResistance(1e-3)) == "ContactResistance(R=0.001)"
