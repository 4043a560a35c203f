r"""Runs on several MPI ranks with PETSc: subdomains, halos and the distributed system.

Every rank holds the particle set (positions, faces, data: O(N) each) and splits it the same way into
subdomains by recursive coordinate bisection balanced by particle count (:func:`bisection`). A rank builds
the system of its subdomain and a halo around it (:func:`halo`), deep enough that the rows of its own
interior particles are those of the whole set (:func:`reach`: the operator's support, and the closures'
around the boundary particles in it), and hands those rows to PETSc as its part of
an MPIAIJ matrix: implicit steps and steady solves use PETSc's KSP (:class:`sphbc.linear_solvers.Petsc`),
explicit steps MatMult. The unknowns are numbered rank by rank, in particle order within a rank.
Control volumes (:class:`DistributedControlVolumes`) are built whole on every rank instead; a rank hands the rows
of its subdomain's unknowns to PETSc. mpi4py and PETSc are imported only when the run has several ranks (:func:`sphbc.communicator.world`).
"""
import time

import numpy as np
from scipy import sparse

from .ode import LinearODE, leading_eigenvalues
from .linear_solvers import Petsc, petsc
from .neighbours import query_neighbours
from .newton import serial_system
from .registry import get
from .system import LinearSystem


def closure_support(problem, discretisation):
    """The factors (N,) by which the stability check of the whole set's serial system widened the closures'
    supports (ones where it widened none or did not check): what each rank of a distributed run takes, so that
    every rank count gives the serial operator."""
    if len(problem.particles.interior) > LinearSystem.stability_check_limit:
        return np.ones(problem.particles.n)
    system = serial_system(problem, discretisation)
    return system.faces.build.h / system.h


def bisection(x, parts):
    """Owner (N,) in [0, parts) of each particle: recursive coordinate bisection balanced by count.

    Each cut splits a group across its longest extent in proportion to the ranks on either side; ties in
    the coordinate go by particle number, so every rank computes the same split."""
    owner = np.empty(len(x), dtype=int)
    todo = [(np.arange(len(x)), 0, parts)]
    while todo:
        index, first, count = todo.pop()
        if count == 1:
            owner[index] = first
            continue
        points = x[index]
        axis = int(np.argmax(points.max(axis=0) - points.min(axis=0)))
        ordered = index[np.lexsort((index, points[:, axis]))]
        left = count // 2
        cut = len(index) * left // count
        todo += [(ordered[:cut], first, left), (ordered[cut:], first + left, count - left)]
    return owner


def reach(problem, discretisation):
    r"""(r, w): the Laplacian's support :math:`r = \kappa h` and the widest support a closure may try,
    :math:`w = f_{max} r` (:attr:`sphbc.closures.Closure.attempts`)."""
    d, ps = discretisation, problem.particles
    specs = [d.closure] + [bc.closure for bc in problem.boundary.values() if bc.closure is not None]
    widest = max(max(a["factor"] for a in get("closure", spec).attempts) for spec in specs)
    h = float(d.smoothing_length(ps).max())
    support = d.kernel_for(ps.dim).radius_scale * h * (1 + 1e-9)   # round-off at the edge
    return support, widest * support


def halo(particles, own, support, closure_support):
    """Sorted indices of the particles a subdomain's rows need: those within the box of its particles ``own``
    grown by ``support``, and the interior ones within ``closure_support`` of the boundary particles among
    them (their closure rows take part in the subdomain's rows). So every boundary particle of the result
    has all the interior neighbours a closure may take."""
    x = particles.x
    lo, hi = x[own].min(axis=0) - support, x[own].max(axis=0) + support
    near = np.flatnonzero(((x >= lo) & (x <= hi)).all(axis=1))
    walls = near[particles.is_boundary[near]]
    lowest, highest = x.min(axis=0), x.max(axis=0)
    out = ((x[walls] - closure_support < lo) & (lo > lowest)) | ((x[walls] + closure_support > hi) & (hi < highest))
    walls = walls[out.any(axis=1)]          # whose closure support leaves the box where there are particles
    needed = np.zeros(len(x), dtype=bool)
    needed[query_neighbours(x[walls], np.full(len(walls), closure_support), np.ascontiguousarray(x),
                            np.zeros(len(x)))[1]] = True
    needed &= ~particles.is_boundary             # closures take interior neighbours only
    needed[near] = True
    return np.flatnonzero(needed)


