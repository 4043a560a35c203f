r"""Interior operators :math:`L_i \approx \nabla\cdot(k \nabla T)_i = \sum_j w_{ij} (T_j - T_i)` (METHOD.md section 4).

Each built-in exists as a matrix-free compiled loop (``apply``) and as an assembled ``scipy.sparse``
CSR operator (``assemble``); both run the same row code in ``_core._sums``. Rows may be any subset
of the particles (``rows``), so a local particle set plus read-only halo particles works as is.
"""
import abc
import dataclasses
import warnings
from dataclasses import dataclass

import numpy as np
from scipy import sparse

from ._core import _cells, _sums
from .kernels import Kernel
from .messages import plain
from .neighbours import as_positions, as_radius, find_neighbours, query_neighbours, within_group
from .parallel import resolve_threads
from .polynomials import hessian_of_monomials, monomials
from .registry import get, plugin_base, register


@dataclass(frozen=True)
class Pairs:
    """Neighbour rows of ``rows`` among all particles, with the kernel derivative of each pair."""
    x: np.ndarray         # (N, d) positions
    volume: np.ndarray    # (N,)
    conductivity: np.ndarray  # (N,)
    h: np.ndarray         # (N,) smoothing lengths
    rows: np.ndarray      # (n_rows,) int64 particle index of each row
    indptr: np.ndarray    # (n_rows+1,) int64
    indices: np.ndarray   # (nnz,) int32
    dwdr: np.ndarray      # (nnz,) dW/dr(r_ij, (h_i + h_j)/2)
    n_threads: int
    radius_scale: float   # the support is radius_scale * h

    @property
    def shape(self):
        return len(self.rows), len(self.x)


_warned_python_kernels = set()


def pair_kernel_derivative(kernel, x, h, rows, indptr, indices, n_threads):
    """dW/dr for every pair: the C path for built-in kernels, numpy for pure-Python ones."""
    if kernel.c_kernel is not None:
        return _sums.pair_dwdr(kernel.c_kernel, x, h, rows, indptr, indices, n_threads)
    if type(kernel) not in _warned_python_kernels:
        _warned_python_kernels.add(type(kernel))
        warnings.warn(f"kernel {kernel.name!r} has no C fast path; pair sums use numpy (slower)", stacklevel=3)
    i = np.repeat(rows, np.diff(indptr))
    r = np.linalg.norm(x[i] - x[indices], axis=1)
    return np.ascontiguousarray(kernel.dW_dr(r, 0.5 * (h[i] + h[indices])), dtype=float)


def pairs(x, volume, h, kernel, rows=None, conductivity=None, n_threads=None):
    """Build the :class:`Pairs` of ``rows`` (default all particles) for a kernel of support radius_scale*h."""
    h, k, radius, n_threads = _pair_inputs(x, h, kernel, conductivity, n_threads)
    if rows is None:
        rows = np.arange(len(x))
        indptr, indices = find_neighbours(x, radius, n_threads=n_threads)
    else:
        rows = np.ascontiguousarray(rows, dtype=np.int64)
        indptr, indices = query_neighbours(x[rows], radius[rows], x, radius, self_index=rows, n_threads=n_threads)
    return _pairs_of_rows(x, volume, k, h, kernel, rows, indptr, indices, n_threads)


def within(pairs, group):
    """The :class:`Pairs` whose two particles are in one group (``group`` (N,) ints, e.g. the material of
    each particle): a body of several materials is discretised material by material."""
    indptr, keep = within_group(pairs.indptr, pairs.rows, pairs.indices, group)
    if keep.all():
        return pairs
    return dataclasses.replace(pairs, indptr=indptr, indices=np.ascontiguousarray(pairs.indices[keep]),
                               dwdr=np.ascontiguousarray(pairs.dwdr[keep]))


