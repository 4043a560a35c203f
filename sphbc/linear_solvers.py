"""Sparse linear solvers for implicit steps and steady solves: plug-ins of kind ``linear_solver``.

A solver prepares a matrix once (an LU factorisation, a preconditioner) and then solves with it for
every right-hand side; the implicit integrators keep what a solver prepared for the two most recent
matrices. ``direct`` (SuperLU), ``krylov`` (GMRES with ILU or Jacobi), ``amg`` (GMRES preconditioned by
pyamg's smoothed or root-node aggregation, which handles the non-symmetric SPH matrices; conjugate gradients
for symmetric ones) and ``auto``
(the default: by dimension and size, at the crossover ``benchmarks/bench_linear_solvers.py`` measures).
"""
import abc
import importlib.util
import time
import warnings

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import LinearOperator, gmres, spilu, splu

from .messages import plain
from .registry import get, plugin_base, register


class LinearSolverError(ValueError):
    """An iterative solve that did not reach its tolerance, or a singular matrix."""


DIVERGED = 1e6      # conjugate gradients stop where the residual grows this many times


class _Diverged(Exception):
    """Raised inside pyamg's conjugate gradients to stop them."""


class NotConverged(LinearSolverError):
    """An iterative solve that ran out of its iteration or time budget, or stagnated."""


class _Stop(Exception):
    """Raised from GMRES's callback to stop it with the iterate x."""

    def __init__(self, x, reason):
        super().__init__(reason)
        self.x, self.reason = x.copy(), reason


@plugin_base("linear_solver")
class LinearSolver(abc.ABC):
    """Plug-in base: ``prepare(A)`` returns ``solve(b) -> x`` for the sparse square matrix A.

    Parameters
    ----------
    dim : int, optional
        Space dimension of the problem, for solvers that choose by it.
    rtol : float
        Iterative solvers stop at a residual ``|b - A x| <= rtol |b|``. The default 1e-11 keeps the
        answer within 1e-8 (relative) of the direct one for the matrices of implicit steps (tested),
        far below any time-discretisation error.
    maxiter : int
        Krylov iterations allowed to one solve of an iterative solver before it raises
        :class:`NotConverged`.
    max_seconds : float
        Wall-clock time allowed to one iterative solve (checked at each GMRES restart) before it raises
        :class:`NotConverged`.
    """

    name = None

    def __init__(self, dim=None, rtol=1e-11, maxiter=5000, max_seconds=300.0):
        if not (isinstance(rtol, (int, float)) and 0 < rtol < 1):
            raise ValueError(f"rtol={plain(rtol)} must be a number between 0 and 1 (e.g. 1e-11)")
        if not (isinstance(maxiter, (int, np.integer)) and maxiter > 0):
            raise ValueError(f"maxiter={plain(maxiter)} must be a positive whole number")
        if not (isinstance(max_seconds, (int, float)) and max_seconds > 0):
            raise ValueError(f"max_seconds={plain(max_seconds)} must be a positive number of seconds")
        self.dim, self.rtol, self.maxiter, self.max_seconds = dim, float(rtol), int(maxiter), float(max_seconds)

    @abc.abstractmethod
    def prepare(self, A):
        """A callable ``solve(b) -> x`` for the sparse matrix ``A``, built once and reused."""


@register("linear_solver")
class Direct(LinearSolver):
    """Sparse LU (SuperLU, ``scipy.sparse.linalg.splu``): exact to round-off; fill-in grows fast in 3D."""

    name = "direct"

    def prepare(self, A):
        try:
            return splu(sparse.csc_matrix(A)).solve
        except RuntimeError as exc:              # "Factor is exactly singular"
            raise LinearSolverError(f"the matrix is singular ({exc})") from None


