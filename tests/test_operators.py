import warnings

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import sparse

import sphbc
from sphbc import operators


def layout(dim, dx, eps=0.2, seed=1):
    return sphbc.geometry.box([0.0] * dim, [1.0] * dim, dx).perturbed(eps, seed=seed)


def random_quadratic(dim, seed):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(dim, dim))
    A = A + A.T
    b, c = rng.normal(size=dim), rng.normal()
    return (lambda x: 0.5 * np.einsum("ni,ij,nj->n", x, A, x) + x @ b + c), np.trace(A)


@pytest.mark.parametrize("eps", [0.0, 0.2])
@pytest.mark.parametrize("dim,dx", [(1, 0.02), (2, 0.05), (3, 0.125)])
def test_consistent_exact_for_quadratics(dim, dx, eps):
    """Exact to round-off at every particle, boundary particles and their neighbours included."""
    ps = layout(dim, dx, eps)
    for seed in range(3):
        f, lap = random_quadratic(dim, seed)
        scale = np.abs(f(ps.x)).max() / dx**2
        assert_allclose(sphbc.laplacian(ps, f(ps.x)), lap, atol=1e-11 * scale)


@pytest.mark.parametrize("dim,dx", [(1, 0.02), (2, 0.05), (3, 0.125)])
def test_consistent_variable_conductivity(dim, dx):
    """div(k grad T) exact for quadratic T and linear k."""
    ps = layout(dim, dx)
    rng = np.random.default_rng(7)
    f, lap = random_quadratic(dim, 3)
    g = rng.normal(size=dim)
    k = 2.0 + 0.5 * ps.x @ g
    # exact: k lap T + grad k . grad T (central differences are exact for a quadratic)
    grad = np.stack([(f(ps.x + 1e-3 * e) - f(ps.x - 1e-3 * e)) / 2e-3 for e in np.eye(dim)], axis=1)
    exact = k * lap + 0.5 * grad @ g
    assert_allclose(sphbc.laplacian(ps, f(ps.x), conductivity=k), exact, atol=1e-6 * np.abs(exact).max())


@pytest.mark.parametrize("graded", [False, True], ids=["one_h", "h_ij"])
@pytest.mark.parametrize("kind", ["consistent", "brookshaw", "fatehi_manzari"])
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_matrix_free_and_assembled_match_the_numpy_reference(kind, dim, graded):
    """Both compiled paths against the independent O(N^2) numpy sums below (variable k, 20 % disorder), with one
    smoothing length and with h growing 2x across the box (the pair values h_ij)."""
    ps = layout(dim, {1: 0.02, 2: 0.05, 3: 0.125}[dim])
    kernel = sphbc.get("kernel", "wendland_c2", dim=dim)
    rng = np.random.default_rng(0)
    k = rng.uniform(0.5, 2.0, ps.n)
    T = rng.normal(size=ps.n)
    h = 1.3 * ps.dx * (1 + ps.x[:, 0] if graded else np.ones(ps.n))
    pairs = operators.pairs(ps.x, ps.volume, h, kernel, conductivity=k)
    op = sphbc.get("laplacian", kind)
    L = op.assemble(pairs)
    ref = REFERENCES[kind](ps.x, ps.volume, k, h, kernel, T)
    scale = np.abs(ref).max()
    assert_allclose(op.apply(pairs, T), ref, rtol=0, atol=1e-11 * scale)
    assert_allclose(L @ T, ref, rtol=0, atol=1e-11 * scale)
    assert_allclose(L.sum(axis=1), 0, atol=1e-13 * np.abs(L).max() * 30)   # constants are in the null space


class AssembledOnly(operators.Laplacian):
    """A plug-in with no matrix-free loop: ``apply`` falls back to ``assemble(pairs) @ T``."""
    name = "assembled_only"

    def assemble(self, pairs):
        return operators.Consistent().assemble(pairs)


