"""Running a heat problem: the time loop (restartable bit for bit), steady solves and their results
(METHOD.md section 6)."""
import math
import numbers
import time
from dataclasses import dataclass, field

import numpy as np

from .distributed import DistributedSystem, gathered, world
from .heat_flow import balance
from .integrators import StabilityError
from .linear_solvers import LinearSolverError, NotConverged
from .messages import plain
from .particles import ParticleSet
from .problem import HeatProblem
from .registry import get


@dataclass
class Result:
    """Temperatures ``T`` (n_out, N) of all particles at ``times``, and the heat flows they carry
    (:mod:`sphbc.heat_flow`)."""
    times: np.ndarray
    T: np.ndarray
    particles: ParticleSet
    problem: HeatProblem
    stats: dict = field(default_factory=dict)
    index: np.ndarray = None      # the particles T holds, in a run on several ranks (None: all)
    comm: object = None           # the MPI communicator of such a run

    def gather(self):
        """On rank 0 of a run on several ranks, the Result of all particles in their order; None on the other
        ranks (collective). A serial run's Result is returned as it is."""
        if self.comm is None:
            return self
        T = gathered(self.comm, self.index, self.T)
        return None if T is None else Result(self.times, T, self.particles, self.problem, self.stats)

    def _whole(self):
        if self.comm is not None:
            raise ValueError("this Result holds one rank's particles; call gather() and use the Result it returns "
                             "on rank 0")
        return self.problem.heat_meter()

    def heat_flux(self):
        """-k grad T (n_out, N, d) at every particle and output time."""
        meter = self._whole()
        return np.array([meter.heat_flux(T, t) for t, T in zip(self.times, self.T)]).reshape(
            len(self.times), self.particles.n, self.particles.dim)

    def heat_rate(self, tag):
        """Heat leaving through the faces of ``tag`` (n_out,), positive outward: W in 3D, W/m in 2D; for an
        interface "a|b" the heat from a to b."""
        self._whole().check_tag(tag)
        return self.heat_rates()[tag]

    def heat_rates(self):
        """{tag or interface: :meth:`heat_rate`} of every boundary tag and interface, in one pass."""
        meter = self._whole()
        rows = [meter.heat_rates(T, t, interfaces=True) for t, T in zip(self.times, self.T)]
        return {name: np.array([row[name] for row in rows]) for name in meter.tags + meter.interfaces}

    def energy(self):
        """Stored heat (n_out,): sum V rho c T; where rho c depends on T, its value at the initial field plus the
        enthalpy gained since (:meth:`sphbc.heat_flow.HeatMeter.energy`)."""
        meter = self._whole()
        return np.array([meter.energy(T, t) for t, T in zip(self.times, self.T)])


def system_of(problem):
    """The system a run integrates: on several MPI ranks this rank's :class:`DistributedSystem`, else
    ``problem.system()``."""
    comm = world()
    return problem.system() if comm is None else DistributedSystem(problem, comm)


