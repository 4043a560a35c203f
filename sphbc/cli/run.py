"""Running a case: its outputs (fields, probes, heat rates, the heat balance), a steady solve, a transient run
with its checkpoints and interrupts, and what a run prints."""
import hashlib
import logging
import pathlib
import signal
import sys
import time

import numpy as np

from .. import __version__, io, quantities
from ..case import Case, CaseError, read
from ..case.geometry import resampled
from ..control_volume import heat_meter
from ..heat_flow import balance
from ..integrators import StabilityError
from ..simulation import Simulation
from ..registry import plugin_name
from ..report import write_report as write_page
from ..steady import solve_steady

log = logging.getLogger("sphbc")


class Outputs:
    """What a run of a case writes and prints: probes and heat rates at every step of its history (from
    :meth:`record`), the fields of its result, the heat balance; the subclass gives ``result()`` and
    ``heat_balance()``."""

    HISTORY = ("t", "probe_T", "heat_rate", "energy", "source_rate")     # one row a step, from t = 0

    def __init__(self, case, folder, comm):
        self.case, self.folder, self.comm = case, pathlib.Path(folder), comm
        self.main = comm.rank == 0                       # the rank that writes gathered outputs
        x = case.particles.x
        self.probe_index = np.array([int(np.argmin(((x - p) ** 2).sum(axis=1))) for p in case.probes], dtype=int)
        self.meter = heat_meter(case.problem, case.problem.discretisation)
        self.history = {key: [] for key in self.HISTORY}

    def record(self, index, T, t):
        """Probe temperatures, heat rates, stored heat and source of the field ``T`` of this rank's particles
        ``index`` at ``t`` (gathered on rank 0; collective)."""
        T = self.comm.gather(index, T)
        if not self.main:
            return
        rates = self.meter.heat_rates(T, t)
        row = (t, T[self.probe_index], [rates[tag] for tag in self.meter.tags],
               None if self.case.steady else self.meter.energy(T, t), self.meter.source_rate(T, t))
        for key, value in zip(self.HISTORY, row):
            self.history[key].append(value)

    def write_outputs(self):
        """Write what the case asks for; returns the result and its (max, L2) errors or None (on rank 0; on
        the other ranks of a distributed run (None, None) once they wrote their VTU pieces)."""
        case, piece = self.case, self.result()
        res = piece.gather()
        fields, errors = {}, None
        if self.main:
            ps = res.particles
            fields["heat_flux"] = res.heat_flux()
            if case.reference is not None:
                exact = np.array([case.reference(ps.x, t) for t in res.times])
                fields.update(T_exact=exact, error=res.T - exact)
                e = fields["error"][-1]
                errors = (float(np.abs(e).max()), float(np.sqrt(e**2 @ ps.volume / ps.volume.sum())))
        name, out = case.name, self.folder
        if case.output["vtu"]:
            path = io.write_vtu_series(out, name, piece, self.comm.scatter(piece.index, fields))
            if self.main:
                log.info("wrote %s", path)
        if not self.main:
            return None, None
        if case.output["npz"]:
            metadata = {"case": case.text, "sphbc_version": __version__, "stats": res.stats,
                        "errors": errors, "probes": case.probes.tolist(), "heat_balance": self.heat_balance()}
            rates = {f"heat_rate_{tag}": rate for tag, rate in res.heat_rates().items() if tag in self.meter.tags}
            stored = {} if case.steady else {"energy": res.energy()}
            log.info("wrote %s", io.write_npz(out / f"{name}.npz", res, metadata, dict(fields, **stored, **rates)))
        h = self.history
        log.info("wrote %s", io.write_probes(out / f"{name}_probes.csv", case.probes, h["t"],
                                             np.reshape(h["probe_T"], (len(h["t"]), -1)), self.meter.tags,
                                             h["heat_rate"]))
        if case.output["png"]:
            when, unit = "steady state" if case.steady else f"t = {res.times[-1]:g} s", case.output["temperature_unit"]
            log.info("wrote %s", io.plot_field(out / f"{name}_T.png", ps, res.T[-1], f"{name}: T, {when}",
                                               f"T ({unit})"))
            if errors is not None:
                log.info("wrote %s", io.plot_field(out / f"{name}_error.png", ps, fields["error"][-1],
                                                   f"{name}: T - T_exact, {when}", f"error ({unit})", signed=True))
        return res, errors


