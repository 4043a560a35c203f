"""Cell-list neighbour search (counting sort, 3^dim stencil), gathered per query point.

Memory layout. The points are sorted by cell; memory axis 0 (contiguous) is the coordinate along which
consecutive query points move most, so that neighbouring queries read neighbouring memory, and its
cells are ``FAST_SPLIT`` times finer than the search radius. A row of cells along axis 0 is one
contiguous run of sorted points, so every query scans 3^(dim-1) runs, read from a per-cell table.

``CellList`` keeps the sorted points, so that rows can be asked for block by block. Each thread fills a
contiguous range of query rows into its own buffer; the buffers are joined in row order, so the result
is the same for any number of threads. Inputs are validated by ``sphbc.neighbours``.
"""
import numpy as np

from cython.parallel cimport prange
from cython.view cimport array as cvarray
from libc.stdlib cimport free, malloc, realloc
from libc.string cimport memcpy, memmove

from ._typedefs cimport float64_t, index_t, offset_t


cdef extern from *:
    """
    #if defined(__linux__)
    #include <sys/mman.h>
    #endif
    /* Transparent huge pages for a large fresh buffer: faulting in 4 KiB pages is a good part of
       the cost of writing a 100 MB neighbour list. A hint; a no-op where it is not available. The
       range is rounded out to whole pages: a large malloc block is its own mapping, and advising all
       of it keeps it one mapping, which realloc can then grow in place (mremap) instead of copying. */
    static void sphbc_advise_huge(void* p, size_t nbytes) {
    #if defined(__linux__) && defined(MADV_HUGEPAGE)
        size_t page = 4096;
        size_t lo = (size_t)p & ~(page - 1), hi = ((size_t)p + nbytes + page - 1) & ~(page - 1);
        if (nbytes >= ((size_t)1 << 22)) madvise((void*)lo, hi - lo, MADV_HUGEPAGE);
    #endif
    }
    """
    void advise_huge "sphbc_advise_huge"(void* p, size_t nbytes) noexcept nogil


cdef extern from "_gather_simd.h" nogil:
    bint have_avx2 "sphbc_have_avx2"()
    offset_t gather_avx2 "sphbc_gather_avx2"(int dim, const float64_t* q, float64_t r2, offset_t me,
                                             const float64_t* xs, offset_t nx, const index_t* order,
                                             const index_t* runs, int n_runs, index_t* buf, offset_t n)

HAVE_SIMD = bool(have_avx2())
cdef bint simd = HAVE_SIMD


def use_simd(bint on):
    """Use the AVX2 gather where the CPU has it (the default), or the scalar loop; returns the previous setting."""
    global simd
    previous = simd
    simd = on and HAVE_SIMD
    return previous


cdef enum:
    PAD = 4             # elements read and written past a run by the 4-wide gather
    FAST_SPLIT = 2      # cells along the contiguous axis: radius / FAST_SPLIT


cdef struct Grid:
    int dim
    int coord[3]            # coordinate of memory axis a; axis 0 is contiguous in memory
    float64_t lo[3]         # per memory axis
    float64_t inv_size[3]   # per memory axis
    offset_t n[3]           # cells per memory axis (1 beyond dim)


cdef struct Search:
    Grid* g
    int runs                        # runs a query scans: 3^(dim-1)
    const index_t* run_table        # (cells, runs, 2) first and past-the-end sorted point of each run
    const offset_t* query_cell
    const float64_t* xq             # (nq, dim) query points
    const float64_t* rq             # query radii: (nq,) or one for all
    offset_t rq_step                # 1, or 0 for one radius
    const offset_t* self_index      # (nq,) point excluded from each row; NULL: query i is point first_row + i
    offset_t first_row
    const float64_t* xs             # (dim, nx) sorted points, one coordinate after the other
    const float64_t* rs2            # (nx,) sorted squared radii, or NULL: every point has point_r2
    float64_t point_r2
    const index_t* order            # sorted position -> point index
    offset_t nx
    bint simd
    offset_t* row_end               # OUT (nq,) end of each row in its thread's buffer


