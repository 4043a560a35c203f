"""The public API contract (shared API.md): every name works as written there, and gives the right answer
(closed forms, analytical solutions and brute-force numpy)."""
import numpy as np
import pytest

import sphbc
from sphbc import analytic


def wendland_c2_3d(r, h):
    """Wendland C2 in 3D (Dehnen & Aly 2012, support 2h): 21 / (16 pi h^3) (1 - q/2)^4 (2q + 1)."""
    q = r / h
    return 21 / (16 * np.pi * h**3) * np.clip(1 - q / 2, 0, None) ** 4 * (2 * q + 1)


def test_api_contract():
    assert "cubic_spline" in sphbc.available("kernel")
    k2 = sphbc.get("kernel", "cubic_spline", dim=2)
    assert isinstance(k2, sphbc.Kernel)
    assert callable(sphbc.register("kernel"))
    k = sphbc.get("kernel", "wendland_c2", dim=3)
    r = np.array([0.0, 0.5, 1.9])
    xij = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 1.9, 0.0]])
    assert k.radius_scale == 2.0 and k.W(r, 1.0).shape == (3,) and k.grad_W(xij, r, 1.0).shape == (3, 3)
    np.testing.assert_allclose(k.W(r, 0.8), wendland_c2_3d(r, 0.8), rtol=1e-14)
    dW_dr = (wendland_c2_3d(r + 1e-6, 1.0) - wendland_c2_3d(r - 1e-6, 1.0)) / 2e-6     # grad W = dW/dr x_ij / r
    expected = np.where(r > 0, dW_dr / np.where(r > 0, r, 1), 0)[:, None] * xij
    np.testing.assert_allclose(k.grad_W(xij, r, 1.0), expected, atol=1e-8)

    x = np.random.default_rng(0).random((50, 2))
    indptr, indices = sphbc.find_neighbours(x, 0.2)
    assert len(indptr) == 51
    distance = np.linalg.norm(x[:, None] - x[None], axis=-1)
    for i in range(50):                                   # all j != i closer than the radius, in any order
        assert sorted(indices[indptr[i]:indptr[i + 1]]) == [j for j in range(50) if j != i and distance[i, j] < 0.2]

    dx = 0.1
    for ps, tags in ((sphbc.geometry.line(0.0, 1.0, dx), {"xmin", "xmax"}),
                     (sphbc.geometry.box([0, 0], [1, 1], dx), {"xmin", "xmax", "ymin", "ymax"}),
                     (sphbc.geometry.box([0, 0, 0], [1, 1, 1], 0.25), {"xmin", "xmax", "ymin", "ymax", "zmin", "zmax"}),
                     (sphbc.geometry.disc([0, 0], 1.0, dx), {"outer"}),
                     (sphbc.geometry.annulus([0, 0], 0.5, 1.0, dx), {"inner", "outer"}),
                     (sphbc.geometry.ball([0, 0, 0], 1.0, 0.25), {"outer"})):
        assert set(ps.tag_names) == tags
    ball = ps
    ps = sphbc.ParticleSet(ps.x, ps.volume, boundary=ps.is_boundary, normals=ps.normal, tags=ps.tag, dx=ps.dx)
    assert np.array_equal(ps.x, ball.x) and np.array_equal(ps.volume, ball.volume) and ps.dx == ball.dx
    assert np.array_equal(ps.is_boundary, ball.is_boundary) and list(ps.tag) == list(ball.tag)
    np.testing.assert_allclose(ps.normal, ball.normal, atol=1e-15)
    lattice = sphbc.geometry.box([0, 0], [1, 1], dx)
    ps = lattice.perturbed(eps=0.2, seed=1)
    n = ps.n
    assert ps.x.shape == (n, 2) and ps.volume.shape == (n,) and ps.is_boundary.dtype == bool and ps.dx == dx
    assert ps.normal.shape == (n, 2) and ps.tag.shape == (n,) and set(ps.tag[ps.is_boundary]) >= {"xmin", "ymax"}
    moved = np.abs(ps.x - lattice.x).max(axis=1)
    assert moved[ps.is_boundary].max() == 0 and 0 < moved[~ps.is_boundary].max() <= 0.2 * dx

    # insulated at x = 0, Robin (Bi = 1) at x = 1, T = 0 at y = 0 and y = 1: the product of two slab solutions.
    # The per-condition lsq2 overrides decide the answer: with the esmaili closure the error is 0.058
    # (at a corner), with h = 2 instead of 1 it is 0.078; with the overrides it is 2.5e-3.
    conditions = {"xmin": sphbc.Neumann(q=0.0, closure="lsq2"), "xmax": sphbc.Robin(h=1.0, T_inf=0.0, closure="lsq2"),
                  "ymin": sphbc.Dirichlet(value=0.0), "ymax": sphbc.Dirichlet(value=0.0)}

    def problem(**changes):
        data = dict(conductivity=1.0, density=1.0, heat_capacity=1.0, initial=1.0, source=None, boundary=conditions,
                    kernel="cubic_spline", hdx=1.2, laplacian="consistent", closure="esmaili")
        return sphbc.HeatProblem(ps, **(data | changes))

    res = sphbc.solve(problem(), t_end=0.1, integrator="backward_euler", dt=None, output_times=None)
    assert res.times.shape == (1,) and res.T.shape == (1, ps.n) and res.particles is ps
    exact = analytic.slab_robin(ps.x[:, 0], 0.1, Bi=1.0) * analytic.slab_dirichlet(ps.x[:, 1], 0.1)
    assert np.abs(res.T[-1] - exact).max() < 6e-3
    # steady, with a source 2 and T_inf(x, t) = T on the Robin face: T = y (1 - y), exact for lsq2
    parabola = lambda x, t: x[:, 1] * (1 - x[:, 1])                                  # noqa: E731
    boundary = conditions | {"xmax": sphbc.Robin(h=1.0, T_inf=parabola, closure="lsq2")}
    steady = sphbc.solve_steady(problem(source=2.0, boundary=boundary))
    np.testing.assert_allclose(steady.T[-1], parabola(ps.x, 0.0), atol=1e-10)
    lap = sphbc.laplacian(ps, ps.x[:, 0] ** 2, kind="consistent", kernel="cubic_spline", hdx=1.2)
    np.testing.assert_allclose(lap, 2.0, atol=1e-9)
    x = np.linspace(0, 1, 5)
    theta = sphbc.analytic.slab_robin(x, 0.1, L=1.0, alpha=1.0, Bi=1.0, n_terms=200)
    assert theta.shape == (5,)
    # the series solves theta_t = theta_xx with theta_x(0) = 0 and -theta_x(1) = Bi theta(1) (differences)
    d = 1e-4
    theta_t = (analytic.slab_robin(x, 0.1 + d) - analytic.slab_robin(x, 0.1 - d)) / (2 * d)
    theta_xx = (analytic.slab_robin(x + d, 0.1) - 2 * theta + analytic.slab_robin(x - d, 0.1)) / d**2
    np.testing.assert_allclose(theta_t[1:-1], theta_xx[1:-1], atol=1e-5)
    assert analytic.slab_robin(d, 0.1) - analytic.slab_robin(-d, 0.1) == pytest.approx(0, abs=1e-12)
    slope = (analytic.slab_robin(1 + d, 0.1) - analytic.slab_robin(1 - d, 0.1)) / (2 * d)
    assert -slope == pytest.approx(theta[-1], rel=1e-6)