def _pair_inputs(x, h, kernel, conductivity, n_threads):
    """Validated (h, conductivity, support radius, threads) for ``pairs`` and ``apply_in_blocks``."""
    n = len(x)
    if not isinstance(kernel, Kernel):
        raise ValueError(f"kernel must be a Kernel instance; got {kernel!r}")
    get("kernel", kernel, dim=np.shape(x)[1])        # refuses a kernel made for another dimension
    h = as_radius(h, n, "h")
    k = np.ones(n) if conductivity is None else as_radius(conductivity, n, "conductivity")
    with np.errstate(over="ignore"):                   # an overflowing support is reported by as_radius
        radius = as_radius(kernel.radius_scale * h, n, "kernel.radius_scale * h")
    return h, k, radius, resolve_threads(n_threads)


def _pairs_of_rows(x, volume, k, h, kernel, rows, indptr, indices, n_threads):
    dwdr = pair_kernel_derivative(kernel, x, h, rows, indptr, indices, n_threads)
    return Pairs(x, np.ascontiguousarray(volume, dtype=float), k, h, rows, indptr, indices, dwdr, n_threads,
                 float(kernel.radius_scale))


ROWS_PER_BLOCK = 16384


def apply_in_blocks(op, x, volume, h, kernel, T, conductivity=None, n_threads=None, block=ROWS_PER_BLOCK):
    """``op.apply(pairs(x, volume, h, kernel, conductivity=...), T)`` without the whole neighbour list.

    The points are sorted into one cell list; then each block of ``block`` rows gets its neighbour
    rows, kernel derivatives and weights, is applied, and is dropped. Memory is one block's lists
    (about ``block * 20`` pairs in 2D) instead of all pairs, and they stay in cache: half the memory of
    a single evaluation over whole lists and 1.0-1.4x faster (``python benchmarks/bench_operators.py``).
    Every Laplacian works, since rows may be any subset.
    """
    if not (isinstance(block, (int, np.integer)) and block > 0):
        raise ValueError(f"block must be a positive number of rows; got {plain(block)}")
    x = as_positions(x)
    h, k, radius, n_threads = _pair_inputs(x, h, kernel, conductivity, n_threads)
    out = np.empty(len(x))
    if len(x) == 0:
        return out
    cells = _cells.CellList(x, radius, float(radius.max()), x)
    for i0 in range(0, len(x), block):
        i1 = min(len(x), i0 + block)
        indptr, indices = cells.rows(x, radius, None, i0, i1, n_threads)
        block_pairs = _pairs_of_rows(x, volume, k, h, kernel, np.arange(i0, i1), indptr, indices, n_threads)
        out[i0:i1] = op.apply(block_pairs, T)
    return out


@plugin_base("laplacian")
class Laplacian(abc.ABC):
    """Plug-in base: row weights w_ij of div(k grad T) on :class:`Pairs`.

    Subclasses implement ``assemble(pairs) -> scipy.sparse.csr_array (n_rows, N)``; ``apply`` is
    ``assemble(pairs) @ T`` unless a subclass provides a matrix-free loop.
    """

    name = None
    product_rule = False     # the weights are k_i (Laplacian) + grad k . (gradient), neither depending on k
    control_volumes = False  # a control-volume operator: the conditions act on its cells' faces (no closure)
    graded = False           # fit for graded sets: its pair terms take h_ij = (h_i + h_j) / 2 or scale by h_i alone

    @abc.abstractmethod
    def assemble(self, pairs):
        """Sparse operator of shape (n_rows, N)."""

    def assemble_tensor(self, pairs, K):
        """Sparse operator (n_rows, N) of div(K grad T) for a conductivity tensor K (N, d, d) per particle."""
        raise ValueError(f"the {self.name!r} Laplacian takes a scalar conductivity; use consistent or consistent4 "
                         f"for an anisotropic one")

    def split(self, pairs):
        r"""(Lap, [Grad_x, Grad_y, ...]) of an operator with the product rule,
        :math:`\nabla\cdot(k\nabla T)_i = k_i (Lap\,T)_i + (Grad\,k)_i\cdot(Grad\,T)_i`: Lap is the
        operator with k = 1 and Grad_c follows from k = 1 + (x_c - min x_c)/l, whose gradient is e_c / l."""
        if not self.product_rule:
            raise ValueError(f"the {self.name!r} Laplacian does not split into k lap T + grad k . grad T")
        lap = self.assemble(dataclasses.replace(pairs, conductivity=np.ones(len(pairs.x))))
        grads = []
        for c in range(pairs.x.shape[1]):
            coordinate = pairs.x[:, c]
            extent = float(np.ptp(coordinate)) or 1.0
            k = 1.0 + (coordinate - coordinate.min()) / extent
            grads.append(extent * (self.assemble(dataclasses.replace(pairs, conductivity=k))
                                   - sparse.diags_array(k[pairs.rows]) @ lap))
        return lap, grads

    def apply(self, pairs, T):
        """Operator applied to the field T (N,), shape (n_rows,)."""
        return self.assemble(pairs) @ T


