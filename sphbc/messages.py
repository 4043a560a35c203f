"""How values appear in error messages: plain Python numbers and lists, never numpy reprs."""
import numpy as np


def plain(value):
    """``repr`` of ``value`` with numpy scalars and arrays as Python numbers and lists (``1.0``, not
    ``np.float64(1.0)``)."""
    if isinstance(value, (np.generic, np.ndarray)):
        value = value.tolist()
    return repr(value)


def rounded_down(value, digits=2):
    """``value`` > 0 rounded down to ``digits`` significant digits, as a plain number for advice such as
    "use dx <= 0.0099" (not above the bound beyond round-off, and without float noise such as 0.009999999999999998:
    that is 0.01)."""
    scale = 10.0 ** (np.floor(np.log10(value)) - digits + 1)
    return float(np.round(np.floor(value / scale * (1 + 1e-12)) * scale, 15))
