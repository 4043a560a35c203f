r"""Material properties and sources that vary in space, time and temperature.

A property is a number, one number per particle, or a function of some of x, t and T, told apart by
the names of its parameters (:mod:`sphbc.callables`). A conductivity may also be a symmetric positive
definite tensor: one (d, d) for all particles, (N, d, d), or a function returning those; and any property a
dict {material: value}. Properties of t make the operator change in time (it is rebuilt at every time
it is needed); properties of T make the problem nonlinear (solved by Newton's method, :mod:`sphbc.newton`).
Properties are immutable once made (:class:`~sphbc.frozen.Immutable`), their arrays read-only.
"""
import copy

import numpy as np

from .callables import Function
from .frozen import Immutable
from .messages import plain


def difference_step(scale):
    """The step of the central differences in T (derivatives of properties and conditions): 1e-6 of the
    problem's temperature scale (:attr:`sphbc.problem.HeatProblem.temperature_scale`), whatever the offset of T."""
    return 1e-6 * scale


class Property(Immutable):
    """A property (or the source) of every particle: a number, an (N,) array or a callable.

    Parameters
    ----------
    value : float, (N,) array, or a function of some of x, t and T (by parameter name)
    x : (N, d) particle positions
    name : str, for messages
    positive : bool, whether values must be > 0 (conductivity, density, heat capacity; not the source)
    tensor : bool, whether (d, d) and (N, d, d) symmetric positive definite tensors are allowed
    """

    def __init__(self, value, x, name, positive=True, tensor=False):
        self.name, self.positive, self.x, self.tensor = name, positive, x, tensor
        self.function = Function(value, name) if callable(value) else None
        self.variables = () if self.function is None else self.function.variables
        if self.function is None or "t" not in self.variables and "T" not in self.variables:
            given = value if self.function is None else self.function(x)
            values = self._array(given).copy()                      # the caller's array stays theirs
            self.value = self._checked(values, None, None)
            self.value.flags.writeable = False
            self.function, self.variables = None, ()

    @property
    def time_dependent(self):
        """True for a function of t."""
        return "t" in self.variables

    @property
    def temperature_dependent(self):
        """True for a function of T."""
        return "T" in self.variables

    def _array(self, value):
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{self.name} must be a number or an array of numbers, one per particle, or a "
                             f"function of some of x, t and T; got {plain(value)[:80]}") from None
        n, d = self.x.shape
        if self.tensor and d > 1 and arr.ndim in (2, 3) and arr.shape[-2:] == (d, d):
            if arr.ndim == 3 and len(arr) != n:
                raise ValueError(f"{self.name} as tensors must have shape ({d}, {d}) or ({n}, {d}, {d}); "
                                 f"got {arr.shape}")
            return np.broadcast_to(arr, (n, d, d)).copy()
        arr = np.full(n, float(arr)) if arr.ndim == 0 else arr
        if arr.shape != (n,):
            tensors = f", ({d}, {d}) or ({n}, {d}, {d})" if self.tensor and d > 1 else ""
            called = ("" if self.function is None else f" (a function of {', '.join(self.variables)} is called with x "
                      f"the positions, shape ({n}, {d}): for a table of T pass lambda x, T: table(T))")
            raise ValueError(f"{self.name} must be a scalar or an array of shape ({n},){tensors}; "
                             f"got shape {arr.shape}{called}")
        return arr

    def _checked(self, arr, t, T):
        if arr.ndim == 3:
            return self._checked_tensors(arr, t)
        bad = ~np.isfinite(arr) | ((arr <= 0) if self.positive else False)
        if bad.any():
            i = int(np.argmax(bad))
            where = "" if t is None else f" at t = {plain(t)}" + ("" if T is None else f", T = {plain(T[i])}")
            raise ValueError(f"{self.name} must be finite{' and positive' if self.positive else ''}; got "
                             f"{plain(arr[i])} at particle {i}{where}")
        return arr

    def _checked_tensors(self, K, t):
        """Finite, symmetric and positive definite, each (d, d) of K; ValueError naming the first that is not."""
        where = "" if t is None else f" at t = {plain(t)}"
        scale = np.abs(K).max(axis=(1, 2))
        bad = ~np.isfinite(K).all(axis=(1, 2)) | (np.abs(K - np.swapaxes(K, 1, 2)).max(axis=(1, 2)) > 1e-12 * scale)
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(f"{self.name} must be a finite symmetric tensor; particle {i}{where} has "
                             f"{plain(K[i].tolist())}")
        lowest = np.linalg.eigvalsh(K)[:, 0]
        if not (lowest > 0).all():
            i = int(np.argmin(lowest))
            raise ValueError(f"{self.name} must be positive definite (all eigenvalues > 0); particle {i}{where} has "
                             f"{plain(K[i].tolist())} with eigenvalue {plain(lowest[i])}")
        return K

    def restricted(self, index, x):
        """The property of the particles ``index``, at positions ``x`` (a subdomain of a distributed run)."""
        out = copy.copy(self)
        object.__setattr__(out, "x", x)
        if self.function is None:
            value = self.value[index]
            value.flags.writeable = False
            object.__setattr__(out, "value", value)
        return out

    def __call__(self, t=0.0, T=None):
        """Values (N,) at time t and temperatures T (N,)."""
        if self.function is None:
            return self.value
        T = None if T is None else np.asarray(T, dtype=float)
        return self._checked(self._array(self.function(self.x, t, T)), t, T)

    def derivative(self, t, T, scale):
        """d value / dT (N,) by central differences of step :func:`difference_step` (``scale``) (0 unless the
        property depends on T)."""
        if not self.temperature_dependent:
            return np.zeros(len(self.x))
        step = difference_step(scale)
        above, below = (self._array(self.function(self.x, t, T + sign * step)) for sign in (1.0, -1.0))
        return (above - below) / (2 * step)


