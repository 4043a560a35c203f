"""Heat flux, heat rates, face areas and stored heat against closed forms (sphbc.heat_flow)."""
import numpy as np
import pytest
from numpy.polynomial.legendre import leggauss

import sphbc
from sphbc.geometry import csg
from sphbc.heat_flow import HeatMeter, balance
from manufactured import Field


def face_sums(ps):
    return {tag: ps.face_area[ps.face_tag == tag].sum() for tag in ps.tag_names}


@pytest.mark.parametrize("ps, exact", [
    (sphbc.geometry.line(0.0, 1.0, 0.1), {"xmin": 1.0, "xmax": 1.0}),
    (sphbc.geometry.box([0, 0], [1, 2], 0.1), {"xmin": 2, "xmax": 2, "ymin": 1, "ymax": 1}),
    (sphbc.geometry.box([0, 0, 0], [1, 2, 3], 0.25),
     {"xmin": 6, "xmax": 6, "ymin": 3, "ymax": 3, "zmin": 2, "zmax": 2}),
    (sphbc.geometry.disc([0, 0], 1.0, 0.1), {"outer": 2 * np.pi}),
    (sphbc.geometry.annulus([0, 0], 0.5, 1.0, 0.1), {"inner": np.pi, "outer": 2 * np.pi}),
    (sphbc.geometry.ball([0, 0, 0], 1.0, 0.25), {"outer": 4 * np.pi}),
], ids=["line", "box2", "box3", "disc", "annulus", "ball"])
def test_generators_give_exact_face_areas(ps, exact):
    assert face_sums(ps) == pytest.approx(exact, rel=1e-13)


def test_shapes_share_their_faces_by_voronoi_cells():
    """Straight faces to round-off; curved ones to second order; no face row without area."""
    pytest.importorskip("shapely")
    ps = sphbc.geometry.polygon([[0, 0], [2, 0], [2, 1], [0, 1]], 0.1, tags=[["s", "e", "n", "w"]])
    assert face_sums(ps) == pytest.approx({"s": 2, "e": 1, "n": 2, "w": 1}, rel=1e-13)
    errors = []
    for dx in (0.1, 0.05):
        plate = (csg.Disc([0, 0], 1.0, tag="rim") - csg.Disc([0.3, 0], 0.3, tag="hole")).particles(dx)
        sums = face_sums(plate)
        errors.append(max(abs(sums["rim"] / (2 * np.pi) - 1), abs(sums["hole"] / (0.6 * np.pi) - 1)))
        assert plate.face_area.min() > 0
    assert errors[1] < 1e-4 and errors[1] < 0.3 * errors[0]


def test_mesh_faces_sum_to_the_triangle_areas():
    pytest.importorskip("trimesh")
    pytest.importorskip("manifold3d")
    part = csg.Box([0, 0, 0], [1.0, 0.6, 0.4]) - csg.Box([0.5, -1, -1], [2, 0.3, 2], tag="notch")
    ps = part.particles(0.1)
    sums = face_sums(ps)
    # the notch's two walls, and the L-shaped prism's whole surface (the CSG mesh holds float32 vertices)
    assert sums["notch"] == pytest.approx(0.5 * 0.4 + 0.3 * 0.4, rel=1e-6)
    assert sum(sums.values()) == pytest.approx(2 * (1.0 * 0.6 - 0.5 * 0.3) + 0.4 * (1.0 + 0.6 + 0.5 + 0.3 + 0.5 + 0.3),
                                               rel=1e-6)


def test_user_sets_get_lattice_areas_and_scale_with_the_unit():
    box = sphbc.geometry.box([0, 0], [1, 1], 0.1)
    mine = sphbc.ParticleSet(box.x, box.volume, box.is_boundary, faces=box.faces[:3])     # no areas given
    assert np.allclose(mine.face_area, box.face_area, rtol=1e-13)
    big = sphbc.ParticleSet(box.x * 1e3, box.volume * 1e6, box.is_boundary, faces=box.faces[:3])
    assert np.allclose(big.face_area, 1e3 * box.face_area, rtol=1e-13)
    with pytest.raises(ValueError, match="face areas must be positive"):
        sphbc.ParticleSet(box.x, box.volume, box.is_boundary, faces=box.faces[:3] + (-box.face_area,))


@pytest.mark.parametrize("ps", [sphbc.geometry.box([0, 0], [1.0, 0.8], 0.1).perturbed(0.2, seed=3),
                                sphbc.geometry.disc([0.1, 0.2], 1.0, 0.1),
                                sphbc.geometry.box([0, 0, 0], [1, 1, 1], 0.2).perturbed(0.2, seed=1)],
                         ids=["disordered box", "disc", "box3"])