class Steady(Outputs):
    """A steady case ([time] steady = true): one :func:`sphbc.solve_steady`, its outputs and its balance of heat
    rates."""

    def __init__(self, case, folder):
        start = time.monotonic()
        self.piece = solve_steady(case.problem)
        self.piece.stats["run_seconds"] = time.monotonic() - start       # the set-up included
        super().__init__(case, folder, self.piece.comm)
        self.record(self.piece.index, self.piece.T[0], 0.0)

    def result(self):
        return self.piece

    def heat_balance(self):
        """:func:`sphbc.steady.steady_balance` of the solution (rank 0)."""
        return self.piece.stats["heat_balance"]


class Run(Outputs):
    """A transient case running to completion: progress, probes and heat rates at every step, periodic and
    final checkpoints, outputs and the heat balance."""

    def __init__(self, case, folder, quiet=False, checkpoint_every=None):
        self.quiet = quiet
        self.every = case.output["checkpoint_every"] if checkpoint_every is None else checkpoint_every
        self.fingerprint = fingerprint(case)
        self.sim = Simulation(case.problem, case.t_end, case.integrator, case.dt, case.output_times,
                              **case.tolerances)
        super().__init__(case, folder, self.sim.system.comm)
        self._record(self.sim)
        self.checkpoint_path = self.folder / f"{case.name}.checkpoint.npz"   # each rank's: io.rank_path
        self.last_checkpoint = time.monotonic()

    def _record(self, sim):
        t = sim.integrator.t
        self.record(sim.system.index, sim.system.expand(sim.integrator.y, t), t)

    def result(self):
        return self.sim.result()

    def restore(self, path):
        state = self.comm.collective(lambda: io.read_checkpoint(io.rank_path(path, self.comm), self.fingerprint))
        self.history = {key: list(state.pop(f"history_{key}")) for key in self.HISTORY}
        self.sim.restore(state)
        log.info("restarted from %s at t = %.6g (step %d)", path, self.sim.integrator.t, self.sim.integrator.n_steps)

    def checkpoint(self):
        state = self.sim.state()
        state.update({f"history_{key}": np.array(values) for key, values in self.history.items()})
        io.write_checkpoint(io.rank_path(self.checkpoint_path, self.comm), state, self.fingerprint)
        self.last_checkpoint = time.monotonic()
        log.info("checkpoint %s at t = %.6g", self.checkpoint_path, self.sim.integrator.t)

    def heat_balance(self):
        """The run's heat balance (:func:`sphbc.heat_flow.balance`) from its step history."""
        h = self.history
        return balance(h["t"], h["energy"], [dict(zip(self.meter.tags, r)) for r in h["heat_rate"]],
                       h["source_rate"])

    def _on_step(self, sim, bar, interrupted):
        self._record(sim)
        if bar is not None:
            bar.update(1)
        if sim.system.comm.agree("interrupted" if interrupted else None):
            raise KeyboardInterrupt     # here, after a whole step: the state is consistent (on every rank)
        if sim.system.comm.agree("due" if time.monotonic() - self.last_checkpoint > self.every else None):
            self.checkpoint()

    def advance(self, max_steps=None):
        """Run; returns True when done. Ctrl-C writes a checkpoint and raises KeyboardInterrupt.

        While stepping, SIGINT only raises a flag that is acted on between steps, so a checkpoint never
        sees a half-recorded step.
        """
        bar, interrupted = self._progress(), []
        previous = signal.signal(signal.SIGINT, lambda signum, frame: interrupted.append(signum))
        try:
            done = self.sim.advance(max_steps=max_steps, on_step=lambda sim: self._on_step(sim, bar, interrupted))
        except (KeyboardInterrupt, StabilityError):
            self.checkpoint()          # the last good state: a bad step is never committed
            raise
        finally:
            signal.signal(signal.SIGINT, previous)
            if bar is not None:
                bar.close()
        if not done:
            self.checkpoint()
        return done

    def _progress(self):
        if self.quiet or not self.main or not sys.stderr.isatty():
            return None
        try:
            from tqdm import tqdm
        except ImportError:
            log.info("install tqdm for a progress bar (pip install tqdm)")
            return None
        return tqdm(total=self.sim.total_steps, initial=self.sim.integrator.n_steps, unit="step", delay=1.0,
                    desc=self.case.name, file=sys.stderr)


def fingerprint(case):
    """The SHA-256 of the case text (checkpoints name the case they belong to by it)."""
    return hashlib.sha256(case.text.encode()).hexdigest()


