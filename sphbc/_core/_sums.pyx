"""Pair loops: kernel derivative on neighbour pairs and the Laplacian row weights.

Every operator writes, for each row particle i and its neighbours j, weights w_ij with
Lap_i = sum_j w_ij (T_j - T_i). ``assemble`` stores them as CSR (plus a diagonal slot a row);
``apply`` evaluates them on a field without storing them. Both call the same ``row`` method.
Formulas and references: ``sphbc.operators``.
"""
import numpy as np

from cython.parallel cimport prange, threadid
from libc.math cimport fabs, sqrt

from ._kernels cimport CKernel
from ._typedefs cimport float64_t, index_t, offset_t

cdef float64_t SINGULAR = 1e-10   # relative pivot below which a moment matrix counts as singular


def pair_dwdr(CKernel kernel, const float64_t[:, ::1] x, const float64_t[::1] h,
              const offset_t[::1] rows, const offset_t[::1] indptr, const index_t[::1] indices,
              int n_threads):
    """dW/dr(r_ij, h_ij) for every pair of the CSR rows, h_ij = (h_i + h_j)/2."""
    cdef offset_t nr = rows.shape[0], r, p, i, j
    cdef int a, dim = x.shape[1]
    cdef float64_t d, r2
    out = np.empty(indices.shape[0])
    cdef float64_t[::1] o = out
    for r in prange(nr, nogil=True, schedule="static", num_threads=n_threads):
        i = rows[r]
        for p in range(indptr[r], indptr[r + 1]):
            j = indices[p]
            r2 = 0.0
            for a in range(dim):
                d = x[i, a] - x[j, a]
                r2 = r2 + d * d
            o[p] = kernel.dW_dr(sqrt(r2), 0.5 * (h[i] + h[j]))
    return out


cdef int solve_dense(float64_t* A, int m, float64_t* B, int nrhs) noexcept nogil:
    """Solve A X = B in place (row-major, A m x m, B m x nrhs), partial pivoting; 1 if singular."""
    cdef int col, r, c, piv
    cdef float64_t scale = 0.0, f, t
    for r in range(m * m):
        if fabs(A[r]) > scale:
            scale = fabs(A[r])
    if scale == 0.0:
        return 1
    for col in range(m):
        piv = col
        for r in range(col + 1, m):
            if fabs(A[r * m + col]) > fabs(A[piv * m + col]):
                piv = r
        if fabs(A[piv * m + col]) <= SINGULAR * scale:
            return 1
        if piv != col:
            for c in range(m):
                t = A[col * m + c]; A[col * m + c] = A[piv * m + c]; A[piv * m + c] = t
            for c in range(nrhs):
                t = B[col * nrhs + c]; B[col * nrhs + c] = B[piv * nrhs + c]; B[piv * nrhs + c] = t
        for r in range(col + 1, m):
            f = A[r * m + col] / A[col * m + col]
            if f != 0.0:
                for c in range(col, m):
                    A[r * m + c] -= f * A[col * m + c]
                for c in range(nrhs):
                    B[r * nrhs + c] -= f * B[col * nrhs + c]
    for col in range(m - 1, -1, -1):
        for c in range(nrhs):
            t = B[col * nrhs + c]
            for r in range(col + 1, m):
                t -= A[col * m + r] * B[r * nrhs + c]
            B[col * nrhs + c] = t / A[col * m + col]
    return 0