class CompiledLaplacian(Laplacian):
    """A Laplacian whose row weights come from a ``_core._sums.PairOperator``."""

    _c_type = None

    def _operator(self, pairs):
        return self._c_type(pairs.x, pairs.volume, pairs.conductivity, pairs.h,
                            pairs.rows, pairs.indptr, pairs.indices, pairs.dwdr)

    def _check(self, pairs, status):
        bad = np.flatnonzero(status)
        if bad.size:
            i = int(pairs.rows[bad[0]])
            count = int(pairs.indptr[bad[0] + 1] - pairs.indptr[bad[0]])
            raise ValueError(f"{self.name} Laplacian: the moment matrix of particle {i} at {pairs.x[i]} is singular "
                             f"({count} neighbours, {bad.size} such particles); increase hdx or check the layout")

    def assemble(self, pairs):
        indptr, indices, data, status = _sums.assemble(self._operator(pairs), pairs.n_threads)
        self._check(pairs, status)
        return sparse.csr_array((data, indices, indptr), shape=pairs.shape)

    def apply(self, pairs, T):
        T = np.ascontiguousarray(T, dtype=float)
        if T.shape != (len(pairs.x),):
            raise ValueError(f"T must have shape ({len(pairs.x)},); got {T.shape}")
        out, status = _sums.apply(self._operator(pairs), T, pairs.n_threads)
        self._check(pairs, status)
        return out


@register("laplacian")
class Voronoi(Laplacian):
    """Two-point fluxes between the particles' Voronoi cells (:mod:`sphbc.control_volume`): conservative, an
    M-matrix, second order on disordered particles; its boundary particles are control volumes whose faces carry
    the conditions, so it takes no closure. Its operator is built from the cells by ``sphbc.assemble``, not from
    kernel pairs."""

    name = "voronoi"
    control_volumes = True
    graded = True

    def assemble(self, pairs):
        raise ValueError("the voronoi operator is made of the particles' cells, not of kernel pairs: build it with "
                         "sphbc.assemble(problem, sphbc.Discretisation(laplacian='voronoi'))")


@register("laplacian")
class Brookshaw(CompiledLaplacian):
    r"""Brookshaw (1985) / Cleary & Monaghan (1999) Laplacian.

    .. math:: L_i = \sum_j V_j \frac{4 k_i k_j}{k_i + k_j} (T_i - T_j)
              \frac{x_{ij}\cdot\nabla_i W_{ij}}{r_{ij}^2 + \eta^2}, \quad \eta^2 = 0.01 h_{ij}^2

    Conservative (pairwise antisymmetric) and flux-continuous at material interfaces, but not
    consistent: about 2 % error on a lattice at hdx = 1.2 and no convergence next to walls without
    ghost particles. Kept for comparison.
    """

    name = "brookshaw"
    graded = True
    _c_type = _sums.Brookshaw