def same_case(comm, case):
    """CaseError on every rank if the ranks did not read the same case."""
    if len(set(comm.allgather(fingerprint(case)))) > 1:
        raise CaseError("the ranks read different case files (their texts differ): give every rank the same "
                        "file, on a file system they all see")


def report(case, run, folder, quiet):
    """Write the outputs of a finished ``run`` (:class:`Run` or :class:`Steady`); print its table and heat
    balance unless ``quiet``."""
    res, errors = run.write_outputs()
    if not quiet and run.main:
        print(f"{'case':<24} {'N':>8} {'dx':>9} {'closure':<18} {'max error':>10} {'L2 error':>10} {'run s':>7}")
        d = case.problem.discretisation
        closure = plugin_name(d.closure) if d.closure is not None else f"({d.laplacian.name})"   # no closure
        err = ("%10.3e %10.3e" % errors) if errors else f"{'-':>10} {'-':>10}"
        seconds = res.stats.get("setup_seconds", 0.0) + res.stats["run_seconds"]
        print(f"{case.name:<24} {case.particles.n:>8} {case.particles.dx:>9.4g} {closure:<18} {err} {seconds:>7.2f}")
        print(balance_table(run.heat_balance(), case.particles.dim, None if case.steady else case.t_end))
        if case.quantities:
            print(quantities_table(res, case.quantities, case.output["temperature_unit"]))
    if case.report is not None and run.main:
        log.info("wrote %s", write_report(case, res, run, folder))
    if not quiet and run.main:
        print(f"outputs in {folder}/")
    return 0


UNITS = {2: ("W/m", "W/(m K)", "L2D"), 3: ("W", "W/K", "L3D")}     # heat flow, coupling coefficient, its name


def quantity_rows(res, asked, unit):
    """[(name, value, unit)] of the standards' quantities (:mod:`sphbc.quantities`) of a steady result, as
    [quantities] asks for them; psi and chi only where the case gives the one-dimensional parts."""
    flow_unit, coefficient_unit, name = UNITS[res.particles.dim]
    inside, outside = asked["inside"], asked["outside"]
    L = quantities.coupling_coefficient(res, inside, outside)
    _, _, theta_i, theta_e = quantities.environments(res.problem, inside, outside)
    rows = [("heat flow, inside to outside", L * (theta_i - theta_e), flow_unit),
            (f"thermal coupling coefficient {name}", L, coefficient_unit)]
    if asked.get("parts"):
        rows.append(("linear thermal transmittance psi", quantities.linear_transmittance(L, asked["parts"]),
                     "W/(m K)"))
    if asked.get("areas") or asked.get("lines"):
        rows.append(("point thermal transmittance chi",
                     quantities.point_transmittance(L, asked.get("areas", []), asked.get("lines", [])), "W/K"))
    if "surface" in asked:
        surface = asked["surface"]
        T, x = quantities.surface_minimum(res, surface)
        rows += [(f"minimum temperature on {surface}", T, f"{unit} at ({', '.join(f'{v:.6g}' for v in x)}) m"),
                 ("temperature factor f_Rsi", quantities.temperature_factor(res, surface, inside, outside), "")]
    return rows


def quantities_table(res, asked, unit):
    """:func:`quantity_rows` as printed lines."""
    rows = quantity_rows(res, asked, unit)
    width = max(len(row[0]) for row in rows)
    lines = [f"quantities (ISO 10211), inside {', '.join(asked['inside'])}, outside {', '.join(asked['outside'])}:"]
    lines += [f"  {row:<{width}}  {value:>12.6g} {unit_}".rstrip() for row, value, unit_ in rows]
    return "\n".join(lines)


def rate_rows(res):
    """[(tag or interface, heat rate at the last output, unit)] of a result."""
    unit = HEAT_UNITS[res.particles.dim][1]
    return [(tag, float(rate[-1]), unit) for tag, rate in res.heat_rates().items()]


