"""Cell-list neighbour search (counting sort, 3^dim stencil), gathered per query point.

Each query writes only its own row, rows are concatenated in order, so the result is the same
for any number of threads. Inputs are validated by ``sphbc.neighbours``.
"""
import numpy as np

from cython.parallel cimport prange
from libc.math cimport floor
from libc.stdlib cimport free, malloc, realloc
from libc.string cimport memcpy

from ._typedefs cimport float64_t, index_t, offset_t

cdef enum:
    BLOCK = 2048   # query rows handled by one task


cdef struct Grid:
    int dim
    float64_t lo[3]
    float64_t inv_size
    offset_t n[3]


cdef inline offset_t cell_coord(Grid* g, float64_t v, int a) noexcept nogil:
    cdef offset_t c = <offset_t> floor((v - g.lo[a]) * g.inv_size)
    if c < 0:
        return 0
    if c >= g.n[a]:
        return g.n[a] - 1
    return c


cdef offset_t fill_block(
    Grid* g,
    const float64_t[:, ::1] xq, const float64_t[::1] rq, const offset_t[::1] self_index,  # IN
    const float64_t[:, ::1] xs, const float64_t[::1] rs, const index_t[::1] order,       # IN
    const offset_t[::1] cell_start,                                                        # IN
    offset_t i0, offset_t i1,                                                              # IN
    offset_t[::1] counts, index_t** out,                                                   # OUT
) noexcept nogil:
    """Neighbour rows i0..i1-1 into a fresh buffer ``*out``; returns the number of pairs, -1 if out of memory."""
    cdef offset_t cap = (i1 - i0) * 32 + 64
    cdef offset_t n = 0, start, i, k, k0, k1, c[3], lo[3], hi[3], cy, cz, base
    cdef float64_t r2, d, ri, rmax
    cdef index_t j
    cdef int a, dim = g.dim
    cdef index_t* buf = <index_t*> malloc(cap * sizeof(index_t))
    cdef index_t* grown
    if buf == NULL:
        return -1
    for i in range(i0, i1):
        start = n
        ri = rq[i]
        for a in range(3):
            lo[a] = 0
            hi[a] = 0
        for a in range(dim):
            c[a] = cell_coord(g, xq[i, a], a)
            lo[a] = c[a] - 1 if c[a] > 0 else 0
            hi[a] = c[a] + 1 if c[a] + 1 < g.n[a] else g.n[a] - 1
        for cz in range(lo[2], hi[2] + 1):
            for cy in range(lo[1], hi[1] + 1):
                base = (cz * g.n[1] + cy) * g.n[0]
                k0 = cell_start[base + lo[0]]
                k1 = cell_start[base + hi[0] + 1]
                for k in range(k0, k1):
                    r2 = 0.0
                    for a in range(dim):
                        d = xq[i, a] - xs[k, a]
                        r2 = r2 + d * d
                    rmax = ri if ri > rs[k] else rs[k]
                    if r2 >= rmax * rmax:
                        continue
                    j = order[k]
                    if j == self_index[i]:
                        continue
                    if n == cap:
                        cap = 2 * cap
                        grown = <index_t*> realloc(buf, cap * sizeof(index_t))
                        if grown == NULL:
                            free(buf)
                            return -1
                        buf = grown
                    buf[n] = j
                    n = n + 1
        counts[i] = n - start
    out[0] = buf
    return n


