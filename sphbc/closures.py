r"""The closures that give boundary particles their temperature from interior neighbours (METHOD.md section 5).

A closure turns a condition :math:`n\cdot\nabla T = a T + g` (:mod:`sphbc.conditions`) into a row of
:math:`T_b = \sum_j P_{bj} T_j + \sum_f G_{bf} g_{bf}` over interior neighbours j only: every closure is linear.

Faces that meet: where any face of a particle is Dirichlet, Dirichlet wins (mean of the Dirichlet
values); a closure named on a condition wins over the problem's default there (two different named
closures may not meet); flux faces combine for the normal-based closures as
:math:`n_c = \sum_f n_f/|\sum_f n_f|`, :math:`a_c = \sum_f a_f/|\sum_f n_f|`, :math:`g_c = \sum_f g_f/|\sum_f n_f|`
(exact when every face condition holds); ``lsq2`` imposes each face condition exactly.
"""
import abc

import numpy as np

from .messages import plain
from .polynomials import exponents, monomials
from .registry import plugin_base, register


@plugin_base("closure")
class Closure(abc.ABC):
    """Plug-in base: rows T_b = sum_j P_bj T_j + sum_f G_bf g_bf over interior neighbours.

    Subclasses implement ``fit(stencil, faces, **options) -> (data (nnz,), G (nb, F), ok (nb,))`` for the
    :class:`~sphbc.stencils.Stencil` and :class:`~sphbc.stencils.Faces` of some boundary particles; ``ok`` marks
    the rows whose local problem was well posed. The base tries ``attempts`` in turn (a support ``factor`` and the
    options for ``fit``) on the rows still failing, so a particle with too few neighbours gets a wider support.
    """

    name = None
    planar_only = False
    exact_for_linear_fields = False    # whatever the direction of the condition (a co-normal K n too)
    attempts = ({"factor": 1.0}, {"factor": 1.5}, {"factor": 2.0})

    @abc.abstractmethod
    def fit(self, st, faces, **options):
        """(data, G, ok) of the closure rows of the stencil's boundary particles."""

    def rows(self, build, boundary, faces):
        """(indptr, indices, data, G) for ``boundary``; ``build(particles, factor)`` makes a Stencil."""
        todo, parts = np.arange(len(boundary)), []
        for attempt in self.attempts:
            options = dict(attempt)
            factor = options.pop("factor")
            st = build(boundary[todo], factor)
            data, G, ok = self.fit(st, faces.take(todo), **options)
            if not parts and ok.all():
                return st.indptr, st.indices, data, G
            parts.append((st, data, G, ok))
            todo = todo[~ok]
            if not todo.size:
                return _merge(boundary, parts)
        i = boundary[todo[0]]
        raise ValueError(f"closure {self.name!r}: boundary particle {i} at {plain(np.round(build.x[i], 12))} has too "
                         f"few interior neighbours for a well-posed closure, even with a {factor}x wider support "
                         f"({todo.size} particles affected); increase hdx or refine the particles")


class NormalClosure(Closure):
    """A closure along one (combined) normal: subclasses implement ``normal_rows(st, n, a)``."""

    min_neighbours = 1

    @abc.abstractmethod
    def normal_rows(self, st, n, a):
        """(data (nnz,), G (nb,), ok (nb,)) for unit normals n (nb, d) and n.grad T = a T + g."""

    def fit(self, st, faces):
        total = (faces.normal * faces.active[..., None]).sum(axis=1)
        length = np.linalg.norm(total, axis=1)
        data, G, ok = self.normal_rows(st, total / length[:, None], (faces.a * faces.active).sum(axis=1) / length)
        return data, (G / length)[:, None] * faces.active, ok & (st.counts() >= self.min_neighbours)


@register("closure")
class Esmaili(NormalClosure):
    r"""Esmaili Sikarudi & Nikseresht (2016): normal SPH gradient with diagonal normalisation.

    .. math:: \sum_j c_j (T_j - T_b) = S (a T_b + g),\ c_j = V_j n\cdot\nabla_b W_{bj},\ S = \sum_j c_j s_j
              \ \Rightarrow\ T_b = \frac{\sum_j c_j T_j - S g}{\sum_j c_j + S a}

    with :math:`s_j = (x_j - x_b)\cdot n`. For Robin on planar and convex walls the weights are
    non-negative, a convex combination of interior values and T_inf; on concave walls (the inner wall of
    an annulus) some are slightly negative (-7e-5 at r_inner = 0.1, dx = 0.05; tested).
    """

    name = "esmaili"

    def coefficients(self, st, n):
        """(c_j, ok): c_j = V_j n . grad_b W_bj with grad_b W_bj = W'(r) (x_b - x_j)/r."""
        nj = np.repeat(n, st.counts(), axis=0)
        return -st.volume * st.dW / st.r * np.einsum("pd,pd->p", st.offset, nj), np.ones(len(n), bool)

    def normal_rows(self, st, n, a):
        c, ok = self.coefficients(st, n)
        s = np.einsum("pd,pd->p", st.offset, np.repeat(n, st.counts(), axis=0))
        S = st.sum(c * s)
        D = st.sum(c) + S * a
        ok = ok & (D != 0)
        D = np.where(ok, D, 1.0)
        return c / np.repeat(D, st.counts()), -S / D, ok


