"""The semi-discrete system dy/dt = F(t, y) as the integrators see it: the contract (:class:`System`), the linear
case with its shifted solves (:class:`LinearODE`) and the leading eigenvalues of its matrix."""
import abc

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import ArpackError, ArpackNoConvergence, eigs

from .communicator import SERIAL
from .registry import get


class System(abc.ABC):
    """What the integrators need of the semi-discrete system dy/dt = F(t, y) of some unknowns y.

    Contract for system authors:

    1. ``rhs(t, y)``: F(t, y);
    2. ``matrix(t)``: K(t) = dF/dy (for a nonlinear system at the last state), a scipy sparse matrix with the rows
       of the unknowns and, first among its columns, the same unknowns (so ``matrix(t).diagonal()`` is theirs);
    3. ``solve_shifted(t, c, b, y, keep)``: the x with x - c F(t, x) = b, from y (a nonlinear solve's start);
       ``keep``: whether what the solve prepares (a factorisation) may be kept for the next one;
    4. the attributes ``comm`` (:mod:`sphbc.communicator`: the reductions of a run on several ranks, trivial on
       one), ``interior`` (the particle of each unknown, for messages), ``nonlinear``,
       ``time_dependent_matrix`` and ``time_dependent_forcing``.

    ``spectrum(t)`` (the leading eigenvalues of K, for the explicit schemes' step) follows from ``matrix``.
    """

    comm = SERIAL
    nonlinear = False

    @abc.abstractmethod
    def rhs(self, t, y):
        """F(t, y)."""

    @abc.abstractmethod
    def matrix(self, t):
        """K(t) = dF/dy, sparse."""

    @abc.abstractmethod
    def solve_shifted(self, t, c, b, y, keep=True):
        """The x with x - c F(t, x) = b."""

    def spectrum(self, t):
        """Eigenvalues of largest magnitude of K(t) (the stability limit of explicit steps)."""
        return leading_eigenvalues(self.matrix(t))


class LinearODE(System):
    """dy/dt = K(t) y + f(t): a subclass gives ``matrix(t)``, ``forcing(t)``, ``time_dependent_matrix`` and
    ``time_dependent_forcing``, and may set ``linear_solver`` (a plug-in spec, default direct) and give
    :meth:`symmetric_form`. The shifted solves (I - c K(t)) x = b + c f(t) (times diag(w) in the symmetric form)
    keep what the solver prepares for the ``cache_size`` most recent (c, t) (t only where K varies in time);
    ``n_prepared`` counts the matrices prepared."""

    linear_solver = "direct"
    cache_size = 2
    n_prepared = 0
    first_unknown = 0      # the column of the first of this system's unknowns (of its rank's, on several ranks)

    def rhs(self, t, y):
        """K(t) y + f(t)."""
        return self.matrix(t) @ y + self.forcing(t)

    def assembled(self, t):
        """K(t) in the form the linear solver takes (the sparse matrix itself here)."""
        return self.matrix(t)

    def state(self):
        """What a restart needs besides the integrator's state (nothing for a linear system)."""
        return {}

    def restore(self, state):
        """Continue from a :meth:`state`."""

    def symmetric_form(self, t):
        """(w, S): weights w (n,) > 0 and S = diag(w) K(t) symmetric, where K is symmetric in the w-weighted
        inner product (the solves are then symmetric positive definite: conjugate gradients); else None."""
        return None

    def solver_matrix(self, A):
        """The rows A (sparse) of a symmetric form's matrix as the linear solver takes them: A itself here."""
        return A

    def steady(self, t):
        """The y with K(t) y + f(t) = 0 (in the symmetric form with one step of iterative refinement on
        :meth:`steady_residual`: the residual, whose sum is the heat balance, falls to the round-off of the
        equations)."""
        form = self.symmetric_form(t)
        if form is None:
            return get("linear_solver", self.linear_solver).prepare(self.assembled(t))(-self.forcing(t))
        w, S = form
        solve = get("linear_solver", self.linear_solver).prepare(self.solver_matrix(-S))
        y = solve(w * self.forcing(t))
        return y + solve(self.steady_residual(t, y))

    def steady_residual(self, t, y):
        """diag(w) (K(t) y + f(t)) in the symmetric form (:meth:`symmetric_form`)."""
        w, S = self.symmetric_form(t)
        return w * self.forcing(t) + S @ y

    def shifted(self, c, t):
        """I - c K(t), the matrix of an implicit step (diag(w) - c S in the symmetric form)."""
        form = self.symmetric_form(t)
        if form is not None:
            w, S = form
            mass = sparse.diags_array(w, offsets=self.first_unknown, shape=S.shape)
            return self.solver_matrix((mass - c * S).tocsr())
        K = self.matrix(t)
        return sparse.identity(K.shape[0], format="csr") - c * K

    def solve_shifted(self, t, c, b, y=None, keep=True):
        prepared = self.__dict__.setdefault("_prepared", {})
        key = (c, t if self.time_dependent_matrix else None)
        solve = prepared.get(key)
        if solve is None:
            solve = get("linear_solver", self.linear_solver).prepare(self.shifted(c, t))
            self.n_prepared += 1
            if keep:
                while len(prepared) >= self.cache_size:
                    del prepared[next(iter(prepared))]      # the oldest goes first
                prepared[key] = solve
        form = self.symmetric_form(t)
        return solve((b + c * self.forcing(t)) * (1.0 if form is None else form[0]))


def leading_eigenvalues(K, count=6):
    """Eigenvalues of largest magnitude of the sparse matrix K (dense for small K)."""
    n = K.shape[0]
    if n <= 400:
        return np.linalg.eigvals(K.toarray())
    try:
        start = np.cos(np.arange(n) * 0.7) + 1.5     # fixed start vector: the same dt on every run
        return eigs(K, k=min(count, n - 2), which="LM", tol=1e-4, maxiter=5000, v0=start,
                    return_eigenvectors=False)
    except (ArpackNoConvergence, ArpackError):
        if n <= 4000:
            return np.linalg.eigvals(K.toarray())
        raise ValueError("could not estimate the spectrum of the operator for an explicit time step; "
                         "pass dt, or use an implicit integrator") from None
