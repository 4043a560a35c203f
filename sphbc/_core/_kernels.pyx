"""C implementations of the built-in kernels (formulas in ``sphbc.kernels``)."""
import numpy as np

from ._typedefs cimport float64_t


cdef inline float64_t ipow(float64_t x, int n) noexcept nogil:
    cdef float64_t out = 1.0
    cdef int i
    for i in range(n):
        out *= x
    return out


cdef class CKernel:
    def __init__(self, int dim, float64_t sigma, float64_t radius_scale):
        self.dim = dim
        self.sigma = sigma
        self.radius_scale = radius_scale

    cdef float64_t w(self, float64_t q) noexcept nogil:
        return 0.0

    cdef float64_t dw_dq(self, float64_t q) noexcept nogil:
        return 0.0

    cdef float64_t W(self, float64_t r, float64_t h) noexcept nogil:
        return self.sigma / ipow(h, self.dim) * self.w(r / h)

    cdef float64_t dW_dr(self, float64_t r, float64_t h) noexcept nogil:
        return self.sigma / ipow(h, self.dim + 1) * self.dw_dq(r / h)

    def w_array(self, q):
        """w(q) elementwise through the C path (for tests against the numpy reference)."""
        return self._elementwise(q, False)

    def dw_dq_array(self, q):
        """dw/dq(q) elementwise through the C path."""
        return self._elementwise(q, True)

    def _elementwise(self, q, bint derivative):
        cdef float64_t[::1] qv = np.ascontiguousarray(q, dtype=np.float64).ravel()
        out = np.empty(qv.shape[0])
        cdef float64_t[::1] o = out
        cdef Py_ssize_t i
        for i in range(qv.shape[0]):
            o[i] = self.dw_dq(qv[i]) if derivative else self.w(qv[i])
        return out.reshape(np.shape(q))


cdef class CubicSplineC(CKernel):
    cdef float64_t w(self, float64_t q) noexcept nogil:
        if q < 1.0:
            return 1.0 - 1.5 * q * q + 0.75 * q * q * q
        if q < 2.0:
            return 0.25 * ipow(2.0 - q, 3)
        return 0.0

    cdef float64_t dw_dq(self, float64_t q) noexcept nogil:
        if q < 1.0:
            return -3.0 * q + 2.25 * q * q
        if q < 2.0:
            return -0.75 * ipow(2.0 - q, 2)
        return 0.0


cdef class QuinticSplineC(CKernel):
    cdef float64_t w(self, float64_t q) noexcept nogil:
        cdef float64_t out = 0.0
        if q < 3.0:
            out += ipow(3.0 - q, 5)
        if q < 2.0:
            out -= 6.0 * ipow(2.0 - q, 5)
        if q < 1.0:
            out += 15.0 * ipow(1.0 - q, 5)
        return out

    cdef float64_t dw_dq(self, float64_t q) noexcept nogil:
        cdef float64_t out = 0.0
        if q < 3.0:
            out -= 5.0 * ipow(3.0 - q, 4)
        if q < 2.0:
            out += 30.0 * ipow(2.0 - q, 4)
        if q < 1.0:
            out -= 75.0 * ipow(1.0 - q, 4)
        return out


cdef class WendlandC2C(CKernel):
    cdef float64_t w(self, float64_t q) noexcept nogil:
        if q >= 2.0:
            return 0.0
        if self.dim == 1:
            return ipow(1.0 - 0.5 * q, 3) * (1.5 * q + 1.0)
        return ipow(1.0 - 0.5 * q, 4) * (2.0 * q + 1.0)

    cdef float64_t dw_dq(self, float64_t q) noexcept nogil:
        if q >= 2.0:
            return 0.0
        if self.dim == 1:
            return -3.0 * q * ipow(1.0 - 0.5 * q, 2)
        return -5.0 * q * ipow(1.0 - 0.5 * q, 3)


cdef class WendlandC4C(CKernel):
    cdef float64_t w(self, float64_t q) noexcept nogil:
        if q >= 2.0:
            return 0.0
        if self.dim == 1:
            return ipow(1.0 - 0.5 * q, 5) * (2.0 * q * q + 2.5 * q + 1.0)
        return ipow(1.0 - 0.5 * q, 6) * (35.0 / 12.0 * q * q + 3.0 * q + 1.0)

    cdef float64_t dw_dq(self, float64_t q) noexcept nogil:
        if q >= 2.0:
            return 0.0
        if self.dim == 1:
            return -3.5 * q * ipow(1.0 - 0.5 * q, 4) * (2.0 * q + 1.0)
        return -14.0 / 3.0 * q * ipow(1.0 - 0.5 * q, 5) * (1.0 + 2.5 * q)
