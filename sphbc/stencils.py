"""The interior neighbours of boundary particles (stencils) and their flux faces, what closures are fitted on."""
from dataclasses import dataclass

import numpy as np

from .neighbours import query_neighbours, within_group


@dataclass
class Stencil:
    """Interior neighbours j of boundary particles b, with the pair geometry and kernel values."""
    boundary: np.ndarray   # (nb,) particle indices
    indptr: np.ndarray     # (nb+1,)
    indices: np.ndarray    # (nnz,) interior particle indices
    offset: np.ndarray     # (nnz, d) x_j - x_b
    r: np.ndarray          # (nnz,)
    W: np.ndarray          # (nnz,) W(r, h_b)
    dW: np.ndarray         # (nnz,) dW/dr(r, h_b)
    volume: np.ndarray     # (nnz,) V_j
    h: np.ndarray          # (nb,) smoothing length of b

    @property
    def row(self):
        """Row (boundary slot) of each pair."""
        return np.repeat(np.arange(len(self.boundary)), np.diff(self.indptr))

    def sum(self, values):
        """Per-row sums of pair values (nnz, ...) -> (nb, ...)."""
        out = np.zeros((len(self.boundary),) + values.shape[1:])
        np.add.at(out, self.row, values)
        return out

    def counts(self):
        return np.diff(self.indptr)


class StencilBuilder:
    """Makes :class:`Stencil` s for boundary particles among the interior particles of a set; the last
    ones made are kept, for closures rebuilt in time or at each Newton iterate (the particles do not move).
    :meth:`widen` gives some particles a wider support for good (the repair of an unstable operator)."""

    def __init__(self, x, volume, interior, h, kernel, n_threads, group=None):
        self.x, self.volume, self.kernel, self.n_threads = x, volume, kernel, n_threads
        self.h = np.array(h, dtype=float)
        self.group = group           # (N,) ints: only neighbours of a particle's own group (its material)
        self.interior = np.flatnonzero(interior)
        self.x_int = np.ascontiguousarray(x[self.interior])
        self._kept = {}

    def widen(self, particles, factor):
        """Multiply the support radius of ``particles`` by ``factor`` in the stencils made from now on."""
        self.h[particles] *= factor
        self._kept.clear()

    def __call__(self, boundary, factor=1.0):
        key = (boundary.tobytes(), factor)
        if key not in self._kept:
            if len(self._kept) >= 16:
                del self._kept[next(iter(self._kept))]
            self._kept[key] = self._stencil(boundary, factor)
        return self._kept[key]

    def _stencil(self, boundary, factor):
        radius = factor * self.kernel.radius_scale * self.h[boundary]
        indptr, local = query_neighbours(np.ascontiguousarray(self.x[boundary]), np.ascontiguousarray(radius),
                                         self.x_int, np.zeros(len(self.interior)), n_threads=self.n_threads)
        indices = self.interior[local]
        if self.group is not None:
            indptr, keep = within_group(indptr, boundary, indices, self.group)
            indices = indices[keep]
        hb = np.repeat(factor * self.h[boundary], np.diff(indptr))
        offset = self.x[indices] - np.repeat(self.x[boundary], np.diff(indptr), axis=0)
        r = np.linalg.norm(offset, axis=1)
        return Stencil(boundary, indptr, indices, offset, r, self.kernel.W(r, hb), self.kernel.dW_dr(r, hb),
                       self.volume[indices], factor * self.h[boundary])


@dataclass
class Faces:
    """The flux faces of boundary particles: up to F faces a particle (unused slots inactive)."""
    normal: np.ndarray   # (nb, F, d)
    a: np.ndarray        # (nb, F)
    active: np.ndarray   # (nb, F) bool

    def take(self, rows):
        return Faces(self.normal[rows], self.a[rows], self.active[rows])

    def merged(self):
        """Faces of a particle that share one normal (tags ``"a+b"``) as one condition with the mean a and g.

        Returns (faces, weight): the first face of each group stays active with the mean a, and
        ``weight[b, f, g]`` averages the data g of group f, so the merged g_f = sum_g weight[b, f, g] g_g.
        """
        F = self.a.shape[1]
        close = np.abs(self.normal[:, :, None] - self.normal[:, None, :]).max(axis=-1, initial=0.0) < 1e-9
        same = self.active[:, :, None] & self.active[:, None, :] & close
        weight = same / np.maximum(same.sum(axis=2, keepdims=True), 1)
        first = self.active & ~(same & np.tril(np.ones((F, F), bool), -1)).any(axis=2)
        return Faces(self.normal, np.einsum("bfg,bg->bf", weight, self.a), first), weight