cdef inline offset_t cell_coord(Grid* g, float64_t v, int a) noexcept nogil:
    """Cell of coordinate v on memory axis a, clamped to the grid (a query outside the points' box still
    finds every point within reach: the reach covers the edge cells)."""
    if g.n[a] == 1 or v <= g.lo[a]:
        return 0
    cdef offset_t c = <offset_t> ((v - g.lo[a]) * g.inv_size[a])     # >= 0: the cast truncates as floor
    if c >= g.n[a]:
        return g.n[a] - 1
    return c


cdef inline offset_t cell_id(Grid* g, const float64_t* p) noexcept nogil:
    cdef offset_t cid = 0
    cdef int a
    for a in range(g.dim - 1, -1, -1):
        cid = cid * g.n[a] + cell_coord(g, p[g.coord[a]], a)
    return cid


cdef inline offset_t scan_run(const Search* s, int dim, bint uniform, const float64_t* q, float64_t r2,
                              offset_t me, index_t k0, index_t k1, index_t* buf, offset_t n) noexcept nogil:
    """Append the points k0..k1-1 within reach of q to ``buf`` at n (branch-free); returns the new n."""
    cdef index_t k, j
    cdef float64_t d, d2, reach2
    cdef int a
    for k in range(k0, k1):
        d2 = 0.0
        for a in range(dim):
            d = q[a] - s.xs[a * s.nx + k]
            d2 = d2 + d * d
        reach2 = r2
        if not uniform:
            reach2 = s.rs2[k] if s.rs2 != NULL else s.point_r2
            reach2 = r2 if r2 > reach2 else reach2
        j = s.order[k]
        buf[n] = j
        n = n + ((d2 < reach2) & (j != me))
    return n


cdef inline offset_t fill_rows(const Search* s, int dim, bint uniform, offset_t i0, offset_t i1,
                               index_t** out) noexcept nogil:
    """Neighbour rows i0..i1-1 into a fresh buffer ``*out``; ``s.row_end[i]`` = end of row i in it.

    Returns the number of pairs, -1 if out of memory. ``dim`` and ``uniform`` are passed as constants by
    ``fill_chunk`` so that the compiler specialises the loop.
    """
    cdef offset_t cap = 24 * (i1 - i0) + 64, n = 0, i, me, candidates
    cdef const index_t* runs
    cdef float64_t r2
    cdef int r
    cdef index_t* buf = <index_t*> malloc(cap * sizeof(index_t))
    cdef index_t* grown
    if buf == NULL:
        return -1
    advise_huge(buf, cap * sizeof(index_t))
    for i in range(i0, i1):
        runs = s.run_table + 2 * s.runs * s.query_cell[i]
        candidates = PAD
        for r in range(s.runs):
            candidates += runs[2 * r + 1] - runs[2 * r]
        if n + candidates > cap:           # every candidate is written once, kept or not
            while n + candidates > cap:
                cap = 2 * cap
            grown = <index_t*> realloc(buf, cap * sizeof(index_t))   # mremap: no copy
            if grown == NULL:
                free(buf)
                return -1
            buf = grown
            advise_huge(buf, cap * sizeof(index_t))
        me = s.first_row + i if s.self_index == NULL else s.self_index[i]
        r2 = s.rq[i * s.rq_step] * s.rq[i * s.rq_step]
        if uniform and s.simd:
            n = gather_avx2(dim, s.xq + dim * i, r2, me, s.xs, s.nx, s.order, runs, s.runs, buf, n)
        else:
            for r in range(s.runs):
                n = scan_run(s, dim, uniform, s.xq + dim * i, r2, me, runs[2 * r], runs[2 * r + 1], buf, n)
        s.row_end[i] = n
    out[0] = buf
    return n