cdef class PairOperator:
    """Row weights of a Laplacian on CSR neighbour rows (rows[r] is the particle of row r)."""
    cdef const float64_t[:, ::1] x
    cdef const float64_t[::1] V
    cdef const float64_t[::1] k
    cdef const float64_t[::1] h
    cdef const float64_t[::1] dwdr
    cdef const offset_t[::1] rows
    cdef const offset_t[::1] indptr
    cdef const index_t[::1] indices
    cdef int dim

    def __init__(self, x, V, k, h, rows, indptr, indices, dwdr):
        self.x = x
        self.V = V
        self.k = k
        self.h = h
        self.rows = rows
        self.indptr = indptr
        self.indices = indices
        self.dwdr = dwdr
        self.dim = self.x.shape[1]

    cdef Py_ssize_t work_size(self, Py_ssize_t max_row):
        return 0

    cdef int row(self, offset_t r, float64_t* w, float64_t* work) noexcept nogil:
        return 0

    cdef inline float64_t pair(self, offset_t r, offset_t p, float64_t* s, float64_t* length) noexcept nogil:
        """For pair p of row r (particles i, j): s = (x_j - x_i)/h_i, *length = |s|;
        returns c = -V_j W'(r_ij) / r_ij (>= 0), the weight of x_ij . grad_i W_ij / r^2 times V_j."""
        cdef int a
        cdef offset_t i = self.rows[r], j = self.indices[p]
        cdef float64_t inv_h = 1.0 / self.h[i], norm = 0.0
        for a in range(self.dim):
            s[a] = (self.x[j, a] - self.x[i, a]) * inv_h
            norm = norm + s[a] * s[a]
        length[0] = sqrt(norm)
        return -self.V[j] * self.dwdr[p] / (length[0] * self.h[i])


cdef class Brookshaw(PairOperator):
    cdef int row(self, offset_t r, float64_t* w, float64_t* work) noexcept nogil:
        cdef offset_t i = self.rows[r], p, j, start = self.indptr[r]
        cdef float64_t r2, d, hij
        cdef int a
        for p in range(start, self.indptr[r + 1]):
            j = self.indices[p]
            r2 = 0.0
            for a in range(self.dim):
                d = self.x[i, a] - self.x[j, a]
                r2 = r2 + d * d
            hij = 0.5 * (self.h[i] + self.h[j])
            w[p - start] = (-4.0 * self.k[i] * self.k[j] * self.V[j] * sqrt(r2) * self.dwdr[p]
                            / ((self.k[i] + self.k[j]) * (r2 + 0.01 * hij * hij)))
        return 0


cdef class Consistent(PairOperator):
    cdef Py_ssize_t work_size(self, Py_ssize_t max_row):
        cdef int m = self.dim + self.dim * (self.dim + 1) // 2
        return m * m + m * (self.dim + 1) + max_row * m

    cdef int row(self, offset_t r, float64_t* w, float64_t* work) noexcept nogil:
        cdef int d = self.dim, m = d + d * (d + 1) // 2, nrhs = d + 1, a, b, slot, q, n
        cdef offset_t i = self.rows[r], start = self.indptr[r]
        cdef float64_t* At = work
        cdef float64_t* Y = work + m * m
        cdef float64_t* psi = Y + m * nrhs
        cdef float64_t s[3]
        cdef float64_t phi[9]
        cdef float64_t gk[3]
        cdef float64_t c, rr, inv_h = 1.0 / self.h[i], lap, dk
        n = <int> (self.indptr[r + 1] - start)
        for a in range(m * m):
            At[a] = 0.0
        for a in range(m * nrhs):
            Y[a] = 0.0
        for q in range(n):
            c = self.pair(r, start + q, s, &rr)
            slot = d
            for a in range(d):
                phi[a] = s[a]
                psi[q * m + a] = c * s[a]
            for a in range(d):
                for b in range(a, d):
                    phi[slot] = s[a] * s[b] * (0.5 if a == b else 1.0)
                    psi[q * m + slot] = c * s[a] * s[b]
                    slot = slot + 1
            for a in range(m):
                for b in range(m):
                    At[b * m + a] += phi[b] * psi[q * m + a]
        slot = d
        for a in range(d):
            Y[a * nrhs + 1 + a] = 1.0
            for b in range(a, d):
                if a == b:
                    Y[slot * nrhs] = 1.0
                slot = slot + 1
        if solve_dense(At, m, Y, nrhs):
            return 1
        for a in range(d):
            gk[a] = 0.0
        for q in range(n):
            dk = self.k[self.indices[start + q]] - self.k[i]
            for a in range(d):
                for b in range(m):
                    gk[a] += Y[b * nrhs + 1 + a] * psi[q * m + b] * inv_h * dk
        for q in range(n):
            lap = 0.0
            for b in range(m):
                lap = lap + Y[b * nrhs] * psi[q * m + b]
            w[q] = self.k[i] * lap * inv_h * inv_h
            for a in range(d):
                for b in range(m):
                    w[q] += gk[a] * Y[b * nrhs + 1 + a] * psi[q * m + b] * inv_h
        return 0


