"""Property-based tests (hypothesis) over random particle sets, kernels and hdx.

``STATS`` counts the cases each property ran and keeps the largest heat-balance error seen, for
``benchmarks/reliability.py``. The default profile is derandomised so that CI is reproducible.
"""
import os
from collections import Counter

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import sphbc
from sphbc import operators
from test_operators import REFERENCES

STATS = Counter()
LARGEST = {"heat_balance": 0.0}
settings.register_profile("ci", max_examples=20, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
EXAMPLES = int(os.environ.get("SPHBC_PROPERTY_EXAMPLES", 0))    # > 0: that many random examples (report)
settings.register_profile("report", max_examples=max(EXAMPLES, 1), deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("report" if EXAMPLES else "ci")

CELLS = {1: (8, 40), 2: (5, 14), 3: (4, 6)}


@st.composite
def layouts(draw, dims=(1, 2, 3), shapes=("box", "disc", "ball"), max_eps=0.3):
    """(particles, kernel, hdx): a random box (any dim), disc (2D) or ball (3D), disorder up to max_eps."""
    dim = draw(st.sampled_from(dims))
    shape = draw(st.sampled_from([s for s in shapes if s == "box" or (s, dim) in (("disc", 2), ("ball", 3))]))
    n = draw(st.integers(*CELLS[dim]))
    if shape == "box":
        lower = np.array(draw(st.lists(st.floats(-1, 1), min_size=dim, max_size=dim)))
        size = np.array(draw(st.lists(st.floats(0.5, 2), min_size=dim, max_size=dim)))
        ps = sphbc.geometry.box(lower, lower + size, size.min() / n)
    elif shape == "disc":
        ps = sphbc.geometry.disc([0.0, 0.0], 1.0, 1.0 / n)
    else:
        ps = sphbc.geometry.ball([0.0, 0.0, 0.0], 1.0, 1.0 / n)
    eps = draw(st.floats(0.0, max_eps))
    if eps > 0:
        ps = ps.perturbed(eps, seed=draw(st.integers(0, 2**16)))
    kernel = sphbc.get("kernel", draw(st.sampled_from(sphbc.available("kernel")[:4])), dim=dim)
    hdx = draw(st.floats(1.2, 2.0) if kernel.radius_scale == 2 else st.floats(0.9, 1.4))
    return ps, kernel, hdx


def quadratic(dim, rng):
    A = rng.normal(size=(dim, dim))
    A = A + A.T
    b, c = rng.normal(size=dim), rng.normal()
    return (lambda x: 0.5 * np.einsum("ni,ij,nj->n", x, A, x) + x @ b + c), (lambda x: x @ A + b), np.trace(A)


@given(st.sampled_from([1, 2, 3]), st.integers(0, 3), st.floats(1.2, 2.0), st.floats(0.5, 2.0))
def test_kernel_moments_on_full_lattice_supports(dim, which, hdx, scale):
    """On full supports of a lattice (hdx >= 1.2, 0.9 for the quintic): sum_j V_j W_ij = 1 within 3 %,
    sum_j V_j grad W_ij = 0 and sum_j V_j (x_j - x_i) (x) grad_i W_ij = I within 5 % (the first moment
    that the gradient corrections restore exactly where supports are truncated or disordered; Wendland C2
    is 3.3 % off at hdx = 1.25 in 2D)."""
    STATS["kernel moments"] += 1
    kernel = sphbc.get("kernel", sphbc.available("kernel")[which], dim=dim)
    hdx = hdx if kernel.radius_scale == 2 else 0.75 * hdx
    n = {1: 50, 2: 20, 3: 10}[dim]
    ps = sphbc.geometry.box([0.0] * dim, [scale] * dim, scale / n)
    h = hdx * ps.dx
    R = kernel.radius_scale * h
    indptr, indices = sphbc.find_neighbours(ps.x, R)
    i = np.repeat(np.arange(ps.n), np.diff(indptr))
    xij = ps.x[i] - ps.x[indices]
    r = np.linalg.norm(xij, axis=1)
    V = ps.volume[indices]
    total = np.bincount(i, V * kernel.W(r, h), ps.n) + ps.volume * kernel.W(0.0, h)
    grad = kernel.grad_W(xij, r, h) * V[:, None]
    zeroth = np.zeros((ps.n, dim))
    np.add.at(zeroth, i, grad)
    first = np.zeros((ps.n, dim, dim))
    np.add.at(first, i, np.einsum("pa,pb->pab", -xij, grad))
    full = np.all((ps.x > R) & (ps.x < scale - R), axis=1)
    if full.any():
        assert np.abs(total[full] - 1).max() < 0.03
        assert np.abs(zeroth[full]).max() < 1e-9 / h
        assert np.abs(first[full] - np.eye(dim)).max() < 0.05


@given(layouts(), st.integers(0, 2**16))
def test_consistent_exact_for_random_quadratics(layout, seed):
    STATS["consistent exact for quadratics"] += 1
    ps, kernel, hdx = layout
    f, _, lap = quadratic(ps.dim, np.random.default_rng(seed))
    scale = np.abs(f(ps.x)).max() / (hdx * ps.dx) ** 2
    np.testing.assert_allclose(sphbc.laplacian(ps, f(ps.x), kernel=kernel, hdx=hdx), lap, atol=1e-10 * scale)


def robin_problem(ps, kernel, hdx, closure, field, gradient, rng):
    """A Robin problem on every tag whose ambient temperature makes ``field`` satisfy the condition.

    -k n.grad T = h (T - T_inf)  =>  T_inf = T + k n.grad T / h, per particle with the normal of its face
    on that tag (a corner gets each face's own normal).
    """
    k = rng.uniform(0.5, 2.0)
    conditions = {}
    for tag in ps.tag_names:
        rows = np.flatnonzero(ps.face_tag == tag)
        p, n = ps.face_particle[rows], ps.face_normal[rows]
        h = rng.uniform(0.1, 10.0)
        T_inf = np.zeros(ps.n)
        T_inf[p] = field(ps.x[p]) + k * np.einsum("nd,nd->n", gradient(ps.x[p]), n) / h
        conditions[tag] = sphbc.Robin(h=h, T_inf=T_inf)
    return sphbc.HeatProblem(ps, conductivity=k, boundary=conditions, kernel=kernel, hdx=hdx, closure=closure)


@pytest.mark.parametrize("closure,dims,degree", [("esmaili_corrected", (2, 3), 1), ("esmaili", (1,), 1),
                                                 ("mls1d", (1,), 1), ("ghost", (1,), 1), ("lsq2", (1, 2), 2)])
@given(data=st.data())
def test_closures_exact_where_consistent(closure, dims, degree, data):
    """Each closure returns the exact wall value of fields that satisfy the condition and that it is
    consistent for: linear for esmaili_corrected (any dim), the normal-based closures in 1D, quadratics
    for lsq2 in 1D and 2D."""
    STATS[f"closure {closure} exact"] += 1
    shapes = ("box",) if closure == "ghost" else ("box", "disc", "ball")
    ps, kernel, hdx = data.draw(layouts(dims=dims, shapes=shapes))
    rng = np.random.default_rng(data.draw(st.integers(0, 2**16)))
    if degree == 1:
        g, c = rng.normal(size=ps.dim), rng.normal()
        field, gradient = (lambda x: x @ g + c), (lambda x: np.broadcast_to(g, x.shape))
    else:
        field, gradient, _ = quadratic(ps.dim, rng)
    system = sphbc.assemble(robin_problem(ps, kernel, hdx, closure, field, gradient, rng))
    T = field(ps.x)
    np.testing.assert_allclose(system.expand(T[system.interior], 0.0), T, atol=1e-9 * (1 + np.abs(T).max()))


@given(layouts(), st.sampled_from(["consistent", "brookshaw", "fatehi_manzari"]), st.integers(0, 2**16))
def test_matrix_free_equals_assembled_and_threads_agree(layout, kind, seed):
    """Both compiled paths (they share the row code) against the independent O(N^2) numpy sums of
    test_operators.py, and 1 thread against 2."""
    STATS["matrix-free = assembled, 1 = 2 threads"] += 1
    ps, kernel, hdx = layout
    rng = np.random.default_rng(seed)
    T, k = rng.normal(size=ps.n), rng.uniform(0.5, 2, ps.n)
    op = sphbc.get("laplacian", kind)
    one = operators.pairs(ps.x, ps.volume, hdx * ps.dx, kernel, conductivity=k, n_threads=1)
    two = operators.pairs(ps.x, ps.volume, hdx * ps.dx, kernel, conductivity=k, n_threads=2)
    try:
        L = op.assemble(one)
    except ValueError as exc:        # fatehi_manzari's second-order tensor can be singular on small sets
        assert "singular" in str(exc)
        return
    free = op.apply(one, T)
    reference = REFERENCES[kind](ps.x, ps.volume, k, np.full(ps.n, hdx * ps.dx), kernel, T)
    np.testing.assert_allclose(free, reference, rtol=0, atol=1e-10 * np.abs(reference).max())
    np.testing.assert_allclose(L @ T, reference, rtol=0, atol=1e-10 * np.abs(reference).max())
    assert np.array_equal(free, op.apply(two, T))
    L2 = op.assemble(two)
    L.sort_indices(), L2.sort_indices()          # scipy may canonicalise L in place during the products above
    assert np.array_equal(L.indices, L2.indices) and np.array_equal(L.data, L2.data)


INTEGRATORS = ["backward_euler", "bdf2", "crank_nicolson", "exponential", "rk2", "ssp_rk3"]


@given(layouts(dims=(1, 2), shapes=("box", "disc"), max_eps=0.3), st.sampled_from(sphbc.available("closure")),
       st.sampled_from(INTEGRATORS), st.integers(0, 2**16))
def test_insulated_heat_balance(layout, closure, integrator, seed):
    """Insulated: the relative change of the total heat stays below 0.25 dx/L after a diffusion time of
    0.01 L^2/alpha: first order in dx as the Neumann/Robin tests establish; the worst constant seen over
    250 random layouts, kernels, hdx and closures was 0.12 (ghost; lsq2 0.023)."""
    ps, kernel, hdx = layout
    if closure == "ghost" and "outer" in ps.tag_names:
        return                                                   # ghost needs planar walls (tested elsewhere)
    STATS["insulated heat balance"] += 1
    rng = np.random.default_rng(seed)
    a, b = rng.normal(size=ps.dim), rng.normal(size=ps.dim)
    center, L = ps.x.mean(axis=0), np.ptp(ps.x, axis=0).max()
    pb = sphbc.HeatProblem(ps, initial=2.0 + np.sin((ps.x - center) @ a / L) + np.cos((ps.x - center) @ b / L),
                           boundary={t: sphbc.Neumann(0.0) for t in ps.tag_names}, kernel=kernel, hdx=hdx,
                           closure=closure)
    t_end = 0.01 * L**2
    dt = None if integrator in ("rk2", "ssp_rk3") else t_end / 20
    res = sphbc.solve(pb, t_end, integrator=integrator, dt=dt, output_times=[0.0, t_end])
    heat = res.T @ ps.volume
    drift = abs(heat[1] - heat[0]) / abs(heat[0])
    LARGEST["heat_balance"] = max(LARGEST["heat_balance"], drift)
    assert drift < 0.25 * ps.dx / L
