r"""SPH kernels :math:`W(r, h) = \sigma_d h^{-d} w(r/h)` (METHOD.md section 3).

The numpy ``w``/``dw_dq`` are the reference; built-ins also carry a C fast path (``c_kernel``)
that the compiled loops call without the GIL. A pure-Python subclass that implements ``w`` and
``dw_dq`` works everywhere through the numpy path.
"""
import abc
import math

import numpy as np

from ._core import _kernels
from .messages import plain
from .registry import plugin_base, register


@plugin_base("kernel")
class Kernel(abc.ABC):
    """Radial kernel with compact support ``radius_scale * h``.

    Subclasses set ``name``, ``radius_scale`` and ``sigma = {1: ., 2: ., 3: .}`` and implement the
    dimensionless ``w(q)`` and ``dw_dq(q)`` on numpy arrays.
    """

    name = None
    radius_scale = None
    sigma = {}
    _c_type = None

    def __init__(self, dim=None):
        if dim is None:
            raise ValueError(f"kernel {self.name!r} needs the dimension of the particles it works on: pass dim=1, 2 "
                             f"or 3, e.g. sphbc.get('kernel', {self.name!r}, dim=2) (HeatProblem and sphbc.laplacian "
                             f"pass their particles' dim when given the name)")
        if dim not in (1, 2, 3):
            raise ValueError(f"dim={plain(dim)} is not supported; use 1, 2 or 3")
        if dim not in self.sigma:
            raise ValueError(f"kernel {self.name!r} has no normalisation for dim={dim}; "
                             f"it defines {sorted(self.sigma)}")
        self.dim = dim
        self.norm = float(self.sigma[dim])
        self.c_kernel = None if self._c_type is None else self._c_type(dim, self.norm, float(self.radius_scale))

    @abc.abstractmethod
    def w(self, q):
        """Dimensionless kernel shape w(q), q = r/h >= 0."""

    @abc.abstractmethod
    def dw_dq(self, q):
        """Derivative of ``w`` with respect to q."""

    def W(self, r, h):
        """Kernel value sigma_d / h^d * w(r/h)."""
        r, h = np.asarray(r, dtype=float), np.asarray(h, dtype=float)
        return self.norm / h ** self.dim * self.w(r / h)

    def dW_dr(self, r, h):
        """Radial derivative sigma_d / h^(d+1) * w'(r/h)."""
        r, h = np.asarray(r, dtype=float), np.asarray(h, dtype=float)
        return self.norm / h ** (self.dim + 1) * self.dw_dq(r / h)

    def grad_W(self, xij, r, h):
        """Gradient with respect to x_i: dW/dr * x_ij / r (zero at r = 0); xij (..., dim), r (...)."""
        xij, r = np.asarray(xij, dtype=float), np.asarray(r, dtype=float)
        with np.errstate(invalid="ignore", divide="ignore"):
            factor = np.where(r > 0, self.dW_dr(r, h) / r, 0.0)
        return factor[..., None] * xij

    def __repr__(self):
        return f"{type(self).__name__}(dim={self.dim})"


def _positive(x):
    return np.maximum(x, 0.0)


@register("kernel")
class CubicSpline(Kernel):
    r"""Cubic B-spline (Monaghan & Lattanzio 1985), support 2h.

    .. math:: w = 1 - \tfrac32 q^2 + \tfrac34 q^3 \ (q<1),\quad \tfrac14 (2-q)^3 \ (1 \le q < 2)
    """

    name = "cubic_spline"
    radius_scale = 2.0
    sigma = {1: 2.0 / 3.0, 2: 10.0 / (7.0 * math.pi), 3: 1.0 / math.pi}
    _c_type = _kernels.CubicSplineC

    def w(self, q):
        q = np.asarray(q, dtype=float)
        return np.where(q < 1, 1 - 1.5 * q**2 + 0.75 * q**3, 0.25 * _positive(2 - q) ** 3)

    def dw_dq(self, q):
        q = np.asarray(q, dtype=float)
        return np.where(q < 1, -3 * q + 2.25 * q**2, -0.75 * _positive(2 - q) ** 2)


@register("kernel")
class QuinticSpline(Kernel):
    r"""Quintic spline (Morris, Fox & Zhu 1997), support 3h.

    .. math:: w = (3-q)_+^5 - 6 (2-q)_+^5 + 15 (1-q)_+^5
    """

    name = "quintic_spline"
    radius_scale = 3.0
    sigma = {1: 1.0 / 120.0, 2: 7.0 / (478.0 * math.pi), 3: 1.0 / (120.0 * math.pi)}
    _c_type = _kernels.QuinticSplineC

    def w(self, q):
        q = np.asarray(q, dtype=float)
        return _positive(3 - q) ** 5 - 6 * _positive(2 - q) ** 5 + 15 * _positive(1 - q) ** 5

    def dw_dq(self, q):
        q = np.asarray(q, dtype=float)
        return -5 * _positive(3 - q) ** 4 + 30 * _positive(2 - q) ** 4 - 75 * _positive(1 - q) ** 4


@register("kernel")
class WendlandC2(Kernel):
    r"""Wendland C2 (Wendland 1995; Dehnen & Aly 2012), support 2h.

    .. math:: w = (1-q/2)_+^3 (\tfrac32 q + 1) \ (1D), \quad (1-q/2)_+^4 (2q + 1) \ (2D, 3D)
    """

    name = "wendland_c2"
    radius_scale = 2.0
    sigma = {1: 5.0 / 8.0, 2: 7.0 / (4.0 * math.pi), 3: 21.0 / (16.0 * math.pi)}
    _c_type = _kernels.WendlandC2C

    def w(self, q):
        t = _positive(1 - 0.5 * np.asarray(q, dtype=float))
        return t**3 * (1.5 * q + 1) if self.dim == 1 else t**4 * (2 * q + 1)

    def dw_dq(self, q):
        t = _positive(1 - 0.5 * np.asarray(q, dtype=float))
        return -3 * q * t**2 if self.dim == 1 else -5 * q * t**3


@register("kernel")
class WendlandC4(Kernel):
    r"""Wendland C4 (Wendland 1995; Dehnen & Aly 2012), support 2h.

    .. math:: w = (1-q/2)_+^5 (2q^2 + \tfrac52 q + 1) \ (1D), \quad
              (1-q/2)_+^6 (\tfrac{35}{12} q^2 + 3q + 1) \ (2D, 3D)
    """

    name = "wendland_c4"
    radius_scale = 2.0
    sigma = {1: 3.0 / 4.0, 2: 9.0 / (4.0 * math.pi), 3: 495.0 / (256.0 * math.pi)}
    _c_type = _kernels.WendlandC4C

    def w(self, q):
        q = np.asarray(q, dtype=float)
        t = _positive(1 - 0.5 * q)
        return t**5 * (2 * q**2 + 2.5 * q + 1) if self.dim == 1 else t**6 * (35 / 12 * q**2 + 3 * q + 1)

    def dw_dq(self, q):
        q = np.asarray(q, dtype=float)
        t = _positive(1 - 0.5 * q)
        return -3.5 * q * t**4 * (2 * q + 1) if self.dim == 1 else -14 / 3 * q * t**5 * (1 + 2.5 * q)
