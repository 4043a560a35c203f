"""Time integrators for the semi-discrete system dy/dt = F(t, y) (:class:`sphbc.ode.System`; METHOD.md section 6).

The public ``step`` does the bookkeeping (time, counters, finiteness check) and calls the one hook
``_step_impl``, as in scipy's ``OdeSolver``. Explicit Runge-Kutta schemes keep their Butcher tables as
class attributes and derive their stability function from them.
"""
import abc

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import expm_multiply

from .messages import plain
from .registry import plugin_base, register


class StabilityError(FloatingPointError, ValueError):
    """A time step produced non-finite values or left the maximum-principle bounds.

    Both a FloatingPointError (what happened) and a ValueError (the input, usually dt, hdx or a normal,
    is what to change).
    """


@plugin_base("integrator")
class Integrator(abc.ABC):
    """Plug-in base for time integrators.

    Contract for subclass authors:

    1. set the class attributes ``name``, ``order`` (nominal order) and ``explicit``;
    2. implement ``_step_impl(t, y, dt) -> y_new`` using ``self.system`` (a :class:`~sphbc.ode.System`: ``rhs(t, y)``;
       implicit schemes ``ImplicitScheme.solve``, which calls its ``solve_shifted``; K only through ``matrix``
       and ``spectrum``, reductions over ranks through ``system.comm``, so that the scheme also runs on several
       ranks); ``step`` rejects a non-finite result with :class:`StabilityError`;
    3. explicit schemes may override ``stability_limit()`` (the largest stable dt);
    4. a scheme that keeps a history overrides ``_side_step_impl``: :meth:`peek` uses it to reach a time
       between two steps without changing the state (the base calls ``_step_impl``);
    5. a scheme that does not keep the maximum principle for some steps overrides ``keeps_bounds(dt)``;
       the ``validator`` (the bounds check of a run) is then skipped for those steps.

    Parameters
    ----------
    system : sphbc.ode.System
    y0 : (n,) array, initial interior temperatures
    t0 : float
    dt : float, the step (``step`` may be given another)
    """

    name = None
    order = None
    explicit = None

    def __init__(self, system, y0, t0=0.0, dt=None):
        self.system = system
        self.y = np.array(y0, dtype=float)
        self.t = float(t0)
        self.dt = dt
        self.n_steps = 0
        self.validator = None    # callable(y, t, step) raising on a bad state; called before y is committed

    @abc.abstractmethod
    def _step_impl(self, t, y, dt):
        """Return y at t + dt."""

    def step(self, dt=None):
        """Advance one step of ``dt`` (default ``self.dt``); :class:`StabilityError` on a bad new state."""
        dt = self.dt if dt is None else dt
        y = self._checked(self._step_impl, dt)
        self.y, self.t, self.n_steps = y, self.t + dt, self.n_steps + 1
        return y

    def peek(self, dt):
        """y at ``t + dt`` by one side step of the scheme, the state unchanged (for output times between
        steps). Implicit schemes factorise for it without caching the factorisation."""
        return self._checked(self._side_step_impl, dt)

    def _side_step_impl(self, t, y, dt):
        return self._step_impl(t, y, dt)

    def _checked(self, impl, dt):
        with np.errstate(over="ignore", invalid="ignore"):   # reported below, with the step and the cause
            y = impl(self.t, self.y, dt)
        bad = np.flatnonzero(~np.isfinite(y))
        message = self.system.comm.agree(
            f"{self.name}: non-finite temperature at step {self.n_steps + 1}, t={self.t + dt:.6g}, at "
            f"particle {self.system.interior[bad[0]]}; dt={dt:.3g} is probably too large for this operator, or a "
            f"particle has too few neighbours" if bad.size else None)
        if message:
            raise StabilityError(message)
        if self.validator is not None and self.keeps_bounds(dt):
            self.validator(y, self.t + dt, self.n_steps + 1)
        return y

    def keeps_bounds(self, dt):
        """Whether a step of ``dt`` keeps the maximum principle (up to the operator's own overshoot)."""
        return True

    def stability_limit(self, t=None):
        """Largest stable dt at time t (inf for unconditionally stable schemes)."""
        return np.inf

    def state(self):
        """What a restart needs: t, y, the step count (subclasses add their history)."""
        return {"t": self.t, "y": self.y, "n_steps": self.n_steps, "dt": self.dt}

    def restore(self, state):
        """Continue from a :meth:`state`."""
        self.t, self.y = float(state["t"]), np.array(state["y"], dtype=float)
        self.n_steps, self.dt = int(state["n_steps"]), float(state["dt"])