def _output_times(t_end, output_times):
    if not (isinstance(t_end, (int, float)) and math.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end={plain(t_end)} must be a positive finite time")
    times = np.array([t_end] if output_times is None else output_times, dtype=float).ravel()
    if not (np.isfinite(times).all() and (times >= 0).all() and (times <= t_end * (1 + 1e-12)).all()
            and (np.diff(times) > 0).all()):
        raise ValueError("output_times must be increasing times in [0, t_end]")
    return times


def default_dt(problem, t_end):
    """Implicit default: about one diffusion time dx^2/alpha a step, 50 to 2000 steps to t_end."""
    steps = t_end * problem.diffusivity.max() / problem.particles.dx ** 2
    return t_end / int(np.clip(math.ceil(steps), 50, 2000))


class Simulation:
    """A run of ``problem`` from t = 0, restartable bit for bit.

    With a ``dt`` (and for explicit schemes) the steps are uniform, ``t_end / ceil(t_end / dt)``, the same for
    the whole run, so output times do not change the sequence of steps (nor add factorisations to an implicit
    scheme's cache). An output time that falls between two steps is reached by one side step from the step
    before it (:meth:`Integrator.peek`), which leaves the state as it was. ``dt=None``: the stability limit for
    explicit schemes (the smallest of five times of the run where the operator changes in time), a single step
    for ``exponential`` (every output is then a side step from t = 0, exact in time), and adaptive steps for the
    implicit schemes, chosen by :class:`StepControl` for the local error tolerances ``rtol`` (default 1e-4, of
    the problem's temperature scale) and ``atol`` (default 0, in the units of T). An explicit dt above the
    stability limit raises ValueError.
    The state (the integrator's, the step control's and the outputs so far) round-trips through
    :meth:`state` / :meth:`restore`, so a restarted run performs the same floating-point operations.
    ``options`` go to the integrator (e.g. ``rannacher_steps`` of crank_nicolson).
    """

    def __init__(self, problem, t_end, integrator="backward_euler", dt=None, output_times=None, rtol=None,
                 atol=None, **options):
        self.problem = problem
        self.t_end = t_end
        self.times = _output_times(t_end, output_times)
        if dt is not None and not (isinstance(dt, numbers.Real) and dt > 0):
            raise ValueError(f"dt={plain(dt)} must be a positive number of time units, or None for the default")
        self.system = system_of(problem)
        if integrator == "exponential" and isinstance(self.system, DistributedSystem):
            raise ValueError("the exponential integrator runs on one rank; use bdf2 on several ranks")
        self.integrator = get("integrator", integrator, system=self.system,
                              y0=problem.initial[self.system.interior], dt=dt, **options)
        integ = self.integrator
        adaptive = dt is None and getattr(integ, "error_constant", None) is not None
        if not adaptive and (rtol, atol) != (None, None):
            raise ValueError(f"rtol and atol choose the step of an implicit integrator with dt=None; drop them, or "
                             f"drop dt (integrator {integ.name!r}, dt={plain(dt)})")
        self.control = StepControl(integ, t_end, default_dt(problem, t_end), rtol, atol,
                                   problem.temperature_scale) if adaptive else None
        if integ.explicit:
            at = np.linspace(0.0, t_end, 5) if self.system.time_dependent_matrix else [0.0]
            limit = min(integ.stability_limit(t) for t in at)
            if dt is None:
                dt = limit
            elif dt > limit:
                raise ValueError(f"dt={dt:.4g} exceeds the stability limit {limit:.4g} of {integ.name} for this "
                                 f"operator; use dt <= {limit:.4g} or an implicit integrator (backward_euler, bdf2)")
        elif dt is None:
            dt = np.inf if integ.name == "exponential" else self.control.dt
        self.grid_steps = max(1, math.ceil(t_end / dt - 1e-9))
        integ.dt = t_end / self.grid_steps            # the adaptive start t_end / 2^k itself
        self.outputs = []
        self.run_seconds = 0.0
        self.bounds = temperature_bounds(problem)
        integ.validator = self._check_bounds

    def _check_bounds(self, y, t, step):
        """Stop at the first step that leaves the maximum-principle bounds (see :func:`temperature_bounds`)."""
        if self.bounds is None:
            return
        lo, hi = self.bounds
        outside = np.maximum(lo - y, y - hi)
        k = int(np.argmax(outside)) if len(y) else 0
        i = int(self.system.interior[k]) if len(y) else None
        message = self.system.agree(
            f"{self.integrator.name}: T = {y[k]:.6g} at particle {i} (x = {self.problem.particles.x[i].tolist()}) "
            f"at step {step}, t = {t:.6g}, leaves [{lo:.6g}, {hi:.6g}], the range of the initial, boundary and "
            f"ambient temperatures (plus 5 %); likely causes: dt too large, too few neighbours (increase hdx) or "
            f"a wrong boundary normal" if len(y) and outside[k] > 0 else None)
        if message:
            raise StabilityError(message)

    def grid_time(self, k):
        """Time after k steps."""
        return self.t_end * k / self.grid_steps

    @property
    def total_steps(self):
        """Steps to the last output time (None with adaptive steps)."""
        if self.control is not None:
            return None
        return min(self.grid_steps, math.floor(self.times[-1] / self.integrator.dt + 1e-9))

    @property
    def done(self):
        return len(self.outputs) == len(self.times)

    def _record_outputs(self):
        """Record every output time before the next step (by a side step where it is not on the grid; by
        interpolation up to the current time with adaptive steps)."""
        integ = self.integrator
        if self.control is not None:
            reached = integ.t if self.control.checked else 0.0      # the first steps may be taken again
            while not self.done and self.times[len(self.outputs)] <= reached:
                t = float(self.times[len(self.outputs)])
                self.outputs.append(self.system.expand(self.control.interpolate(t), t))
            return
        tol = 1e-9 * integ.dt
        next_step = self.grid_time(integ.n_steps + 1)
        while not self.done and self.times[len(self.outputs)] < next_step - tol:
            t = float(self.times[len(self.outputs)])
            y = integ.y if t <= integ.t + tol else integ.peek(t - integ.t)
            self.outputs.append(self.system.expand(y, t))

    def advance(self, max_steps=None, on_step=None):
        """Step until the last output (or ``max_steps`` more steps); ``on_step(simulation)`` after each step.

        Returns True when the run is complete.
        """
        integ, taken = self.integrator, 0
        start = time.perf_counter()
        try:
            while True:
                self._record_outputs()
                if self.done:
                    return True
                if max_steps is not None and taken >= max_steps:
                    return False
                if self.control is not None:
                    self.control.step()
                else:
                    integ.step()
                    integ.t = self.grid_time(integ.n_steps)      # no drift from summing the steps
                taken += 1
                if on_step is not None:
                    on_step(self)
        finally:
            self.run_seconds += time.perf_counter() - start

    def result(self):
        """The :class:`Result` of the outputs reached so far."""
        integ = self.integrator
        stats = dict(setup_seconds=self.system.setup_seconds, run_seconds=self.run_seconds,
                     steps=integ.n_steps, dt=integ.dt, integrator=integ.name,
                     prepared=getattr(integ, "n_prepared", None))
        if self.control is not None:
            stats.update(self.control.stats())
        stats["n_ranks"] = self.system.n_ranks
        return Result(self.times[:len(self.outputs)], np.array(self.outputs).reshape(-1, self.system.n),
                      self.problem.particles, self.problem, stats, self.system.index, self.system.comm)

    def state(self):
        """The run's state as a dict of numpy arrays (for checkpoints)."""
        parts = {"integrator": self.integrator, "system": self.system, "control": self.control}
        out = {f"{name}_{k}": np.asarray(v) for name, part in parts.items() if part is not None
               for k, v in part.state().items()}
        out.update(outputs=np.array(self.outputs).reshape(-1, self.system.n), times=self.times,
                   n_particles=np.asarray(self.system.n), n_ranks=np.asarray(self.system.n_ranks),
                   integrator=np.asarray(self.integrator.name),
                   run_seconds=np.asarray(self.run_seconds))
        return out

    def restore(self, state):
        """Continue from a :meth:`state` of the same problem and schedule."""
        def part(name):
            return {k[len(name) + 1:]: v for k, v in state.items() if k.startswith(name + "_")}

        control = part("control")
        if int(state.get("n_ranks", 1)) != self.system.n_ranks:
            raise ValueError(f"the checkpoint was written by a run on {int(state['n_ranks'])} ranks; continue it on "
                             f"as many (mpiexec -n {int(state['n_ranks'])})")
        if (str(state["integrator"]) != self.integrator.name or int(state["n_particles"]) != self.system.n
                or not np.array_equal(state["times"], self.times) or bool(control) != (self.control is not None)
                or (self.control is None and float(state["integrator_dt"]) != self.integrator.dt)
                or (control and not self.control.same_tolerances(control))):
            raise ValueError("the checkpoint belongs to another run (integrator, particles, step, tolerances or "
                             "output times differ)")
        self.integrator.restore(part("integrator"))
        self.system.restore(part("system"))
        if control:
            self.control.restore(control)
        self.outputs = list(state["outputs"])
        self.run_seconds = float(state["run_seconds"])


class StepControl:
    r"""Adaptive steps of an implicit integrator for the local error tolerances ``rtol`` and ``atol``.

    The local error of a step of an order-p scheme is estimated from the last p + 2 solutions by their
    (p+1)-th divided difference (Milne's device; Hairer & Wanner, Solving ODEs II, III.7):
    :math:`e = C\, dt^{p+1} (p+1)!\, y[t_{n-p}, \dots, t_{n+1}]`, C the scheme's ``error_constant`` (1/2
    backward Euler, 2/9 BDF2, 1/12 Crank-Nicolson). A step is accepted when
    :math:`\max_i |e_i| / (atol + rtol\, S) \le 1`, S the problem's temperature scale
    (:attr:`~sphbc.problem.HeatProblem.temperature_scale`: a tolerance relative to the temperature
    differences, not to |T|, whose offset is arbitrary), atol absolute (default 0). The steps are t_end / 2^k: a
    rejected step is retried with dt / 2^m for the m the estimate asks for (the first steps, which have no
    estimate of their own, are taken again from t = 0), and dt doubles when the estimate allows twice the
    step and the time is a multiple of the doubled step. So the run ends on t_end exactly, each step size is
    one set of factorisations, and times are exact binary fractions of t_end (restarts bit for bit). A step
    that leaves the maximum-principle bounds is retried with half the step. Output times are interpolated by
    the polynomial through the last p + 1 solutions, of the order of the local error: no extra solve.
    """

    SAFETY = 0.9
    LEVELS = 52          # the smallest step is t_end / 2^52

    def __init__(self, integrator, t_end, dt_start, rtol=None, atol=None, scale=1.0):
        self.rtol = 1e-4 if rtol is None else rtol
        self.atol = 0.0 if atol is None else atol
        self.scale = scale
        if not (isinstance(self.rtol, numbers.Real) and 0 <= self.rtol < 1 and math.isfinite(self.rtol)):
            raise ValueError(f"rtol={plain(self.rtol)} must be a number in [0, 1) (e.g. rtol=1e-4)")
        if not (isinstance(self.atol, numbers.Real) and 0 <= self.atol and math.isfinite(self.atol)):
            raise ValueError(f"atol={plain(self.atol)} must be a temperature >= 0 (e.g. atol=1e-3 K)")
        if self.rtol == 0 and self.atol == 0:
            raise ValueError("rtol and atol cannot both be 0; e.g. rtol=1e-4")
        self.integrator, self.t_end = integrator, t_end
        self.order, self.constant = integrator.order, integrator.error_constant
        self.level = min(self.LEVELS, max(0, math.ceil(math.log2(t_end / dt_start) - 1e-9)))
        self.start = None                            # the integrator's state at t = 0
        self.position = 0                            # time in units of t_end / 2^LEVELS
        self.history = [(0.0, integrator.y)]         # (t, y) of the last p + 2 solutions
        self.checked = False                         # whether a step has passed an estimate yet
        self.rejected = 0
        self.dt_range = [np.inf, 0.0]

    @property
    def dt(self):
        return self.t_end * 2.0 ** -self.level

    def _time(self, position):
        return self.t_end * (position / 2 ** self.LEVELS)

    def step(self):
        """Take one accepted step (retrying rejected ones)."""
        integ = self.integrator
        if self.start is None:
            self.start = integ.state()
        while True:
            saved, units, dt = integ.state(), 2 ** (self.LEVELS - self.level), self.dt
            try:
                y = integ.step(dt)
            except StabilityError as exc:
                integ.restore(saved)
                self._reject(1, exc)
                continue
            integ.t = self._time(self.position + units)
            ratio = self._error_ratio(integ.t, y)
            factor = None if ratio is None else np.inf if ratio == 0 else self.SAFETY * ratio ** (-1 / (self.order + 1))
            if ratio is not None and ratio > 1.0:
                integ.restore(saved)
                self._reject(max(1, math.ceil(-math.log2(factor))),
                             f"the local error estimate was {ratio:.3g} times the tolerance")
                continue
            self.checked = self.checked or ratio is not None
            self.position += units
            self.history = (self.history + [(integ.t, y)])[-(self.order + 2):]
            self.dt_range = [min(self.dt_range[0], dt), max(self.dt_range[1], dt)]
            if factor is not None and factor >= 2.0 and self.level > 0 and self.position % (2 * units) == 0:
                self.level -= 1
            integ.dt = self.dt
            return y

    def _error_ratio(self, t, y):
        """max_i |e_i| / (atol + rtol S) of a step to (t, y), or None without the history."""
        points = self.history + [(t, y)]
        if len(points) < self.order + 2:
            return None
        ts, ys = zip(*points[-(self.order + 2):])
        e = self.constant * (t - ts[-2]) ** (self.order + 1) * math.factorial(self.order + 1) * \
            divided_difference(ts, ys)
        tolerance = self.atol + self.rtol * self.scale
        return float(self.integrator.system.global_max(np.max(np.abs(e), initial=0.0) / tolerance))

    def _reject(self, halvings, why):
        self.rejected += 1
        self.level += halvings
        if self.level > self.LEVELS:
            raise StabilityError(f"{self.integrator.name}: the adaptive step fell below t_end / 2^{self.LEVELS} at "
                                 f"t = {self.integrator.t:.6g} ({why}); loosen rtol/atol, or check the data for "
                                 f"jumps in time and the operator (hdx, normals)")
        if not self.checked:                         # the first steps had no estimate: take them again
            self.integrator.restore(self.start)
            self.position, self.history = 0, self.history[:1]
        self.integrator.dt = self.dt

    def interpolate(self, t):
        """Interior temperatures at a time t within the kept solutions, by the polynomial through the p + 1 of
        them around the step that holds t."""
        times = [ti for ti, _ in self.history]
        end = next((i for i, ti in enumerate(times) if ti >= t), len(times) - 1)
        first = max(0, min(end - self.order, len(times) - self.order - 1))
        ts, ys = zip(*self.history[first:first + self.order + 1])
        weights = [math.prod((t - tj) / (ti - tj) for j, tj in enumerate(ts) if j != i) for i, ti in enumerate(ts)]
        return sum(w * y for w, y in zip(weights, ys))

    def stats(self):
        return dict(rejected_steps=self.rejected, dt_min=self.dt_range[0], dt_max=self.dt_range[1],
                    rtol=self.rtol, atol=self.atol)

    def state(self):
        """What a restart needs (with the integrator's own state)."""
        return dict(level=self.level, position=self.position, checked=self.checked, rejected=self.rejected,
                    dt_range=self.dt_range, rtol=self.rtol, atol=self.atol,
                    history_t=[t for t, _ in self.history], history_y=[y for _, y in self.history])

    def same_tolerances(self, state):
        return float(state["rtol"]) == self.rtol and float(state["atol"]) == self.atol

    def restore(self, state):
        self.level, self.position = int(state["level"]), int(state["position"])
        self.checked, self.rejected = bool(state["checked"]), int(state["rejected"])
        self.dt_range = [float(v) for v in state["dt_range"]]
        self.history = [(float(t), np.array(y, dtype=float)) for t, y in zip(state["history_t"], state["history_y"])]


def divided_difference(ts, ys):
    """The divided difference y[t_0, ..., t_m] of the arrays ys at the times ts."""
    d = list(ys)
    for gap in range(1, len(ts)):
        d = [(d[i + 1] - d[i]) / (ts[i + gap] - ts[i]) for i in range(len(d) - 1)]
    return d[0]


def temperature_bounds(problem, margin=0.05):
    """(lo, hi) that a source-free solution must stay within, or None where no such bound holds.

    With no source, insulated or convective (Robin) flux conditions, Dirichlet values and time-independent
    data, the maximum principle keeps T within the range of the initial, boundary and ambient
    temperatures. The bound is widened by ``margin`` times that range: the corrected operators are not
    monotone and may overshoot slightly, a blow-up grows far beyond it.
    """
    pb = problem
    if pb.source is not None or pb.nonlinear or pb.time_dependent_properties or \
            any(bc.time_dependent or bc.time_dependent_data for bc in pb.boundary.values()):
        return None
    alpha, _, gamma = pb.condition_coefficients(0.0)
    fixed = alpha != 0
    if np.any(~fixed & (gamma != 0)):
        return None                        # a prescribed non-zero flux adds or removes heat: no bound
    values = np.concatenate([pb.initial[pb.particles.interior], gamma[fixed] / alpha[fixed]])
    lo, hi = values.min(), values.max()
    pad = margin * max(hi - lo, 1e-12 * max(abs(lo), abs(hi), 1.0))
    return lo - pad, hi + pad


def solve(problem, t_end, integrator="backward_euler", dt=None, output_times=None, rtol=None, atol=None, **options):
    """Integrate ``problem`` from t = 0 to ``t_end``; returns a :class:`Result` (see :class:`Simulation`: dt=None
    with an implicit integrator takes adaptive steps for ``rtol``/``atol``; ``options`` go to the integrator)."""
    run = Simulation(problem, t_end, integrator, dt, output_times, rtol, atol, **options)
    run.advance()
    return run.result()


def solve_steady(problem, t=0.0):
    """Steady state K T = -f with the data frozen at time ``t``; a :class:`Result` with one time, whose
    ``stats["heat_balance"]`` is :func:`steady_balance` (on rank 0 of a run on several ranks).

    A nonlinear problem solves F(t, T) = 0 by Newton's method from the initial temperatures, and where that
    fails (an iterate a condition or property refuses, or no convergence) by pseudo-transient continuation from
    them (:func:`steady_newton`); ``stats["continuation_steps"]`` counts its steps (0: Newton alone)."""
    system = system_of(problem)
    singular = ("the steady problem is singular (e.g. insulated everywhere with no fixed temperature); add a "
                "Dirichlet or Robin condition")
    try:
        if system.nonlinear:
            y, steps = steady_newton(system, problem, t)
        else:
            y = system.linear_solver.prepare(system.matrix(t))(-system.forcing(t))
    except NotConverged:
        raise
    except LinearSolverError as exc:
        raise LinearSolverError(f"{singular} ({exc})") from None
    if system.agree(None if np.isfinite(y).all() else singular):
        raise LinearSolverError(singular)
    stats = {"n_ranks": system.n_ranks, **({"continuation_steps": steps} if system.nonlinear else {})}
    result = Result(np.array([t]), system.expand(y, t)[None, :], problem.particles, problem, stats,
                    system.index, system.comm)
    whole = result.gather()            # the same stats on rank 0 (collective); None on the other ranks
    if whole is not None:
        whole.stats["heat_balance"] = steady_balance(problem.heat_meter(), whole.T[0], t)
    return result


def steady_newton(system, problem, t, settle=1e-6, growth=2.0, halvings=30, doublings=60, attempts=300):
    r"""(y, steps): the interior temperatures where F(t, y) = 0, and the continuation steps it took.

    Newton's method from the initial temperatures first. Where it fails (StabilityError: no convergence or a
    non-finite iterate; ValueError: a condition or property refuses an iterate, e.g. radiation below 0 K), the
    solve restarts from them by pseudo-transient continuation (Kelley & Keyes, SIAM J. Numer. Anal. 35, 1998):
    backward-Euler steps :math:`y_{n+1} - y_n = \Delta t\, F(t, y_{n+1})` of the physical transient, each solved
    by Newton from :math:`y_n`, with :math:`\Delta t` from one particle's diffusion time dx^2 / alpha, times
    ``growth`` after a converged step and divided by it after a failed one (at most ``halvings`` times below the
    start, and ``attempts`` steps in all). Once a step changes T by less than ``settle`` times the temperature scale, or
    after ``doublings``, a final Newton solve of F = 0 starts from there (the continuation goes on if it fails
    before the last doubling)."""
    y0 = problem.initial[system.interior]

    def attempt(c, rhs, y, mass):
        saved = system.state()
        try:
            return system.newton(t, c, rhs, y, system.linear_solver, mass)
        except LinearSolverError:
            raise
        except ValueError as exc:                  # StabilityError is one too
            system.restore(saved)                  # the boundary temperatures of the failed iterate
            return exc

    direct = attempt(-1.0, 0.0, y0, 0.0)
    if not isinstance(direct, Exception):
        return direct, 0
    start = dt = problem.particles.dx ** 2 / problem.diffusivity.max()
    y, steps, failure = y0, 0, "the steps did not settle"
    for _ in range(attempts):
        if dt < start * growth ** -halvings:
            break
        new = attempt(dt, y, y, 1.0)
        if isinstance(new, Exception):
            dt, failure = dt / growth, new
            continue
        change, y, steps = np.abs(new - y).max(initial=0.0), new, steps + 1
        last = dt >= start * growth ** doublings
        if change <= settle * problem.temperature_scale or last:
            final = attempt(-1.0, 0.0, y, 0.0)
            if not isinstance(final, Exception):
                return final, steps
            if last:
                failure = final
                break
        dt *= growth
    raise StabilityError(
        f"no steady state found at t = {t:.6g}: Newton's method from the initial temperatures failed ({direct}), "
        f"and so did pseudo-transient continuation from them after {steps} steps, at dt = {dt:.3g} ({failure}); "
        f"check that a steady state exists (the heat the sources release or absorb must be able to cross the "
        f"boundary at temperatures the data allow), or give an initial temperature close to it")


def steady_balance(meter, T, t):
    """The heat balance of a steady field ``T``: :func:`sphbc.heat_flow.balance` over a unit of time with no heat
    stored, so that its terms are rates (W in 3D, W/m in 2D) and the imbalance is the source's release minus the
    heat out through the faces."""
    rates, source = meter.heat_rates(T, t), meter.source_rate(T, t)
    return balance([0.0, 1.0], [0.0, 0.0], [rates, rates], [source, source])