cdef class FatehiManzari(PairOperator):
    cdef Py_ssize_t work_size(self, Py_ssize_t max_row):
        cdef int ns = self.dim * (self.dim + 1) // 2
        return 2 * self.dim * self.dim + ns * ns + ns + max_row * (self.dim + 2)

    cdef int row(self, offset_t r, float64_t* w, float64_t* work) noexcept nogil:
        cdef int d = self.dim, ns = d * (d + 1) // 2, a, b, slot, q, n
        cdef offset_t i = self.rows[r], start = self.indptr[r]
        cdef float64_t* M = work
        cdef float64_t* Minv = M + d * d
        cdef float64_t* Q = Minv + d * d
        cdef float64_t* beta = Q + ns * ns
        cdef float64_t* pair = beta + ns          # per pair: c, |s|, s[0..d-1]
        cdef float64_t s[3]
        cdef float64_t mu[6]
        cdef float64_t nu[6]
        cdef float64_t ksum[3]
        cdef float64_t gk[3]
        cdef float64_t g[3]
        cdef float64_t c, rr, inv_h = 1.0 / self.h[i], kappa, dk
        n = <int> (self.indptr[r + 1] - start)
        for a in range(d * d):
            M[a] = 0.0
            Minv[a] = 1.0 if a % (d + 1) == 0 else 0.0
        for a in range(ns * ns):
            Q[a] = 0.0
        for q in range(n):
            c = self.pair(r, start + q, s, &rr)
            pair[q * (d + 2)] = c
            pair[q * (d + 2) + 1] = rr
            slot = d
            for a in range(d):
                pair[q * (d + 2) + 2 + a] = s[a]
                mu[a] = s[a] * s[a]
                nu[a] = s[a] * s[a] / (rr * rr)
                for b in range(d):
                    M[a * d + b] += c * s[a] * s[b]
            for a in range(d):
                for b in range(a + 1, d):
                    mu[slot] = 2.0 * s[a] * s[b]
                    nu[slot] = 2.0 * s[a] * s[b] / (rr * rr)
                    slot = slot + 1
            for a in range(ns):
                for b in range(ns):
                    Q[a * ns + b] += c * mu[a] * nu[b]
        for a in range(ns):
            beta[a] = 1.0 if a < d else 0.0
        if solve_dense(Q, ns, beta, 1) or solve_dense(M, d, Minv, d):
            return 1
        for a in range(d):
            ksum[a] = 0.0
            gk[a] = 0.0
        for q in range(n):
            kappa = 2.0 * pair[q * (d + 2)] * self.nu_dot(beta, &pair[q * (d + 2)])
            w[q] = kappa
            for a in range(d):
                ksum[a] += kappa * pair[q * (d + 2) + 2 + a]
        for q in range(n):
            self.gradient_weight(Minv, &pair[q * (d + 2)], g)
            dk = self.k[self.indices[start + q]] - self.k[i]
            for a in range(d):
                w[q] -= ksum[a] * g[a]
                gk[a] += g[a] * dk * inv_h
        for q in range(n):
            self.gradient_weight(Minv, &pair[q * (d + 2)], g)
            w[q] = self.k[i] * w[q] * inv_h * inv_h
            for a in range(d):
                w[q] += gk[a] * g[a] * inv_h
        return 0

    cdef inline float64_t nu_dot(self, float64_t* beta, float64_t* pair) noexcept nogil:
        """beta . nu(u) with u the unit offset of the pair (c, |s|, s)."""
        cdef int d = self.dim, a, b, slot = d
        cdef float64_t out = 0.0, r2 = pair[1] * pair[1]
        for a in range(d):
            out = out + beta[a] * pair[2 + a] * pair[2 + a] / r2
        for a in range(d):
            for b in range(a + 1, d):
                out = out + beta[slot] * 2.0 * pair[2 + a] * pair[2 + b] / r2
                slot = slot + 1
        return out

    cdef inline void gradient_weight(self, float64_t* Minv, float64_t* pair, float64_t* g) noexcept nogil:
        """g = c M^-1 s: the corrected-gradient weight of the pair (times h)."""
        cdef int d = self.dim, a, b
        for a in range(d):
            g[a] = 0.0
            for b in range(d):
                g[a] += pair[0] * Minv[a * d + b] * pair[2 + b]


