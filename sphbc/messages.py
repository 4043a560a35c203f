"""How values appear in error messages: plain Python numbers and lists, never numpy reprs."""
import numpy as np


def plain(value):
    """``repr`` of ``value`` with numpy scalars and arrays as Python numbers and lists (``1.0``, not
    ``np.float64(1.0)``)."""
    if isinstance(value, (np.generic, np.ndarray)):
        value = value.tolist()
    return repr(value)
