r"""The quantities thermal-bridge calculations report, as ISO 10211:2017 defines them, from a steady result.

A detail exchanges heat between two environments, each a set of boundary tags whose convective conditions share
one ambient temperature :math:`\theta`; every other tag is an adiabatic cut plane, and there is no source.

* heat flow :math:`\Phi` from the environment ``inside`` to ``outside`` (W/m for a 2D section, W in 3D): the
  mean of the heat entering through the faces of ``inside`` and leaving through those of ``outside``, which
  differ by the discretisation's imbalance (warned above :data:`BALANCE` of :math:`\Phi`);
* thermal coupling coefficient :math:`L = \Phi / (\theta_i - \theta_e)`: :math:`L_{2D}` in W/(m K),
  :math:`L_{3D}` in W/K;
* linear thermal transmittance :math:`\Psi = L_{2D} - \sum_j U_j l_j` (W/(m K)) and point thermal transmittance
  :math:`\chi = L_{3D} - \sum_i U_i A_i - \sum_j \Psi_j l_j` (W/K), from the one-dimensional parts of the detail;
* the minimum temperature of the internal surface (a tag of ``inside``) and the temperature factor
  :math:`f_{Rsi} = (\theta_{si,min} - \theta_e) / (\theta_i - \theta_e)`.
"""
import warnings

import numpy as np

from .messages import plain, user_level

BALANCE = 1e-4          # heat in and heat out may differ by this fraction of the heat flow before a warning


def _tags(tags, known, name):
    """``tags`` (a tag or a list of tags, each once) checked against the tags ``known``, as a tuple."""
    tags = (tags,) if isinstance(tags, str) else tags
    if not (isinstance(tags, (list, tuple)) and tags and all(isinstance(t, str) for t in tags)):
        raise ValueError(f"{name} must be a boundary tag or a list of tags (e.g. 'xmin' or ['xmin']); got "
                         f"{plain(tags)}")
    unknown = sorted(set(tags) - set(known))
    if unknown or len(set(tags)) != len(tags):
        raise ValueError(f"{name} must name each of its tags once, among the particle set's ({', '.join(known)}); "
                         f"got {plain(list(tags))}")
    return tuple(tags)


def _ambient(problem, tags):
    """The one constant ambient temperature of the convective conditions on ``tags``."""
    values = set()
    for tag in tags:
        condition = problem.boundary[tag]
        value = getattr(condition, "T_inf", None)
        if value is None or callable(value) or np.ndim(value) != 0:
            raise ValueError(f"tag {tag!r} has {condition!r}: an environment's tags need convective conditions "
                             f"(sphbc.Robin, or sphbc.Radiation with T_inf = T_env) of one constant T_inf")
        environment = getattr(condition, "T_env", value)
        if callable(environment) or np.ndim(environment) != 0 or float(environment) != float(value):
            raise ValueError(f"tag {tag!r} radiates to T_env {plain(environment)} and convects to T_inf "
                             f"{plain(value)}: an environment has one temperature; give T_inf = T_env")
        values.add(float(value))
    if len(values) != 1:
        raise ValueError(f"the tags {list(tags)} of one environment have different T_inf {sorted(values)}: give "
                         f"each environment tags of one ambient temperature")
    return values.pop()


def environments(problem, inside, outside):
    """(inside, outside, theta_i, theta_e): the two environments of ``problem`` checked to be what the standards'
    quantities assume (disjoint tags, convective conditions of one constant temperature each and different from
    each other, every other tag adiabatic, no source, 2D or 3D); ValueError saying what is not."""
    ps = problem.particles
    if ps.dim == 1:
        raise ValueError("the standards' quantities are those of 2D sections and 3D details; this set is 1D")
    inside, outside = _tags(inside, ps.tag_names, "inside"), _tags(outside, ps.tag_names, "outside")
    shared = sorted(set(inside) & set(outside))
    if shared:
        raise ValueError(f"inside and outside share the tags {shared}: give the two environments different tags")
    for tag in sorted(set(ps.tag_names) - set(inside) - set(outside)):
        condition = problem.boundary[tag]
        if condition.name != "neumann" or callable(condition.q) or np.any(condition.q != 0):
            raise ValueError(f"tag {tag!r} is neither inside, outside nor adiabatic ({condition!r}): the quantities "
                             f"assume two environments and adiabatic cut planes; add it to an environment, or "
                             f"make it sphbc.Neumann(q=0.0)")
    if problem.source is not None:
        raise ValueError("the problem has a source: the quantities of ISO 10211 are those of heat crossing a detail "
                         "between two environments, with no source")
    theta_i, theta_e = _ambient(problem, inside), _ambient(problem, outside)
    if theta_i == theta_e:
        raise ValueError(f"the two environments have the same temperature {theta_i}: the quantities need them to "
                         f"differ")
    return inside, outside, theta_i, theta_e