def _spectrum_on_rank_0(comm, matrix):
    """The leading eigenvalues of the sparse matrix ``matrix()`` made and found on rank 0 and sent to every rank
    (so every rank takes the same step), or its ValueError raised on every rank."""
    lam = message = None
    if comm.rank == 0:
        try:
            lam = leading_eigenvalues(matrix())
        except ValueError as exc:
            message = str(exc)
    lam, message = comm.broadcast((lam, message))
    if message:
        raise ValueError(message)
    return lam


def _mpiaij(PETSc, comm, rows, symmetric=False):
    """The PETSc MPIAIJ matrix on the ranks of ``comm`` whose rows here are the CSR ``rows`` (columns numbered over
    all ranks), flagged ``symmetric``."""
    if not rows.has_sorted_indices:
        rows = rows.copy()                                   # (not the caller's)
        rows.sort_indices()
    layout = rows.shape                                      # (the rank's rows, all columns)
    A = PETSc.Mat().createAIJ(size=(layout, layout), comm=comm.comm, csr=(rows.indptr.astype(PETSc.IntType),
                                                                          rows.indices.astype(PETSc.IntType),
                                                                          rows.data))
    if symmetric:
        A.setOption(PETSc.Mat.Option.SYMMETRIC, True)
    return A


def _check_linear(problem):
    if problem.nonlinear:
        raise ValueError("runs on several ranks take linear problems; a property, source or condition of T "
                         "(nonlinear) runs on one rank")


