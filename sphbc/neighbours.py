"""Neighbour search: validation in Python, the cell list in ``_core._cells``."""
import numpy as np

from ._core import _cells
from .messages import plain
from .parallel import resolve_threads


def as_positions(x, name="x"):
    """``x`` as a C-contiguous float64 (N, d) array, d in 1..3, finite; else ValueError."""
    arr = np.asarray(x)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[1] not in (1, 2, 3):
        raise ValueError(f"{name} must have shape (N, d) with d in 1..3; got shape {np.shape(x)}")
    if not np.issubdtype(arr.dtype, np.number) or np.iscomplexobj(arr):
        raise ValueError(f"{name} must hold real numbers; got dtype {arr.dtype}")
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    with np.errstate(over="ignore", invalid="ignore"):
        total = np.sum(arr)
    if not np.isfinite(total) and not np.isfinite(arr).all():   # a finite sum: every entry is finite
        bad = int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])
        raise ValueError(f"{name} has non-finite coordinates (first at row {bad}); remove or fix those particles")
    return arr


def as_radius(radius, n, name="radius"):
    """A per-particle (n,) positive finite float64 radius from a scalar or an array."""
    r = np.asarray(radius, dtype=np.float64)
    if r.ndim == 0:
        r = np.full(n, float(r))
    if r.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have shape ({n},); got shape {np.shape(radius)}")
    if n and not (np.isfinite(r).all() and r.min() > 0):
        raise ValueError(f"{name} must be positive and finite; got min {plain(r.min())}")
    return np.ascontiguousarray(r)


def find_neighbours(x, radius, n_threads=None):
    """Every j != i with |x_i - x_j| < max(radius_i, radius_j), as CSR.

    Parameters
    ----------
    x : (N, d) array of float, d in 1..3
    radius : float or (N,) array
        Per-particle search radius (support of the kernel); a pair is kept if it lies within the
        support of either particle (symmetric for variable smoothing length).
    n_threads : int, optional

    Returns
    -------
    indptr : (N+1,) int64
    indices : (nnz,) int32
        Neighbours of i are ``indices[indptr[i]:indptr[i+1]]`` (order within a row unspecified).
    """
    x = as_positions(x)
    r = as_radius(radius, 1 if np.ndim(radius) == 0 else len(x))     # one radius for all is not repeated
    check_size(x)
    return _cells.neighbour_lists(x, r, x, r, None, resolve_threads(n_threads))


def query_neighbours(xq, rq, x, rx, self_index=None, n_threads=None):
    """CSR rows for query points xq against points x: |xq_i - x_j| < max(rq_i, rx_j), j != self_index[i].

    Inputs must already be validated (``as_positions``, ``as_radius``).
    """
    check_size(x)
    if xq.shape[1] != x.shape[1]:
        raise ValueError(f"query points have dimension {xq.shape[1]} but particles {x.shape[1]}")
    if self_index is None:
        self_index = np.full(len(xq), -1)
    return _cells.neighbour_lists(xq, rq, x, rx, np.ascontiguousarray(self_index, dtype=np.int64),
                                  resolve_threads(n_threads))


def check_size(x):
    """The 4-byte neighbour indices hold at most 2**31 - 1 particles."""
    if len(x) >= 2**31:
        raise ValueError(f"at most 2**31 - 1 particles are supported; got {len(x)}")


def within_group(indptr, owner, indices, group):
    """Neighbour rows cut to the neighbours j of their owner's group, group[j] == group[owner[row]] (a body of
    several materials is discretised material by material): (the new indptr, the mask of kept entries)."""
    row = np.repeat(np.arange(len(indptr) - 1), np.diff(indptr))
    keep = group[owner[row]] == group[indices]
    counts = np.bincount(row[keep], minlength=len(indptr) - 1)
    return np.concatenate([[0], np.cumsum(counts)]).astype(np.int64), keep
