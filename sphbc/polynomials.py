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


def laplacian_of_monomials(dim, degree):
    """Laplacian at 0 of each monomial of :func:`exponents`: 2 for s_a^2, else 0."""
    return np.array([2.0 if sum(e) == 2 and max(e) == 2 else 0.0 for e in exponents(dim, degree)])