def resolution_study(case):
    """(header, rows) of the study [report] asks for: the case solved at each of its resolutions, coarse to fine,
    with the particles, the heat rates per tag (or the standards' quantities where the case asks for them), the
    imbalance and the time; each value after the first with its change from the coarser row. A resolution the case
    cannot be built or solved at gets a row that says why."""
    names, rows, previous = None, [], None
    for dx in case.report["resolutions"]:
        source = read(text=case.text)
        source.update(geometry=resampled(source["geometry"], dx), _base=str(case.base))
        start = time.monotonic()
        try:
            study = Case(source, n_threads=case.problem.discretisation.n_threads)
            res = solve_steady(study.problem)
        except (CaseError, ValueError) as exc:
            rows.append([dx, "-", f"not solved: {exc}"])
            continue
        values = quantity_rows(res, study.quantities, case.output["temperature_unit"]) if study.quantities else \
            rate_rows(res)
        names = names or [f"{name} ({unit.split(' at ')[0]})" if unit else name for name, _, unit in values]
        values = [value for _, value, _ in values]
        cells = [f"{v:.6g}" if previous is None else f"{v:.6g} ({v - p:+.3g})" for v, p in
                 zip(values, previous or values)]
        rows.append([dx, study.particles.n, *cells, f"{res.stats['heat_balance']['imbalance_percent']:.3g}",
                     f"{time.monotonic() - start:.2f}"])
        previous = values
    return ["dx (m)", "particles"] + (names or ["result"]) + ["imbalance (%)", "time (s)"], rows


def write_report(case, res, run, folder):
    """NAME_report.html of a finished run (:mod:`sphbc.report`), with the study [report] asks for."""
    d = case.problem.discretisation
    when = "steady state" if case.steady else f"t = {res.times[-1]:g} s"
    method = plugin_name(d.closure) if d.closure is not None else "none (control volumes)"
    summary = [("case", case.name), ("particles", f"{case.particles.n} ({int(case.particles.is_boundary.sum())} "
                                                  f"on the boundary), {case.particles.dim}D, dx = "
                                                  f"{case.particles.dx:.6g} m"),
               ("solved", "the steady state" if case.steady else f"from t = 0 to {case.t_end:g} s, "
                                                                 f"{case.integrator}"),
               ("Laplacian / closure", f"{d.laplacian.name} / {method}"), ("kernel", plugin_name(d.kernel)),
               ("run time (s)", f"{res.stats.get('setup_seconds', 0.0) + res.stats['run_seconds']:.2f}")]
    return write_page(
        folder, case.name, summary=summary, particles=res.particles, T=res.T[-1],
        flux=res.meter().heat_flux(res.T[-1], res.times[-1]),
        unit=case.output["temperature_unit"], when=when, rates=rate_rows(res),
        balance=balance_rows(run.heat_balance(), case.particles.dim, None if case.steady else case.t_end),
        quantities=quantity_rows(res, case.quantities, case.output["temperature_unit"]) if case.quantities else None,
        study=resolution_study(case) if case.report["resolutions"] else None, case_text=case.text)


def header(case):
    """The run's first lines: the particles, their bounding box (m) and what is solved."""
    ps = case.particles
    box = " x ".join(f"[{lo:.6g}, {hi:.6g}]" for lo, hi in zip(ps.x.min(axis=0), ps.x.max(axis=0)))
    if case.steady:
        what = "the steady state"
    else:
        step = "adaptive steps" if case.dt is None else f"dt = {case.dt:g} s"
        what = f"from t = 0 to {case.t_end:g} s, {case.integrator}, {step}"
    return (f"{case.name}: {ps.dim}D, {ps.n} particles ({int(ps.is_boundary.sum())} on the boundary), "
            f"dx = {ps.dx:.6g} m, within {box} m; {what}")


HEAT_UNITS = {1: ("J/m^2", "W/m^2"), 2: ("J/m", "W/m"), 3: ("J", "W")}   # per unit cross-section or depth


def balance_rows(b, dim, t_end=None):
    """(title, [(term, value)]) of the heat balance: amounts from t = 0 to ``t_end``, or rates of a steady state
    (``t_end`` None), in SI units."""
    energy, power = HEAT_UNITS[dim]
    if t_end is None:
        title, terms = f"heat balance of the steady state (heat rates, {power}):", []
    else:
        title = f"heat balance from t = 0 to {t_end:g} s (the rates integrated over the steps, {energy}):"
        terms = [("stored heat change", b["stored"])]
    terms.append(("released by the source", b["source"]))
    terms += [("out through " + tag, value) for tag, value in b["out"].items()]
    terms.append(("imbalance", b["imbalance"]))
    terms.append(("imbalance, % of the largest term", b["imbalance_percent"]))
    return title, terms


def balance_table(b, dim, t_end=None):
    """:func:`balance_rows` as printed lines."""
    title, terms = balance_rows(b, dim, t_end)
    lines = [title] + [f"  {term:<30} {value:>13.6g}" for term, value in terms[:-1]]
    lines[-1] += f"  ({terms[-1][1]:.3g} % of the largest term)"
    return "\n".join(lines)
