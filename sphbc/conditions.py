r"""Boundary conditions :math:`\alpha T + \beta\, n\cdot\nabla T = \gamma` on the particles of a boundary tag, and
the contact resistance of an interface (METHOD.md section 1).

Dirichlet (:math:`\beta = 0`), Neumann :math:`-k\,\partial_n T = q`, Robin
:math:`-k\,\partial_n T = h (T - T_\infty)` and radiation. Where :math:`\beta \ne 0` a condition reads
:math:`n\cdot\nabla T = a T + g` with :math:`a = -\alpha/\beta`, :math:`g = \gamma/\beta`; the closures
(:mod:`sphbc.closures`) turn it into rows of the boundary temperatures.
"""
import abc
import inspect

import numpy as np

from .callables import Function, varies_in_time
from .frozen import Immutable
from .messages import plain
from .registry import plugin_base, register


def field(value, x, t, index, name):
    """Evaluate condition data: a scalar, a per-particle (N,) array indexed by ``index``, or a function of
    some of x and t (:class:`~sphbc.callables.Function`)."""
    if callable(value):
        out = np.asarray(value(x, t), dtype=float)
        out = np.broadcast_to(out, (len(x),)) if out.ndim == 0 else out
        if out.shape != (len(x),):
            raise ValueError(f"{name}(x, t) must return a scalar or shape ({len(x)},); got {out.shape}")
    else:
        arr = np.asarray(value, dtype=float)
        if arr.ndim > 1 or (arr.ndim == 1 and len(index) and index.max() >= len(arr)):
            raise ValueError(f"{name} must be a scalar, a function of x and t or an array with one value per "
                             f"particle of the set; got shape {arr.shape}")
        out = np.broadcast_to(arr, (len(x),)) if arr.ndim == 0 else arr[index]
    if not np.isfinite(out).all():
        raise ValueError(f"{name} is not finite at t={plain(t)} (first at particle {index[~np.isfinite(out)][0]})")
    return out


def _check_data(value, name, minimum=None):
    """Condition data as stored: a :class:`~sphbc.callables.Function` of some of (x, t), or a read-only number or
    (N,) array."""
    if callable(value):
        return Function(value, name, ("x", "t"))
    arr = np.array(value)
    if not np.issubdtype(arr.dtype, np.number) or arr.ndim > 1 or not np.isfinite(arr).all():
        raise ValueError(f"{name}={plain(value)} must be a finite number, an array of one per particle, or a "
                         f"function of x and t")
    if minimum is not None and (arr < minimum).any():
        raise ValueError(f"{name} must be >= {minimum}; got min {plain(arr.min())}")
    arr = arr.astype(float)
    arr.flags.writeable = False
    return arr


@plugin_base("boundary_condition")
class BoundaryCondition(Immutable):
    r"""Plug-in base: :math:`\alpha T + \beta\, n\cdot\nabla T = \gamma` on a boundary tag.

    A subclass sets ``name`` and implements ``coefficients``. Two attributes say what changes in time:
    ``time_dependent`` (:math:`\alpha` or :math:`\beta`: the closures and the operator are rebuilt at
    every step) and ``time_dependent_data`` (:math:`\gamma`). Both default to True, the safe assumption;
    a condition whose coefficients are constant sets them False, which allows the exponential integrator
    and steady solves and lets implicit schemes keep one factorisation. ``closure`` overrides the
    problem's closure.

    A condition whose coefficients depend on the temperature sets ``nonlinear = True``; its
    ``coefficients`` then take the boundary temperatures as a last argument ``T`` and return the
    coefficients there (any form whose :math:`\alpha(T) T + \beta(T) n\cdot\nabla T = \gamma(T)`
    is the condition, e.g. the secant form of :class:`Radiation`). The problem is then solved by
    Newton's method, which linearises the condition at each iterate.
    """

    name = None
    time_dependent = True
    time_dependent_data = True
    nonlinear = False

    def __init__(self, closure=None):
        self.closure = closure

    @abc.abstractmethod
    def coefficients(self, x, t, conductivity, index):
        """(alpha, beta, gamma), each a scalar or (n,) array, at boundary points x (n, d), time t.

        ``conductivity`` is k at those particles, ``index`` their particle indices.
        """

    def __repr__(self):
        """The condition as it would be made: its constructor's arguments, numbers as plain Python numbers."""
        names = [n for n in inspect.signature(type(self).__init__).parameters if n != "self"]
        args = ", ".join(f"{n}={plain(getattr(self, n))}" for n in names if getattr(self, n, None) is not None)
        return f"{type(self).__name__}({args})"


class DataCondition(BoundaryCondition):
    """A condition whose data are constants, per-particle arrays or functions of some of (x, t); its alpha and
    beta are constant unless a subclass says otherwise."""

    time_dependent = False

    @property
    def time_dependent_data(self):
        """True if any datum is a function of t."""
        return any(varies_in_time(v) for v in self.data().values())