cdef offset_t fill_chunk(const Search* s, bint uniform, offset_t i0, offset_t i1, index_t** out) noexcept nogil:
    """``fill_rows`` specialised for the dimension and for uniform or variable radii."""
    if uniform:
        if s.g.dim == 1:
            return fill_rows(s, 1, True, i0, i1, out)
        if s.g.dim == 2:
            return fill_rows(s, 2, True, i0, i1, out)
        return fill_rows(s, 3, True, i0, i1, out)
    return fill_rows(s, s.g.dim, False, i0, i1, out)


def memory_axes(xq):
    """Coordinates by how far consecutive query points move along them (median step), largest first."""
    sample = np.asarray(xq[:4097])
    if len(sample) < 2:
        return list(range(sample.shape[1]))
    step = np.median(np.abs(np.diff(sample, axis=0)), axis=0)
    return [int(a) for a in np.argsort(-step, kind="stable")]


cdef void scan_box(const float64_t[:, ::1] x, float64_t* lo, float64_t* hi) noexcept nogil:   # IN, IN/OUT
    """Grow the bounding box lo, hi by the points x."""
    cdef Py_ssize_t i
    cdef int a
    cdef float64_t v
    for i in range(x.shape[0]):
        for a in range(x.shape[1]):
            v = x[i, a]
            lo[a] = v if v < lo[a] else lo[a]
            hi[a] = v if v > hi[a] else hi[a]


cdef void scan_radii(const float64_t[::1] r, float64_t* rmin, float64_t* rmax) noexcept nogil:   # IN, OUT
    cdef Py_ssize_t i
    rmin[0] = r[0]
    rmax[0] = r[0]
    for i in range(r.shape[0]):
        rmin[0] = r[i] if r[i] < rmin[0] else rmin[0]
        rmax[0] = r[i] if r[i] > rmax[0] else rmax[0]


cdef Grid make_grid(const float64_t[:, ::1] x, float64_t rmax, axes) except *:
    """Cells of at least rmax (memory axis 0: a FAST_SPLIT-th of it) over the bounding box of x, coarser
    if that is too many cells."""
    cdef Grid g
    cdef int a, dim = x.shape[1]
    cdef float64_t lo[3]
    cdef float64_t hi[3]
    for a in range(3):
        lo[a] = np.inf
        hi[a] = -np.inf
    with nogil:
        scan_box(x, lo, hi)
    extent = np.array([max(hi[c] - lo[c], 0.0) for c in axes])
    if not np.isfinite(extent).all():
        raise ValueError("the particle coordinates span more than the float range; rescale them")
    size = np.full(dim, rmax * (1.0 + 1e-9))    # a little over: rounding never moves a neighbour out of reach
    size[0] /= FAST_SPLIT
    cap = 4.0 * x.shape[0] + 64
    with np.errstate(over="ignore"):                     # an overflowing cell count is just too many cells
        while np.prod(np.floor(extent / size) + 1) > cap:   # sparse, spread-out input: coarser cells, same pairs
            size *= 2.0
    cells = np.floor(extent / size) + 1
    g.dim = dim
    for a in range(3):
        g.coord[a] = axes[a] if a < dim else 0
        g.lo[a] = lo[axes[a]] if a < dim else 0.0
        g.inv_size[a] = 1.0 / size[a] if a < dim else 0.0
        g.n[a] = <offset_t> cells[a] if a < dim else 1
    return g


cdef void fill_run_table(Grid* g, const offset_t* cell_start, int reach0, index_t* table) noexcept nogil:
    """For every cell, the runs of sorted points in the cell rows around it (cells c0 -+ reach0 on axis 0)."""
    cdef offset_t c0, c1, c2, r1, r2, lo0, hi0, base
    cdef index_t* t = table
    cdef int d1, d2
    for c2 in range(g.n[2]):
        for c1 in range(g.n[1]):
            for c0 in range(g.n[0]):
                lo0 = c0 - reach0 if c0 >= reach0 else 0
                hi0 = c0 + reach0 if c0 + reach0 < g.n[0] else g.n[0] - 1
                for d2 in range(-1 if g.dim == 3 else 0, 2 if g.dim == 3 else 1):
                    for d1 in range(-1 if g.dim >= 2 else 0, 2 if g.dim >= 2 else 1):
                        r1 = c1 + d1
                        r2 = c2 + d2
                        if 0 <= r1 < g.n[1] and 0 <= r2 < g.n[2]:
                            base = (r2 * g.n[1] + r1) * g.n[0]
                            t[0] = <index_t> cell_start[base + lo0]
                            t[1] = <index_t> cell_start[base + hi0 + 1]
                        else:
                            t[0] = 0
                            t[1] = 0
                        t += 2


