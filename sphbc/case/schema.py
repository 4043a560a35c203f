"""The schema of a case file: reading the TOML, its sections, and the checks of single values.

Every error is a :class:`CaseError` that names the offending key; typos get a suggestion.
"""
import difflib
import pathlib
import sys

import numpy as np

from .. import expressions

if sys.version_info >= (3, 11):
    import tomllib
else:   # pragma: no cover
    import tomli as tomllib


class CaseError(ValueError):
    """A case file that cannot be used; the message names the key and how to fix it."""


def expression(text, dim, key, temperature=False):
    """:func:`sphbc.expressions.expression`, its ValueError turned into a CaseError (it names ``key``)."""
    try:
        return expressions.expression(text, dim, key, temperature)
    except ValueError as exc:
        raise CaseError(str(exc)) from None


def check_keys(table, allowed, where, required=()):
    if not isinstance(table, dict):
        raise CaseError(f"[{where}] must be a table; got {table!r}")
    for key in table:
        if key not in allowed:
            hint = difflib.get_close_matches(key, allowed, n=1)
            raise CaseError(f"unknown key {key!r} in [{where}]" + (f"; did you mean {hint[0]!r}?" if hint else
                            f"; allowed: {', '.join(sorted(allowed))}"))
    for key in required:
        if key not in table:
            raise CaseError(f"[{where}] needs the key {key!r}")


def choice(value, options, key):
    """``value`` if it is one of the names ``options``; else CaseError with the closest name."""
    if not isinstance(value, str) or value not in options:
        hint = difflib.get_close_matches(value, options, n=1) if isinstance(value, str) else []
        raise CaseError(f"{key} {value!r} is unknown" + (f"; did you mean {hint[0]!r}?" if hint else "")
                        + f" (available: {', '.join(options)})")
    return value


def number(value, key, positive=False, integer=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise CaseError(f"{key} must be a finite number; got {value!r}")
    if integer and int(value) != value:
        raise CaseError(f"{key} must be an integer; got {value!r}")
    if positive and value <= 0:
        raise CaseError(f"{key} must be positive; got {value!r}")
    return int(value) if integer else float(value)


def vector(value, key, dim=None):
    if not isinstance(value, list) or not value or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                          for v in value):
        raise CaseError(f"{key} must be a list of numbers; got {value!r}")
    if dim is not None and len(value) != dim:
        raise CaseError(f"{key} must have {dim} entries; got {len(value)}")
    return [float(v) for v in value]


def value(given, dim, key, temperature=False):
    """A number stays a number; a string becomes an expression f(x, t) (f(x, t, T) where ``temperature``
    allows T), or a number if it is constant (so that, for example, a constant Robin h keeps the operator
    time-independent)."""
    if isinstance(given, str):
        f = expression(given, dim, key, temperature)
        return f if f.variables else float(f(np.zeros((1, dim)), 0.0)[0])
    return number(given, key)


def flag(value, key):
    if not isinstance(value, bool):
        raise CaseError(f"{key} must be true or false; got {value!r}")
    return value


SECTIONS = {"name", "geometry", "material", "initial", "source", "boundary", "interfaces", "numerics", "time",
            "output", "reference", "quantities", "report"}


def read(path=None, text=None):
    """The case as a dict, from a TOML file or string; CaseError on syntax errors."""
    if text is None:
        path = pathlib.Path(path)
        if not path.is_file():
            raise CaseError(f"no case file {str(path)!r}")
        text = path.read_text(encoding="utf-8")
    try:
        case = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"{path or 'case'} is not valid TOML: {exc}") from None
    check_keys(case, SECTIONS, "case file (top level)", required=("geometry", "boundary", "time"))
    case["_text"] = text
    case["_base"] = str(pathlib.Path(path).resolve().parent) if path else "."
    return case