@pytest.mark.parametrize("op", [operators.Consistent(), operators.Brookshaw(), operators.FatehiManzari(),
                                AssembledOnly()], ids=lambda op: op.name)
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_blocks_match_whole_lists(op, dim):
    """Block by block (several blocks, a short last one) equals one pass over all neighbour lists and the
    numpy reference."""
    ps = layout(dim, {1: 0.002, 2: 0.04, 3: 0.1}[dim])
    kernel = sphbc.get("kernel", "quintic_spline", dim=dim)
    rng = np.random.default_rng(dim)
    k, T = rng.uniform(0.5, 2.0, ps.n), rng.normal(size=ps.n)
    h = np.full(ps.n, 1.2 * ps.dx)
    whole = op.apply(operators.pairs(ps.x, ps.volume, h, kernel, conductivity=k), T)
    blocks = operators.apply_in_blocks(op, ps.x, ps.volume, h, kernel, T, conductivity=k, block=97)
    assert ps.n > 3 * 97 and ps.n % 97
    assert_allclose(blocks, whole, rtol=0, atol=1e-13 * np.abs(whole).max())
    reference = REFERENCES["consistent" if op.name == "assembled_only" else op.name]
    assert_allclose(blocks, reference(ps.x, ps.volume, k, h, kernel, T), rtol=0, atol=1e-11 * np.abs(whole).max())
    with pytest.raises(ValueError, match="block must be a positive"):
        operators.apply_in_blocks(op, ps.x, ps.volume, 1.2 * ps.dx, kernel, T, block=0)


def brookshaw_brute_force(x, V, k, h, kernel, T):
    """Independent O(N^2) numpy sum of the Brookshaw / Cleary-Monaghan formula."""
    xij = x[:, None, :] - x[None, :, :]
    r = np.linalg.norm(xij, axis=-1)
    hij = 0.5 * (h[:, None] + h[None, :])
    inside = (r > 0) & (r < kernel.radius_scale * np.maximum(h[:, None], h[None, :]))
    dwdr = np.where(inside, kernel.dW_dr(r, hij), 0.0)
    x_dot_grad = r * dwdr
    kbar = 4 * k[:, None] * k[None, :] / (k[:, None] + k[None, :])
    terms = V[None, :] * kbar * (T[:, None] - T[None, :]) * x_dot_grad / (r**2 + 0.01 * hij**2)
    return terms.sum(axis=1)


def neighbourhoods(x, h, kernel):
    """For each particle i: (j, dx = x_j - x_i, r, F = dW/dr(r, h_ij) / r) over all j != i within the support of
    either (the pair smoothing length h_ij = (h_i + h_j) / 2)."""
    for i in range(len(x)):
        dx = x - x[i]
        r = np.linalg.norm(dx, axis=1)
        j = np.flatnonzero((r > 0) & (r < kernel.radius_scale * np.maximum(h[i], h)))
        yield i, j, dx[j], r[j], kernel.dW_dr(r[j], 0.5 * (h[i] + h[j])) / r[j]


def consistent_brute_force(x, V, k, h, kernel, T):
    """Independent numpy form of METHOD.md section 4: per particle A m = sum_j psi_j (T_j - T_i),
    psi = V F [dx; dx_c dx_d (c <= d)], A = sum_j psi phi^T, phi = (dx, dx_c dx_d with 1/2 on the diagonal);
    div(k grad T) = k_i trace(Hessian) + grad k . grad T, both gradients from the same fit."""
    dim = x.shape[1]
    pairs = [(a, b) for a in range(dim) for b in range(a, dim)]
    out = np.empty(len(x))
    for i, j, dx, r, F in neighbourhoods(x, h, kernel):
        phi = np.hstack([dx, np.stack([dx[:, a] * dx[:, b] * (0.5 if a == b else 1.0) for a, b in pairs], 1)])
        psi = (V[j] * F)[:, None] * np.hstack([dx, np.stack([dx[:, a] * dx[:, b] for a, b in pairs], 1)])
        fit = np.linalg.solve(psi.T @ phi, psi.T)           # moments = fit @ (values_j - value_i)
        m_T, m_k = fit @ (T[j] - T[i]), fit @ (k[j] - k[i])
        hessian_trace = sum(m_T[dim + q] for q, (a, b) in enumerate(pairs) if a == b)
        out[i] = k[i] * hessian_trace + m_k[:dim] @ m_T[:dim]
    return out