class PerMaterial(Immutable):
    """A property given per material, {material: value}, each value as :class:`Property` takes it."""

    def __init__(self, values, x, material, name, positive=True, tensor=False):
        present = set(np.asarray(material).tolist())
        missing, unknown = sorted(present - set(values)), sorted(set(values) - present)
        if missing or unknown:
            raise ValueError(f"{name} per material needs one value for each of the materials "
                             f"{sorted(present)}" + (f"; missing {missing}" if missing else "")
                             + (f"; no particle is of {unknown}" if unknown else ""))
        self.x, self.tensor = x, tensor
        self.parts = tuple((np.flatnonzero(material == m), Property(values[m], x[material == m], f"{name}[{m!r}]",
                                                                    positive, tensor)) for m in sorted(present))
        self.variables = tuple(sorted({v for _, part in self.parts for v in part.variables}))

    time_dependent = Property.time_dependent
    temperature_dependent = Property.temperature_dependent

    def _joined(self, pieces):
        """One array of the parts' values; scalars become k I where another part is a tensor."""
        d = self.x.shape[1]
        tensor = any(p.ndim == 3 for p in pieces)
        out = np.zeros((len(self.x), d, d) if tensor else len(self.x))
        for (rows, _), piece in zip(self.parts, pieces):
            out[rows] = piece[:, None, None] * np.eye(d) if tensor and piece.ndim == 1 else piece
        return out

    def restricted(self, index, x):
        """The property of the particles ``index`` (sorted), at positions ``x`` (:meth:`Property.restricted`)."""
        out, parts = copy.copy(self), []
        for rows, part in self.parts:
            mine = np.flatnonzero(np.isin(index, rows))
            parts.append((mine, part.restricted(np.searchsorted(rows, index[mine]), x[mine])))
        object.__setattr__(out, "x", x)
        object.__setattr__(out, "parts", tuple(parts))
        return out

    def __call__(self, t=0.0, T=None):
        return self._joined([part(t, None if T is None else np.asarray(T)[rows]) for rows, part in self.parts])

    def derivative(self, t, T, scale):
        return self._joined([part.derivative(t, np.asarray(T)[rows], scale) for rows, part in self.parts])


def property_of(value, x, material, name, positive=True, tensor=False):
    """A :class:`PerMaterial` for a dict {material: value}, else a :class:`Property`."""
    if isinstance(value, dict):
        return PerMaterial(value, x, material, name, positive, tensor)
    return Property(value, x, name, positive, tensor)


def conormal(k, normal):
    """(|K n|, K n / |K n|) of unit normals n (F, d) for conductivities k: (F,) scalars give (k, n),
    (F, d, d) tensors the co-normal, along which a flux condition -K grad T . n acts."""
    if k.ndim == 1:
        return k, normal
    Kn = np.einsum("fcd,fd->fc", k, normal)
    size = np.linalg.norm(Kn, axis=1)
    return size, Kn / size[:, None]


def times(k, vectors):
    """K v for each particle: (N,) scalars or (N, d, d) tensors times vectors (N, d)."""
    return k[:, None] * vectors if k.ndim == 1 else np.einsum("ncd,nd->nc", k, vectors)