class DistributedSystem(LinearODE):
    r"""The system :math:`dy/dt = K y + f` of one rank's interior particles in a run on the ranks of ``comm``
    (:class:`sphbc.communicator.Mpi`), for a problem under a discretisation.

    Offers what the integrators and :class:`sphbc.simulation.Simulation` use of a
    :class:`~sphbc.system.LinearSystem`: ``rhs`` (PETSc MatMult) and ``forcing`` act on the rank's own unknowns,
    ``matrix`` gives their rows (their own columns first), ``shifted`` and ``assembled`` PETSc matrices for the
    shifted and steady solves, ``expand`` the temperatures of the rank's own particles (``index``, numbers in the
    whole set).
    """

    def __init__(self, problem, discretisation, comm):
        start = time.perf_counter()
        self.PETSc = PETSc = petsc()
        self.problem, self.discretisation, self.comm = problem, discretisation, comm
        ps, rank, size = problem.particles, comm.rank, comm.size
        _check_linear(problem)
        if ps.n < size:
            raise ValueError(f"{size} ranks for {ps.n} particles: run on at most {ps.n} ranks")
        owner = bisection(ps.x, size)
        counts = np.bincount(owner[ps.interior], minlength=size)
        if not counts.all():
            raise ValueError(f"the subdomain of rank {int(np.argmin(counts))} has no interior particles ({ps.n} "
                             f"particles, {len(ps.interior)} interior, on {size} ranks): run on fewer ranks")
        self.n_ranks = size
        support = comm.broadcast(comm.collective(lambda: closure_support(problem, discretisation) if rank == 0
                                                 else None))
        radius, widest = reach(problem, discretisation)
        local = halo(ps, np.flatnonzero(owner == rank), radius, widest * float(support.max()))
        self.halo_fraction = 1.0 - np.count_nonzero(owner[local] == rank) / len(local)
        rows = np.flatnonzero((owner[local] == rank) & ~ps.is_boundary[local])
        self.inner = comm.collective(lambda: LinearSystem(problem.restricted(local), discretisation, rows,
                                                          support[local]))
        unknown = np.full(ps.n, -1)
        unknown[ps.interior[np.argsort(owner[ps.interior], kind="stable")]] = np.arange(len(ps.interior))
        self.column_particles = local[self.inner.interior]    # each local unknown's particle
        self.columns = unknown[self.column_particles]         # and its number among all unknowns
        self.mine = np.searchsorted(self.inner.interior, rows)   # the rank's unknowns among the local ones
        self.interior = local[rows]
        self.own = np.flatnonzero(owner[local] == rank)       # the rank's particles among the local ones
        self.index = local[self.own]
        self.n = len(self.index)
        self.n_unknowns = len(ps.interior)
        self.layout = (len(rows), self.n_unknowns)
        solver = discretisation.linear_solver
        self.linear_solver = solver if isinstance(solver, Petsc) else get("linear_solver", "petsc", dim=ps.dim)
        self.time_dependent_matrix = self.inner.time_dependent_matrix
        self.time_dependent_forcing = self.inner.time_dependent_forcing
        others = np.setdiff1d(np.arange(len(self.columns)), self.mine)
        self._own_first = np.concatenate([self.mine, others])   # the local columns, the rank's own unknowns first
        self._halo_values = PETSc.Vec().createSeq(len(self.columns), comm=PETSc.COMM_SELF)
        self._own_values = PETSc.Vec().createMPI(self.layout, comm=comm.comm)
        self._product = self._own_values.duplicate()
        self._scatter = PETSc.Scatter().create(
            self._own_values, PETSc.IS().createGeneral(self.columns.astype(PETSc.IntType), comm=PETSc.COMM_SELF),
            self._halo_values, None)
        self._matrices = {}
        self.setup_seconds = time.perf_counter() - start

    def _petsc_matrix(self, rows):
        """The PETSc MPIAIJ matrix whose rows here are ``rows`` (CSR, columns numbered as the local unknowns)."""
        return _mpiaij(self.PETSc, self.comm, sparse.csr_array((rows.data, self.columns[rows.indices], rows.indptr),
                                                               shape=self.layout))

    def assembled(self, t):
        """K(t) as a PETSc matrix (kept while K does not change in time)."""
        key = t if self.time_dependent_matrix else None
        if key not in self._matrices:
            self._matrices = {key: self._petsc_matrix(self.inner.matrix(t))}
        return self._matrices[key]

    def matrix(self, t):
        """The rows of K(t) of the rank's unknowns, over the local unknowns with the rank's own first."""
        return self.inner.matrix(t)[:, self._own_first]

    def shifted(self, c, t):
        """I - c K(t) as a PETSc matrix."""
        n = len(self.mine)
        own = sparse.csr_array((np.ones(n), (np.arange(n), self.mine)), shape=(n, len(self.columns)))
        return self._petsc_matrix((own - c * self.inner.matrix(t)).tocsr())

    def forcing(self, t):
        """f(t) on the rank's unknowns."""
        return self.inner.forcing(t)

    def rhs(self, t, y):
        """K(t) y + f(t) on the rank's unknowns (PETSc MatMult)."""
        self._own_values.array[:] = y
        self.assembled(t).mult(self._own_values, self._product)
        return self._product.array + self.forcing(t)

    def expand(self, y, t):
        """Temperatures T = P y + p of the rank's particles, from its unknowns y (the halo's from their ranks)."""
        self._own_values.array[:] = y
        self._scatter.scatter(self._own_values, self._halo_values, self.PETSc.InsertMode.INSERT,
                              self.PETSc.ScatterMode.FORWARD)
        return self.inner.expand(self._halo_values.array.copy(), t, rows=self.own)

    def spectrum(self, t):
        """The leading eigenvalues of K(t) (explicit steps): K is gathered on rank 0 in the serial numbering of
        the unknowns, so the step is the serial run's; O(nnz) memory on rank 0, once a run."""
        K, serial = self.inner.matrix(t).tocoo(), self.problem.particles.interior
        parts = self.comm.comm.gather((np.searchsorted(serial, self.interior[K.row]),
                                       np.searchsorted(serial, self.column_particles[K.col]), K.data), root=0)

        def whole():
            rows, cols, data = (np.concatenate(p) for p in zip(*parts))
            return sparse.csr_array((data, (rows, cols)), shape=(self.n_unknowns, self.n_unknowns))

        return _spectrum_on_rank_0(self.comm, whole)


