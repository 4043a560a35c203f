import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import integrate

import sphbc
from sphbc import operators, registry

BUILT_IN = ["cubic_spline", "quintic_spline", "wendland_c2", "wendland_c4"]
DIMS = [1, 2, 3]


def radial_integral(kernel, f, h=1.0):
    """Integral over R^d of f(r) for a radial function, by adaptive quadrature over the kernel joints."""
    d = kernel.dim
    surface = {1: 2.0, 2: 2 * math.pi, 3: 4 * math.pi}[d]
    R = kernel.radius_scale * h
    points = [p * h for p in (1.0, 2.0, 3.0) if p * h < R]
    value, _ = integrate.quad(lambda r: surface * r ** (d - 1) * f(r), 0, R, points=points, epsabs=1e-14,
                              epsrel=1e-13, limit=200)
    return value


@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("name", BUILT_IN)
def test_normalised(name, dim):
    k = sphbc.get("kernel", name, dim=dim)
    for h in (0.3, 1.0):
        assert abs(radial_integral(k, lambda r: float(k.W(r, h)), h) - 1) < 1e-10


@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("name", BUILT_IN)
def test_gradient_integrates_to_zero(name, dim):
    """Integral of grad W = 0 and of x (x) grad W = -I: exact radial quadrature and a shifted lattice sum."""
    k = sphbc.get("kernel", name, dim=dim)
    assert abs(radial_integral(k, lambda r: float(r * k.dW_dr(r, 1.0)) / dim) + 1) < 1e-10
    h, dx = 1.0, 0.05 if dim < 3 else 0.1
    g = np.arange(-k.radius_scale, k.radius_scale + dx / 2, dx) + 0.013
    x = np.stack(np.meshgrid(*[g] * dim, indexing="ij"), -1).reshape(-1, dim)
    r = np.linalg.norm(x, axis=1)
    gw = k.grad_W(x, r, h) * dx**dim
    assert np.abs(gw.sum(axis=0)).max() < 1e-5 * np.abs(gw).sum()
    # and the first moment: integral of x (x) grad W = -I
    moment = np.einsum("pa,pb->ab", x, gw)
    assert_allclose(moment, -np.eye(dim), atol=2e-3)


@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("name", BUILT_IN)
def test_compact_support_and_continuity(name, dim):
    k = sphbc.get("kernel", name, dim=dim)
    R = k.radius_scale
    q = np.linspace(R, R + 2, 50)
    assert np.all(k.w(q) == 0) and np.all(k.dw_dq(q) == 0)
    eps = 1e-9
    for joint in np.arange(1.0, R + 0.5):
        for f in (k.w, k.dw_dq):
            scale = np.abs(f(np.linspace(0, R, 101))).max()
            assert abs(f(joint - eps) - f(joint + eps)) < 1e-7 * scale
    # dw_dq is the derivative of w
    q = np.linspace(0.01, R - 0.01, 301)
    numeric = (k.w(q + 1e-6) - k.w(q - 1e-6)) / 2e-6
    assert_allclose(k.dw_dq(q), numeric, atol=1e-6)
    assert k.dw_dq(0.0) == 0


@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("name", BUILT_IN)
def test_c_path_matches_numpy(name, dim):
    k = sphbc.get("kernel", name, dim=dim)
    q = np.linspace(0, k.radius_scale + 0.5, 1001)
    assert_allclose(k.c_kernel.w_array(q), k.w(q), rtol=0, atol=1e-14 * abs(k.w(0.0)))
    assert_allclose(k.c_kernel.dw_dq_array(q), k.dw_dq(q), rtol=0, atol=1e-14 * np.abs(k.dw_dq(q)).max())


def test_every_registered_kernel_has_its_normalisations():
    for name in sphbc.available("kernel"):
        cls = registry.lookup("kernel", name)
        for dim in cls.sigma:
            k = cls(dim=dim)
            assert abs(radial_integral(k, lambda r: float(k.W(r, 1.0))) - 1) < 1e-8


def test_bad_dim():
    with pytest.raises(ValueError, match="dim=4"):
        sphbc.get("kernel", "cubic_spline", dim=4)


def test_pure_python_kernel_works_everywhere(fake_plugin):
    """A kernel with only numpy w/dw_dq goes through the slower path, with a warning, and gives the same answer."""
    ps = sphbc.geometry.box([0, 0], [1, 1], 0.1).perturbed(0.1, seed=3)
    T = ps.x[:, 0] ** 2 + ps.x[:, 0] * ps.x[:, 1]
    with pytest.warns(UserWarning, match="no C fast path"):
        lap = sphbc.laplacian(ps, T, kernel="fake_gaussian", hdx=1.0)
    assert_allclose(lap, 2.0, atol=1e-9)


def test_a_kernel_needs_its_dimension():
    """No default dim: a kernel made without one would be normalised for 1D whatever the particles are."""
    with pytest.raises(ValueError, match=r"needs the dimension .* pass dim=1, 2 or 3"):
        sphbc.get("kernel", "cubic_spline")
    with pytest.raises(ValueError, match="pass dim=1, 2 or 3"):
        sphbc.kernels.WendlandC2()


@pytest.mark.parametrize("made_for", [1, 2])
def test_a_kernel_of_another_dimension_is_refused_by_the_problem_and_the_operator(made_for):
    ps = sphbc.geometry.box([0, 0, 0], [1, 1, 1], 0.25)
    kernel = sphbc.get("kernel", "cubic_spline", dim=made_for)
    with pytest.raises(ValueError, match=f"made for {made_for}D, but the particles are 3D; make it with dim=3"):
        sphbc.HeatProblem(ps, kernel=kernel, boundary={t: sphbc.Neumann(q=0.0) for t in ps.tag_names})
    with pytest.raises(ValueError, match=f"made for {made_for}D, but the particles are 3D"):
        sphbc.laplacian(ps, ps.x[:, 0], kernel=kernel)


def test_a_kernel_of_the_particles_dimension_is_used_as_given():
    """The instance is the one the problem keeps, and it gives the exact Laplacian of a quadratic (6 in 3D)."""
    ps = sphbc.geometry.box([0, 0, 0], [1, 1, 1], 0.1).perturbed(0.2, seed=1)
    kernel = sphbc.get("kernel", "wendland_c2", dim=3)
    insulated = {t: sphbc.Neumann(q=0.0) for t in ps.tag_names}
    assert sphbc.HeatProblem(ps, kernel=kernel, boundary=insulated).discretisation.kernel is kernel
    inside = ~ps.is_boundary
    lap = sphbc.laplacian(ps, (ps.x ** 2).sum(axis=1), kernel=kernel, hdx=1.3)
    assert_allclose(lap[inside], 6.0, atol=1e-8)


def test_the_pair_sums_refuse_a_kernel_of_another_dimension():
    x = np.random.default_rng(0).random((20, 3))
    with pytest.raises(ValueError, match="made for 2D, but the particles are 3D"):
        operators.pairs(x, np.full(20, 1e-3), np.full(20, 0.3), sphbc.get("kernel", "cubic_spline", dim=2))
