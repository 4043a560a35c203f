from ._typedefs cimport float64_t

cdef class CKernel:
    """Fast path of a kernel: dimensionless shape w(q) and its derivative, callable without the GIL."""
    cdef readonly int dim
    cdef readonly float64_t sigma
    cdef readonly float64_t radius_scale
    cdef float64_t w(self, float64_t q) noexcept nogil
    cdef float64_t dw_dq(self, float64_t q) noexcept nogil
    cdef float64_t W(self, float64_t r, float64_t h) noexcept nogil
    cdef float64_t dW_dr(self, float64_t r, float64_t h) noexcept nogil
