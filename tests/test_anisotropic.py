"""Conductivity tensors: div(K grad T) and the co-normal conditions against closed forms."""
import numpy as np
import pytest

import sphbc
from sphbc import case as casefile

H = 2.0


def rotated(dim, ratio=10.0):
    """A symmetric positive definite tensor with principal conductivities 5 and 5 / ratio, rotated."""
    rng = np.random.default_rng(4)
    Q = np.linalg.qr(rng.normal(size=(dim, dim)))[0]
    return Q @ np.diag(np.geomspace(5.0, 5.0 / ratio, dim)) @ Q.T


class Quadratic:
    def __init__(self, dim):
        self.A = np.array([[1.0, -0.5, 0.2], [-0.5, 0.5, 0.1], [0.2, 0.1, -0.3]])[:dim, :dim]
        self.b = np.array([1.0, 2.0, -1.0])[:dim]

    def T(self, x, t=0.0):
        return 1 + x @ self.b + np.einsum("ni,ij,nj->n", x, self.A, x)

    def grad(self, x):
        return self.b + 2 * x @ self.A


def conormal_robin(ps, field, K_of, closure):
    """Dirichlet on the min faces, -K grad T . n = h (T - T_inf) on the max faces with T_inf from the field."""
    bc = {}
    for tag in ps.tag_names:
        if tag.endswith("min"):
            bc[tag] = sphbc.Dirichlet(field.T)
            continue
        n = ps.face_normal[np.flatnonzero(ps.face_tag == tag)[0]]
        flux = lambda x, n=n: np.einsum("ncd,nc,d->n", K_of(x), field.grad(x), n)
        bc[tag] = sphbc.Robin(h=H, T_inf=lambda x, t, flux=flux: field.T(x) + flux(x) / H, closure=closure)
    return bc


@pytest.mark.parametrize("dim, dx", [(2, 0.05), (3, 0.2)])
@pytest.mark.parametrize("varying", [False, True], ids=["constant", "linear in x"])
def test_rotated_tensor_is_exact_for_quadratics_with_conormal_robin(dim, dx, varying):
    """A rotated tensor (ratio 10), constant or linear in x, a quadratic field, Dirichlet and co-normal Robin,
    20 % disorder: the consistent operator and lsq2 are exact; so are the heat flux -K grad T and the rates."""
    ps = sphbc.geometry.box([0.0] * dim, [1.0] * dim, dx).perturbed(0.2, seed=1)
    field, K0 = Quadratic(dim), rotated(dim)
    slope = 0.3 * np.eye(dim)

    def K_of(x):
        return K0 + (x[:, :1, None] * slope if varying else 0.0) * np.ones((len(x), 1, 1))

    def source(x, t):
        # -div(K grad T) = -(K : 2A + (div K) . grad T), div K = sum_c d_c K_cd = slope[0] (from x_0)
        return -(np.einsum("ncd,cd->n", K_of(x), 2 * field.A) + (field.grad(x) @ slope[0] if varying else 0.0))

    pb = sphbc.HeatProblem(ps, conductivity=(lambda x: K_of(x)) if varying else K0, source=source, closure="lsq2",
                           boundary=conormal_robin(ps, field, K_of, "lsq2"))
    assert pb.anisotropic
    steady = sphbc.solve_steady(pb)
    scale = np.ptp(field.T(ps.x))
    assert np.abs(steady.T[-1] - field.T(ps.x)).max() < 1e-10 * scale
    flux = -np.einsum("ncd,nd->nc", K_of(ps.x), field.grad(ps.x))
    assert np.abs(steady.heat_flux()[0] - flux).max() < 1e-9 * np.abs(flux).max()
    released = ps.volume @ source(ps.x, 0.0)
    out = sum(steady.heat_rate(tag)[0] for tag in ps.tag_names)
    assert out == pytest.approx(released, rel=2e-2, abs=1e-9)


