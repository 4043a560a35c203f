# C types shared by the compiled modules, in one place.
from libc.stdint cimport int32_t, int64_t

ctypedef double float64_t
ctypedef int32_t index_t    # particle index in a neighbour list: 4 bytes a pair
ctypedef int64_t offset_t   # CSR row offset
