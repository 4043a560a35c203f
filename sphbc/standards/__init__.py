"""The standards' validation cases: their data (:mod:`iso10211_case1`, :mod:`iso10211_case2`, :mod:`iso10077_d4`,
each naming its sources) and their sections built with the public API, for ``sphbc verify --suite iso10211`` and
the acceptance tests.

Each builder returns ``(particles, boundary, conductivity)`` for :class:`sphbc.HeatProblem`: polygons on one lattice
(dx must divide every dimension, so that the corners are particles), one per material, joined by
:func:`sphbc.geometry.bodies`; the edges tagged by the surface they run along.
"""
import functools
import operator

import numpy as np
import shapely

from .. import geometry
from ..conditions import Dirichlet, Neumann, Robin
from . import iso10077_d4, iso10211_case1, iso10211_case2


def column(dx):
    """ISO 10211 case 1: half of a square column, 20 C on BA (ymax), 0 C on BC (xmin) and CD (ymin), the symmetry
    line AD (xmax) adiabatic; dx a divisor of AB / 4 (the table's points are then particles)."""
    case = iso10211_case1
    ps = geometry.box([0.0, 0.0], [case.AB, case.BC], dx)
    boundary = {"ymax": Dirichlet(20.0), "xmin": Dirichlet(0.0), "ymin": Dirichlet(0.0), "xmax": Neumann(q=0.0)}
    return ps, boundary, case.k


def _section(parts, surfaces, dx, grading=1.3):
    """The particles of ``parts`` {material: (k, polygon)}, each edge tagged by the first of ``surfaces``
    {tag: polyline} it runs along for a part of its length, else "cut" (the pieces where it touches another part
    become interfaces); ``dx`` a number (one lattice) or graded: {material: spacing} or a function of the points
    (:mod:`sphbc.geometry.graded`)."""
    lines = {tag: shapely.LineString(line).buffer(1e-9) for tag, line in surfaces.items()}

    def tag(a, b):
        edge = shapely.LineString([a, b])
        return next((name for name, line in lines.items() if edge.intersection(line).length > 1e-6), "cut")

    def tags(corners):
        return [[tag(a, b) for a, b in zip(corners, corners[1:] + corners[:1])]]

    conductivity = {name: k for name, (k, _) in parts.items()}
    if isinstance(dx, dict) or callable(dx):
        shape = functools.reduce(operator.or_, [geometry.csg.Polygon(corners, tag=tags(corners)).of(name)
                                                for name, (_, corners) in parts.items()])
        return shape.particles(dx, grading=grading), conductivity
    sets = [geometry.polygon(corners, dx, tags=tags(corners), material=name) for name, (_, corners) in parts.items()]
    return geometry.bodies(*sets), conductivity


GRADED = {"1_concrete": 3e-3, "2_wood": 1e-3, "3_insulation": 6e-3, "4_aluminium": 0.5e-3}   # m, case 2's graded
GRADING = 1.5                     # spacing (10,235 particles within the standard's tolerances; 0.5 mm takes 98,233)


def aluminium_profile(dx, grading=GRADING):
    """ISO 10211 case 2: four materials with a 1.5 mm aluminium profile; "inside" (y = 0, Rsi = 0.11, 20 C),
    "outside" (y = H, Rse = 0.06, 0 C), the cut planes adiabatic; dx a divisor of 0.5 mm, or graded (see
    :func:`_section`)."""
    case = iso10211_case2
    ps, conductivity = _section(case.materials, {"inside": [(0.0, 0.0), (case.W, 0.0)],
                                                 "outside": [(0.0, case.H), (case.W, case.H)]}, dx, grading)
    boundary = {"inside": Robin(h=1 / 0.11, T_inf=20.0), "outside": Robin(h=1 / 0.06, T_inf=0.0), "cut": Neumann(q=0.0)}
    return ps, boundary, conductivity


def window_frame(dx):
    """ISO 10077-2 D.4: ten parts of wood, EPDM, an insulation panel and air cavities; "internal" (20 C, Rsi = 0.13,
    0.20 in the corners the data name), "external" (0 C, Rse = 0.04), the cut planes adiabatic; dx a divisor of
    1 mm."""
    case = iso10077_d4
    ps, conductivity = _section(case.parts, {"internal": case.internal, "external": case.external}, dx)
    boundary = {"internal": Robin(h=lambda x: window_frame_film(x[:, 0], x[:, 1]), T_inf=case.T_internal),
                "external": Robin(h=1 / case.R_external, T_inf=case.T_external), "cut": Neumann(q=0.0)}
    return ps, boundary, conductivity


def window_frame_film(x, y):
    """The internal film coefficient of D.4 at the points (x, y): 1 / R_internal_increased in the corners the data
    name, 1 / R_internal elsewhere (W/(m2 K))."""
    case = iso10077_d4
    corners = shapely.MultiPolygon([shapely.Polygon(p) for p in case.increased]).buffer(1e-9)
    return np.where(shapely.contains_xy(corners, x, y), 1 / case.R_internal_increased, 1 / case.R_internal)


def temperature_at(particles, T, point):
    """The temperature of the field T (N,) at ``point``, a particle's position: the mean of the particles there
    (one per material where materials meet)."""
    return float(T[np.linalg.norm(particles.x - np.asarray(point), axis=1) < 1e-9 * particles.dx].mean())