@register("laplacian")
class Consistent(CompiledLaplacian):
    r"""Quadratic-consistent moment Laplacian (in the spirit of FPM/MSPH; METHOD.md section 4).

    Per particle solve :math:`A_i m_i = \sum_j \psi_{ij} (T_j - T_i)` for
    :math:`m = (\nabla T, \partial_c\partial_d T)` with test weights
    :math:`\psi_{ij} = V_j F_{ij} [\delta x; \delta x_c \delta x_d]`, :math:`F_{ij} = x_{ij}\cdot\nabla_i W_{ij}/r^2`,
    :math:`A_i = \sum_j \psi_{ij}\phi(\delta x)^T`. Variable conductivity:
    :math:`\nabla\cdot(k\nabla T) = k_i \Delta T + \nabla k\cdot\nabla T` with both from the same solve
    (exact for quadratic T and linear k). Exact for quadratics on truncated and disordered supports;
    not conservative. For conductivity that jumps at material interfaces make a body of several
    materials (:func:`sphbc.geometry.bodies`, interfaces closed like boundaries); on one particle set
    with a jumping k this form is off by ~10 % there. A conductivity tensor takes the least-squares
    form of :func:`least_squares_conduction` (degree 2).
    """

    name = "consistent"
    product_rule = True
    graded = True

    def assemble_tensor(self, pairs, K):
        """A tensor conductivity: the degree-2 least-squares form of :func:`least_squares_conduction`."""
        return least_squares_conduction(pairs, K, 2, self.name)
    _c_type = _sums.Consistent


@register("laplacian")
class FatehiManzari(CompiledLaplacian):
    r"""Fatehi & Manzari (2011) Laplacian with the corrected gradient and a second-order tensor.

    .. math:: L_i = \sum_j 2 V_j [T_i - T_j - x_{ij}\cdot\widetilde{\nabla T}_i]
              \frac{x_{ij}\cdot(\hat B_i \nabla_i W_{ij})}{r_{ij}^2}

    with :math:`\widetilde{\nabla T}_i = B_i \sum_j V_j (T_j - T_i)\nabla_i W_{ij}`,
    :math:`B_i = [\sum_j V_j (x_j - x_i)\otimes\nabla_i W_{ij}]^{-1}` and the symmetric :math:`\hat B_i`
    solved per particle so that the operator is exact for quadratics where the corrected gradient is:
    on lattices away from walls (tested to round-off). Where the support is truncated (walls) or the
    particles disordered, the corrected gradient of a quadratic is not exact and neither is the
    Laplacian: O(1) errors at and next to walls, about 20 % inside with 20 % disorder (tested).
    Variable conductivity: :math:`k_i L_i + \widetilde{\nabla k}\cdot\widetilde{\nabla T}`.
    """

    name = "fatehi_manzari"
    product_rule = True
    _c_type = _sums.FatehiManzari


@register("laplacian")
class Consistent4(Laplacian):
    r"""Fourth-order consistent Laplacian: generalised moving least squares of total degree 4.

    Row i over its neighbours j within the support :math:`R = ` radius_scale h_i, itself included, with
    scaled offsets :math:`s_j = (x_j - x_i)/R`, the monomials :math:`P_j` of degree <= 4 (15 in 2D, 35 in
    3D) and the Wendland weight :math:`\phi_j = (1 - |s_j|)^4 (1 + 4 |s_j|)`:

    .. math:: w_{ij} = \phi_j P_j \cdot (P^T \Phi P)^{-1} b / R^2,

    b the Laplacian of each monomial at 0 (METHOD.md section 9). Exact for every polynomial of degree 4
    at interior particles, their supports truncated by walls and disordered (tested to 1e-12); the rows
    of boundary particles themselves (half or quarter supports) are ill-conditioned and not used.
    Variable conductivity: :math:`k_i \Delta T + \nabla k\cdot\nabla T` with both gradients from the
    same fit. It needs about
    twice the neighbours of the second-order operators: ``HeatProblem(order=4)`` sets hdx = 1.75 (a
    support of 3.5 dx with the default kernels). numpy, evaluated in blocks of rows.
    """

    name = "consistent4"
    product_rule = True
    graded = True
    degree = 4

    def assemble(self, pairs):
        return least_squares_conduction(pairs, pairs.conductivity, self.degree, self.name)

    def assemble_tensor(self, pairs, K):
        return least_squares_conduction(pairs, K, self.degree, self.name)


ROWS_PER_FIT_BLOCK = 2048


