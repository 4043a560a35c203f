import warnings

import numpy as np
import pytest
from scipy.spatial import cKDTree

import sphbc
from sphbc._core import _cells


def brute(x, radius):
    r = np.broadcast_to(radius, (len(x),))
    d = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=-1)
    m = d < np.maximum(r[:, None], r[None, :])
    np.fill_diagonal(m, False)
    return [set(np.flatnonzero(row)) for row in m]


def as_sets(indptr, indices):
    return [set(indices[indptr[i]:indptr[i + 1]].tolist()) for i in range(len(indptr) - 1)]


def layouts():
    rng = np.random.default_rng(42)
    g = np.arange(12) * 0.1
    yield "random1d", rng.random((300, 1)), 0.03
    yield "random2d", rng.random((500, 2)), 0.08
    yield "random3d", rng.random((600, 3)), 0.15
    yield "lattice2d", np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2), 0.24
    yield "lattice3d", np.stack(np.meshgrid(g[:6], g[:6], g[:6], indexing="ij"), -1).reshape(-1, 3), 0.21
    clustered = np.concatenate([rng.normal(0, 0.01, (200, 2)), rng.normal(50, 0.01, (200, 2))])
    yield "clustered", clustered, 0.01
    yield "one", np.array([[0.5, 0.5]]), 1.0
    yield "one_cell", rng.random((100, 2)) * 1e-3, 1.0
    yield "collinear2d", np.stack([np.linspace(0, 1, 200), np.zeros(200)], 1), 0.02
    yield "coincident", np.repeat(rng.random((20, 3)), 3, axis=0), 0.1
    yield "variable_h", rng.random((400, 2)), rng.uniform(0.01, 0.15, 400)


@pytest.mark.parametrize("name,x,radius", list(layouts()), ids=[c[0] for c in layouts()])
def test_matches_brute_force(name, x, radius):
    indptr, indices = sphbc.find_neighbours(x, radius)
    assert indptr.dtype == np.int64 and indices.dtype == np.int32
    assert as_sets(indptr, indices) == brute(x, radius)
    assert len(indices) == len(np.unique(np.stack([np.repeat(np.arange(len(x)), np.diff(indptr)), indices]), axis=1)[0])


@pytest.mark.parametrize("name,x,radius", [c for c in layouts() if np.ndim(c[2]) == 0], ids=lambda v: v
                         if isinstance(v, str) else "")
def test_matches_ckdtree(name, x, radius):
    indptr, indices = sphbc.find_neighbours(x, radius)
    pairs = cKDTree(x).query_pairs(radius * (1 - 1e-12), output_type="ndarray")
    ours = {(i, j) for i, row in enumerate(as_sets(indptr, indices)) for j in row if i < j}
    assert ours == set(map(tuple, pairs.tolist()))


@pytest.mark.skipif(not _cells.HAVE_SIMD, reason="this CPU has no AVX2: only the scalar loop runs")
@pytest.mark.parametrize("name,x,radius", list(layouts()), ids=[c[0] for c in layouts()])
def test_simd_gather_matches_scalar_loop(name, x, radius):
    fast = sphbc.find_neighbours(x, radius)
    previous = _cells.use_simd(False)
    try:
        slow = sphbc.find_neighbours(x, radius)
    finally:
        _cells.use_simd(previous)
    assert np.array_equal(fast[0], slow[0]) and np.array_equal(fast[1], slow[1])


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_same_pairs_in_any_input_order(dim):
    """The cell layout follows the input order (row- or column-major lattice, shuffled): the pairs do not."""
    n = {1: 500, 2: 40, 3: 12}[dim]
    g = np.arange(n) / n
    lattice = np.stack(np.meshgrid(*[g] * dim, indexing="ij"), -1).reshape(-1, dim)
    radius = 2.4 / n
    expected = {(i, j) for i, j in cKDTree(lattice).query_pairs(radius * (1 - 1e-12))}
    for perm in (np.arange(len(lattice)), np.lexsort(lattice.T),
                 np.random.default_rng(dim).permutation(len(lattice))):
        indptr, indices = sphbc.find_neighbours(lattice[perm], radius)
        rows = perm[np.repeat(np.arange(len(perm)), np.diff(indptr))]
        got = {(min(a, b), max(a, b)) for a, b in zip(rows.tolist(), perm[indices].tolist())}
        assert got == expected and len(indices) == 2 * len(expected)


@pytest.mark.parametrize("n_threads", [1, 2])
def test_cell_list_blocks_match_one_query(n_threads):
    """Rows asked block by block (two thread chunks a block, the last block short) equal all rows at once."""
    x = np.random.default_rng(3).random((20000, 2))
    radius = np.full(len(x), 0.012)
    indptr, indices = sphbc.find_neighbours(x, radius, n_threads=n_threads)
    cells = _cells.CellList(x, radius, 0.012, x)
    for i0 in range(0, len(x), 8500):
        i1 = min(len(x), i0 + 8500)
        block_indptr, block_indices = cells.rows(x, radius, None, i0, i1, n_threads)
        assert np.array_equal(block_indptr, indptr[i0:i1 + 1] - indptr[i0])
        assert np.array_equal(block_indices, indices[indptr[i0]:indptr[i1]])
    with pytest.raises(ValueError, match="exceeds"):
        cells.rows(x, 2 * radius, None, 0, 10, n_threads)


def test_threads_identical():
    rng = np.random.default_rng(1)
    x = rng.random((30000, 2))
    one = sphbc.find_neighbours(x, 0.01, n_threads=1)
    two = sphbc.find_neighbours(x, 0.01, n_threads=2)
    assert np.array_equal(one[0], two[0]) and np.array_equal(one[1], two[1])


@pytest.mark.parametrize("x,radius,match", [
    (np.array([[0.0, np.nan]]), 0.1, "non-finite"),
    (np.zeros((3, 4)), 0.1, "shape"),
    (np.zeros((2, 2, 2)), 0.1, "shape"),
    (np.array([["a", "b"]]), 0.1, "real numbers"),
    (np.zeros((3, 2)), 0.0, "positive"),
    (np.zeros((3, 2)), -1.0, "positive"),
    (np.zeros((3, 2)), np.ones(2), "shape"),
    (np.zeros((3, 2)), np.inf, "positive and finite"),
])
def test_bad_input(x, radius, match):
    with pytest.raises(ValueError, match=match):
        sphbc.find_neighbours(x, radius)


def test_huge_but_finite_coordinates_are_accepted():
    x = np.array([[1e308, 0.0], [1e308, 0.5], [0.0, 1e308]])     # their sum overflows
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert as_sets(*sphbc.find_neighbours(x, 1.0)) == [{1}, {0}, set()]


def test_empty_and_far_apart():
    indptr, indices = sphbc.find_neighbours(np.zeros((0, 2)), 0.1)
    assert indptr.tolist() == [0] and len(indices) == 0
    x = np.array([[0.0, 0.0], [1e9, 1e9], [1e9, 1e9 + 0.5]])
    assert as_sets(*sphbc.find_neighbours(x, 1.0)) == [set(), {2}, {1}]
