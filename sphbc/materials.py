r"""Material properties and sources that vary in space, time and temperature.

A property is a number, one number per particle, or a callable told apart by its number of
parameters: f(x), f(x, t) or f(x, t, T) (compiled case-file expressions say which of x, t and T they
use). Properties of t make the operator change in time (it is rebuilt at every time it is needed);
properties of T make the problem nonlinear (solved by Newton's method, :mod:`sphbc.system`).
"""
import inspect

import numpy as np

from .messages import plain


def _arity(value, name):
    """How many of (x, t, T) the callable ``value`` takes."""
    used = getattr(value, "variables", None)
    if used is not None:                     # a compiled expression: the variables it uses
        return 3 if "T" in used else 2 if "t" in used else 1
    try:
        parameters = [p for p in inspect.signature(value).parameters.values()
                      if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) and p.default is p.empty]
    except (TypeError, ValueError):
        raise ValueError(f"{name}: cannot read the parameters of {value!r}; pass a function of (x), (x, t) or "
                         f"(x, t, T)") from None
    if not 1 <= len(parameters) <= 3:
        raise ValueError(f"{name} must be a function of (x), (x, t) or (x, t, T); {value!r} takes "
                         f"{len(parameters)} parameters")
    return len(parameters)


class Property:
    """A property (or the source) of every particle: a number, an (N,) array or a callable.

    Parameters
    ----------
    value : float, (N,) array, callable(x), callable(x, t) or callable(x, t, T)
    x : (N, d) particle positions
    name : str, for messages
    positive : bool, whether values must be > 0 (conductivity, density, heat capacity; not the source)
    """

    def __init__(self, value, x, name, positive=True):
        self.name, self.positive, self.x = name, positive, x
        self.arity = _arity(value, name) if callable(value) else 0
        self.value = value if callable(value) else self._checked(self._array(value), None, None)
        if self.arity == 1:
            self.value, self.arity = self._checked(self._array(value(x)), None, None), 0

    @property
    def time_dependent(self):
        """True for a callable of (x, t) or (x, t, T)."""
        return self.arity >= 2

    @property
    def temperature_dependent(self):
        """True for a callable of (x, t, T)."""
        return self.arity == 3

    def _array(self, value):
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{self.name} must be a number or an array of numbers, one per particle, or a "
                             f"function of (x), (x, t) or (x, t, T); got {plain(value)[:80]}") from None
        n = len(self.x)
        arr = np.full(n, float(arr)) if arr.ndim == 0 else arr
        if arr.shape != (n,):
            raise ValueError(f"{self.name} must be a scalar or an array of shape ({n},); got shape {arr.shape}")
        return arr

    def _checked(self, arr, t, T):
        bad = ~np.isfinite(arr) | ((arr <= 0) if self.positive else False)
        if bad.any():
            i = int(np.argmax(bad))
            where = "" if t is None else f" at t = {plain(t)}" + ("" if T is None else f", T = {plain(T[i])}")
            raise ValueError(f"{self.name} must be finite{' and positive' if self.positive else ''}; got "
                             f"{plain(arr[i])} at particle {i}{where}")
        return arr

    def __call__(self, t=0.0, T=None):
        """Values (N,) at time t and temperatures T (N,)."""
        if self.arity == 0:
            return self.value
        args = (self.x, t) if self.arity == 2 else (self.x, t, np.asarray(T, dtype=float))
        return self._checked(self._array(self.value(*args)), t, T)

    def derivative(self, t, T):
        """d value / dT (N,) by central differences (0 unless the property depends on T)."""
        if not self.temperature_dependent:
            return np.zeros(len(self.x))
        step = 1e-6 * (np.abs(T) + 1.0)
        above, below = (self._array(self.value(self.x, t, T + sign * step)) for sign in (1.0, -1.0))
        return (above - below) / (2 * step)
