r"""The equivalent thermal conductivity of air cavities in frame sections, as ISO 10077-2:2012 section 6.4 defines it.

An unventilated cavity (closed, or open to an environment through a slit of at most 2 mm) is a solid of
conductivity

.. math:: \lambda_{eq} = d\,(h_a + h_r), \qquad
          h_a = \begin{cases} C_1 / d & b < 5\ \mathrm{mm} \\ \max(C_1 / d,\ C_2\,\Delta T^{1/3}) & b \ge 5\ \mathrm{mm}
          \end{cases}, \qquad h_r = 4 \sigma E F T_m^3,

with :math:`d` the cavity's dimension along the heat flow, :math:`b` across it, :math:`C_1 = 0.025` W/(m K),
:math:`C_2 = 0.73` W/(m² K^(4/3)), :math:`\Delta T` the largest temperature difference across the cavity (10 K
unless computed), :math:`T_m` its mean temperature (283.15 K), the intersurface emittance
:math:`E = (1/\varepsilon_1 + 1/\varepsilon_2 - 1)^{-1}` of the two surfaces the heat crosses and the view factor
of the rectangular section :math:`F = \tfrac12 (1 + \sqrt{1 + d^2/b^2} - d/b)`. A cavity that is not a rectangle
is the rectangle of its area :math:`A` whose sides keep the ratio of its bounding rectangle's,
:math:`b' = \sqrt{A b / d}`, :math:`d' = \sqrt{A d / b}` (section 6.4.2.3). A slightly ventilated cavity (a slit
of more than 2 and at most 10 mm) has twice the conductivity of the unventilated one (section 6.4.3).

With :math:`\varepsilon = 0.9` and :math:`T_m = 283.15` K, :math:`h_r` is the edition of 2000's
:math:`C_4 (1 - d/b + \sqrt{1 + d^2/b^2})` with :math:`C_4 = 2E\sigma T_m^3 \approx 2.11` W/(m² K)
(:mod:`sphbc.standards.iso10077_d4` uses that form, as its source does).
"""
import math

import numpy as np

from .messages import plain

C1, C2 = 0.025, 0.73                   # W/(m K), W/(m2 K^(4/3))
STEFAN_BOLTZMANN = 5.670374419e-8      # W/(m2 K4)
NARROW = 0.005                         # m: below this width b, h_a = C1 / d
VENTILATION = {"unventilated": 1.0, "slightly ventilated": 2.0}    # factor on the unventilated conductivity


def _positive(value, name):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
            or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a positive number; got {plain(value)}")
    return float(value)


def cavity_conductivity(width, depth, area=None, emissivity=(0.9, 0.9), ventilation="unventilated",
                        delta_T=10.0, T_mean=283.15):
    r"""The equivalent conductivity :math:`\lambda_{eq}` (W/(m K)) of an air cavity, ISO 10077-2:2012 section 6.4.

    Parameters
    ----------
    width, depth : float
        The cavity's dimensions across (b) and along (d) the heat flow (m): those of its bounding rectangle when
        the cavity is not a rectangle.
    area : float, optional
        The cavity's area (m²) when it is not the rectangle ``width`` x ``depth``; the cavity is then the rectangle
        of this area with the same ratio of sides.
    emissivity : float or (float, float)
        The hemispherical emissivities of the two surfaces the heat crosses (0.9 for most non-metallic surfaces).
    ventilation : {"unventilated", "slightly ventilated"}
        Closed or opening through a slit of at most 2 mm, or through a slit of 2 to 10 mm (twice the conductivity).
    delta_T, T_mean : float
        The largest temperature difference across the cavity (K) and its mean temperature (K).

    Returns
    -------
    float
        :math:`d' (h_a + h_r)`, with the formulas of the module's docstring.
    """
    b, d = _positive(width, "width"), _positive(depth, "depth")
    if area is not None:
        A = _positive(area, "area")
        if A > b * d * (1 + 1e-9):
            raise ValueError(f"area {A:g} m^2 exceeds the bounding rectangle {b:g} x {d:g} m: width and depth are "
                             f"the cavity's extents across and along the heat flow")
        b, d = math.sqrt(A * b / d), math.sqrt(A * d / b)
    pair = (emissivity, emissivity) if np.ndim(emissivity) == 0 else tuple(emissivity)
    if len(pair) != 2:
        raise ValueError(f"emissivity is one number or the two surfaces' pair, e.g. (0.9, 0.9); got "
                         f"{plain(emissivity)}")
    e1, e2 = pair
    for e in (e1, e2):
        if not (isinstance(e, (int, float)) and not isinstance(e, bool) and 0 < e <= 1):
            raise ValueError(f"an emissivity is a number in (0, 1]; got {plain(emissivity)}")
    if ventilation not in VENTILATION:
        raise ValueError(f"ventilation must be one of {', '.join(map(repr, VENTILATION))} (a well-ventilated cavity "
                         f"is part of the environment: give its walls surface conditions); got {plain(ventilation)}")
    delta_T, T_mean = _positive(delta_T, "delta_T"), _positive(T_mean, "T_mean (K)")
    h_a = C1 / d if b < NARROW else max(C1 / d, C2 * delta_T ** (1 / 3))
    E = 1 / (1 / e1 + 1 / e2 - 1)
    F = 0.5 * (1 + math.sqrt(1 + (d / b) ** 2) - d / b)
    h_r = 4 * STEFAN_BOLTZMANN * E * F * T_mean ** 3
    return VENTILATION[ventilation] * d * (h_a + h_r)


def cavity_of(particles, material, heat_flow, **options):
    """:func:`cavity_conductivity` of the cavity that is ``material``'s particles in a 2D section: its bounding
    rectangle across and along the axis ``heat_flow`` ("x" or "y") and its area (the particles' volumes)."""
    if particles.dim != 2:
        raise ValueError(f"a cavity's equivalent conductivity is that of a 2D section; these particles are "
                         f"{particles.dim}D")
    axes = {"x": 0, "y": 1}
    if heat_flow not in axes:
        raise ValueError(f"heat_flow is the axis the heat crosses the cavity along, 'x' or 'y'; got {plain(heat_flow)}")
    mask = particles.material == material
    if not mask.any():
        raise ValueError(f"the particles have no material {plain(material)} (they have "
                         f"{', '.join(sorted(set(particles.material.tolist())))})")
    x = particles.x[mask]
    extent = x.max(axis=0) - x.min(axis=0)
    along = axes[heat_flow]
    return cavity_conductivity(extent[1 - along], extent[along], area=float(particles.volume[mask].sum()),
                               **options)