@register("boundary_condition")
class Dirichlet(DataCondition):
    """Prescribed temperature T = value (required: a number, a per-particle array or a function of x and t)."""

    name = "dirichlet"

    def __init__(self, value, closure=None):
        super().__init__(closure)
        self.value = _check_data(value, "value")

    def coefficients(self, x, t, conductivity, index):
        return 1.0, 0.0, field(self.value, x, t, index, "value")


@register("boundary_condition")
class Neumann(DataCondition):
    """Prescribed flux -k dT/dn = q (q > 0: heat leaves; q = 0 insulates). q is required."""

    name = "neumann"

    def __init__(self, q, closure=None):
        super().__init__(closure)
        self.q = _check_data(q, "q")

    def coefficients(self, x, t, conductivity, index):
        return 0.0, conductivity, -field(self.q, x, t, index, "q")


@register("boundary_condition")
class Robin(DataCondition):
    """Convection -k dT/dn = h (T - T_inf), h >= 0 the heat-transfer coefficient; both are required."""

    name = "robin"

    def __init__(self, h, T_inf, closure=None):
        super().__init__(closure)
        self.h = _check_data(h, "h", minimum=0.0)
        self.T_inf = _check_data(T_inf, "T_inf")
        self.time_dependent = varies_in_time(self.h)

    def coefficients(self, x, t, conductivity, index):
        h = field(self.h, x, t, index, "h")
        if (h < 0).any():
            raise ValueError(f"Robin h must be >= 0; got {plain(h.min())} at t={plain(t)}")
        return h, conductivity, h * field(self.T_inf, x, t, index, "T_inf")


class ContactResistance(Immutable):
    r"""The condition of an interface between two materials: the heat flux from a to b is
    :math:`q = (T_a - T_b) / R` (R in m^2 K / W, >= 0: a number, one per particle or a function of x and t),
    two temperatures at the interface, one on each side; :math:`R = 0` is perfect contact (one
    temperature, continuous normal flux), the default of every interface."""

    def __init__(self, R=0.0):
        self.R = _check_data(R, "R", minimum=0.0)
        self.time_dependent = varies_in_time(self.R)

    def resistance(self, x, t, index):
        """R at the interface points x (n, d) of the particles ``index`` at time t."""
        R = field(self.R, x, t, index, "R")
        if (R < 0).any():
            raise ValueError(f"contact resistance R must be >= 0; got {plain(R.min())} at t={plain(t)}")
        return R

    def __repr__(self):
        return f"ContactResistance(R={plain(self.R)})"


STEFAN_BOLTZMANN = 5.670374419e-8     # W m^-2 K^-4 (CODATA 2018, exact in the 2019 SI)


@register("boundary_condition")
class Radiation(DataCondition):
    r"""Convection and grey-body radiation:
    :math:`-k\,\partial_n T = h (T - T_\infty) + \varepsilon\sigma (T^4 - T_{env}^4)`.

    Temperatures are absolute (kelvin with the default ``sigma``); ``T_inf`` defaults to ``T_env``. The
    coefficients at T are the secant form :math:`\alpha = h + \varepsilon\sigma T^3`,
    :math:`\beta = k`, :math:`\gamma = h T_\infty + \varepsilon\sigma T_{env}^4`; Newton's method
    linearises it at each iterate. A negative ``T_env`` or a temperature that becomes negative raises
    ValueError.
    """

    name = "radiation"
    nonlinear = True

    def __init__(self, emissivity, T_env, sigma=STEFAN_BOLTZMANN, h=0.0, T_inf=None, closure=None):
        super().__init__(closure)
        self.emissivity = _check_data(emissivity, "emissivity", minimum=0.0)
        if not callable(self.emissivity) and (self.emissivity > 1).any():
            raise ValueError(f"emissivity must lie in [0, 1]; got max {plain(np.max(emissivity))}")
        self.T_env = _check_data(T_env, "T_env", minimum=0.0)
        self.sigma = _check_data(sigma, "sigma", minimum=0.0)
        self.h = _check_data(h, "h", minimum=0.0)
        self.T_inf = self.T_env if T_inf is None else _check_data(T_inf, "T_inf")
        self.time_dependent = any(varies_in_time(v) for v in (self.emissivity, self.sigma, self.h))

    def coefficients(self, x, t, conductivity, index, T):
        T = np.asarray(T, dtype=float)
        if not (T >= 0).all():
            i = int(index[np.argmin(T)])
            raise ValueError(f"radiation needs absolute temperatures (kelvin), but T = {plain(T.min())} at boundary "
                             f"particle {i} at t = {plain(t)}; give temperatures in K, or take a smaller step")
        data = {name: field(getattr(self, name), x, t, index, name) for name in ("emissivity", "T_env", "sigma", "h")}
        if (data["T_env"] < 0).any() or (data["emissivity"] > 1).any() or (data["emissivity"] < 0).any():
            raise ValueError(f"radiation at t = {plain(t)}: T_env must be >= 0 and emissivity in [0, 1]")
        radiative = data["emissivity"] * data["sigma"]
        return (data["h"] + radiative * T**3, conductivity,
                data["h"] * field(self.T_inf, x, t, index, "T_inf") + radiative * data["T_env"] ** 4)
