r"""The quantities thermal-bridge calculations report, as ISO 10211:2017 defines them, from a steady result.

* heat flow :math:`\Phi` from one environment to another (each a set of boundary tags whose convective
  conditions share one ambient temperature): the heat entering through the faces of the first;
* thermal coupling coefficient :math:`L = \Phi / (\theta_i - \theta_e)` between them: :math:`L_{2D}` in W/(m K)
  for a 2D section (per metre of depth), :math:`L_{3D}` in W/K in 3D;
* linear thermal transmittance :math:`\Psi = L_{2D} - \sum_j U_j l_j` (W/(m K)) and point thermal transmittance
  :math:`\chi = L_{3D} - \sum_i U_i A_i - \sum_j \Psi_j l_j` (W/K), from the one-dimensional parts of the detail;
* the minimum surface temperature on a tag, and the temperature factor
  :math:`f_{Rsi} = (\theta_{si,min} - \theta_e) / (\theta_i - \theta_e)`.
"""
import numpy as np

from .messages import plain


def _tags(result, tags, name):
    """``tags`` (a tag or a list of tags) checked against the result's boundary tags, as a tuple."""
    tags = (tags,) if isinstance(tags, str) else tuple(tags)
    known = result.particles.tag_names
    unknown = sorted(set(tags) - set(known))
    if not tags or unknown:
        raise ValueError(f"{name} must name boundary tags of the particle set ({', '.join(known)}); got "
                         f"{plain(list(tags))}")
    return tags


def _steady(result):
    """The one field of a steady result (:func:`sphbc.solve_steady`); ValueError for a transient one."""
    if len(result.times) != 1 or "heat_balance" not in result.stats:
        raise ValueError("the standards' quantities are defined for steady states: pass the result of "
                         "sphbc.solve_steady(problem)")
    return result.T[0]


def ambient(result, tags):
    r"""The ambient temperature :math:`\theta` of an environment: the one ``T_inf`` of the convective conditions
    (Robin, radiation) on ``tags``; ValueError if they have none, or several, or one that varies."""
    tags = _tags(result, tags, "the environment")
    values = set()
    for tag in tags:
        condition = result.problem.boundary[tag]
        value = getattr(condition, "T_inf", None)
        if value is None or callable(value) or np.ndim(value) != 0:
            raise ValueError(f"the environment's tag {tag!r} has {condition!r}: an environment is a set of tags with "
                             f"convective conditions (sphbc.Robin) of one constant T_inf")
        values.add(float(value))
    if len(values) != 1:
        raise ValueError(f"the tags {list(tags)} of one environment have different T_inf {sorted(values)}: give "
                         f"each environment its own tags")
    return values.pop()


def heat_flow(result, inside, outside):
    r"""Heat flow :math:`\Phi` (W/m in 2D, W in 3D) from the environment ``inside`` (its tags) to ``outside``: the
    heat entering through the faces of ``inside``; ValueError if the two share a tag."""
    inside, outside = _tags(result, inside, "inside"), _tags(result, outside, "outside")
    if set(inside) & set(outside):
        raise ValueError(f"inside and outside share the tags {sorted(set(inside) & set(outside))}")
    _steady(result)
    rates = result.heat_rates()
    return -float(sum(rates[tag][0] for tag in inside))


def coupling_coefficient(result, inside, outside):
    r"""Thermal coupling coefficient :math:`L = \Phi / (\theta_i - \theta_e)` between two environments (ISO 10211):
    :math:`L_{2D}` in W/(m K) for a 2D section, :math:`L_{3D}` in W/K in 3D."""
    difference = ambient(result, inside) - ambient(result, outside)
    if difference == 0:
        raise ValueError("the two environments have the same temperature: L = heat flow / (theta_i - theta_e) "
                         "needs them to differ")
    return heat_flow(result, inside, outside) / difference


def linear_transmittance(L2D, parts):
    r"""Linear thermal transmittance :math:`\Psi = L_{2D} - \sum_j U_j l_j` (W/(m K), ISO 10211) of a 2D detail whose
    one-dimensional parts ``parts`` are (U_j in W/(m^2 K), l_j in m) pairs."""
    return float(L2D) - sum(float(U) * float(length) for U, length in parts)


def point_transmittance(L3D, areas, lines=()):
    r"""Point thermal transmittance :math:`\chi = L_{3D} - \sum_i U_i A_i - \sum_j \Psi_j l_j` (W/K, ISO 10211) of a
    3D detail: ``areas`` (U_i, A_i in m^2) of its flat parts, ``lines`` (Psi_j, l_j in m) of its linear ones."""
    return (float(L3D) - sum(float(U) * float(A) for U, A in areas)
            - sum(float(psi) * float(length) for psi, length in lines))


def surface_minimum(result, tag):
    """(T, x): the lowest temperature of the particles on the faces of ``tag`` in a steady result, and where."""
    (tag,) = _tags(result, tag, "the surface")
    T = _steady(result)
    ps = result.particles
    on = np.unique(ps.face_particle[ps.face_tag == tag])
    k = on[np.argmin(T[on])]
    return float(T[k]), ps.x[k].copy()


def temperature_factor(result, surface, inside, outside):
    r"""Temperature factor at the internal surface
    :math:`f_{Rsi} = (\theta_{si,min} - \theta_e) / (\theta_i - \theta_e)` (ISO 10211), with
    :math:`\theta_{si,min}` the lowest temperature on the tag ``surface`` (:func:`surface_minimum`)."""
    theta_i, theta_e = ambient(result, inside), ambient(result, outside)
    if theta_i == theta_e:
        raise ValueError("the two environments have the same temperature: f_Rsi needs them to differ")
    return (surface_minimum(result, surface)[0] - theta_e) / (theta_i - theta_e)
