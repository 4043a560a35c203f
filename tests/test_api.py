"""The public API contract (shared API.md): every name works as written there."""
import numpy as np

import sphbc


def test_api_contract():
    assert "cubic_spline" in sphbc.available("kernel")
    k2 = sphbc.get("kernel", "cubic_spline", dim=2)
    assert isinstance(k2, sphbc.Kernel)
    assert callable(sphbc.register("kernel"))
    k = sphbc.get("kernel", "wendland_c2", dim=3)
    r = np.array([0.0, 0.5, 1.9])
    xij = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 1.9, 0.0]])
    assert k.radius_scale == 2.0 and k.W(r, 1.0).shape == (3,) and k.grad_W(xij, r, 1.0).shape == (3, 3)

    x = np.random.default_rng(0).random((50, 2))
    indptr, indices = sphbc.find_neighbours(x, 0.2)
    assert len(indptr) == 51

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

    problem = sphbc.HeatProblem(
        ps, conductivity=1.0, density=1.0, heat_capacity=1.0, initial=1.0, source=None,
        boundary={"xmin": sphbc.Neumann(q=0.0), "xmax": sphbc.Robin(h=1.0, T_inf=0.0),
                  "ymin": sphbc.Dirichlet(value=0.0), "ymax": sphbc.Robin(h=1.0, T_inf=0.0, closure="lsq2")},
        kernel="cubic_spline", hdx=1.2, laplacian="consistent", closure="esmaili")
    res = sphbc.solve(problem, t_end=0.1, integrator="backward_euler", dt=None, output_times=None)
    assert res.times.shape == (1,) and res.T.shape == (1, ps.n) and res.particles is ps
    assert np.isfinite(res.T[-1]).all()
    steady = sphbc.solve_steady(problem)
    assert steady.T[-1].shape == (ps.n,)
    lap = sphbc.laplacian(ps, ps.x[:, 0] ** 2, kind="consistent", kernel="cubic_spline", hdx=1.2)
    np.testing.assert_allclose(lap, 2.0, atol=1e-9)
    theta = sphbc.analytic.slab_robin(np.linspace(0, 1, 5), 0.1, L=1.0, alpha=1.0, Bi=1.0, n_terms=200)
    assert theta.shape == (5,)