class Iterative(LinearSolver):
    r"""Restarted GMRES(50) (``scipy.sparse.linalg.gmres``) with the preconditioner of ``preconditioner(A)``.

    A solve stops at :math:`|b - A x| \le \max(rtol\,|b|, 10\,\epsilon\,\| |A| |x| \|)`: the second
    term is the round-off level of the residual of any computed x (a sparse LU's is about
    :math:`2\epsilon\,\| |A| |x| \|`), which exceeds rtol |b| for large stiff matrices (about 1e-10 |b| at
    2.5e5 particles in 2D), where GMRES would otherwise restart for ever. It fails
    (:class:`NotConverged`) after ``maxiter`` iterations, ``max_seconds``, or a restart that does not
    lower the residual by 1 %.
    """

    restart = 50

    @abc.abstractmethod
    def preconditioner(self, A):
        """An operator approximating A^-1, or None."""

    def prepare(self, A):
        A = sparse.csr_matrix(A)
        M = self.preconditioner(A)
        magnitude = abs(A)

        def solve(b):
            start, norm_b, checks = time.perf_counter(), max(np.linalg.norm(b), 1e-300), []

            def check(x):                       # after every restart: stop on success or on a spent budget
                residual = np.linalg.norm(b - A @ x)
                reason = None
                if residual <= 10 * np.finfo(float).eps * np.linalg.norm(magnitude @ np.abs(x)):
                    reason = "converged"
                elif (len(checks) + 1) * self.restart >= self.maxiter:
                    reason = f"maxiter={self.maxiter} reached"
                elif time.perf_counter() - start > self.max_seconds:
                    reason = f"max_seconds={plain(self.max_seconds)} exceeded"
                elif not np.isfinite(residual) or (checks and residual > 0.99 * checks[-1]):
                    reason = "stagnated: a restart did not lower the residual"
                checks.append(residual)
                if reason:
                    raise _Stop(x, reason)

            try:
                x, _ = gmres(A, b, rtol=self.rtol, atol=0.0, M=M, restart=self.restart, maxiter=self.maxiter,
                             callback=check, callback_type="x")
                reason = "converged" if np.linalg.norm(b - A @ x) <= self.rtol * norm_b else "maxiter reached"
            except _Stop as stop:
                x, reason = stop.x, stop.reason
            if reason == "converged" and np.isfinite(x).all():
                return x
            residual = np.linalg.norm(b - A @ x) / norm_b
            raise NotConverged(
                f"linear solver {self.name!r} failed: GMRES({self.restart}) reached a relative residual of "
                f"{residual:.3g} (asked {self.rtol:.3g}) after {len(checks)} restarts ({len(checks) * self.restart} "
                f"iterations at most) in {time.perf_counter() - start:.1f} s ({reason}); use "
                f"linear_solver='direct' (sparse LU), another preconditioner, or raise maxiter / max_seconds")

        return solve


@register("linear_solver")
class Krylov(Iterative):
    """GMRES with an incomplete LU (``scipy.sparse.linalg.spilu``) or a Jacobi (diagonal) preconditioner."""

    name = "krylov"

    def __init__(self, dim=None, rtol=1e-11, maxiter=5000, max_seconds=300.0, preconditioner="ilu"):
        super().__init__(dim, rtol, maxiter, max_seconds)
        if preconditioner not in ("ilu", "jacobi"):
            raise ValueError(f"preconditioner={plain(preconditioner)} is unknown; use 'ilu' or 'jacobi'")
        self.kind = preconditioner

    def preconditioner(self, A):
        if self.kind == "jacobi":
            inverse = 1.0 / A.diagonal()
            return LinearOperator(A.shape, lambda v: inverse * v.ravel())
        ilu = spilu(sparse.csc_matrix(A), drop_tol=1e-4, fill_factor=10)
        return LinearOperator(A.shape, ilu.solve)