def fatehi_manzari_brute_force(x, V, k, h, kernel, T):
    """Independent numpy form of Fatehi & Manzari (2011): corrected gradient
    g = [sum V F dx dx^T]^-1 sum V F dx (T_j - T_i), L_i = sum_j kappa_j (T_j - T_i - dx . g) with
    kappa_j = -2 V_j F_j u^T B u (u = dx / r) and the symmetric B fixed by: L exact for every quadratic
    whose corrected gradient is exact; div(k grad T) = k_i L_i + g_k . g_T."""
    dim = x.shape[1]
    pairs = [(a, b) for a in range(dim) for b in range(a, dim)]
    out = np.empty(len(x))
    for i, j, dx, r, F in neighbourhoods(x, h, kernel):
        c = -V[j] * F
        mu = np.stack([dx[:, a] * dx[:, b] * (1.0 if a == b else 2.0) for a, b in pairs], 1)
        nu = mu / r[:, None] ** 2
        beta = np.linalg.solve((c[:, None] * mu).T @ nu, [1.0 if a == b else 0.0 for a, b in pairs])
        kappa = 2 * c * (nu @ beta)
        gradient = np.linalg.solve((c[:, None] * dx).T @ dx, (c[:, None] * dx).T)    # g = gradient @ (f_j - f_i)
        g_T, g_k = gradient @ (T[j] - T[i]), gradient @ (k[j] - k[i])
        out[i] = k[i] * kappa @ (T[j] - T[i] - dx @ g_T) + g_k @ g_T
    return out