cdef void assemble_row(PairOperator op, offset_t r, float64_t* w, float64_t* work, signed char[::1] status,
                       offset_t[::1] out_indptr, index_t[::1] out_indices, float64_t[::1] data) noexcept nogil:
    cdef offset_t start = op.indptr[r], n = op.indptr[r + 1] - start, q, o = out_indptr[r]
    cdef float64_t total = 0.0
    status[r] = op.row(r, w, work)
    for q in range(n):
        out_indices[o + q] = op.indices[start + q]
        data[o + q] = w[q]
        total = total + w[q]
    out_indices[o + n] = <index_t> op.rows[r]
    data[o + n] = -total


cdef void apply_row(PairOperator op, offset_t r, float64_t* w, float64_t* work, signed char[::1] status,
                    const float64_t[::1] T, float64_t[::1] out) noexcept nogil:
    cdef offset_t start = op.indptr[r], n = op.indptr[r + 1] - start, q
    cdef float64_t acc = 0.0, Ti = T[op.rows[r]]
    status[r] = op.row(r, w, work)
    for q in range(n):
        acc = acc + w[q] * (T[op.indices[start + q]] - Ti)
    out[r] = acc


def _buffers(PairOperator op, int n_threads):
    cdef Py_ssize_t max_row = int(np.max(np.diff(op.indptr), initial=0))
    per_thread = (max_row + 1) + op.work_size(max_row) + 1
    return np.empty((max(n_threads, 1), per_thread)), max_row + 1


def assemble(PairOperator op, int n_threads):
    """CSR (indptr, indices, data, status) of the rows, each with its diagonal slot last."""
    cdef offset_t nr = op.rows.shape[0], r
    buffers, w_size = _buffers(op, n_threads)
    cdef float64_t[:, ::1] buf = buffers
    cdef Py_ssize_t off = w_size
    indptr_arr = np.asarray(op.indptr) + np.arange(nr + 1)
    indices_arr = np.empty(indptr_arr[nr], dtype=np.int32)
    data_arr = np.empty(indptr_arr[nr])
    status_arr = np.zeros(nr, dtype=np.int8)
    cdef offset_t[::1] out_indptr = indptr_arr
    cdef index_t[::1] out_indices = indices_arr
    cdef float64_t[::1] data = data_arr
    cdef signed char[::1] status = status_arr
    for r in prange(nr, nogil=True, schedule="static", num_threads=n_threads):
        assemble_row(op, r, &buf[threadid(), 0], &buf[threadid(), off], status,
                     out_indptr, out_indices, data)
    return indptr_arr, indices_arr, data_arr, status_arr


def apply(PairOperator op, const float64_t[::1] T, int n_threads):
    """(Lap_r for every row r, status) without storing the weights."""
    cdef offset_t nr = op.rows.shape[0], r
    buffers, w_size = _buffers(op, n_threads)
    cdef float64_t[:, ::1] buf = buffers
    cdef Py_ssize_t off = w_size
    out_arr = np.empty(nr)
    status_arr = np.zeros(nr, dtype=np.int8)
    cdef float64_t[::1] out = out_arr
    cdef signed char[::1] status = status_arr
    for r in prange(nr, nogil=True, schedule="static", num_threads=n_threads):
        apply_row(op, r, &buf[threadid(), 0], &buf[threadid(), off], status, T, out)
    return out_arr, status_arr