class ExplicitRungeKutta(Integrator):
    """Explicit Runge-Kutta scheme given by its Butcher table (A, b, c)."""

    explicit = True
    A = b = c = None
    safety = 0.9

    def _step_impl(self, t, y, dt):
        stages = []
        for i, ci in enumerate(self.c):
            yi = y + dt * sum(a * k for a, k in zip(self.A[i][:i], stages))
            stages.append(self.system.rhs(t + ci * dt, yi))
        return y + dt * sum(bi * k for bi, k in zip(self.b, stages))

    def amplification(self, z):
        """Stability function R(z) = 1 + z b^T (I - z A)^-1 1."""
        A, b = np.asarray(self.A, float), np.asarray(self.b, float)
        z = np.atleast_1d(z)
        eye = np.eye(len(b))
        return np.array([1 + zi * b @ np.linalg.solve(eye - zi * A, np.ones(len(b))) for zi in z])

    def stability_limit(self, t=None):
        """``safety`` times the largest dt with |R(dt lambda)| <= 1 for the leading eigenvalues of K(t)
        (default: at the current time).

        A run whose operator changes in time takes the smallest over a few times of the run
        (:class:`sphbc.simulation.Simulation`); a nonlinear problem's is that of its Jacobian at the start,
        so where the temperature changes the properties much prefer an implicit integrator.
        """
        lam = self.system.spectrum(self.t if t is None else t)
        lam = lam[np.abs(lam) > 1e-12 * np.abs(lam).max(initial=0.0)]
        if not lam.size:
            return np.inf
        if (lam.real > 1e-9 * np.abs(lam)).any():
            raise ValueError("the operator has eigenvalues with positive real part: the discretisation is "
                             "unstable for any dt; check the normals, hdx and the closure")
        lo, hi = 0.0, 8.0 / np.abs(lam).max()
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if (np.abs(self.amplification(mid * lam)) <= 1 + 1e-12).all():
                lo = mid
            else:
                hi = mid
        return self.safety * lo


@register("integrator")
class ForwardEuler(ExplicitRungeKutta):
    """Forward Euler, order 1."""
    name, order = "forward_euler", 1
    A, b, c = [[0.0]], [1.0], [0.0]


@register("integrator")
class RK2(ExplicitRungeKutta):
    """Heun's method (explicit trapezoid), order 2."""
    name, order = "rk2", 2
    A, b, c = [[0.0, 0.0], [1.0, 0.0]], [0.5, 0.5], [0.0, 1.0]


@register("integrator")
class SSPRK3(ExplicitRungeKutta):
    """Shu-Osher strong-stability-preserving RK3, order 3."""
    name, order = "ssp_rk3", 3
    A = [[0, 0, 0], [1.0, 0, 0], [0.25, 0.25, 0]]
    b, c = [1 / 6, 1 / 6, 2 / 3], [0.0, 1.0, 0.5]


@register("integrator")
class RK4(ExplicitRungeKutta):
    """Classical Runge-Kutta, order 4."""
    name, order = "rk4", 4
    A = [[0, 0, 0, 0], [0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 1.0, 0]]
    b, c = [1 / 6, 1 / 3, 1 / 3, 1 / 6], [0.0, 0.5, 0.5, 1.0]


class ImplicitScheme(Integrator):
    """Implicit scheme solving y1 - c F(t, y1) = rhs (c = dt for backward Euler) by the system's shifted solve
    (:meth:`sphbc.ode.System.solve_shifted`: a linear solve whose preparation the system keeps, or Newton's
    method); a side step (:meth:`peek`) keeps nothing."""

    explicit = False
    error_constant = None     # C of the local error C dt^(p+1) y^(p+1), for adaptive steps

    def __init__(self, system, y0, t0=0.0, dt=None):
        super().__init__(system, y0, t0, dt)
        self._keep = True

    def solve(self, t, c, rhs):
        """Solve x - c F(t, x) = rhs from the current state."""
        return self.system.solve_shifted(t, c, rhs, self.y, keep=self._keep)

    def peek(self, dt):
        self._keep = False
        try:
            return super().peek(dt)
        finally:
            self._keep = True

    def backward_euler(self, t, y, dt):
        """One backward-Euler step: y1 - dt F(t + dt, y1) = y."""
        return self.solve(t + dt, dt, y)


@register("integrator")
class BackwardEuler(ImplicitScheme):
    """Backward Euler, order 1, L-stable: the default."""
    name, order, error_constant = "backward_euler", 1, 0.5

    def _step_impl(self, t, y, dt):
        return self.backward_euler(t, y, dt)