REFERENCES = {"brookshaw": brookshaw_brute_force, "consistent": consistent_brute_force,
              "fatehi_manzari": fatehi_manzari_brute_force}


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_brookshaw_matches_brute_force(dim):
    ps = layout(dim, {1: 0.02, 2: 0.08, 3: 0.2}[dim])
    rng = np.random.default_rng(dim)
    k, T = rng.uniform(0.5, 3, ps.n), rng.normal(size=ps.n)
    kernel = sphbc.get("kernel", "cubic_spline", dim=dim)
    h = np.full(ps.n, 1.2 * ps.dx)
    pairs = operators.pairs(ps.x, ps.volume, h, kernel, conductivity=k)
    ours = sphbc.get("laplacian", "brookshaw").apply(pairs, T)
    ref = brookshaw_brute_force(ps.x, ps.volume, k, h, kernel, T)
    assert_allclose(ours, ref, rtol=0, atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize("graded", [False, True], ids=["one_h", "h_ij"])
def test_brookshaw_is_conservative(graded):
    """sum_i V_i L_i = 0 for every T: V_i w_ij = V_j w_ji, with one h and with the pair values h_ij."""
    ps = layout(2, 0.05)
    kernel = sphbc.get("kernel", "cubic_spline", dim=2)
    k = np.random.default_rng(0).uniform(1, 10, ps.n)
    h = 1.2 * ps.dx * (1 + 2 * ps.x[:, 1] ** 2 if graded else np.ones(ps.n))
    L = sphbc.get("laplacian", "brookshaw").assemble(operators.pairs(ps.x, ps.volume, h, kernel, conductivity=k))
    assert_allclose(ps.volume @ L, 0, atol=1e-12 * np.abs(L).max())
    weighted = sparse.diags_array(ps.volume) @ L
    assert_allclose((weighted - weighted.T).toarray(), 0, atol=1e-12 * np.abs(weighted).max())


def interior_error(kind, n, eps, hdx=1.2):
    """Max relative error of Lap(sin(pi x) sin(pi y)) at particles at least 3 h from the walls."""
    ps = sphbc.geometry.box([0, 0], [1, 1], 1 / n).perturbed(eps, seed=2)
    T = np.sin(np.pi * ps.x[:, 0]) * np.sin(np.pi * ps.x[:, 1])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # brookshaw warns about truncated supports; only far rows are checked
        lap = sphbc.laplacian(ps, T, kind=kind, hdx=hdx)
    far = np.all((ps.x > 3 * hdx / n) & (ps.x < 1 - 3 * hdx / n), axis=1) & (np.abs(T) > 0.3)
    return np.max(np.abs(lap[far] / (-2 * np.pi**2 * T[far]) - 1))


def test_brookshaw_floor_and_consistent_convergence():
    """Documents the brookshaw error floor (~2 % at hdx = 1.2 on a lattice) that does not shrink with dx,
    and its growth like 1/dx with 20 % disorder, while the consistent operator converges: second order on
    the lattice, about first order (odd moments no longer cancel) with disorder."""
    brook = [interior_error("brookshaw", n, 0.0) for n in (20, 40, 80)]
    assert all(0.015 < e < 0.03 for e in brook)
    assert brook[-1] > 0.7 * brook[0]
    brook_disordered = [interior_error("brookshaw", n, 0.2) for n in (20, 40, 80)]
    assert brook_disordered[-1] > 4 * brook_disordered[0] > 4
    consistent = [interior_error("consistent", n, 0.0) for n in (20, 40, 80)]
    assert consistent[0] / consistent[-1] > 12 and consistent[-1] < 0.05 * brook[-1]
    disordered = [interior_error("consistent", n, 0.2) for n in (20, 40, 80)]
    assert disordered[-1] < 0.5 * disordered[0] and disordered[-1] < 0.01 * brook_disordered[-1]


def test_rows_subset_with_halo():
    """Rows of a local set evaluated with read-only halo particles equal the rows of the whole set."""
    ps = layout(2, 0.05)
    kernel = sphbc.get("kernel", "cubic_spline", dim=2)
    T = np.random.default_rng(5).normal(size=ps.n)
    full = operators.pairs(ps.x, ps.volume, 1.2 * ps.dx, kernel)
    local = np.flatnonzero(ps.x[:, 0] < 0.5)
    part = operators.pairs(ps.x, ps.volume, 1.2 * ps.dx, kernel, rows=local)
    for kind in ("consistent", "brookshaw", "fatehi_manzari"):
        op = sphbc.get("laplacian", kind)
        assert_allclose(op.apply(part, T), op.apply(full, T)[local], rtol=1e-13, atol=1e-10)
        assert op.assemble(part).shape == (len(local), ps.n)


def test_threads_identical():
    ps = layout(2, 0.02)
    T = np.random.default_rng(0).normal(size=ps.n)
    for kind in ("consistent", "brookshaw", "fatehi_manzari"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            a = sphbc.laplacian(ps, T, kind=kind, n_threads=1)
            b = sphbc.laplacian(ps, T, kind=kind, n_threads=2)
        assert np.array_equal(a, b)


def test_singular_moment_matrix_is_reported():
    x = np.stack([np.linspace(0, 1, 30), np.zeros(30)], axis=1)    # collinear particles in 2D
    ps = sphbc.ParticleSet(x, 1.0 / 30, dx=1.0 / 29)
    with pytest.raises(ValueError, match="singular.*increase hdx"):
        sphbc.laplacian(ps, np.zeros(30))


def test_bad_field():
    ps = layout(1, 0.1)
    with pytest.raises(ValueError, match="T must be a finite array"):
        sphbc.laplacian(ps, np.full(ps.n, np.nan))
    with pytest.raises(ValueError, match="T must be a finite array"):
        sphbc.laplacian(ps, np.zeros(3))
    with pytest.raises(ValueError, match="hdx"):
        sphbc.laplacian(ps, np.zeros(ps.n), hdx=0)
    with pytest.raises(ValueError, match="unknown laplacian"):
        sphbc.laplacian(ps, np.zeros(ps.n), kind="nope")


def test_fatehi_manzari_is_exact_for_quadratics_only_on_full_lattice_supports():
    """What its docstring and the README claim: round-off far from walls on a lattice; O(1) errors at and
    next to walls; about 20 % inside with 20 % disorder."""
    dx = 0.05
    for eps, far_error in ((0.0, 1e-10), (0.2, 0.4)):
        ps = layout(2, dx, eps)
        x = ps.x
        lap = sphbc.laplacian(ps, x[:, 0] ** 2 + 3 * x[:, 0] * x[:, 1] - 0.5 * x[:, 1] ** 2, kind="fatehi_manzari")
        far = np.minimum(x, 1 - x).min(axis=1) > 2.4 * dx * (1 + eps) + 1e-9
        assert np.abs(lap[far] - 1).max() < far_error
        if eps:
            assert np.abs(lap[far] - 1).max() > 0.05
        assert np.abs(lap[ps.is_boundary] - 1).max() > 1.0 and np.abs(lap[~far & ~ps.is_boundary] - 1).max() > 0.1
