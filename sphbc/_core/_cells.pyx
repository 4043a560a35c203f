"""Cell-list neighbour search (counting sort, 3^dim stencil), gathered per query point.

Each thread fills a contiguous range of query rows into its own buffer; the buffers are joined in
row order, so the result is the same for any number of threads. Inputs are validated by
``sphbc.neighbours``.
"""
import numpy as np

from cython.parallel cimport prange
from cython.view cimport array as cvarray
from libc.math cimport floor
from libc.stdlib cimport free, malloc, realloc
from libc.string cimport memcpy

from ._typedefs cimport float64_t, index_t, offset_t


cdef struct Grid:
    float64_t lo[3]
    float64_t inv_size
    offset_t n[3]


cdef inline offset_t cell_coord(Grid* g, float64_t v, int a) noexcept nogil:
    if g.n[a] == 1:
        return 0
    cdef offset_t c = <offset_t> floor((v - g.lo[a]) * g.inv_size)
    if c < 0:
        return 0
    if c >= g.n[a]:
        return g.n[a] - 1
    return c


cdef inline offset_t cell_id(Grid* g, const float64_t* p, int dim) noexcept nogil:
    cdef offset_t cid = 0
    cdef int a
    for a in range(dim - 1, -1, -1):
        cid = cid * g.n[a] + cell_coord(g, p[a], a)
    return cid


cdef offset_t fill_rows(
    Grid* g, int dim, const float64_t* xq, const float64_t* rq, const offset_t* self_index,  # IN  queries
    const float64_t* xs, const float64_t* rs, const index_t* order,                          # IN  points, cell order, 3 coords
    const offset_t* cell_start, bint uniform, offset_t i0, offset_t i1,                      # IN
    offset_t* counts, index_t** out,                                                         # OUT
) noexcept nogil:
    """Neighbour rows i0..i1-1 into a fresh buffer ``*out``; returns the number of pairs, -1 if out of memory."""
    cdef offset_t cap = (i1 - i0) * 16 + 64
    cdef offset_t n = 0, start, i, k, k0, k1, lo[3], hi[3], cy, cz, base, c, me
    cdef float64_t r2, dx, dy, dz, ri, rmax, q[3]
    cdef index_t j
    cdef int a
    cdef index_t* buf = <index_t*> malloc(cap * sizeof(index_t))
    cdef index_t* grown
    if buf == NULL:
        return -1
    for i in range(i0, i1):
        start = n
        ri = rq[i]
        me = self_index[i]
        q[1] = 0.0
        q[2] = 0.0
        for a in range(3):
            lo[a] = 0
            hi[a] = 0
        for a in range(dim):
            q[a] = xq[dim * i + a]
            c = cell_coord(g, q[a], a)
            lo[a] = c - 1 if c > 0 else 0
            hi[a] = c + 1 if c + 1 < g.n[a] else g.n[a] - 1
        for cz in range(lo[2], hi[2] + 1):
            for cy in range(lo[1], hi[1] + 1):
                base = (cz * g.n[1] + cy) * g.n[0]
                k0 = cell_start[base + lo[0]]
                k1 = cell_start[base + hi[0] + 1]
                if n + (k1 - k0) > cap:
                    while n + (k1 - k0) > cap:
                        cap = 2 * cap
                    grown = <index_t*> realloc(buf, cap * sizeof(index_t))
                    if grown == NULL:
                        free(buf)
                        return -1
                    buf = grown
                for k in range(k0, k1):     # branch-free: write always, keep if accepted
                    dx = q[0] - xs[3 * k]
                    dy = q[1] - xs[3 * k + 1]
                    dz = q[2] - xs[3 * k + 2]
                    r2 = dx * dx + dy * dy + dz * dz
                    rmax = ri
                    if not uniform:
                        rmax = rs[k] if rs[k] > ri else ri
                    j = order[k]
                    buf[n] = j
                    n = n + ((r2 < rmax * rmax) & (j != me))
        counts[i] = n - start
    out[0] = buf
    return n


cdef void scan(const float64_t[:, ::1] x, const float64_t[::1] r, float64_t* lo, float64_t* hi,  # IN, IN/OUT
               float64_t* rmax, bint* uniform, float64_t r0) noexcept nogil:                      # IN/OUT
    """Grow the bounding box and largest radius by the points x; clear ``uniform`` if a radius != r0."""
    cdef Py_ssize_t i
    cdef int a
    for i in range(x.shape[0]):
        for a in range(x.shape[1]):
            if x[i, a] < lo[a]:
                lo[a] = x[i, a]
            if x[i, a] > hi[a]:
                hi[a] = x[i, a]
        if r[i] > rmax[0]:
            rmax[0] = r[i]
        if r[i] != r0:
            uniform[0] = False