@register("integrator")
class CrankNicolson(ImplicitScheme):
    r"""Crank-Nicolson, order 2, A-stable but not L-stable, with a Rannacher start.

    Its amplification tends to -1 for stiff modes, so initial data that violate the boundary condition
    ring. The first ``rannacher_steps`` steps (default 2) are therefore each taken as two backward-Euler
    half steps (Rannacher 1984), which damp those modes; the global order stays 2 and the half steps
    use the same matrix :math:`I - \tfrac{dt}{2} K` as the Crank-Nicolson steps. The maximum principle is
    checked only on steps that keep it: backward-Euler half steps, and Crank-Nicolson steps with
    :math:`\tfrac{dt}{2} \max_i |K_{ii}| \le 1` (the explicit half is then a non-negative combination).
    """

    name, order, error_constant = "crank_nicolson", 2, 1.0 / 12.0

    def __init__(self, system, y0, t0=0.0, dt=None, rannacher_steps=2):
        super().__init__(system, y0, t0, dt)
        if not (isinstance(rannacher_steps, (int, np.integer)) and rannacher_steps >= 0):
            raise ValueError(f"rannacher_steps={plain(rannacher_steps)} must be a whole number >= 0 (0: no Rannacher "
                             f"start)")
        self.rannacher_steps = int(rannacher_steps)

    def _starting(self):
        return self.n_steps < self.rannacher_steps

    def _step_impl(self, t, y, dt):
        if self._starting():
            return self.backward_euler(t + 0.5 * dt, self.backward_euler(t, y, 0.5 * dt), 0.5 * dt)
        return self.solve(t + dt, 0.5 * dt, y + 0.5 * dt * self.system.rhs(t, y))

    def keeps_bounds(self, dt):
        if self._starting():
            return True
        diagonal = np.abs(self.system.matrix(self.t).diagonal()).max(initial=0.0)
        return 0.5 * dt * self.system.comm.max(diagonal) <= 1.0


@register("integrator")
class BDF2(ImplicitScheme):
    r"""Second-order backward differentiation, L-stable, started by backward Euler. Its two factorisations
    (I - dt K for the start, I - 2/3 dt K) fill the cache of two.

    A step of dt after one of dt / w is the variable-step formula (Hairer, Norsett & Wanner, Solving ODEs I,
    III.5): :math:`y_{n+1} - \frac{1 + w}{1 + 2w} dt F_{n+1} = \frac{(1 + w)^2 y_n - w^2 y_{n-1}}{1 + 2w}`,
    zero-stable for :math:`w < 1 + \sqrt 2`; a larger ratio restarts with backward Euler.
    """
    name, order, error_constant = "bdf2", 2, 2.0 / 9.0

    def __init__(self, system, y0, t0=0.0, dt=None):
        super().__init__(system, y0, t0, dt)
        self._previous = None   # (y_{n-1}, dt) of the last step

    def _step_impl(self, t, y, dt):
        prev = self._previous
        w = np.inf if prev is None else dt / prev[1]
        if w >= 1.0 + np.sqrt(2.0):
            new = self.backward_euler(t, y, dt)
        else:
            new = self.solve(t + dt, dt * (1.0 + w) / (1.0 + 2.0 * w),
                             ((1.0 + w) ** 2 * y - w ** 2 * prev[0]) / (1.0 + 2.0 * w))
        self._previous = (y, dt)
        return new

    def _side_step_impl(self, t, y, dt):
        """Backward Euler: a side step must not touch the two-step history."""
        return self.backward_euler(t, y, dt)

    def state(self):
        out = super().state()
        if self._previous is not None:
            out.update(previous_y=self._previous[0], previous_dt=self._previous[1])
        return out

    def restore(self, state):
        super().restore(state)
        self._previous = ((np.array(state["previous_y"], float), float(state["previous_dt"]))
                          if "previous_y" in state else None)


@register("integrator")
class Exponential(Integrator):
    """Exact in time for constant K and f: y(t+dt) = exp(dt K) y + dt phi1(dt K) f (scipy expm_multiply).

    Its matrix-vector products grow with t ||K|| ~ 1/dx^2, so its cost grows like N^2 in 2D: as fast as
    100 BDF2 steps at 1681 particles, 2.8-3.4x slower at 25921 (``python benchmarks/bench_exponential.py``).
    Use it for verification and small sets; use bdf2 beyond about 1e4 particles.
    """

    name, order, explicit = "exponential", np.inf, False

    def __init__(self, system, y0, t0=0.0, dt=None):
        if getattr(system, "nonlinear", False) or system.time_dependent_matrix or system.time_dependent_forcing:
            raise ValueError("the exponential integrator needs a linear problem with time-independent properties, "
                             "boundary data and sources; use backward_euler or bdf2")
        super().__init__(system, y0, t0, dt)
        K, f = system.matrix(t0), system.rhs(t0, np.zeros(len(self.y)))
        n = K.shape[0]
        self._augmented = sparse.bmat([[K, sparse.csr_matrix(f[:, None])], [sparse.csr_matrix((1, n)), None]],
                                      format="csr")

    def _step_impl(self, t, y, dt):
        return expm_multiply(dt * self._augmented, np.append(y, 1.0))[:-1]
