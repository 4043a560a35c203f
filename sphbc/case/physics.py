"""The physics of a case file: the [material] properties, the [source], the [boundary] conditions per tag, the
[interfaces] contact resistances, the [reference] solution and the standards' [quantities] to report."""
import difflib

import numpy as np

from .. import cavities, quantities
from ..conditions import ContactResistance
from ..particles import ParticleSet
from ..references import REFERENCES
from ..registry import available, get
from .schema import CaseError, check_keys, choice, expression, number, value, vector

BUILT_IN_CONDITIONS = {"dirichlet": (("value",), ()), "neumann": (("q",), ()), "robin": (("h", "T_inf"), ()),
                       "radiation": (("emissivity", "T_env"), ("sigma", "h", "T_inf"))}   # (required, optional)


def build_condition(name, table, dim):
    where = f"boundary.{name}"
    if not isinstance(table, dict) or "type" not in table:
        raise CaseError(f"[{where}] must be a table with a 'type' (one of {', '.join(available('boundary_condition'))})")
    kind = choice(table["type"], available("boundary_condition"), f"{where}.type")
    params = {k: v for k, v in table.items() if k != "type"}
    if kind in BUILT_IN_CONDITIONS:
        required, optional = BUILT_IN_CONDITIONS[kind]
        check_keys(params, set(required) | set(optional) | {"closure"}, where, required=required)
    if "closure" in params:
        choice(params["closure"], available("closure"), f"{where}.closure")
    kwargs = {k: (v if k == "closure" else value(v, dim, f"{where}.{k}")) for k, v in params.items()}
    try:
        return get("boundary_condition", kind, **kwargs)
    except TypeError as exc:
        raise CaseError(f"[{where}]: {exc}") from None
    except ValueError as exc:
        raise CaseError(f"[{where}]: {exc}") from None


def build_conditions(boundary, ps):
    """{tag: condition} from [boundary], one table per boundary tag of the particles ``ps``, each tag named once."""
    if not isinstance(boundary, dict):
        raise CaseError("[boundary] must hold one table per boundary tag, e.g. [boundary.xmin]")
    unknown = sorted(set(boundary) - set(ps.tag_names))
    if unknown:
        hint = difflib.get_close_matches(unknown[0], ps.tag_names, n=1)
        raise CaseError(f"[boundary.{unknown[0]}]: the geometry has no tag {unknown[0]!r}"
                        + (f"; did you mean {hint[0]!r}?" if hint else "") + f" (tags: {', '.join(ps.tag_names)})")
    missing = sorted(set(ps.tag_names) - set(boundary))
    if missing:
        raise CaseError(f"[boundary] has no condition for the tags {missing}; add [boundary.{missing[0]}]")
    return {tag: build_condition(tag, table, ps.dim) for tag, table in boundary.items()}


def build_source(source, dim):
    """The heat source: None, a number or an expression of x, t and T, or a table {material: source}."""
    if isinstance(source, dict):
        return {m: value(v, dim, f"source.{m}", temperature=True) for m, v in source.items()}
    return None if source is None else value(source, dim, "source", temperature=True)


PROPERTIES = {"conductivity": "W/(m K)", "density": "kg/m^3", "heat_capacity": "J/(kg K)"}   # [material], SI


def needed(case, steady):
    """The [material] table, once the case is seen to name what its run uses: the conductivity always, and the
    density, the heat capacity and the initial field in a transient run (nothing defaults to 1 or 0 unseen)."""
    run = "a steady case" if steady else "a transient case (steady = true in [time] for the steady state)"
    needed = ["conductivity"] if steady else list(PROPERTIES)
    material = case.get("material")
    if material is None:
        raise CaseError(f"the case has no [material]: {run} needs " + ", ".join(f"{k} ({PROPERTIES[k]})"
                        for k in needed) + " there, e.g. [material] conductivity = 1.0")
    check_keys(material, set(PROPERTIES), "material")
    missing = [k for k in needed if k not in material]
    if missing:
        raise CaseError(f"[material] needs {' and '.join(repr(k) for k in missing)} ("
                        + ", ".join(PROPERTIES[k] for k in missing) + f"): {run} uses them")
    if not steady and "initial" not in case:
        raise CaseError("the case has no 'initial' (the temperature at t = 0): a transient case needs it, a number or "
                        "an expression of x, y, z, as a top-level key before the first [section]")
    return {k: material[k] for k in PROPERTIES if k in material}


CAVITY_KEYS = {"cavity", "heat_flow", "emissivity", "width", "depth", "area", "delta_T", "T_mean"}


def build_cavity(table, material, ps, key):
    """The equivalent conductivity of the air cavity ``material`` (:func:`sphbc.cavities.cavity_conductivity`):
    ``cavity`` = "unventilated" or "slightly ventilated", and either ``heat_flow`` = "x" or "y" (its dimensions and
    area are then the material's particles') or ``width`` and ``depth`` (and ``area``) in m."""
    check_keys(table, CAVITY_KEYS, key, required=("cavity",))
    options = {k: (vector(v, f"{key}.{k}", 2) if isinstance(v, list) else number(v, f"{key}.{k}", positive=True))
               for k, v in table.items() if k in ("emissivity", "delta_T", "T_mean")}
    sized = {"width", "depth"} <= set(table)
    if sized == ("heat_flow" in table) or (set(table) & {"width", "depth", "area"} and not sized):
        raise CaseError(f"[{key}] takes heat_flow = \"x\" or \"y\" (the cavity's extent and area are then those of "
                        f"its particles) or width and depth (and area) in m, across and along the heat flow")
    try:
        if sized:
            return cavities.cavity_conductivity(*(number(table[k], f"{key}.{k}", positive=True)
                                                  for k in ("width", "depth")),
                                                area=table.get("area"), ventilation=table["cavity"], **options)
        return cavities.cavity_of(ps, material, table["heat_flow"], ventilation=table["cavity"], **options)
    except ValueError as exc:
        raise CaseError(f"[{key}]: {exc}") from None