def neighbour_lists(const float64_t[:, ::1] xq, const float64_t[::1] rq, const offset_t[::1] self_index,
                    const float64_t[:, ::1] x, const float64_t[::1] rx, int n_threads):
    """CSR rows: for query i every j with |xq_i - x_j| < max(rq_i, rx_j) and j != self_index[i].

    Returns ``(indptr int64 (nq+1,), indices int32 (nnz,))``.
    """
    cdef offset_t nq = xq.shape[0], nx = x.shape[0]
    cdef int dim = x.shape[1], a
    cdef Grid g
    xa = np.asarray(x)
    lo = np.minimum(xa.min(axis=0), np.asarray(xq).min(axis=0)) if nq and nx else np.zeros(dim)
    hi = np.maximum(xa.max(axis=0), np.asarray(xq).max(axis=0)) if nq and nx else np.zeros(dim)
    size = max(float(np.max(rq, initial=0.0)), float(np.max(rx, initial=0.0)))
    extent = np.maximum(hi - lo, 0.0)
    counts_per_axis = np.floor(extent / size).astype(np.int64) + 1
    cap = 4 * (nx + nq) + 64
    if np.prod(counts_per_axis.astype(float)) > cap:   # sparse, spread-out input: coarser cells, same pairs
        size *= (np.prod(counts_per_axis.astype(float)) / cap) ** (1.0 / dim)
        counts_per_axis = np.floor(extent / size).astype(np.int64) + 1
    g.dim = dim
    g.inv_size = 1.0 / size
    for a in range(3):
        g.lo[a] = lo[a] if a < dim else 0.0
        g.n[a] = counts_per_axis[a] if a < dim else 1
    cdef offset_t n_cells = g.n[0] * g.n[1] * g.n[2]

    # counting sort of the points by cell
    cdef offset_t[::1] cell_of = np.empty(nx, dtype=np.int64)
    cdef offset_t[::1] cell_start = np.zeros(n_cells + 1, dtype=np.int64)
    cdef index_t[::1] order = np.empty(nx, dtype=np.int32)
    cdef offset_t i, k, cid
    with nogil:
        for i in range(nx):
            cid = 0
            for a in range(dim - 1, -1, -1):
                cid = cid * g.n[a] + cell_coord(&g, x[i, a], a)
            cell_of[i] = cid
            cell_start[cid + 1] += 1
        for k in range(n_cells):
            cell_start[k + 1] += cell_start[k]
    cdef offset_t[::1] slot = np.asarray(cell_start[:n_cells]).copy()
    xs_arr = np.empty((nx, dim))
    rs_arr = np.empty(nx)
    cdef float64_t[:, ::1] xs = xs_arr
    cdef float64_t[::1] rs = rs_arr
    with nogil:
        for i in range(nx):
            k = slot[cell_of[i]]
            slot[cell_of[i]] = k + 1
            order[k] = <index_t> i
            for a in range(dim):
                xs[k, a] = x[i, a]
            rs[k] = rx[i]

    # rows by blocks, each block in its own buffer
    cdef offset_t n_blocks = (nq + BLOCK - 1) // BLOCK, b
    cdef offset_t[::1] counts = np.zeros(nq, dtype=np.int64)
    cdef offset_t[::1] block_pairs = np.zeros(n_blocks, dtype=np.int64)
    cdef index_t[::1] ind_view
    cdef index_t** buffers = <index_t**> malloc((n_blocks + 1) * sizeof(index_t*))
    if buffers == NULL:
        raise MemoryError("neighbour search: cannot allocate block table")
    for b in range(n_blocks):
        buffers[b] = NULL
    for b in prange(n_blocks, nogil=True, schedule="dynamic", num_threads=n_threads):
        block_pairs[b] = fill_block(&g, xq, rq, self_index, xs, rs, order, cell_start,
                                    b * BLOCK, min((b + 1) * BLOCK, nq), counts, &buffers[b])
    try:
        if n_blocks and np.min(block_pairs) < 0:
            raise MemoryError("neighbour search ran out of memory; use a smaller radius")
        indptr = np.zeros(nq + 1, dtype=np.int64)
        np.cumsum(counts, out=indptr[1:])
        indices = np.empty(indptr[-1], dtype=np.int32)
        ind_view = indices
        offsets = indptr[::BLOCK]
        for b in range(n_blocks):
            if block_pairs[b]:
                memcpy(&ind_view[offsets[b]], buffers[b], block_pairs[b] * sizeof(index_t))
    finally:
        for b in range(n_blocks):
            free(buffers[b])
        free(buffers)
    return indptr, indices