cdef Grid make_grid(const float64_t[:, ::1] xq, const float64_t[::1] rq,
                    const float64_t[:, ::1] x, const float64_t[::1] rx) except *:
    """Cells of size >= the largest radius over the joint bounding box (coarser if that is too many cells)."""
    cdef Grid g
    cdef int a, dim = x.shape[1]
    cdef float64_t lo[3]
    cdef float64_t hi[3]
    cdef float64_t size = 0.0
    cdef bint uniform = True
    for a in range(3):
        lo[a] = np.inf
        hi[a] = -np.inf
    with nogil:
        scan(x, rx, lo, hi, &size, &uniform, 0.0)
        scan(xq, rq, lo, hi, &size, &uniform, 0.0)
    extent = np.array([max(hi[a] - lo[a], 0.0) for a in range(dim)])
    if not np.isfinite(extent).all():
        raise ValueError("the particle coordinates span more than the float range; rescale them")
    cap = 4.0 * (x.shape[0] + xq.shape[0]) + 64
    while np.prod(np.floor(extent / size) + 1) > cap:   # sparse, spread-out input: coarser cells, same pairs
        size *= 2.0
    cells = np.floor(extent / size) + 1
    g.inv_size = 1.0 / size
    for a in range(3):
        g.lo[a] = lo[a] if a < dim else 0.0
        g.n[a] = <offset_t> cells[a] if a < dim else 1
    return g


def neighbour_lists(const float64_t[:, ::1] xq, const float64_t[::1] rq, const offset_t[::1] self_index,
                    const float64_t[:, ::1] x, const float64_t[::1] rx, int n_threads):
    """CSR rows: for query i every j with |xq_i - x_j| < max(rq_i, rx_j) and j != self_index[i].

    Returns ``(indptr int64 (nq+1,), indices int32 (nnz,))``.
    """
    cdef offset_t nq = xq.shape[0], nx = x.shape[0], i, k, cid, n_cells, b
    cdef int dim = x.shape[1], a
    if nq == 0 or nx == 0:
        return np.zeros(nq + 1, dtype=np.int64), np.zeros(0, dtype=np.int32)
    cdef Grid g = make_grid(xq, rq, x, rx)
    cdef bint uniform = np.all(np.asarray(rx) == rx[0]) and np.all(np.asarray(rq) == rx[0])
    n_cells = g.n[0] * g.n[1] * g.n[2]

    # counting sort of the points by cell; sorted copies padded to 3 coordinates
    cdef offset_t[::1] cell_start = np.zeros(n_cells + 1, dtype=np.int64)
    cdef index_t[::1] order = np.empty(nx, dtype=np.int32)
    cdef float64_t[:, ::1] xs = np.zeros((nx, 3))
    cdef float64_t[::1] rs = np.empty(nx)
    with nogil:
        for i in range(nx):
            cell_start[cell_id(&g, &x[i, 0], dim) + 1] += 1
        for k in range(n_cells):
            cell_start[k + 1] += cell_start[k]
    cdef offset_t[::1] slot = np.asarray(cell_start[:n_cells]).copy()
    with nogil:
        for i in range(nx):
            cid = cell_id(&g, &x[i, 0], dim)
            k = slot[cid]
            slot[cid] = k + 1
            order[k] = <index_t> i
            for a in range(dim):
                xs[k, a] = x[i, a]
            rs[k] = rx[i]

    # one contiguous range of rows per thread, each into its own buffer
    cdef offset_t n_chunks = max(1, min(n_threads, nq // 4096))
    cdef offset_t[::1] counts = np.empty(nq, dtype=np.int64)
    cdef offset_t[::1] chunk_pairs = np.zeros(n_chunks, dtype=np.int64)
    cdef index_t** buffers = <index_t**> malloc(n_chunks * sizeof(index_t*))
    if buffers == NULL:
        raise MemoryError("neighbour search: cannot allocate the chunk table")
    for b in range(n_chunks):
        buffers[b] = NULL
    for b in prange(n_chunks, nogil=True, schedule="static", chunksize=1, num_threads=n_threads):
        chunk_pairs[b] = fill_rows(&g, dim, &xq[0, 0], &rq[0], &self_index[0], &xs[0, 0], &rs[0], &order[0],
                                   &cell_start[0], uniform, b * nq // n_chunks, (b + 1) * nq // n_chunks,
                                   &counts[0], &buffers[b])
    cdef offset_t total = 0, at
    cdef index_t* joined = NULL
    try:
        if np.min(chunk_pairs) < 0:
            raise MemoryError("neighbour search ran out of memory; use a smaller radius")
        total = int(np.sum(chunk_pairs))
        joined = <index_t*> realloc(buffers[0], max(total, 1) * sizeof(index_t))   # mremap: no copy
        if joined == NULL:
            raise MemoryError("neighbour search ran out of memory; use a smaller radius")
        buffers[0] = NULL
        at = chunk_pairs[0]
        for b in range(1, n_chunks):
            memcpy(joined + at, buffers[b], chunk_pairs[b] * sizeof(index_t))
            at += chunk_pairs[b]
    finally:
        for b in range(n_chunks):
            free(buffers[b])
        free(buffers)
    indptr = np.zeros(nq + 1, dtype=np.int64)
    np.cumsum(counts, out=indptr[1:])
    if total == 0:
        free(joined)
        return indptr, np.zeros(0, dtype=np.int32)
    cdef cvarray owner = cvarray(shape=(total,), itemsize=sizeof(index_t), format="i", allocate_buffer=False)
    owner.data = <char*> joined
    owner.callback_free_data = free
    return indptr, np.asarray(owner)
