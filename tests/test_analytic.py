import numpy as np
import pytest
from numpy.testing import assert_allclose

from sphbc import analytic


def test_slab_check_values():
    lam = analytic.slab_eigenvalues(1.0, 3)
    assert_allclose(lam[0], 0.86033, atol=5e-6)
    assert_allclose(analytic.slab_coefficients(lam)[0], 1.1191, atol=5e-5)
    assert_allclose(analytic.slab_eigenvalues(10.0, 1)[0], 1.42887, atol=5e-6)
    lam = analytic.slab_eigenvalues(3.7, 50)
    assert_allclose(lam * np.tan(lam), 3.7, rtol=1e-10)
    assert np.all((lam > np.arange(50) * np.pi) & (lam < np.arange(50) * np.pi + np.pi / 2))


def test_disc_check_values():
    lam = analytic.disc_eigenvalues(1.0, 3)
    assert_allclose(lam[0], 1.25578, atol=5e-6)
    from scipy import special
    c1 = 2 / lam[0] * special.j1(lam[0]) / (special.j0(lam[0]) ** 2 + special.j1(lam[0]) ** 2)
    assert_allclose(c1, 1.2071, atol=5e-5)
    lam = analytic.disc_eigenvalues(2.5, 40)
    assert_allclose(lam * special.j1(lam), 2.5 * special.j0(lam), atol=1e-10)


def test_initial_condition_is_reproduced():
    x = np.linspace(0, 0.95, 20)
    assert_allclose(analytic.slab_robin(x, 0.0, Bi=1.0, n_terms=4000), 1.0, atol=2e-3)
    assert_allclose(analytic.disc_robin(x, 1e-4, Bi=1.0, n_terms=400), 1.0, atol=1e-3)
    assert_allclose(analytic.slab_dirichlet(x[1:] + 0.02, 1e-6, n_terms=4000), 1.0, atol=3e-3)


def test_large_biot_tends_to_dirichlet():
    x = np.linspace(0, 1, 11)
    dirichlet = analytic.slab_dirichlet(x + 1.0, 0.05, L=2.0)    # symmetric slab of width 2 about x = 0
    assert_allclose(analytic.slab_robin(x, 0.05, Bi=np.inf), dirichlet, atol=1e-12)
    assert_allclose(analytic.slab_robin(x, 0.05, Bi=1e6), dirichlet, atol=1e-5)
    assert_allclose(analytic.slab_robin(x, 0.05, Bi=0.0), 1.0)


def test_flux_solution_satisfies_the_pde():
    x, t, h = np.linspace(0.05, 0.95, 7), 0.1, 1e-4
    T = lambda x, t: analytic.slab_flux(x, t, q=2.0, k=1.5, alpha=0.7, T0=1.0)   # noqa: E731
    dTdt = (T(x, t + h) - T(x, t - h)) / (2 * h)
    d2T = (T(x + h, t) - 2 * T(x, t) + T(x - h, t)) / h**2
    assert_allclose(dTdt, 0.7 * d2T, rtol=1e-4)
    # flux at the wall: -k dT/dx = q at x = L, 0 at x = 0
    assert_allclose(-1.5 * (T(1.0, t) - T(1.0 - h, t)) / h, 2.0, rtol=1e-3)
    assert abs((T(h, t) - T(0.0, t)) / h) < 1e-3


def test_insulated_square_and_box():
    x = np.random.default_rng(0).random((50, 2))
    assert_allclose(analytic.box_robin(x, 0.1, [0, 0], [1, 1], h=1e9),
                    analytic.box_dirichlet(x, 0.1, [0, 0], [1, 1]), atol=1e-6)
    assert_allclose(analytic.insulated_square(x[:, 0], x[:, 1], 0.0), np.cos(np.pi * x[:, 0]) * np.cos(np.pi * x[:, 1]))


def test_bad_biot():
    with pytest.raises(ValueError, match="Bi"):
        analytic.slab_eigenvalues(-1.0)
