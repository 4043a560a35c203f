"""Adaptive steps of an implicit integrator by Milne's device, on binary fractions of the run (METHOD.md
section 6)."""
import math
import numbers

import numpy as np

from .integrators import StabilityError
from .messages import plain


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
        return float(self.integrator.system.comm.max(np.max(np.abs(e), initial=0.0) / tolerance))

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
