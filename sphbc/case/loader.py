"""The Case: a case file checked and turned into the particles, the problem and the run settings."""
import pathlib

import numpy as np

from ..problem import HeatProblem
from ..registry import available
from .geometry import build_particles, resampled
from .physics import (build_conditions, build_interfaces, build_material, build_quantities, build_reference,
                      build_source, needed)
from .schema import CaseError, check_keys, choice, flag, number, value, vector


class Case:
    """A validated case: the particles, the problem, the run settings (``steady``, or ``t_end`` and the output
    times) and the outputs it asks for."""

    def __init__(self, case, n_threads=None):
        self.text = case.get("_text", "")
        self.name = str(case.get("name", "case"))
        if not self.name.replace("_", "").replace("-", "").isalnum():
            raise CaseError(f"name {self.name!r} must be letters, digits, '-' and '_' (it names the output files)")
        timing = case["time"]
        check_keys(timing, {"steady", "t_end", "output_times", "n_outputs"}, "time")
        self.steady = flag(timing.get("steady", False), "time.steady")
        material = needed(case, self.steady)
        self.particles = ps = build_particles(case["geometry"], pathlib.Path(case.get("_base", ".")))
        dim = ps.dim
        props = {k: build_material(v, f"material.{k}", ps) for k, v in material.items()}
        numerics = case.get("numerics", {})
        check_keys(numerics, {"kernel", "hdx", "laplacian", "closure", "integrator", "dt", "rtol", "atol",
                              "linear_solver", "order"}, "numerics")
        order = number(numerics.get("order", 2), "numerics.order", integer=True)
        for kind in ("kernel", "laplacian", "closure", "integrator", "linear_solver"):
            if kind in numerics:
                choice(numerics[kind], available(kind), f"numerics.{kind}")
        conditions = build_conditions(case["boundary"], ps)
        source = build_source(case.get("source"), dim)
        interfaces = build_interfaces(case.get("interfaces", {}), dim)
        try:
            self.problem = HeatProblem(
                ps, initial=self._at_particles(case.get("initial", 0.0), "initial"), source=source,
                boundary=conditions, kernel=numerics.get("kernel", "cubic_spline"),
                hdx=number(numerics["hdx"], "numerics.hdx", positive=True) if "hdx" in numerics else None,
                laplacian=numerics.get("laplacian"), closure=numerics.get("closure"), order=order,
                linear_solver=numerics.get("linear_solver", "auto"), interfaces=interfaces,
                n_threads=n_threads, **props)
        except CaseError:
            raise
        except ValueError as exc:
            raise CaseError(str(exc)) from None
        self.integrator = numerics.get("integrator", "backward_euler")
        self.dt = None if "dt" not in numerics else number(numerics["dt"], "numerics.dt", positive=True)
        self.tolerances = {k: number(numerics[k], f"numerics.{k}") for k in ("rtol", "atol") if k in numerics}
        if self.tolerances and self.dt is not None:
            raise CaseError("[numerics] takes dt (uniform steps) or rtol/atol (adaptive steps of an implicit "
                            "integrator), not both")
        self._times(timing, numerics)
        output = case.get("output", {})
        check_keys(output, {"folder", "vtu", "npz", "png", "probes", "checkpoint_every", "temperature_unit"},
                   "output")
        unit = output.get("temperature_unit", "K")
        if not (isinstance(unit, str) and 0 < len(unit) <= 8):
            raise CaseError(f"output.temperature_unit must be a short name such as \"K\" or \"°C\"; got {unit!r}")
        self.output = {"folder": str(output.get("folder", "sphbc-output")), "vtu": bool(output.get("vtu", True)),
                       "temperature_unit": unit,
                       "npz": bool(output.get("npz", True)), "png": bool(output.get("png", True)),
                       "checkpoint_every": number(output.get("checkpoint_every", 60.0), "output.checkpoint_every",
                                                  positive=True)}
        probes = output.get("probes", [])
        if not isinstance(probes, list):
            raise CaseError("output.probes must be a list of points, e.g. [[0.5, 0.5]]")
        self.probes = np.array([vector(p, f"output.probes[{i}]", dim) for i, p in enumerate(probes)]).reshape(-1, dim)
        self.reference = build_reference(case.get("reference"), dim)
        self.quantities = build_quantities(case.get("quantities"), self.problem, self.steady)
        self.report = self._report(case)

    def _report(self, case):
        """[report]: None (no report), or the resolutions (dx, m) of its study, coarse to fine, the geometry's table
        checked to take each."""
        if "report" not in case:
            return None
        table = case["report"]
        check_keys(table, {"resolutions"}, "report")
        given = table.get("resolutions", [])
        resolutions = vector(given, "report.resolutions") if given != [] else []
        if resolutions and not self.steady:
            raise CaseError("[report] resolutions are a study of steady states: add steady = true to [time], or "
                            "remove resolutions")
        if any(dx <= 0 for dx in resolutions):
            raise CaseError(f"report.resolutions must be particle spacings dx > 0 (m); got {resolutions}")
        for dx in resolutions:
            resampled(case["geometry"], dx)
        self.base = pathlib.Path(case.get("_base", "."))
        return {"resolutions": sorted(resolutions, reverse=True)}

    def _times(self, timing, numerics):
        """t_end and the output times of a transient [time] (t = 0 first); a steady one takes no times."""
        if self.steady:
            given = sorted(set(timing) - {"steady"}) + [f"numerics.{k}" for k in ("integrator", "dt", "rtol", "atol")
                                                         if k in numerics]
            if given:
                raise CaseError(f"a steady case ([time] steady = true) has no time steps: remove {', '.join(given)}")
            self.t_end, self.output_times = 0.0, [0.0]
            return
        if "t_end" not in timing:
            raise CaseError("[time] needs the key 't_end' (the end of the run, in s), or steady = true for the "
                            "steady state")
        self.t_end = number(timing["t_end"], "time.t_end", positive=True)
        if "output_times" in timing and "n_outputs" in timing:
            raise CaseError("[time] takes output_times or n_outputs, not both")
        if "n_outputs" in timing:
            n = number(timing["n_outputs"], "time.n_outputs", positive=True, integer=True)
            if n > 10_000:
                raise CaseError(f"time.n_outputs={n} is too many; use at most 10000")
            self.output_times = list(np.linspace(self.t_end / n, self.t_end, n))
        else:
            times = timing.get("output_times", [self.t_end])
            self.output_times = vector(times, "time.output_times")
            if not (all(0 <= t <= self.t_end for t in self.output_times) and np.all(np.diff(self.output_times) > 0)):
                raise CaseError("time.output_times must be increasing times in [0, t_end]")
        if self.output_times[0] > 0:
            self.output_times.insert(0, 0.0)               # the initial state is always the first output

    def _at_particles(self, given, key):
        """A number, or an expression evaluated at the particles at t = 0."""
        given = value(given, self.particles.dim, key)
        return given(self.particles.x, 0.0) if callable(given) else given
