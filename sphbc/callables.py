"""Functions given as data (properties, the source, conditions, the initial field), told apart by the names of
their parameters: ``x`` (positions, (n, d)), ``t`` (time) and ``T`` (temperatures, (n,)).

One rule for every callable the API takes: the parameters named x, t or T are the variables the function
depends on, whether they have defaults or not (``lambda x, t=0.0: 1 + 10 * t`` depends on t); any other
parameter must have a default. A compiled case-file expression says which names it uses
(:func:`sphbc.expressions.expression`). The function is called with its variables by name.
"""
import inspect

from .frozen import Immutable

VARIABLES = ("x", "t", "T")
MEANING = {"x": "positions", "t": "time", "T": "temperature"}


def _variables(fn, name, allowed):
    """The variables of ``fn`` among ``allowed`` (a tuple in the order of VARIABLES); ValueError naming
    ``name`` if a parameter is none of them."""
    used = getattr(fn, "variables", None)
    if used is not None:                     # a compiled expression: x always (it gives the particle count)
        used = {"x"} | (set(used) & {"t", "T"})
    else:
        try:
            parameters = inspect.signature(fn).parameters.values()
        except (TypeError, ValueError):
            raise ValueError(f"{name}: cannot read the parameters of {fn!r}; pass a function whose parameters are "
                             f"named {_names(allowed)}") from None
        used = set()
        for p in parameters:
            if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
                raise ValueError(f"{name}: cannot tell from *{p.name} which of {_names(allowed)} {fn!r} takes; "
                                 f"name its parameters {_names(allowed)}")
            if p.name in VARIABLES and p.kind == p.POSITIONAL_ONLY:
                raise ValueError(f"{name}: {fn!r} takes {p.name!r} by position only and is called by name; wrap it, "
                                 f"e.g. lambda {p.name}: f({p.name})")
            if p.name in VARIABLES:
                used.add(p.name)
            elif p.default is p.empty:
                raise ValueError(f"{name}: parameter {p.name!r} of {fn!r} is not one of {_names(allowed)}; a function "
                                 f"given as data names its parameters " + ", ".join(
                                     f"{v} ({MEANING[v]})" for v in allowed))
    unknown = sorted(used - set(allowed), key=VARIABLES.index)
    if unknown:
        raise ValueError(f"{name} may depend on {_names(allowed)} only; {fn!r} takes {', '.join(unknown)} "
                         f"({', '.join(MEANING[v] for v in unknown)})")
    return tuple(v for v in VARIABLES if v in used)


def _names(allowed):
    return ", ".join(allowed[:-1]) + (" and " if len(allowed) > 1 else "") + allowed[-1]


class Function(Immutable):
    """A user function of some of x, t and T (the module's rule), called by name.

    Parameters
    ----------
    fn : callable
    name : str, the argument it was given as, for messages
    allowed : tuple of the variables that argument may depend on
    """

    def __init__(self, fn, name, allowed=VARIABLES):
        if isinstance(fn, Function):
            fn = fn.fn
        self.fn, self.name = fn, name
        self.variables = _variables(fn, name, allowed)

    def __call__(self, x, t=0.0, T=None):
        values = {"x": x, "t": t, "T": T}
        return self.fn(**{v: values[v] for v in self.variables})

    def __repr__(self):
        return getattr(self.fn, "text", None) or repr(self.fn)


def varies_in_time(value):
    """True if ``value`` is a :class:`Function` of t."""
    return isinstance(value, Function) and "t" in value.variables