def least_squares_conduction(pairs, conductivity, degree, name):
    r"""The rows of :math:`\nabla\cdot(K\nabla T) = K:\nabla\nabla T + (\nabla\cdot K)\cdot\nabla T` from
    the derivative weights of :func:`derivative_weights` (the gradient of K from the same fit), for a
    scalar conductivity (N,) or a tensor (N, d, d); exact for polynomials T of ``degree`` with K of
    degree 1. Evaluated in blocks of rows."""
    rows, cols, data = [], [], []
    for r0 in range(0, len(pairs.rows), ROWS_PER_FIT_BLOCK):
        r1 = min(len(pairs.rows), r0 + ROWS_PER_FIT_BLOCK)
        J, valid, grad, hessian, cond = derivative_weights(pairs, r0, r1, degree)
        if not (cond < 1e12).all():
            bad = int(np.argmax(~(cond < 1e12)))
            i = int(J[bad, 0])
            raise ValueError(f"{name} Laplacian: the degree-{degree} fit of particle {i} at {pairs.x[i].tolist()} is "
                             f"singular ({int(valid[bad].sum())} particles in its support); increase hdx"
                             + (" (order 4 needs about 2x the neighbours of order 2)" if degree == 4 else ""))
        around = conductivity[np.where(valid, J, 0)] * (valid if conductivity.ndim == 1 else valid[..., None, None])
        if conductivity.ndim == 1:                                        # k lap T + grad k . grad T
            w = (conductivity[J[:, 0]][:, None] * np.einsum("rkcc->rk", hessian)
                 + np.einsum("rc,rkc->rk", np.einsum("rkc,rk->rc", grad, around), grad))
        else:                                                             # (div K)_d = sum_c d_c K_cd
            div_K = np.einsum("rkc,rkcd->rd", grad, around)
            w = np.einsum("rcd,rkcd->rk", conductivity[J[:, 0]], hessian) + np.einsum("rd,rkd->rk", div_K, grad)
        rows.append(np.nonzero(valid)[0] + r0), cols.append(J[valid]), data.append(w[valid])
    if not rows:
        return sparse.csr_array(pairs.shape)
    return sparse.csr_array((np.concatenate(data), (np.concatenate(rows), np.concatenate(cols))), shape=pairs.shape)


def derivative_weights(pairs, r0, r1, degree):
    r"""Weights of the gradient and the second derivatives at the rows r0..r1 of ``pairs`` from a weighted
    least-squares polynomial of total ``degree`` through each row's particle and its neighbours.

    With :math:`R` = radius_scale h_i, :math:`s_j = (x_j - x_i)/R`, the monomials :math:`P_j` and the
    Wendland weight :math:`\phi_j = (1 - |s_j|)^4 (1 + 4|s_j|)`, the derivative weights are
    :math:`\phi_j P_j\cdot(P^T\Phi P)^{-1} b`, b the derivative of each monomial at 0 (METHOD.md
    section 9): exact for every polynomial of that degree, on truncated and disordered supports.

    Returns (J (nr, k) particle of each slot, the row's own in slot 0, -1 unused; valid (nr, k);
    gradient (nr, k, d); second derivatives (nr, k, d, d); condition of each row's fit (nr,)).
    """
    x, d = pairs.x, pairs.x.shape[1]
    start, stop = pairs.indptr[r0], pairs.indptr[r1]
    counts = np.diff(pairs.indptr[r0:r1 + 1])
    nr = r1 - r0
    J = np.full((nr, int(counts.max(initial=0)) + 1), -1, dtype=np.int64)
    J[:, 0] = pairs.rows[r0:r1]
    J[np.repeat(np.arange(nr), counts), np.arange(stop - start) - np.repeat(pairs.indptr[r0:r1] - start, counts)
      + 1] = pairs.indices[start:stop]
    valid = J >= 0
    Jv = np.where(valid, J, 0)
    R = pairs.radius_scale * pairs.h[J[:, 0]]
    s = (x[Jv] - x[J[:, 0]][:, None, :]) / R[:, None, None]
    q = np.linalg.norm(s, axis=-1)
    phi = np.where(valid & (q < 1), (1 - q) ** 4 * (1 + 4 * q), 0.0)
    P = monomials(s, degree)
    m = P.shape[-1]
    rhs = np.zeros((nr, m, d + d * d))
    rhs[:, 1:d + 1, :d] = np.eye(d)                                  # gradient: the linear monomials
    rhs[:, :, d:] = hessian_of_monomials(d, degree).reshape(m, d * d)
    M = np.einsum("rk,rki,rkj->rij", phi, P, P)
    cond = np.linalg.cond(M) if nr else np.zeros(0)
    singular = ~(cond < 1e12)
    M[singular] = np.eye(m)
    W = phi[..., None] * np.einsum("rkm,rmc->rkc", P, np.linalg.solve(M, rhs))
    return (J, valid, W[..., :d] / R[:, None, None], W[..., d:].reshape(nr, -1, d, d) / R[:, None, None, None] ** 2,
            cond)