class DistributedControlVolumes(LinearODE):
    r"""The control-volume system (:class:`~sphbc.control_volume.ControlVolumeSystem`,
    ``laplacian="voronoi"``) of one rank's unknowns in a run on the ranks of ``comm``.

    Every rank builds the cells of the whole set (it holds the whole set: O(N) each, so the build does not
    speed up with ranks) and owns the unknowns of its subdomain (:func:`bisection` of their particles). Their
    rows of the symmetric form :math:`M\,dy/dt = S y + g` go to PETSc (:meth:`solver_matrix`): steady solves
    (:math:`-S`) and implicit steps (:math:`\mathrm{diag}(M) - c S`) are symmetric positive definite, solved by
    conjugate gradients with PETSc's GAMG (:class:`sphbc.linear_solvers.Petsc`). The unknowns are numbered rank by rank; the other
    products (rhs, residual, temperatures) gather all unknowns on every rank.
    """

    def __init__(self, problem, discretisation, comm):
        from .control_volume import ControlVolumeSystem
        start = time.perf_counter()
        self.PETSc = petsc()
        self.problem, self.discretisation, self.comm = problem, discretisation, comm
        ps, rank, size = problem.particles, comm.rank, comm.size
        _check_linear(problem)
        self.whole = whole = comm.collective(lambda: ControlVolumeSystem(problem, discretisation))
        owner = bisection(ps.x, size)
        counts = np.bincount(owner[whole.interior], minlength=size)
        if not counts.all():
            raise ValueError(f"the subdomain of rank {int(np.argmin(counts))} has no unknowns ({len(whole.interior)} "
                             f"unknowns on {size} ranks): run on fewer ranks")
        self.order = np.argsort(owner[whole.interior], kind="stable")     # the serial unknowns, rank by rank
        self.number = np.empty_like(self.order)
        self.number[self.order] = np.arange(len(self.order))          # each serial unknown's number here
        first = int(counts[:rank].sum())
        self.mine = self.order[first:first + counts[rank]]            # the rank's unknowns (serial numbers)
        self._own_first = np.concatenate([self.mine, np.setdiff1d(self.order, self.mine)])
        self.interior = whole.interior[self.mine]
        self.index = np.flatnonzero(owner == rank)                   # the rank's particles
        self.n, self.n_ranks, self.n_unknowns = len(self.index), size, len(self.order)
        self.layout = (len(self.mine), self.n_unknowns)
        self.first_unknown = first
        self._forms, self._k_rows = {}, {}
        solver = discretisation.linear_solver
        self.linear_solver = solver if isinstance(solver, Petsc) else get("linear_solver", "petsc", dim=ps.dim)
        self.time_dependent_matrix = whole.time_dependent_matrix
        self.time_dependent_forcing = whole.time_dependent_forcing
        self.setup_seconds = time.perf_counter() - start

    def _gathered(self, y):
        """The serial unknowns (n_unknowns,) from every rank's own ``y``."""
        return self.comm.concatenated(y)[self.number]

    def solver_matrix(self, rows):
        """The symmetric PETSc MPIAIJ matrix whose rows here are ``rows`` (CSR over the unknowns numbered here):
        -S of the steady solves, diag(M) - c S of the implicit steps (:class:`sphbc.ode.LinearODE`)."""
        return _mpiaij(self.PETSc, self.comm, sparse.csr_array(rows), symmetric=True)

    def symmetric_form(self, t):
        """(M, S): the rank's entries of M and rows of S, over the unknowns numbered here (kept while they do not
        change in time)."""
        key = t if self.time_dependent_forcing else None
        if key not in self._forms:
            M, S = self.whole.symmetric_form(t)
            S = sparse.csr_array(S[self.mine])
            self._forms = {key: (M[self.mine], sparse.csr_array((S.data, self.number[S.indices], S.indptr),
                                                                  shape=self.layout))}
        return self._forms[key]

    def steady_residual(self, t, y):
        """The rank's rows of the serial system's residual (the heat into its unknowns' cells)."""
        return self.whole.steady_residual(t, self._gathered(y))[self.mine]

    def _rows(self, t):
        """The rows of K(t) of the rank's unknowns, over the serial unknowns (kept while K does not change in
        time)."""
        key = t if self.time_dependent_matrix else None
        if key not in self._k_rows:
            self._k_rows = {key: sparse.csr_array(self.whole.matrix(t)[self.mine])}
        return self._k_rows[key]

    def matrix(self, t):
        """The rows of K(t) of the rank's unknowns, over all unknowns with the rank's own first."""
        return self._rows(t)[:, self._own_first]

    def forcing(self, t):
        """f(t) on the rank's unknowns."""
        return self.whole.forcing(t)[self.mine]

    def rhs(self, t, y):
        """K(t) y + f(t) on the rank's unknowns."""
        return self._rows(t) @ self._gathered(y) + self.forcing(t)

    def expand(self, y, t):
        """Temperatures of the rank's particles, from its unknowns y."""
        return self.whole.expand(self._gathered(y), t, rows=self.index)

    def spectrum(self, t):
        """The leading eigenvalues of the whole K(t) (every rank holds it), found on rank 0."""
        return _spectrum_on_rank_0(self.comm, lambda: self.whole.matrix(t))