cdef class CellList:
    """Points sorted by cell, with the run table: built once, then queried row block by row block.

    Parameters
    ----------
    x : (N, d) points; rx : (N,) or (1,) their radii
    rmax : the largest radius any query will use (cells are sized for it)
    axes_from : (M, d) the query points, whose order picks the memory layout (see the module docstring)
    """
    cdef Grid g
    cdef int runs
    cdef offset_t nx
    cdef float64_t rmax, rx_max, rx_min
    cdef offset_t[::1] point_cell
    cdef index_t[::1] order
    cdef index_t[::1] run_table
    cdef float64_t[::1] xs
    cdef float64_t[::1] rs2

    def __init__(self, const float64_t[:, ::1] x, const float64_t[::1] rx, float64_t rmax, axes_from):
        cdef offset_t nx = x.shape[0], i, k, cid, n_cells
        cdef int dim = x.shape[1], a
        if nx == 0:
            raise ValueError("a cell list needs at least one point")
        self.nx = nx
        with nogil:
            scan_radii(rx, &self.rx_min, &self.rx_max)
        self.rmax = max(rmax, self.rx_max)
        self.g = make_grid(x, self.rmax, memory_axes(axes_from))
        n_cells = self.g.n[0] * self.g.n[1] * self.g.n[2]
        # counting sort by cell, coordinates one after the other (padded for the 4-wide gather)
        cdef offset_t[::1] cell_start = np.zeros(n_cells + 1, dtype=np.int64)
        self.point_cell = np.empty(nx, dtype=np.int64)
        order = np.empty(nx + PAD, dtype=np.int32)
        xs = np.empty(dim * nx + PAD)
        order[nx:] = 0
        xs[dim * nx:] = 0.0
        self.order = order
        self.xs = xs
        cdef bint point_radii = self.rx_min != self.rx_max
        self.rs2 = np.empty(nx if point_radii else 0)
        with nogil:
            for i in range(nx):
                cid = cell_id(&self.g, &x[i, 0])
                self.point_cell[i] = cid
                cell_start[cid + 1] += 1
            for k in range(n_cells):
                cell_start[k + 1] += cell_start[k]
            for i in range(nx):                 # cell_start[c] moves from the start to the end of cell c ...
                k = cell_start[self.point_cell[i]]
                cell_start[self.point_cell[i]] = k + 1
                self.order[k] = <index_t> i
                for a in range(dim):
                    self.xs[a * nx + k] = x[i, a]
                if point_radii:
                    self.rs2[k] = rx[i] * rx[i]
            memmove(&cell_start[1], &cell_start[0], n_cells * sizeof(offset_t))   # ... the start of cell c + 1
            cell_start[0] = 0
        self.runs = (1, 3, 9)[dim - 1]
        self.run_table = np.empty(2 * self.runs * n_cells, dtype=np.int32)
        with nogil:
            fill_run_table(&self.g, &cell_start[0], FAST_SPLIT, &self.run_table[0])

    def rows(self, const float64_t[:, ::1] xq, const float64_t[::1] rq, self_index, offset_t i0, offset_t i1,
             int n_threads):
        """CSR rows of the queries i0..i1-1: every j with |xq_i - x_j| < max(rq_i, rx_j), j != self_index[i].

        ``rq`` holds one radius per query or one for all. ``self_index=None``: the queries are the points
        (``xq`` is ``x``) and row i leaves out i itself. Returns ``(indptr int64, indices int32)``.
        """
        cdef offset_t nq = i1 - i0, i, b, total = 0, at
        cdef bint same = self_index is None
        cdef const offset_t[::1] exclude
        cdef const offset_t* exclude_rows = NULL
        if not same:
            exclude = self_index
            exclude_rows = &exclude[i0]
        indptr = np.zeros(nq + 1, dtype=np.int64)
        if nq <= 0:
            return indptr, np.zeros(0, dtype=np.int32)
        cdef offset_t[::1] row_end = indptr
        cdef float64_t rq_min = 0.0, rq_max = 0.0
        cdef const float64_t[::1] rq_rows = rq
        if rq.shape[0] > 1:
            rq_rows = rq[i0:i1]
        with nogil:
            scan_radii(rq_rows, &rq_min, &rq_max)
        if rq_max > self.rmax:
            raise ValueError(f"query radius {rq_max} exceeds the {self.rmax} this cell list was built for")
        cdef offset_t[::1] query_cell
        if same:
            query_cell = self.point_cell[i0:i1]
        else:
            query_cell = np.empty(nq, dtype=np.int64)
            with nogil:
                for i in range(nq):
                    query_cell[i] = cell_id(&self.g, &xq[i0 + i, 0])
        cdef bint uniform = rq_min >= self.rx_max     # max(rq_i, rx_j) is rq_i for every pair
        cdef Search s
        s.g = &self.g
        s.runs = self.runs
        s.run_table = &self.run_table[0]
        s.query_cell = &query_cell[0]
        s.xq = &xq[i0, 0]
        s.rq = &rq_rows[0]
        s.rq_step = 1 if rq_rows.shape[0] > 1 else 0
        s.self_index = exclude_rows
        s.first_row = i0
        s.xs = &self.xs[0]
        s.rs2 = &self.rs2[0] if self.rs2.shape[0] else NULL
        s.point_r2 = self.rx_max * self.rx_max
        s.order = &self.order[0]
        s.nx = self.nx
        s.simd = simd
        s.row_end = &row_end[1]

        # one contiguous range of rows per thread, each into its own buffer, joined in row order
        cdef offset_t n_chunks = max(1, min(n_threads, nq // 4096))
        cdef offset_t[::1] chunk_pairs = np.zeros(n_chunks, dtype=np.int64)
        cdef index_t** buffers = <index_t**> malloc(n_chunks * sizeof(index_t*))
        if buffers == NULL:
            raise MemoryError("neighbour search: cannot allocate the chunk table")
        for b in range(n_chunks):
            buffers[b] = NULL
        for b in prange(n_chunks, nogil=True, schedule="static", chunksize=1, num_threads=n_threads):
            chunk_pairs[b] = fill_chunk(&s, uniform, b * nq // n_chunks, (b + 1) * nq // n_chunks, &buffers[b])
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
                for i in range(b * nq // n_chunks, (b + 1) * nq // n_chunks):
                    row_end[i + 1] += at
                at += chunk_pairs[b]
        finally:
            for b in range(n_chunks):
                free(buffers[b])
            free(buffers)
        if total == 0:
            free(joined)
            return indptr, np.zeros(0, dtype=np.int32)
        cdef cvarray owner = cvarray(shape=(total,), itemsize=sizeof(index_t), format="i", allocate_buffer=False)
        owner.data = <char*> joined
        owner.callback_free_data = free
        return indptr, np.asarray(owner)


def neighbour_lists(const float64_t[:, ::1] xq, const float64_t[::1] rq, const float64_t[:, ::1] x,
                    const float64_t[::1] rx, self_index, int n_threads):
    """All rows of ``CellList(x, rx, max(rq), xq).rows(xq, rq, self_index, 0, len(xq))``."""
    if xq.shape[0] == 0 or x.shape[0] == 0:
        return np.zeros(xq.shape[0] + 1, dtype=np.int64), np.zeros(0, dtype=np.int32)
    cells = CellList(x, rx, float(np.max(rq)), xq)
    return cells.rows(xq, rq, self_index, 0, xq.shape[0], n_threads)
