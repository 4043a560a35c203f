r"""The discrete system of a heat problem whose properties, source or conditions depend on T, and Newton's method
on it."""
import numpy as np
from scipy import sparse

from .integrators import StabilityError
from .system import LinearSystem


class NonlinearSystem(LinearSystem):
    r"""The system of a problem whose properties, source or conditions depend on T.

    The interior temperatures obey :math:`dy/dt = F(t, y) = N(T) / (\rho c)(T)` with
    :math:`N(T) = \nabla\cdot(k(T)\nabla T) + Q(T)` on the interior rows and T = T(y) the closed field:
    the conditions, linearised at the boundary temperatures (:meth:`sphbc.faces.FaceClosures.coefficients`),
    close the boundary particles, and the boundary temperatures are iterated to convergence
    (:meth:`close`; a Newton iteration of the boundary equations). With k of T the operator is taken in
    its product-rule form :math:`N = k\,\Delta_h T + \nabla_h k\cdot\nabla_h T` (Laplacian and gradient
    weights that do not depend on k, :meth:`sphbc.operators.Laplacian.split`), which gives F and its
    Jacobian :math:`A = \partial F/\partial T` as sparse products; dT/dy = P at a closed field, so
    :meth:`newton` takes exact Newton steps.
    """

    nonlinear = True
    tolerance = 1e-10        # Newton stops when the update is below this fraction of the temperature scale
    roundoff = 256           # ... or below this many eps of max |T| (:meth:`settled`)
    max_iterations = 50

    def _setup(self, pairs):
        pb = self.problem
        self._pairs = pairs
        self.temperature_dependent_conductivity = pb.properties["conductivity"].temperature_dependent
        if self.temperature_dependent_conductivity:
            self._lap, self._grad = self.discretisation.laplacian.split(pairs)
        self.closed_boundary = (self.temperature_dependent_conductivity or
                                any(bc.nonlinear for bc in pb.boundary.values()))
        self._select = sparse.csr_array((np.ones(len(self.interior)), (np.arange(len(self.interior)), self.interior)),
                                        shape=(len(self.interior), self.n))
        self._guess = pb.initial.copy()

    def state(self):
        """The boundary temperatures the next :meth:`close` starts from (a restart repeats the run)."""
        return {"guess": self._guess}

    def restore(self, state):
        self._guess = np.array(state["guess"], dtype=float)

    def settled(self, change, T):
        """Whether an iteration (:meth:`close`, :meth:`newton`) whose last change was ``change`` (max norm) at the
        field T has converged: change <= max(tolerance S, roundoff eps max|T|), S the temperature scale. The
        floor is the round-off of T itself (eps |T|, times the growth of rounding errors through the closure and
        Newton solves): with an offset large against the span (T ~ 293 K spanning 1e-3 K, tolerance S = 1e-13 K
        against eps |T| = 6.5e-14 K) the change stalls at a few ulp of T and would never reach tolerance S."""
        floor = self.roundoff * np.finfo(float).eps * np.abs(T).max(initial=0.0)
        return change <= max(self.tolerance * self.problem.temperature_scale, floor)

    def close(self, y, t):
        """(T, P, p): the field of the interior temperatures y at time t, and its closure rows there."""
        if not self.closed_boundary:                  # closures that do not depend on T: one evaluation
            P, p = self._at(t)[0], self.offsets(t)
            self._guess = T = P @ y + p
            return T, P, p
        T = self._guess.copy()
        T[self.interior] = y
        for _ in range(self.max_iterations):
            a, g, dvalue = self.faces.coefficients(t, T)
            P, G, C = self.faces.rows(t, a, T)
            p = self.faces.offsets(G, g, dvalue, C)
            new = P @ y + p
            change = np.abs(new - T).max(initial=0.0)
            T = new
            if self.settled(change, T):
                break
        else:
            raise ValueError(f"the boundary temperatures did not converge at t = {t:.6g} (last change {change:.3g}); "
                             f"check that the boundary data are physical")
        self._guess = T
        return T, P, p

    def function(self, t, T):
        r"""(F (n_int,), A (n_int, N) sparse): :math:`F = N(T)/(\rho c)(T)` and :math:`\partial F/\partial T`."""
        pb = self.problem
        rho_c = pb.heat_capacity_per_volume(t, T)
        S = pb.temperature_scale
        d_rho_c = (pb.properties["density"].derivative(t, T, S) * pb.properties["heat_capacity"](t, T)
                   + pb.properties["density"](t, T) * pb.properties["heat_capacity"].derivative(t, T, S))
        if self.temperature_dependent_conductivity:
            k, dk = pb.properties["conductivity"](t, T), pb.properties["conductivity"].derivative(t, T, S)
            lap_T = self._lap @ T
            N = k[self.interior] * lap_T
            dN = sparse.diags_array(k[self.interior]) @ self._lap + sparse.diags_array(lap_T) @ self._select * dk
            for grad in self._grad:
                grad_T, grad_k = grad @ T, grad @ k
                N = N + grad_k * grad_T
                dN = dN + sparse.diags_array(grad_T) @ (grad * dk) + sparse.diags_array(grad_k) @ grad
        else:
            key = ("conduction", t if pb.time_dependent_properties else None)
            if key not in self._constant:
                self._constant.clear() if pb.time_dependent_properties else None
                self._constant[key] = self.conduction(t)
            dN = self._constant[key]
            N = dN @ T
        if pb.source is not None:
            N = N + pb.source(t, T)[self.interior]
            dN = dN + sparse.diags_array(pb.source.derivative(t, T, S)[self.interior]) @ self._select
        D, dD = rho_c[self.interior], d_rho_c[self.interior]
        F = N / D
        return F, sparse.diags_array(1.0 / D) @ dN - sparse.diags_array(F * dD / D) @ self._select

    def rhs(self, t, y):
        """F(t, y), the properties and conditions at the current temperatures (explicit schemes)."""
        return self.function(t, self.close(y, t)[0])[0]

    def matrix(self, t):
        """The Jacobian dF/dy = A P at the last closed field (the explicit schemes' stability limit)."""
        T, P, _ = self.close(self._guess[self.interior], t)
        return (self.function(t, T)[1] @ P).tocsr()

    def expand(self, y, t, rows=None):
        T = self.close(y, t)[0]
        return T if rows is None else T[rows]

    def _closure_rows_at_start(self):
        """P (N, n_int) at t = 0 at the initial field."""
        return self.close(self._guess[self.interior], 0.0)[1]

    def solve_shifted(self, t, c, b, y, keep=True):
        """The x with x - c F(t, x) = b, by Newton's method from y (:meth:`newton`)."""
        return self.newton(t, c, b, y)

    def newton(self, t, c, rhs, y, mass=1.0):
        """Solve mass (y - rhs) - c F(t, y) = 0 by Newton's method from y: an implicit step (mass = 1) or,
        with mass = 0 and c = -1, the steady state F = 0."""
        y = np.array(y, dtype=float)
        identity = sparse.identity(len(y), format="csr")
        for iteration in range(self.max_iterations):
            T, P, _ = self.close(y, t)
            F, A = self.function(t, T)
            jacobian = (mass * identity - c * (A @ P)).tocsr()
            step = self.linear_solver.prepare(jacobian)(-(mass * (y - rhs) - c * F))
            y = y + step
            if not np.isfinite(y).all():
                break
            if self.settled(np.abs(step).max(initial=0.0), T):
                return y
        raise StabilityError(f"Newton's method did not converge at t = {t:.6g} in {iteration + 1} iterations; take "
                             f"a smaller dt, or start a steady solve from a closer initial temperature")


def serial_system(problem, discretisation=None, **options):
    """The discrete system of ``problem`` on one process: a :class:`NonlinearSystem` where the problem is nonlinear,
    else a :class:`~sphbc.system.LinearSystem` (``options``: theirs)."""
    return (NonlinearSystem if problem.nonlinear else LinearSystem)(problem, discretisation, **options)