@pytest.mark.parametrize("closure, order", [("lsq2", 1.8), ("esmaili_corrected", 0.9)])
def test_conormal_closures_converge_at_their_order(closure, order):
    K, w = rotated(2), np.array([1.3, 0.7])

    class Smooth:
        T = staticmethod(lambda x, t=0.0: np.sin(x @ w))
        grad = staticmethod(lambda x: np.cos(x @ w)[:, None] * w)

    errors = []
    for dx in (0.05, 0.025):
        ps = sphbc.geometry.box([0, 0], [1, 1], dx)
        pb = sphbc.HeatProblem(ps, conductivity=K, source=lambda x, t: np.sin(x @ w) * (w @ K @ w), closure=closure,
                               boundary=conormal_robin(ps, Smooth, lambda x: np.broadcast_to(K, (len(x), 2, 2)),
                                                       closure))
        errors.append(np.abs(sphbc.solve_steady(pb).T[-1] - Smooth.T(ps.x)).max())
    assert np.log2(errors[0] / errors[1]) > order


def test_closures_that_cannot_follow_a_conormal_say_so():
    ps = sphbc.geometry.box([0, 0], [1, 1], 0.1)
    bc = {t: sphbc.Robin(h=1.0, T_inf=0.0) for t in ps.tag_names}
    with pytest.raises(ValueError, match="closure 'ghost' mirrors across the wall"):
        sphbc.solve_steady(sphbc.HeatProblem(ps, conductivity=rotated(2), boundary=bc, closure="ghost"))
    with pytest.warns(UserWarning, match="closure 'esmaili' takes the derivative along the co-normal"):
        sphbc.solve_steady(sphbc.HeatProblem(ps, conductivity=rotated(2), boundary=bc, closure="esmaili"))
    with pytest.raises(ValueError, match="'brookshaw' Laplacian takes a scalar conductivity"):
        with pytest.warns(UserWarning, match="brookshaw"):
            sphbc.solve_steady(sphbc.HeatProblem(ps, conductivity=rotated(2), boundary=bc, closure="lsq2",
                                                 laplacian="brookshaw"))


@pytest.mark.parametrize("K, message", [
    ([[1.0, 0.5], [0.4, 1.0]], "must be a finite symmetric tensor"),
    ([[1.0, 2.0], [2.0, 1.0]], "must be positive definite"),
    (np.ones((3, 2, 2)), "as tensors must have shape"),
    (lambda x, t, T: np.eye(2) * (1 + T[:, None, None]), "tensor that depends on the temperature"),
])
def test_bad_tensors_are_refused(K, message):
    ps = sphbc.geometry.box([0, 0], [1, 1], 0.25)
    with pytest.raises(ValueError, match=message):
        sphbc.HeatProblem(ps, conductivity=K, boundary={t: sphbc.Dirichlet(0.0) for t in ps.tag_names})


def test_case_files_take_a_tensor_as_a_nested_list():
    text = """
[geometry]
type = "box"
lower = [0.0, 0.0]
upper = [1.0, 1.0]
dx = 0.1
[material]
conductivity = [[2.0, 0.5], [0.5, 1.0]]
[boundary.xmin]
type = "dirichlet"
value = 0.0
[boundary.xmax]
type = "dirichlet"
value = 1.0
[boundary.ymin]
type = "neumann"
q = 0.0
[boundary.ymax]
type = "neumann"
q = 0.0
[time]
steady = true
"""
    problem = casefile.Case(casefile.read(text=text)).problem
    assert problem.anisotropic and np.allclose(problem.conductivity[0], [[2.0, 0.5], [0.5, 1.0]])
    with pytest.raises(casefile.CaseError, match="a list of 2 rows of 2 numbers"):
        casefile.Case(casefile.read(text=text.replace("[[2.0, 0.5], [0.5, 1.0]]", "[[2.0, 0.5]]")))
