"""How values appear in error messages and warnings: plain Python numbers and lists, never numpy reprs; warnings
at the user's line."""
import pathlib
import sys

import numpy as np

PACKAGE = str(pathlib.Path(__file__).resolve().parent)


def plain(value):
    """``repr`` of ``value`` with numpy scalars and arrays as Python numbers and lists (``1.0``, not
    ``np.float64(1.0)``)."""
    if isinstance(value, (np.generic, np.ndarray)):
        value = value.tolist()
    return repr(value)


def user_level():
    """The ``stacklevel`` of a ``warnings.warn`` in the caller of this function that names the first line outside
    sphbc (the user's code), however deep in sphbc the warning is raised."""
    frame, level = sys._getframe(1), 1
    while frame is not None and str(pathlib.Path(frame.f_code.co_filename).resolve()).startswith(PACKAGE):
        frame, level = frame.f_back, level + 1
    return level


def rounded_down(value, digits=2):
    """``value`` > 0 rounded down to ``digits`` significant digits, as a plain number for advice such as
    "use dx <= 0.0099" (not above the bound beyond round-off, and without float noise such as 0.009999999999999998:
    that is 0.01)."""
    scale = 10.0 ** (np.floor(np.log10(value)) - digits + 1)
    return float(np.round(np.floor(value / scale * (1 + 1e-12)) * scale, 15))
