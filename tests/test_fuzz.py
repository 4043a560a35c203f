"""Input fuzzing: random and malformed case files and HeatProblem arguments end in a ValueError-family
error with a message, or in a finite result; never another exception, a hang or a NaN.

``STATS`` counts the cases run for ``benchmarks/reliability.py``."""
import copy
import os
import re
from collections import Counter

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import sphbc
from sphbc import case as casefile
from sphbc.simulation import Simulation

STATS = Counter()
EXAMPLES = int(os.environ.get("SPHBC_FUZZ_EXAMPLES", 0))     # > 0: that many random examples (reliability report)
FUZZ = settings(max_examples=EXAMPLES or 60, deadline=None, derandomize=not EXAMPLES,
                suppress_health_check=list(HealthCheck))

BASE = {
    "name": "fuzz", "initial": 1.0,
    "geometry": {"type": "box", "lower": [0.0, 0.0], "upper": [1.0, 1.0], "dx": 0.1},
    "material": {"conductivity": 1.0, "density": 1.0, "heat_capacity": 1.0},
    "boundary": {t: {"type": "robin", "h": 1.0, "T_inf": 0.0} for t in ("xmin", "xmax", "ymin", "ymax")},
    "numerics": {"closure": "esmaili", "integrator": "backward_euler", "hdx": 1.2},
    "time": {"t_end": 0.05, "n_outputs": 2},
}

scalars = st.one_of(st.integers(-10**12, 10**12), st.floats(allow_nan=True, allow_infinity=True), st.booleans(),
                    st.text(max_size=12), st.sampled_from(["x*y", "sin(pi*x)", "1/0", "nan", "t**2", "box", "line",
                                                           "disc", "robin", "lsq2", "bdf2", "-1", "1e308*1e308"]))
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6),
                                                                                             inner, max_size=3),
                      max_leaves=8)
PATHS = [(s, k) for s, table in BASE.items() if isinstance(table, dict) for k in table] + \
    [("boundary", "xmin", k) for k in ("type", "h", "T_inf", "closure", "q", "value")] + \
    [("name",), ("initial",), ("source",), ("output", "probes"), ("reference", "solution"), ("time", "output_times")]


def set_path(case, path, value):
    table = case
    for key in path[:-1]:
        table = table.setdefault(key, {}) if isinstance(table.get(key, {}), dict) else table
    table[path[-1]] = value


def assert_plain_message(exc):
    """A message exists and shows numbers as a user writes them, never as numpy reprs (np.float64(1.0))."""
    assert str(exc), "an error without a message"
    assert not NUMPY_REPR.search(str(exc)), str(exc)


NUMPY_REPR = re.compile(r"\bnp\.[a-z_]+[0-9]*\(")


def finite_or_value_error(make):
    """Run ``make()`` -> Simulation; return 'ok' for a finite result, 'error' for a ValueError-family error."""
    try:
        sim = make()
        if sim is None:
            return "error"
        sim.advance(max_steps=30)
    except ValueError as exc:
        assert_plain_message(exc)
        return "error"
    assert all(np.isfinite(T).all() for T in sim.outputs) and np.isfinite(sim.integrator.y).all()
    return "ok"


@FUZZ
@given(st.lists(st.tuples(st.sampled_from(PATHS), values), min_size=1, max_size=3), st.booleans())
def test_case_loader_fuzz(changes, drop):
    STATS["case file fuzz"] += 1
    case = copy.deepcopy(BASE)
    for path, value in changes:
        if drop and len(path) == 2 and path[0] in case and isinstance(case[path[0]], dict):
            case[path[0]].pop(path[1], None)
        else:
            set_path(case, path, value)

    def make():
        c = casefile.Case(case)
        return Simulation(c.problem, c.t_end, c.integrator, c.dt, c.output_times) if c.particles.n < 5000 else None

    finite_or_value_error(make)


@FUZZ
@given(st.text(max_size=200))
def test_toml_text_fuzz(text):
    STATS["TOML text fuzz"] += 1
    try:
        casefile.Case(casefile.read(text=text))
    except ValueError as exc:
        assert_plain_message(exc)


floats = st.floats(allow_nan=True, allow_infinity=True, width=64)


@FUZZ
@given(st.data())
def test_heat_problem_fuzz(data):
    """Random particle arrays (empty, NaN, inf, duplicated, huge) and material / initial / boundary data."""
    STATS["HeatProblem fuzz"] += 1
    n = data.draw(st.integers(0, 30))
    dim = data.draw(st.integers(1, 3))
    if data.draw(st.booleans()):
        x = data.draw(hnp.arrays(np.float64, (n, dim), elements=floats))
    else:
        x = np.sort(np.random.default_rng(data.draw(st.integers(0, 99))).random((n, dim)), axis=0)
        if n > 2 and data.draw(st.booleans()):
            x[1] = x[0]                                    # a duplicated particle
    boundary = np.zeros(n, bool)
    if n:
        boundary[data.draw(st.lists(st.integers(0, n - 1), max_size=n))] = True
    normals = data.draw(hnp.arrays(np.float64, (n, dim), elements=st.floats(-2, 2) | floats))
    tags = np.array([data.draw(st.sampled_from(["a", "b", "a+b", ""])) for _ in range(n)], dtype=object)
    volume = data.draw(st.one_of(floats, hnp.arrays(np.float64, (n,), elements=floats)))
    material = {key: data.draw(st.one_of(floats, hnp.arrays(np.float64, (n,), elements=floats)))
                for key in ("conductivity", "density", "heat_capacity") if data.draw(st.booleans())}
    initial = data.draw(st.one_of(floats, hnp.arrays(np.float64, (n,), elements=floats)))
    conditions = {tag: data.draw(st.sampled_from([sphbc.Neumann(q=0.0), sphbc.Robin(h=2.0, T_inf=0.0), sphbc.Dirichlet(1.0)]))
                  for tag in ("a", "b") if data.draw(st.booleans())}
    hdx = data.draw(st.one_of(st.floats(0.5, 3.0), floats))
    closure = data.draw(st.sampled_from(sphbc.available("closure")))

    def make():
        ps = sphbc.ParticleSet(x, volume, boundary=boundary, normals=normals, tags=tags)
        pb = sphbc.HeatProblem(ps, initial=initial, boundary=conditions, hdx=hdx, closure=closure, **material)
        return Simulation(pb, 0.01, "backward_euler", 0.002)

    finite_or_value_error(make)


def test_messages_show_plain_numbers():
    """The review's example: a box too small for dx named its extent as np.float64(1.0)."""
    errors = []
    for make in (lambda: sphbc.geometry.box([0, 0], [1, 1], 2.0), lambda: sphbc.geometry.line(0.0, 1.0, np.float64(0.9)),
                 lambda: sphbc.HeatProblem(sphbc.geometry.line(0, 1, 0.1), conductivity=np.array([-1.0] * 11),
                                           boundary={t: sphbc.Neumann(q=0.0) for t in ("xmin", "xmax")})):
        try:
            make()
        except ValueError as exc:
            errors.append(exc)
    assert len(errors) == 3
    for exc in errors:
        assert_plain_message(exc)
    assert "upper[0] - lower[0]=1.0; use dx <= 0.5" in str(errors[0])
