"""Steady states: K T = -f, or F(t, T) = 0 by Newton's method and pseudo-transient continuation, and their heat
balance."""
import math
import numbers

import numpy as np

from .assembly import system_for
from .discretisation import Discretisation
from .heat_flow import balance
from .integrators import StabilityError
from .linear_solvers import LinearSolverError, NotConverged
from .messages import plain
from .result import Result


def solve_steady(problem, t=0.0, discretisation=None, system=None):
    """Steady state K T = -f with the data frozen at time ``t``, under ``discretisation`` (default the problem's:
    :func:`sphbc.assembly.assemble`; or ``system``, built so before); a :class:`~sphbc.result.Result` with one
    time, whose ``stats["heat_balance"]`` is :func:`steady_balance` (on rank 0 of a run on several ranks).

    A nonlinear problem solves F(t, T) = 0 by Newton's method from the initial temperatures, and where that
    fails (an iterate a condition or property refuses, or no convergence) by pseudo-transient continuation from
    them (:func:`steady_newton`); ``stats["continuation_steps"]`` counts its steps (0: Newton alone)."""
    if not (isinstance(t, numbers.Real) and math.isfinite(t)):
        raise ValueError(f"t={plain(t)} must be the time the data are frozen at (a number)" + (
            "; a Discretisation goes in discretisation=" if isinstance(t, Discretisation) else ""))
    system = system_for(problem, discretisation, system)
    singular = ("the steady problem is singular (e.g. insulated everywhere with no fixed temperature); add a "
                "Dirichlet or Robin condition")
    try:
        if system.nonlinear:
            y, steps = steady_newton(system, problem, t)
        else:
            y = system.steady(t)
    except NotConverged:
        raise
    except LinearSolverError as exc:
        raise LinearSolverError(f"{singular} ({exc})") from None
    if system.comm.agree(None if np.isfinite(y).all() else singular):
        raise LinearSolverError(singular)
    stats = {"n_ranks": system.n_ranks, **({"continuation_steps": steps} if system.nonlinear else {})}
    result = Result(np.array([t]), system.expand(y, t)[None, :], problem.particles, problem, stats,
                    system.index, system.comm, system.discretisation)
    whole = result.gather()            # the same stats on rank 0 (collective); None on the other ranks
    if whole is not None:
        whole.stats["heat_balance"] = steady_balance(whole.meter(), whole.T[0], t)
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
            return system.newton(t, c, rhs, y, mass)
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