@register("linear_solver")
class AMG(Iterative):
    """GMRES preconditioned by one V-cycle of pyamg's algebraic multigrid, built once per matrix.

    ``aggregation="smoothed"`` (default) or ``"rootnode"``, both in their non-symmetric form; a symmetric matrix
    (the control-volume systems, ``laplacian="voronoi"``) is solved by conjugate gradients with its symmetric
    hierarchy instead. The non-symmetric hierarchy
    is built from :func:`lumped` ``(A, drop)``, the matrix without its weak off-diagonal entries (the outer
    shell of an SPH support); GMRES iterates with the whole A, so only the number of iterations depends on
    ``drop`` (0 keeps every entry). ``python benchmarks/bench_linear_solvers.py`` measures what it saves.
    Needs the optional package pyamg (``pip install "sphbc[amg]"``).
    """

    name = "amg"

    def __init__(self, dim=None, rtol=1e-11, maxiter=5000, max_seconds=300.0, aggregation="smoothed", drop=0.05):
        super().__init__(dim, rtol, maxiter, max_seconds)
        if aggregation not in ("smoothed", "rootnode"):
            raise ValueError(f"aggregation={plain(aggregation)} is unknown; use 'smoothed' or 'rootnode'")
        if not (isinstance(drop, (int, float)) and 0 <= drop < 1):
            raise ValueError(f"drop={plain(drop)} must be a number in [0, 1) (0 keeps every entry)")
        self.drop = float(drop)
        if not amg_available():
            raise ValueError("linear_solver='amg' needs pyamg: pip install pyamg (or \"sphbc[amg]\"); or use "
                             "linear_solver='krylov' or 'direct'")
        self.aggregation = aggregation
        self.solves = self.iterations = 0       # conjugate-gradient solves so far and their iterations

    def hierarchy(self, A, symmetry):
        """pyamg's multigrid hierarchy of A (``symmetry`` "symmetric" or "nonsymmetric"), the same every time; the
        symmetric smoothed aggregation with energy-minimising prolongators (with pyamg's default, Jacobi's, CG
        stalls on the cells of disordered particles: above 500 iterations at 1e6 in 2D, against 20)."""
        import pyamg
        build = pyamg.smoothed_aggregation_solver if self.aggregation == "smoothed" else pyamg.rootnode_solver
        options = {"smooth": "energy"} if symmetry == "symmetric" and self.aggregation == "smoothed" else {}
        saved = np.random.get_state()          # pyamg's spectral-radius estimates start from np.random.rand: a
        np.random.seed(0)                      # fixed start makes the hierarchy, so the run, the same every time
        try:
            return build(narrow(sparse.csr_matrix(A)), symmetry=symmetry, **options)   # int32 indices, as pyamg's
        finally:
            np.random.set_state(saved)         # the caller's random stream is left as it was

    def preconditioner(self, A):
        return self.hierarchy(lumped(A, self.drop), "nonsymmetric").aspreconditioner(cycle="V")

    def prepare(self, A):
        """GMRES with the V-cycle, or for a symmetric A (the control-volume systems) conjugate gradients with the
        symmetric hierarchy of A itself (``solves`` and their ``iterations`` counted)."""
        A = sparse.csr_matrix(A)
        if not symmetric(A):
            return super().prepare(A)
        ml = self.hierarchy(A, "symmetric")

        def solve(b):
            residuals = []

            def watch(_):
                if not residuals[-1] <= DIVERGED * residuals[0]:           # (NaN too)
                    raise _Diverged

            try:
                x = ml.solve(b, tol=self.rtol, accel="cg", maxiter=self.maxiter, residuals=residuals, callback=watch)
            except _Diverged:
                raise NotConverged(f"linear solver {self.name!r} failed: conjugate gradients diverged (the residual "
                                   f"grew {residuals[-1] / residuals[0]:.3g} times in {len(residuals) - 1} "
                                   f"iterations: the multigrid hierarchy does not precondition this system, as at a "
                                   f"large contrast of conductivities); use linear_solver='direct'") from None
            self.solves, self.iterations = self.solves + 1, self.iterations + len(residuals) - 1
            residual = np.linalg.norm(b - A @ x)
            if np.isfinite(x).all() and residual <= max(10 * self.rtol * np.linalg.norm(b),
                                                         10 * np.finfo(float).eps * np.linalg.norm(abs(A) @ abs(x))):
                return x
            raise NotConverged(f"linear solver {self.name!r} failed: conjugate gradients reached a relative residual "
                               f"of {residual / max(np.linalg.norm(b), 1e-300):.3g} (asked {self.rtol:.3g}) after "
                               f"{len(residuals) - 1} iterations; use linear_solver='direct' or raise maxiter")

        return solve