@register("closure")
class EsmailiCorrected(Esmaili):
    r"""Esmaili closure with the fully corrected gradient :math:`c_j = V_j n\cdot M_b^{-1}\nabla_b W_{bj}`,
    :math:`M_b = \sum_j V_j \nabla_b W_{bj}\otimes(x_j - x_b)`: exact for every linear field."""

    name = "esmaili_corrected"
    exact_for_linear_fields = True
    max_condition = 1e10

    def coefficients(self, st, n):
        """(c_j, ok); ok is False where M_b is singular (the neighbours do not span the space)."""
        grad = (-st.dW / st.r)[:, None] * st.offset * st.volume[:, None]       # V_j grad_b W_bj
        M = st.sum(np.einsum("pa,pb->pab", grad, st.offset))
        cond = np.linalg.cond(M) if len(M) else np.zeros(0)
        ok = np.isfinite(cond) & (cond < self.max_condition)
        M[~ok] = np.eye(M.shape[1])
        y = np.linalg.solve(M, n[..., None])[..., 0]
        return np.einsum("pd,pd->p", grad, np.repeat(y, st.counts(), axis=0)), ok


@register("closure")
class MLS1D(NormalClosure):
    r"""The paper's comparator: 1D moving least squares along the normal.

    Fit :math:`T = A + B s` with weights :math:`W_{bj}` under :math:`B = a A + g`:
    :math:`T_b = A = \sum_j W_{bj} u_j (T_j - g s_j) / \sum_j W_{bj} u_j^2`, :math:`u_j = 1 + a s_j`.
    """

    name = "mls1d"

    def normal_rows(self, st, n, a):
        s = np.einsum("pd,pd->p", st.offset, np.repeat(n, st.counts(), axis=0))
        u = 1 + np.repeat(a, st.counts()) * s
        den = st.sum(st.W * u * u)
        ok = den > 0
        den = np.where(ok, den, 1.0)
        return st.W * u / np.repeat(den, st.counts()), -st.sum(st.W * u * s) / den, ok


@register("closure")
class Ghost(NormalClosure):
    r"""Classic mirrored virtual particles (planar walls only).

    Each interior neighbour j at wall distance :math:`d_j` has a mirror with
    :math:`T_m = T_j + 2 d_j \partial_n T`, the condition taken at the wall value
    :math:`(T_j + T_m)/2`; the boundary particle takes the Shepard average of
    :math:`(T_j + T_m)/2 = (T_j + d_j g)/(1 - d_j a)` with weights :math:`V_j W_{bj}`
    (mirror and particle are equidistant from b). Curved walls raise ValueError.
    """

    name = "ghost"
    planar_only = True

    def normal_rows(self, st, n, a):
        d = -np.einsum("pd,pd->p", st.offset, np.repeat(n, st.counts(), axis=0))
        omega = st.volume * st.W
        total = st.sum(omega)
        ok = total > 0
        scale = np.repeat(np.where(ok, total, 1.0), st.counts()) * (1 - np.repeat(a, st.counts()) * d)
        return omega / scale, st.sum(omega * d / scale), ok