def _steady(result):
    """The one field of a steady result (:func:`sphbc.solve_steady`); ValueError for a transient one."""
    if len(result.times) != 1 or "heat_balance" not in result.stats:
        raise ValueError("the standards' quantities are defined for steady states: pass the result of "
                         "sphbc.solve_steady(problem)")
    return result.T[0]


def heat_flow(result, inside, outside):
    r"""Heat flow :math:`\Phi` from the environment ``inside`` to ``outside``.

    Parameters
    ----------
    result : Result of :func:`sphbc.solve_steady`
    inside, outside : a boundary tag or a list of tags each (:func:`environments`)

    Returns
    -------
    float : the mean of the heat entering through ``inside`` and leaving through ``outside`` (W/m in 2D, W in 3D);
        a warning says when they differ by more than :data:`BALANCE` of it.
    """
    inside, outside, _, _ = environments(result.problem, inside, outside)
    return _mean_flow(result, inside, outside)


def _mean_flow(result, inside, outside):
    """:func:`heat_flow` between environments already checked (:func:`environments`)."""
    _steady(result)
    rates = result.heat_rates()
    entering = -sum(float(rates[tag][0]) for tag in inside)
    leaving = sum(float(rates[tag][0]) for tag in outside)
    flow = 0.5 * (entering + leaving)
    if abs(entering - leaving) > BALANCE * abs(flow):
        warnings.warn(f"heat in through {', '.join(inside)} ({entering:.6g}) and out through {', '.join(outside)} "
                      f"({leaving:.6g}) differ by {100 * abs(entering - leaving) / abs(flow):.3g} % of the heat flow "
                      f"(the default operator is not conservative): the quantities take their mean; a smaller dx "
                      f"reduces the difference", stacklevel=user_level())
    return flow


def coupling_coefficient(result, inside, outside):
    r"""Thermal coupling coefficient :math:`L = \Phi / (\theta_i - \theta_e)` between two environments (ISO 10211):
    :math:`L_{2D}` in W/(m K) for a 2D section, :math:`L_{3D}` in W/K in 3D (:func:`heat_flow`)."""
    inside, outside, theta_i, theta_e = environments(result.problem, inside, outside)
    return _mean_flow(result, inside, outside) / (theta_i - theta_e)


def _pairs(pairs, name):
    """``pairs`` as a list of (value, positive extent) pairs; ValueError showing the form otherwise."""
    try:
        out = [(float(a), float(b)) for a, b in pairs]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a list of pairs, e.g. [(0.35, 1.2)]; got {plain(pairs)}") from None
    if not all(np.isfinite(a) and np.isfinite(b) and b > 0 for a, b in out):
        raise ValueError(f"{name} must hold finite values with positive lengths or areas; got {plain(pairs)}")
    return out


def linear_transmittance(L2D, parts):
    r"""Linear thermal transmittance :math:`\Psi = L_{2D} - \sum_j U_j l_j` (W/(m K), ISO 10211).

    Parameters
    ----------
    L2D : float, thermal coupling coefficient of the 2D section (W/(m K))
    parts : list of (U_j in W/(m^2 K), l_j in m), its one-dimensional parts
    """
    return float(L2D) - sum(U * length for U, length in _pairs(parts, "parts"))


def point_transmittance(L3D, areas, lines=()):
    r"""Point thermal transmittance :math:`\chi = L_{3D} - \sum_i U_i A_i - \sum_j \Psi_j l_j` (W/K, ISO 10211).

    Parameters
    ----------
    L3D : float, thermal coupling coefficient of the 3D detail (W/K)
    areas : list of (U_i in W/(m^2 K), A_i in m^2), its flat parts
    lines : list of (Psi_j in W/(m K), l_j in m), its linear thermal bridges
    """
    return (float(L3D) - sum(U * A for U, A in _pairs(areas, "areas"))
            - sum(psi * length for psi, length in _pairs(lines, "lines")))


def surface_minimum(result, tag):
    """(T, x): the lowest temperature of the particles on the faces of the one tag ``tag`` of a steady result, and
    where it is."""
    ps = result.particles
    if not isinstance(tag, str) or tag not in ps.tag_names:
        raise ValueError(f"the surface must be one boundary tag ({', '.join(ps.tag_names)}); got {plain(tag)}")
    T = _steady(result)
    on = np.unique(ps.face_particle[ps.face_tag == tag])
    k = on[np.argmin(T[on])]
    return float(T[k]), ps.x[k].copy()


def temperature_factor(result, surface, inside, outside):
    r"""Temperature factor at the internal surface
    :math:`f_{Rsi} = (\theta_{si,min} - \theta_e) / (\theta_i - \theta_e)` (ISO 10211), with
    :math:`\theta_{si,min}` the lowest temperature on ``surface``, a tag of ``inside`` (:func:`surface_minimum`)."""
    inside, _, theta_i, theta_e = environments(result.problem, inside, outside)
    if surface not in inside:
        raise ValueError(f"the surface {surface!r} of f_Rsi must be an internal surface: one of the inside tags "
                         f"{list(inside)}")
    return (surface_minimum(result, surface)[0] - theta_e) / (theta_i - theta_e)