def gradient(x, h, kernel, rows, degree=2, n_threads=None, factors=(1.0, 1.5, 2.0), group=None):
    r"""Sparse gradient operators :math:`\nabla T_i \approx \sum_j G^c_{ij} T_j` (one (len(rows), N) CSR per
    axis c) from the least-squares polynomial of ``degree`` of :func:`derivative_weights` over every
    particle within the kernel support (boundary particles included): exact for polynomials of that
    degree, at walls and corners too. A row whose fit is rank-deficient gets a support 1.5, then 2
    times wider; ValueError if that is not enough. With ``group`` (N,) only particles of a row's own
    group are used (:func:`within`).
    """
    rows = np.asarray(rows, dtype=np.int64)
    d = x.shape[1]
    parts, todo = [], np.arange(len(rows))
    for factor in factors:
        pr = pairs(x, np.ones(len(x)), factor * np.asarray(h, float), kernel, rows=rows[todo], n_threads=n_threads)
        pr = pr if group is None else within(pr, group)
        J, valid, grad, _, cond = derivative_weights(pr, 0, len(todo), degree)
        ok = cond < 1e12
        slot_row = np.nonzero(valid & ok[:, None])
        parts.append((todo[slot_row[0]], J[slot_row], grad[slot_row]))
        todo = todo[~ok]
        if not todo.size:
            break
    else:
        i = int(rows[todo[0]])
        raise ValueError(f"gradient: the degree-{degree} fit of particle {i} at {x[i].tolist()} is singular even with "
                         f"a {factors[-1]}x wider support; increase hdx or check the layout")
    r, c, w = (np.concatenate(part) for part in zip(*parts))
    return [sparse.csr_array((w[:, a], (r, c)), shape=(len(rows), len(x))) for a in range(d)]


def laplacian(ps, T, kind="consistent", kernel="cubic_spline", hdx=1.2, conductivity=None, n_threads=None):
    r"""Evaluate :math:`\nabla\cdot(k\nabla T)` (:math:`\nabla^2 T` when ``conductivity`` is None) at every particle.

    Evaluated block of rows by block (:func:`apply_in_blocks`), matrix-free for the built-ins; no whole
    neighbour list is stored. ``kind`` is a laplacian name, class or instance; ``kernel`` likewise.
    """
    op = get("laplacian", kind)
    kern = get("kernel", kernel, dim=ps.dim)
    if op.name == "brookshaw" and ps.is_boundary.any():
        warnings.warn("the brookshaw Laplacian does not converge next to walls with truncated supports "
                      "(boundary particles and no ghosts); use 'consistent' for accuracy", stacklevel=2)
    if not (np.isfinite(hdx) and hdx > 0):
        raise ValueError(f"hdx={plain(hdx)} must be positive (typically 1.2 to 2)")
    T = np.asarray(T, dtype=float)
    if T.shape != (ps.n,) or not np.isfinite(T).all():
        raise ValueError(f"T must be a finite array of shape ({ps.n},); got shape {T.shape}")
    if ps.graded and not op.graded:
        raise ValueError(f"the {op.name!r} Laplacian is not fit for graded sets (Laplacian.graded); use 'consistent'")
    return apply_in_blocks(op, ps.x, ps.volume, hdx * ps.spacing, kern, T, conductivity=conductivity,
                           n_threads=n_threads)