@register("closure")
class LSQ2(Closure):
    r"""Second-order closure: weighted least-squares quadratic around x_b with the face conditions exact.

    Minimise :math:`\sum_j W_{bj} (\phi_j\cdot u - T_j)^2` over :math:`u = (T_b, \nabla T, \nabla\nabla T)`
    subject to :math:`n_f\cdot\nabla T = a_f T_b + g_f` for every flux face f (faces that share one
    normal, as tags ``"a+b"`` give, count once with their mean a and g). It is solved through the QR
    factors of :math:`W^{1/2}\Phi` and the augmented system of the constrained problem (Bjorck, Numerical
    Methods for Least Squares Problems, SIAM 1996, section 5.1), so round-off grows with the condition of
    the fit, not its square. The rank of the local fit is checked (the condition of the normal equations,
    below ``max_condition``): a rank-deficient particle gets a support 1.5, 2, 2.5, then 3.5 times wider
    (the corner of a 26-degree wedge needs 3.5), and if that is not enough a linear fit.
    """

    name = "lsq2"
    exact_for_linear_fields = True
    max_condition = 1e10
    attempts = tuple({"factor": f, "degree": 2} for f in (1.0, 1.5, 2.0, 2.5, 3.5)) + (
        {"factor": 1.5, "degree": 1}, {"factor": 2.0, "degree": 1})

    def fit(self, st, faces, degree):
        """(data, G, ok) of the constrained fits of ``degree`` for every row of the stencil."""
        faces, weight = faces.merged()          # two identical constraints would make the fit singular
        counts = st.counts()
        d = faces.normal.shape[2]
        nb, kmax = len(st.boundary), max(int(counts.max(initial=0)), len(exponents(d, degree)))
        slot = np.arange(len(st.indices)) - np.repeat(st.indptr[:-1], counts)
        s = np.zeros((nb, kmax, d))
        w = np.zeros((nb, kmax))
        s[st.row, slot] = st.offset / np.repeat(st.h, counts)[:, None]
        w[st.row, slot] = st.W
        peak = w.max(axis=1, keepdims=True)
        w /= np.where(peak > 0, peak, 1.0)           # each row's weights up to 1: the fit is unit-free
        phi = monomials(s, degree) * (w > 0)[..., None]
        m, F = phi.shape[2], faces.a.shape[1]
        q, r = np.linalg.qr(np.sqrt(w)[..., None] * phi)      # sqrt(W) phi = Q R: no normal equations
        C = np.zeros((nb, F, m))
        C[:, :, 0] = -faces.a * st.h[:, None]
        C[:, :, 1:1 + d] = faces.normal
        C *= faces.active[..., None]
        kkt = np.zeros((nb, m + F, m + F))           # the normal-equation system: its condition decides the rank
        kkt[:, :m, :m] = np.swapaxes(r, 1, 2) @ r
        kkt[:, :m, m:] = np.swapaxes(C, 1, 2)
        kkt[:, m:, :m] = C
        kkt[:, m:, m:] = np.eye(F) * ~faces.active[:, None, :]
        cond = np.linalg.cond(kkt) if nb else np.zeros(0)
        ok = np.isfinite(cond) & (cond < self.max_condition) & (counts >= m - faces.active.sum(axis=1))
        scale = 1.0 / np.maximum(np.linalg.norm(C, axis=2), 1.0)   # unit constraint rows (h -> inf stays posed)
        C *= scale[..., None]
        aug = np.zeros((nb, 2 * m + F, 2 * m + F))
        aug[:, :m, :m] = np.eye(m)
        aug[:, :m, m:2 * m] = r
        aug[:, m:2 * m, :m] = np.swapaxes(r, 1, 2)
        aug[:, m:2 * m, 2 * m:] = np.swapaxes(C, 1, 2)
        aug[:, 2 * m:, m:2 * m] = C
        aug[:, 2 * m:, 2 * m:] = np.eye(F) * ~faces.active[:, None, :]
        e0 = np.zeros((nb, 2 * m + F))
        e0[:, m] = 1.0
        aug[~ok] = np.eye(2 * m + F)
        z = np.linalg.solve(aug, e0[..., None])[..., 0]       # aug is symmetric: T_b = z . (Q^T sqrt(W) T, 0, g)
        data = (np.sqrt(w) * np.einsum("bkm,bm->bk", q, z[:, :m]))[st.row, slot]
        G = z[:, 2 * m:] * scale * st.h[:, None] * faces.active
        return data, np.einsum("bf,bfg->bg", G, weight), ok


@register("closure")
class LSQ4(LSQ2):
    """Fourth-order closure: the constrained least-squares fit of lsq2 with a polynomial of degree 4.

    The fit needs more neighbours: the support is first 9/7 of the interior one (4.5 dx with order=4's
    3.5 dx, METHOD.md section 9), then 1.2x and 1.44x that; where degree 4 stays rank-deficient, degree 3,
    then 2 (the rank check of lsq2).
    """

    name = "lsq4"
    max_condition = 1e7         # degree-4 fits accepted up to 1e10 made coarse disordered sets unstable
    attempts = tuple({"factor": 9 / 7 * grow, "degree": degree}
                     for degree, grows in ((4, (1.0, 1.2, 1.44)), (3, (1.44,)), (2, (1.44, 2.0))) for grow in grows)


def _segments(indptr, rows):
    """Positions in a CSR of the entries of ``rows``, concatenated, and the row lengths."""
    counts = indptr[rows + 1] - indptr[rows]
    starts = np.repeat(indptr[rows] - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts)
    return np.arange(counts.sum()) + starts, counts


def _merge(boundary, parts):
    """Join closure rows fitted for subsets (the rows where ``ok``) back in the order of ``boundary``."""
    order = np.argsort(boundary)
    position, indices, data, lengths, G = [], [], [], [], []
    for st, d, g, ok in parts:
        rows = np.flatnonzero(ok)
        take, counts = _segments(st.indptr, rows)
        position.append(order[np.searchsorted(boundary[order], st.boundary[rows])])
        indices.append(st.indices[take]), data.append(d[take]), lengths.append(counts), G.append(g[rows])
    position, lengths = np.concatenate(position), np.concatenate(lengths)
    rank = np.argsort(position)
    indptr = np.concatenate([[0], np.cumsum(lengths[rank])]).astype(np.int64)
    joined_ptr = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    take, _ = _segments(joined_ptr, rank)
    return indptr, np.concatenate(indices)[take], np.concatenate(data)[take], np.concatenate(G)[rank]