def test_heat_flux_and_dirichlet_rates_are_exact_for_quadratics(ps):
    """-k grad T at every particle (boundary particles too), and the Dirichlet faces' heat rates
    against the exact boundary integral (the face shares of a lattice make it exact for linear fluxes)."""
    field = Field("quadratic", ps.dim)
    k = 2.5
    pb = sphbc.HeatProblem(ps, conductivity=k, source=-k * field.laplacian(ps.x[:1])[0],
                           boundary={t: sphbc.Dirichlet(lambda x, t: field.T(x)) for t in ps.tag_names})
    steady = sphbc.solve_steady(pb)
    assert np.abs(steady.T[-1] - field.T(ps.x)).max() < 1e-11
    flux = steady.heat_flux()[0]
    assert np.abs(flux + k * field.grad(ps.x)).max() < 1e-10 * k * np.abs(field.grad(ps.x)).max()
    if ps.dim == 2 and "xmin" in ps.tag_names:
        # xmin (x = 0, n = -x): q = k dT/dx, linear in y: exact on the trapezoidal shares
        y = ps.x[ps.face_particle[ps.face_tag == "xmin"], 1]
        dTdx = lambda y: field.grad(np.stack([np.zeros_like(y), y], axis=1))[:, 0]
        g, w = leggauss(4)
        exact = k * np.sum(w * 0.4 * dTdx(0.4 * (g + 1)))
        assert steady.heat_rate("xmin")[0] == pytest.approx(exact, rel=1e-12)
        assert y.min() == 0 and y.max() == 0.8
    total = sum(steady.heat_rate(tag)[0] for tag in ps.tag_names)
    released = -k * field.laplacian(ps.x[:1])[0] * ps.volume.sum()
    assert total == pytest.approx(released, rel=1e-2)           # the divergence theorem, to the areas' accuracy


@pytest.mark.parametrize("ps", [sphbc.geometry.box([0, 0], [1.0, 0.5], 0.05),
                                sphbc.geometry.disc([0, 0], 0.5, 0.05)], ids=["box", "disc"])
def test_constant_flux_heat_rate_is_qA_and_the_stored_heat_grows_by_it(ps):
    q = -3.0                                              # heat enters
    tag = ps.tag_names[0]
    boundary = {t: sphbc.Neumann(q if t == tag else 0.0) for t in ps.tag_names}
    pb = sphbc.HeatProblem(ps, conductivity=1.5, density=2.0, heat_capacity=0.5, initial=1.0, closure="lsq2",
                           boundary=boundary)
    times = np.linspace(0, 0.05, 6)
    res = sphbc.solve(pb, 0.05, "crank_nicolson", dt=1e-3, output_times=times)
    area = {"box": 0.5, "disc": np.pi}["box" if tag == "xmax" else "disc"]
    assert np.allclose(res.heat_rate(tag), q * area, rtol=1e-13, atol=0)
    injected = -q * area * times
    stored = res.energy() - res.energy()[0]
    assert np.abs(stored - injected).max() < 2e-3 * injected[-1]


def robin_square_loss(t, h=2.0):
    """-dE/dt of the Robin square (T0 = 1, T_inf = 0): the boundary integral of h T by Gauss quadrature."""
    g, w = leggauss(40)
    s = 0.5 * (g + 1)
    edge = sphbc.analytic.box_robin(np.stack([np.zeros_like(s), s], axis=1), t, [0, 0], [1, 1], h=h)
    return 4 * h * 0.5 * np.sum(w * edge)


def test_robin_square_heat_rate_matches_the_analytic_energy_loss():
    ps = sphbc.geometry.box([0, 0], [1, 1], 1 / 40)
    pb = sphbc.HeatProblem(ps, initial=1.0, closure="lsq2",
                           boundary={t: sphbc.Robin(h=2.0, T_inf=0.0) for t in ps.tag_names})
    times = [0.02, 0.05, 0.1]
    res = sphbc.solve(pb, 0.1, "bdf2", dt=5e-4, output_times=times)
    total = sum(res.heat_rate(tag) for tag in ps.tag_names)
    exact = np.array([robin_square_loss(t) for t in times])
    assert np.abs(total / exact - 1).max() < 0.01
    with pytest.raises(ValueError, match="no boundary tag or interface .left."):
        res.heat_rate("left")


def test_the_energy_balance_closes_as_dx_shrinks():
    """Stored change against the heat through the faces and the source, the rates integrated in time."""
    imbalance = []
    for dx in (0.1, 0.05, 0.025):
        ps = sphbc.geometry.disc([0, 0], 1.0, dx)
        pb = sphbc.HeatProblem(ps, initial=lambda x: 1 + x[:, 0], source=lambda x, t: 1 + x[:, 1] ** 2,
                               boundary={"outer": sphbc.Robin(h=3.0, T_inf=0.5)}, closure="lsq2")
        times = np.linspace(0, 0.1, 101)
        res = sphbc.solve(pb, 0.1, "crank_nicolson", dt=1e-3, output_times=times)
        meter = HeatMeter(pb, pb.discretisation)
        b = balance(times, res.energy(), [{"outer": r} for r in res.heat_rate("outer")],
                    [meter.source_rate(T, t) for t, T in zip(times, res.T)])
        assert b["out"]["outer"] > 0 and b["source"] > 0
        imbalance.append(b["imbalance_percent"])
    assert imbalance[2] < imbalance[1] < imbalance[0] and imbalance[2] < 0.5


def test_order_four_heat_flux_is_exact_for_quartics():
    """With order=4 the gradient is the degree-4 least-squares fit's: a quartic's flux at every particle."""
    ps = sphbc.geometry.box([0, 0], [1, 1], 0.05).perturbed(0.2, seed=2)
    T = lambda x, t=0.0: x[:, 0] ** 4 + x[:, 0] * x[:, 1] ** 3 + x[:, 1] ** 2
    grad = np.stack([4 * ps.x[:, 0] ** 3 + ps.x[:, 1] ** 3, 3 * ps.x[:, 0] * ps.x[:, 1] ** 2 + 2 * ps.x[:, 1]], axis=1)
    pb = sphbc.HeatProblem(ps, order=4, boundary={t: sphbc.Dirichlet(T) for t in ps.tag_names})
    flux = HeatMeter(pb, pb.discretisation).heat_flux(T(ps.x), 0.0)
    assert np.abs(flux + grad).max() < 1e-7 * np.abs(grad).max()
