"""Fourth order: the consistent4 Laplacian and the lsq4 closure (HeatProblem(order=4)), against closed forms."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

import sphbc
from sphbc import analytic, operators
from sphbc.polynomials import exponents


def box(dim, n, eps=0.0):
    ps = sphbc.geometry.line(0.0, 1.0, 1.0 / n) if dim == 1 else sphbc.geometry.box([0.0] * dim, [1.0] * dim, 1.0 / n)
    return ps.perturbed(eps, seed=1) if eps else ps


def random_quartic(dim, rng):
    """A random polynomial of degree 4, its gradient and its Laplacian, as functions of x (N, dim)."""
    terms = [(e, rng.normal()) for e in exponents(dim, 4)]

    def derivative(e, a):
        return tuple(p - (b == a) for b, p in enumerate(e)), e[a]

    def value(x, poly):
        return sum(c * np.prod([x[:, a] ** p for a, p in enumerate(e)], axis=0) for e, c in poly)

    grad = [[(derivative(e, a)[0], c * derivative(e, a)[1]) for e, c in terms if e[a]] for a in range(dim)]
    second = [[(derivative(e, a)[0], c * derivative(e, a)[1]) for e, c in grad[a] if e[a]] for a in range(dim)]
    return (lambda x: value(x, terms), lambda x: np.stack([value(x, g) for g in grad], axis=1),
            lambda x: sum(value(x, s) for s in second))


@pytest.mark.parametrize("eps", [0.0, 0.2])
@pytest.mark.parametrize("dim,n", [(1, 20), (2, 12), (3, 6)])
def test_consistent4_is_exact_for_quartics(dim, n, eps):
    """Every interior row (the rows the solver uses; next to walls their supports are truncated), with a
    linear conductivity."""
    ps = box(dim, n, eps)
    rng = np.random.default_rng(dim)
    T, grad, lap = random_quartic(dim, rng)
    g = rng.normal(size=dim)
    k = 2.0 + 0.3 * ps.x @ g
    kernel = sphbc.get("kernel", "cubic_spline", dim=dim)
    pairs = operators.pairs(ps.x, ps.volume, 1.75 * ps.dx, kernel, conductivity=k, rows=ps.interior)
    ours = sphbc.get("laplacian", "consistent4").assemble(pairs) @ T(ps.x)
    exact = (k * lap(ps.x) + grad(ps.x) @ (0.3 * g))[ps.interior]
    assert_allclose(ours, exact, rtol=0, atol=1e-9 * np.abs(exact).max())


def robin_quartic(ps, rng):
    """A problem with Robin data that a random quartic satisfies on every face (each face its own normal)."""
    T, grad, _ = random_quartic(ps.dim, rng)
    h, k = 2.0, 1.5
    boundary = {}
    for tag in ps.tag_names:
        rows = np.flatnonzero(ps.face_tag == tag)
        p, normal = ps.face_particle[rows], ps.face_normal[rows]
        T_inf = np.zeros(ps.n)
        T_inf[p] = T(ps.x[p]) + k * np.einsum("nd,nd->n", grad(ps.x[p]), normal) / h
        boundary[tag] = sphbc.Robin(h=h, T_inf=T_inf)
    return sphbc.HeatProblem(ps, conductivity=k, boundary=boundary, order=4), T(ps.x)


@pytest.mark.parametrize("make", [lambda: box(1, 20, 0.2), lambda: box(2, 12), lambda: box(2, 12, 0.2),
                                  lambda: sphbc.geometry.disc([0.0, 0.0], 1.0, 0.1).perturbed(0.2, seed=2)],
                         ids=["slab", "square", "square-disordered", "disc-disordered"])
def test_lsq4_gives_the_exact_wall_values_of_quartics(make):
    """Corners take both face conditions; the closure is exact for quartics that satisfy them."""
    pb, T = robin_quartic(make(), np.random.default_rng(5))
    system = sphbc.assemble(pb)
    assert_allclose(system.expand(T[system.interior], 0.0), T, rtol=0, atol=1e-8 * np.abs(T).max())


def order(errors):
    return np.log2(errors[0] / errors[-1]) / (len(errors) - 1)


def robin_box_error(dim, n, eps=0.0):
    ps = box(dim, n, eps)
    pb = sphbc.HeatProblem(ps, initial=1.0, order=4, boundary={t: sphbc.Robin(h=2.0, T_inf=0.0) for t in ps.tag_names})
    T = sphbc.solve(pb, 0.1, integrator="exponential").T[-1]
    if dim == 1:      # half-width 0.5, h = 2: Bi = 1 on the half slab
        return np.abs(T - analytic.slab_robin(np.abs(ps.x[:, 0] - 0.5), 0.1, L=0.5, Bi=1.0)).max()
    return np.abs(T - analytic.box_robin(ps.x, 0.1, [0.0] * dim, [1.0] * dim, h=2.0)).max()


@pytest.mark.parametrize("eps", [0.0, 0.2])
def test_fourth_order_on_the_slab_and_the_square(eps):
    slab = [robin_box_error(1, n, eps) for n in (10, 20, 40)]
    square = [robin_box_error(2, n, eps) for n in (10, 20)]
    assert order(slab) > 3.6 and order(square) > 3.6, (slab, square)
    assert square[-1] < 5e-5                         # METHOD.md section 9 prototype: 4.54e-5 / 4.62e-5 at n = 20


@pytest.mark.slow
def test_fourth_order_on_the_cube_and_the_disc():
    cube = [robin_box_error(3, n) for n in (8, 12)]
    assert np.log(cube[0] / cube[1]) / np.log(1.5) > 3.6, cube
    disc = []
    for dx in (0.1, 0.05, 0.025):
        ps = sphbc.geometry.disc([0.0, 0.0], 1.0, dx).perturbed(0.2, seed=1)
        pb = sphbc.HeatProblem(ps, initial=1.0, order=4, boundary={"outer": sphbc.Robin(h=1.0, T_inf=0.0)})
        T = sphbc.solve(pb, 0.1, integrator="exponential").T[-1]
        disc.append(np.abs(T - analytic.disc_robin(np.linalg.norm(ps.x, axis=1), 0.1, Bi=1.0)).max())
    assert order(disc) > 3.6, disc


@pytest.mark.parametrize("make", [lambda: box(2, 10), lambda: box(2, 10, 0.2), lambda: box(3, 6, 0.2),
                                  lambda: sphbc.geometry.disc([0.0, 0.0], 1.0, 0.1).perturbed(0.2, seed=3)],
                         ids=["square", "square-disordered", "cube-disordered", "disc-disordered"])
def test_no_growing_mode(make):
    """Every eigenvalue of the semi-discrete operator has a negative real part (the slowest physical decay
    rate of these cases is about -3.4 to -5.9)."""
    ps = make()
    pb = sphbc.HeatProblem(ps, order=4, boundary={t: sphbc.Robin(h=2.0, T_inf=0.0) for t in ps.tag_names})
    assert np.linalg.eigvals(sphbc.assemble(pb).matrix(0.0).toarray()).real.max() < -1.0


def test_order_selects_the_defaults_and_explicit_arguments_win():
    ps = box(2, 10)
    bc = {t: sphbc.Robin(h=2.0, T_inf=0.0) for t in ps.tag_names}
    four = sphbc.Discretisation(order=4)
    assert (four.laplacian.name, four.closure, four.hdx) == ("consistent4", "lsq4", 1.75)
    two = sphbc.HeatProblem(ps, boundary=bc).discretisation
    assert (two.laplacian.name, two.closure, two.hdx) == ("consistent", "lsq2", 1.2)
    mixed = sphbc.HeatProblem(ps, boundary=bc, order=4, hdx=2.0, closure="lsq2").discretisation
    assert (mixed.laplacian.name, mixed.closure, mixed.hdx) == ("consistent4", "lsq2", 2.0)
    for made in (lambda: sphbc.HeatProblem(ps, boundary=bc, order=3), lambda: sphbc.Discretisation(order=3)):
        with pytest.raises(ValueError, match="order=3 is not available; use 2 or 4"):
            made()
    with pytest.raises(ValueError, match="consistent4 Laplacian: the degree-4 fit of particle .* increase hdx"):
        sphbc.assemble(sphbc.HeatProblem(ps, boundary=bc, laplacian="consistent4", hdx=0.8))


def test_the_defaults_of_order_2_are_second_order():
    """The README's Robin slab (insulated at 0, Bi = 1 at 1, T = 1 at t = 0) with the defaults, exact in time:
    the observed order is 2 (the paper's esmaili closure, the old default, gives 1)."""
    errors = []
    for n in (20, 40):
        ps = sphbc.geometry.line(0.0, 1.0, 1.0 / n)
        pb = sphbc.HeatProblem(ps, initial=1.0, boundary={"xmin": sphbc.Neumann(0.0),
                                                          "xmax": sphbc.Robin(h=1.0, T_inf=0.0)})
        T = sphbc.solve(pb, 0.1, "exponential").T[-1]
        errors.append(np.abs(T - sphbc.analytic.slab_robin(ps.x[:, 0], 0.1, Bi=1.0)).max())
    assert np.log2(errors[0] / errors[1]) > 1.8, errors
