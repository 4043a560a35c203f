"""A third-party plug-in package, installed only as a fake distribution on sys.path in the tests."""
import numpy as np

import sphbc


class Gaussian(sphbc.Kernel):
    """Truncated Gaussian, pure Python (no C fast path), support 3h."""

    name = "fake_gaussian"
    radius_scale = 3.0
    sigma = {1: 1 / np.sqrt(np.pi), 2: 1 / np.pi, 3: np.pi ** -1.5}

    def w(self, q):
        q = np.asarray(q, float)
        return np.where(q < 3, np.exp(-q**2), 0.0)

    def dw_dq(self, q):
        q = np.asarray(q, float)
        return np.where(q < 3, -2 * q * np.exp(-q**2), 0.0)


class FixedFlux(sphbc.Neumann):
    """A flux condition shipped by a plug-in."""

    name = "fake_fixed_flux"
