"""The standards' validation cases as acceptance tests: ISO 10211 cases 1 and 2 (tests/iso10211_case1.py and
tests/iso10211_case2.py, data only)."""
import math

import numpy as np

import sphbc
import iso10211_case1 as case1
import iso10211_case2 as case2
import iso10077_d4 as d4


def case1_temperatures(dx):
    """T at the standard's 28 points (rows from the top, as its table), built with the README's API on a lattice
    of spacing dx (a divisor of AB / 4, so that the points are particles)."""
    ps = sphbc.geometry.box([0.0, 0.0], [case1.AB, case1.BC], dx)
    boundary = {"ymax": sphbc.Dirichlet(20.0), "xmin": sphbc.Dirichlet(0.0), "ymin": sphbc.Dirichlet(0.0),
                "xmax": sphbc.Neumann(q=0.0)}                               # AD is the symmetry line
    T = sphbc.solve_steady(sphbc.HeatProblem(ps, conductivity=case1.k, boundary=boundary)).T[0]
    points = np.array([(x, y) for y in case1.grid_y for x in case1.grid_x])
    nearest = np.argmin(((ps.x[None, :, :] - points[:, None, :]) ** 2).sum(axis=2), axis=1)
    assert np.abs(ps.x[nearest] - points).max() < 1e-12
    return T[nearest].reshape(len(case1.grid_y), len(case1.grid_x))


def test_iso_10211_case_1_is_within_the_tolerance_at_a_coarse_resolution():
    """Eight particles across the column's half (dx = 62.5 mm): within 0.1 K of the standard's table."""
    T = case1_temperatures(case1.AB / 8)
    assert np.abs(T - np.array(case1.T_ref_standard)).max() <= case1.tolerance_K


def test_iso_10211_case_1_converges_at_second_order_to_the_series():
    errors = [np.abs(case1_temperatures(case1.AB / m) - np.array(case1.T_series_4dp)).max() for m in (8, 16, 32)]
    orders = [math.log2(a / b) for a, b in zip(errors, errors[1:])]
    assert min(orders) > 1.8 and errors[-1] < 5e-4


def case2_section(dx):
    """The four materials of ISO 10211 case 2 (tests/iso10211_case2.py, data only) as polygons on one lattice
    (dx divides every dimension), joined by geometry.bodies: the inside surface y = 0, the outside y = H, the cut
    planes x = 0 and x = W; points where three materials meet (D, G and the aluminium's corners)."""
    def tags(corners):
        edges = zip(corners, corners[1:] + corners[:1])
        return [["inside" if a[1] == b[1] == 0.0 else "outside" if a[1] == b[1] == case2.H else "cut"
                 for a, b in edges]]
    return sphbc.geometry.bodies(*[sphbc.geometry.polygon(corners, dx, tags=tags(corners), material=name)
                                   for name, (_, corners) in case2.materials.items()])


def test_iso_10211_case_2_is_within_the_tolerances_with_the_conservative_operator():
    """dx = 0.5 mm (three particles across the 1.5 mm aluminium): every temperature within 0.1 K of the standard's
    table and the heat flow within 0.1 W/m, heat in = heat out."""
    ps = case2_section(0.5e-3)
    boundary = {"inside": sphbc.Robin(h=1 / 0.11, T_inf=20.0), "outside": sphbc.Robin(h=1 / 0.06, T_inf=0.0),
                "cut": sphbc.Neumann(q=0.0)}
    res = sphbc.solve_steady(sphbc.HeatProblem(ps, conductivity={m: k for m, (k, _) in case2.materials.items()},
                                               boundary=boundary, laplacian="voronoi"))
    for name, point in case2.points.items():
        at = np.linalg.norm(ps.x - point, axis=1) < 1e-9 * ps.dx       # one particle per material there
        assert at.any() and np.ptp(res.T[0, at]) < 1e-12
        assert abs(res.T[0, at].mean() - case2.T_ref[name]) <= case2.tolerance["T_K"], name
    heat_in, heat_out = -res.heat_rate("inside")[0], res.heat_rate("outside")[0]
    assert abs(heat_in - case2.heat_flow_ref_W_per_m) <= case2.tolerance["heat_flow_W_per_m"]
    assert abs(heat_in - heat_out) <= 1e-10 * heat_in


def d4_section(dx):
    """ISO 10077-2 D.4 (tests/iso10077_d4.py, data only) as polygons on one lattice (dx divides every coordinate),
    joined by geometry.bodies; each polygon edge tagged by the surface it runs along: "internal", "external" or
    "cut" (x = 0 and x = 0.3; where an edge touches another part, that piece becomes an interface), and its Robin conditions, the increased internal
    surface resistance where the data put it."""
    import shapely
    lines = {"internal": shapely.LineString(d4.internal).buffer(1e-9), "external":
             shapely.LineString(d4.external).buffer(1e-9)}

    def tag(a, b):                      # the surface the edge runs along for a part of its length, if any
        edge = shapely.LineString([a, b])
        return next((name for name, line in lines.items() if edge.intersection(line).length > 1e-6), "cut")

    sets = [sphbc.geometry.polygon(corners, dx, tags=[[tag(a, b) for a, b in zip(corners, corners[1:] + corners[:1])]],
                                   material=name) for name, (_, corners) in d4.parts.items()]
    increased = shapely.MultiPolygon([shapely.Polygon(p) for p in d4.increased]).buffer(1e-9)
    film = lambda x: np.where(shapely.contains_xy(increased, x[:, 0], x[:, 1]), 1 / d4.R_internal_increased,
                              1 / d4.R_internal)
    boundary = {"internal": sphbc.Robin(h=film, T_inf=d4.T_internal),
                "external": sphbc.Robin(h=1 / d4.R_external, T_inf=d4.T_external), "cut": sphbc.Neumann(q=0.0)}
    return sphbc.geometry.bodies(*sets), boundary


def test_iso_10077_d4_window_frame_is_within_0_3_percent_of_the_finite_element_reference():
    """Ten parts of four materials (wood, EPDM, an insulation panel, three air cavities of equivalent
    conductivity), points where three parts meet, the increased internal surface resistance in the corners, at
    dx = 1 mm: the heat flow within 0.3 % of a converged finite-element reference, heat in = heat out."""
    ps, boundary = d4_section(1e-3)
    res = sphbc.solve_steady(sphbc.HeatProblem(ps, conductivity={m: k for m, (k, _) in d4.parts.items()},
                                               boundary=boundary, laplacian="voronoi"))
    heat_in, heat_out = -res.heat_rate("internal")[0], res.heat_rate("external")[0]
    assert abs(heat_in - d4.reference_heat_flow_W_per_m) <= 3e-3 * d4.reference_heat_flow_W_per_m
    assert abs(heat_in - heat_out) <= 1e-10 * heat_in and abs(res.heat_rate("cut")[0]) <= 1e-12 * heat_in
