"""Monomial bases for the least-squares operators and closures (consistent4, lsq2, lsq4)."""
import itertools

import numpy as np


def exponents(dim, degree):
    """Exponent tuples of the monomials of total degree <= ``degree`` in ``dim`` variables, by degree:
    the constant first, then the linear ones in axis order (x, y, z), then degree 2, ..."""
    return [e for p in range(degree + 1)
            for e in sorted(itertools.product(range(p + 1), repeat=dim), reverse=True) if sum(e) == p]


def monomials(s, degree):
    """The monomials of :func:`exponents` evaluated at the offsets s (..., dim): shape (..., m)."""
    powers = [s[..., a, None] ** np.arange(degree + 1) for a in range(s.shape[-1])]     # (..., degree + 1) each
    return np.stack([np.prod([powers[a][..., e[a]] for a in range(len(e))], axis=0)
                     for e in exponents(s.shape[-1], degree)], axis=-1)


def hessian_of_monomials(dim, degree):
    """Second derivatives at 0 of each monomial of :func:`exponents` (m, dim, dim): 2 on (a, a) for
    s_a^2, 1 on (a, b) and (b, a) for s_a s_b, else 0."""
    out = np.zeros((len(exponents(dim, degree)), dim, dim))
    for k, e in enumerate(exponents(dim, degree)):
        if sum(e) == 2:
            a, b = [axis for axis in range(dim) for _ in range(e[axis])]
            out[k, a, b] = out[k, b, a] = 2.0 if a == b else 1.0
    return out