def narrow(M):
    """The CSR matrix M with int32 indices where they fit: a third less memory, faster products."""
    if M.nnz < 2**31 and max(M.shape) < 2**31:
        M.indices, M.indptr = M.indices.astype(np.int32, copy=False), M.indptr.astype(np.int32, copy=False)
    return M


def lumped(A, drop):
    """A copy of the CSR matrix A whose off-diagonal entries below ``drop`` times the largest off-diagonal
    magnitude of their row are added to the diagonal instead (row sums kept), for a cheaper
    preconditioner."""
    counts = np.diff(A.indptr)
    rows = np.repeat(np.arange(A.shape[0], dtype=A.indices.dtype), counts)
    off = np.abs(A.data)
    off[A.indices == rows] = 0.0
    largest = np.zeros(A.shape[0])
    filled = counts > 0
    largest[filled] = np.maximum.reduceat(off, A.indptr[:-1][filled])
    weak = off < np.repeat(drop * largest, counts)
    weak &= off > 0
    del off                                      # the temporaries are of the size of A: freed as soon as used
    lump = np.bincount(rows[weak], A.data[weak], minlength=A.shape[0]).astype(float)
    del rows
    data = A.data.copy()
    data[weak] = 0.0
    kept = sparse.csr_matrix((data, A.indices.copy(), A.indptr.copy()), shape=A.shape)
    del data, weak
    kept.eliminate_zeros()
    return (kept + sparse.diags(lump)).tocsr()


MPI_EXTRA = ("install the extra 'mpi' (petsc4py and mpi4py against the system's PETSc and MPI; README, "
             "'Distributed runs'): e.g. apt-get install petsc-dev, then PETSC_DIR=/usr/lib/petsc pip install "
             "--no-build-isolation \"sphbc[mpi]\"")


class MissingExtra(ImportError, ValueError):
    """A feature asked for needs an optional extra that is not installed (the message says which)."""


def symmetric(A):
    """Whether the sparse matrix A equals its transpose to 1e-14 of its largest entry."""
    return abs(A - A.T).max() <= 1e-14 * abs(A).max()


def petsc(options=()):
    """The petsc4py ``PETSc`` module, initialised once (with the command-line ``options``, e.g. -ksp_type cg,
    added to PETSc's options database)."""
    try:
        import petsc4py
        petsc4py.init()
        from petsc4py import PETSc
    except ImportError:
        raise MissingExtra(f"PETSc is not installed: {MPI_EXTRA}") from None
    if options:
        PETSc.Options().insertString(" ".join(options))
    return PETSc