def build_material(given, key, ps):
    """A number, an expression of x, y, z, t and T (checked where it is evaluated), or for the conductivity
    a tensor as a nested list of numbers; a table {material: value} gives each material its own, and an air
    cavity's conductivity may be a table of :func:`build_cavity`."""
    dim = ps.dim
    if isinstance(given, dict) and key.startswith("material.conductivity."):
        return build_cavity(given, key.rsplit(".", 1)[1], ps, key)
    if isinstance(given, dict):
        return {m: build_material(v, f"{key}.{m}", ps) for m, v in given.items()}
    if isinstance(given, list) and key.startswith("material.conductivity"):
        if not (len(given) == dim and all(isinstance(row, list) and len(row) == dim and
                                           all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in row)
                                           for row in given)):
            raise CaseError(f"{key}: a conductivity tensor is a list of {dim} rows of {dim} numbers, e.g. "
                            f"{[[1.0 if i == j else 0.0 for j in range(dim)] for i in range(dim)]}")
        return np.array(given, dtype=float)
    given = value(given, dim, key, temperature=True)
    if not callable(given) and given <= 0:
        raise CaseError(f"{key} must be positive everywhere")
    return given


def build_interfaces(table, dim):
    """{(a, b): ContactResistance} from [interfaces."a|b"] tables with R."""
    if not isinstance(table, dict):
        raise CaseError('[interfaces] holds one table per interface, e.g. [interfaces."copper|steel"] with R')
    out = {}
    for name, entry in table.items():
        where = f'interfaces."{name}"'
        if name.count(ParticleSet.INTERFACE) != 1 or not isinstance(entry, dict):
            raise CaseError(f'[{where}] must name two materials as "a|b" and be a table with R')
        check_keys(entry, {"R"}, where, required=("R",))
        try:
            R = value(entry["R"], dim, f"{where}.R")
            out[tuple(name.split(ParticleSet.INTERFACE))] = ContactResistance(R)
        except ValueError as exc:
            raise CaseError(f"[{where}]: {exc}") from None
    return out


def build_reference(table, dim):
    """The analytical solution T(x, t) to compare with, or None."""
    if table is None:
        return None
    check_keys(table, {"solution"} | {k for _, keys in REFERENCES.values() for k in keys}, "reference",
               required=("solution",))
    name = choice(table["solution"], list(REFERENCES), "reference.solution")
    fn, keys = REFERENCES[name]
    extra = set(table) - {"solution"} - set(keys)
    if extra:
        raise CaseError(f"reference {name!r} takes {', '.join(keys)}; remove {', '.join(sorted(extra))}")
    if name == "expression":
        f = expression(str(table.get("T", "")), dim, "reference.T")
        return lambda x, t: f(x, t)
    kwargs = {k: (v if isinstance(v, (int, float)) else vector(v, f"reference.{k}")) for k, v in table.items()
              if k != "solution"}
    return lambda x, t: fn(x, t, **kwargs)


def build_quantities(table, problem, steady):
    """[quantities] of a steady case, or None: the tags of the environments ``inside`` and ``outside``
    (:func:`sphbc.quantities.environments`, checked here, before the solve), an optional ``surface`` (a tag of
    ``inside``: its minimum temperature and f_Rsi), and the one-dimensional parts that psi subtracts in 2D
    (``parts`` = [[U, length], ...]) or chi in 3D (``areas`` = [[U, A], ...], ``lines`` = [[psi, length], ...])."""
    if table is None:
        return None
    if not steady:
        raise CaseError("[quantities] are those of steady states (ISO 10211): add steady = true to [time]")
    check_keys(table, {"inside", "outside", "surface", "parts", "areas", "lines"}, "quantities",
               required=("inside", "outside"))
    dim = problem.particles.dim
    if dim == 1:
        raise CaseError("[quantities] are those of 2D sections and 3D details (ISO 10211); this case is 1D: remove "
                        "[quantities] (its heat rates are printed with the balance)")
    try:
        inside, outside, _, _ = quantities.environments(problem, table["inside"], table["outside"])
    except ValueError as exc:
        raise CaseError(f"[quantities]: {exc}") from None
    out = {"inside": inside, "outside": outside}
    if "surface" in table:
        if table["surface"] not in inside:
            raise CaseError(f"quantities.surface must be one tag of inside {list(inside)} (the internal surface of "
                            f"f_Rsi); got {table['surface']!r}")
        out["surface"] = table["surface"]
    allowed = ("parts",) if dim == 2 else ("areas", "lines")
    for key in ("parts", "areas", "lines"):
        if key in table and key not in allowed:
            raise CaseError(f"quantities.{key} is for {'3D (chi)' if dim == 2 else '2D (psi)'} cases; this case "
                            f"is {dim}D: use {' and '.join(allowed)}")
        rows = table.get(key, [])
        if not isinstance(rows, list):
            raise CaseError(f"quantities.{key} must be a list of pairs, e.g. [[1.75, 1.0]]")
        out[key] = []
        for i, row in enumerate(rows):
            value, extent = vector(row, f"quantities.{key}[{i}]", 2)
            out[key].append((value, number(extent, f"quantities.{key}[{i}] (its length or area)", positive=True)))
    return out
