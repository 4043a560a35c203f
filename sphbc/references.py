"""Reference (analytical) solutions a case file can name in its [reference] table (METHOD.md section 7).

Each entry of ``REFERENCES`` maps a name to ``(T(x, t, **parameters), parameter names)``; ``expression``
takes a closed form ``T`` written in the case file itself.
"""
import numpy as np

from .analytic import box_robin, disc_robin, insulated_square, slab_robin


def _radial(x, t, center=(0.0, 0.0), R=1.0, alpha=1.0, Bi=1.0, T0=1.0, T_inf=0.0):
    return T_inf + (T0 - T_inf) * disc_robin(np.linalg.norm(x - np.asarray(center), axis=1), t, R=R, alpha=alpha,
                                             Bi=Bi)


def _slab(x, t, L=1.0, alpha=1.0, Bi=1.0, T0=1.0, T_inf=0.0):
    return T_inf + (T0 - T_inf) * slab_robin(x[:, 0], t, L=L, alpha=alpha, Bi=Bi)


def _box(x, t, lower=(0.0, 0.0), upper=(1.0, 1.0), alpha=1.0, k=1.0, h=1.0, T0=1.0, T_inf=0.0):
    return T_inf + (T0 - T_inf) * box_robin(x, t, lower, upper, alpha=alpha, k=k, h=h)


def _insulated(x, t, alpha=1.0):
    return insulated_square(x[:, 0], x[:, 1], t, alpha=alpha)


REFERENCES = {
    "slab_robin": (_slab, ("L", "alpha", "Bi", "T0", "T_inf")),
    "box_robin": (_box, ("lower", "upper", "alpha", "k", "h", "T0", "T_inf")),
    "disc_robin": (_radial, ("center", "R", "alpha", "Bi", "T0", "T_inf")),
    "insulated_square": (_insulated, ("alpha",)),
    "expression": (None, ("T",)),
}
