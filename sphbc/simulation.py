"""Running a heat problem in time: the time loop, restartable bit for bit (METHOD.md section 6)."""
import math
import numbers
import time

import numpy as np

from .assembly import system_for
from .discretisation import Discretisation
from .integrators import StabilityError
from .messages import plain
from .registry import get
from .result import Result
from .step_control import StepControl


def _output_times(t_end, output_times):
    if not (isinstance(t_end, numbers.Real) and math.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end={plain(t_end)} must be a positive finite time" + (
            "; a Discretisation goes in discretisation=" if isinstance(t_end, Discretisation) else ""))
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
    ``options`` go to the integrator (e.g. ``rannacher_steps`` of crank_nicolson). The system is built from the
    problem and ``discretisation`` (default the problem's, :func:`sphbc.assembly.assemble`), or is ``system``, one
    built so before (:func:`sphbc.assembly.system_for`).
    """

    def __init__(self, problem, t_end, integrator="backward_euler", dt=None, output_times=None, rtol=None,
                 atol=None, discretisation=None, system=None, **options):
        self.problem = problem
        self.t_end = t_end
        self.times = _output_times(t_end, output_times)
        if dt is not None and not (isinstance(dt, numbers.Real) and dt > 0):
            raise ValueError(f"dt={plain(dt)} must be a positive number of time units, or None for the default")
        Discretisation.refuse_keywords(options, "solve")
        self.system = system_for(problem, discretisation, system)
        if integrator == "exponential" and self.system.comm.size > 1:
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
        message = self.system.comm.agree(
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
                     prepared=getattr(self.system, "n_prepared", None))
        if self.control is not None:
            stats.update(self.control.stats())
        stats["n_ranks"] = self.system.n_ranks
        return Result(self.times[:len(self.outputs)], np.array(self.outputs).reshape(-1, self.system.n),
                      self.problem.particles, self.problem, stats, self.system.index, self.system.comm,
                      self.system.discretisation)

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


def solve(problem, t_end, integrator="backward_euler", dt=None, output_times=None, rtol=None, atol=None,
          discretisation=None, system=None, **options):
    """Integrate ``problem`` from t = 0 to ``t_end``; returns a :class:`Result` (see :class:`Simulation`: dt=None
    with an implicit integrator takes adaptive steps for ``rtol``/``atol``; ``discretisation`` default the problem's,
    ``system`` one built before by :func:`sphbc.assemble`; ``options`` go to the integrator)."""
    run = Simulation(problem, t_end, integrator, dt, output_times, rtol, atol, discretisation, system, **options)
    run.advance()
    return run.result()