@register("linear_solver")
class Petsc(LinearSolver):
    """PETSc's Krylov solvers (KSP) on a PETSc matrix, serial or distributed (MPIAIJ); the solver of runs on
    several ranks. By default GMRES(100) with PETSc's algebraic multigrid (``gamg``; ``pc_type="hypre"`` for
    BoomerAMG where PETSc has it), or, on a symmetric matrix (flagged so; the control-volume systems), conjugate
    gradients (``ksp_type`` names one for all; PETSc takes the side of the preconditioner that the method's
    unpreconditioned norm allows: right for GMRES, left for CG), stopped at ``|b - A x| <= rtol |b|`` as the other
    solvers; PETSc's options database (``-ksp_type``, ``-pc_type``, ``-ksp_monitor``, ... on the command line or in
    PETSC_OPTIONS) overrides these."""

    name = "petsc"

    def __init__(self, dim=None, rtol=1e-11, maxiter=1000, ksp_type=None, pc_type="gamg"):
        super().__init__(dim, rtol, maxiter)
        self.ksp_type, self.pc_type = ksp_type, pc_type
        self.solves = self.iterations = 0       # solves so far and their Krylov iterations

    def method(self, A):
        """The KSP type for the PETSc matrix A: ``ksp_type``, else CG where A is flagged symmetric, else GMRES."""
        return self.ksp_type or ("cg" if all(A.isSymmetricKnown()) else "gmres")

    def prepare(self, A):
        PETSc = petsc()
        if sparse.issparse(A):
            A = narrow(sparse.csr_array(A))
            flagged = symmetric(A)
            A = PETSc.Mat().createAIJ(size=A.shape, csr=(A.indptr, A.indices, A.data), comm=PETSc.COMM_SELF)
            A.setOption(PETSc.Mat.Option.SYMMETRIC, flagged)
        ksp_type = self.method(A)
        ksp = PETSc.KSP().create(A.getComm())
        ksp.setOperators(A)
        ksp.setType(ksp_type)
        ksp.getPC().setType(self.pc_type)
        if ksp_type == "gmres":
            ksp.setGMRESRestart(100)
        ksp.setNormType(PETSc.KSP.NormType.UNPRECONDITIONED)
        ksp.setTolerances(rtol=self.rtol, atol=0.0, max_it=self.maxiter)
        ksp.setFromOptions()
        ksp.setUp()
        x, b = A.createVecs()

        def solve(rhs):
            b.array[:] = rhs
            ksp.solve(b, x)
            self.solves, self.iterations = self.solves + 1, self.iterations + ksp.getIterationNumber()
            if ksp.getConvergedReason() < 0 or not np.isfinite(x.norm()):     # both the same on every rank
                raise LinearSolverError(
                    f"linear solver 'petsc' ({ksp.getType()}, {ksp.getPC().getType()}) stopped after "
                    f"{ksp.getIterationNumber()} iterations at a residual of {ksp.getResidualNorm():.3g} (reason "
                    f"{ksp.getConvergedReason()}); try -pc_type hypre or raise maxiter")
            return x.array.copy()

        return solve


def amg_available():
    """Whether pyamg is installed."""
    return importlib.util.find_spec("pyamg") is not None


@register("linear_solver")
class Auto(LinearSolver):
    """``direct`` below ``CROSSOVER[dim]`` unknowns (and in 1D), ``amg`` above when pyamg is installed.

    Measured by ``python benchmarks/bench_linear_solvers.py`` (backward-Euler matrices of a Robin box with
    lsq2, set-up plus the run's default number of steps, one thread): in 3D AMG took 1.8x the LU's time
    at 1331 unknowns, 0.42x at 3375 and 0.13x at 13824 (LU fill-in). In 2D the LU's cheaper solves keep
    it ahead over the default 2000 steps (AMG 1.4x slower at 4e4 and at 9e4 unknowns), while for 10 steps
    AMG is 5x faster at 9e4; the LU's set-up (5.5 s at 4e4, 16 s at 9e4, growing like N^1.3-1.5) and
    memory decide above 2e5. For few large steps in 2D pass ``linear_solver="amg"``. An amg solve that fails
    (:class:`NotConverged`) is done again by the LU up to ``FALLBACK[dim]`` unknowns, with a warning.
    """

    name = "auto"
    CROSSOVER = {1: np.inf, 2: 2e5, 3: 3000}
    FALLBACK = {2: 3e5, 3: 3e4}       # up to these sizes a failed iterative solve is done again by sparse LU

    def prepare(self, A):
        chosen = self.choice(A.shape[0])
        solve = chosen.prepare(A)
        if chosen.name == "direct" or A.shape[0] > self.FALLBACK.get(self.dim, 0):
            return solve
        lu = []

        def guarded(b):
            if not lu:
                try:
                    return solve(b)
                except NotConverged as exc:
                    warnings.warn(f"{exc}; solving by sparse LU instead", stacklevel=2)
                    lu.append(get("linear_solver", "direct").prepare(A))
            return lu[0](b)

        return guarded

    def choice(self, n):
        """The solver for a matrix of n unknowns."""
        limit = self.CROSSOVER.get(self.dim, self.CROSSOVER[3])
        name = "amg" if n >= limit and amg_available() else "direct"
        return get("linear_solver", name, dim=self.dim, rtol=self.rtol, maxiter=self.maxiter,
                   max_seconds=self.max_seconds)
