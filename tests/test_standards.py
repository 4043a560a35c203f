"""The standards' validation cases as acceptance tests: ISO 10211 cases 1 and 2 and the ISO 10077-2 D.4 window
frame (data and sections in sphbc.standards), and ``sphbc verify --suite iso10211``."""
import math

import numpy as np
import pytest

from sphbc import standards
from sphbc.standards import iso10077_d4 as d4, iso10211_case1 as case1, iso10211_case2 as case2
from sphbc.verify import solve_section


def case1_temperatures(dx):
    """T at the standard's 28 points (rows from the top, as its table), on a lattice of spacing dx (a divisor of
    AB / 4, so that the points are particles), under the default discretisation."""
    ps, res, _ = solve_section(standards.column, dx)
    points = np.array([(x, y) for y in case1.grid_y for x in case1.grid_x])
    nearest = np.argmin(((ps.x[None, :, :] - points[:, None, :]) ** 2).sum(axis=2), axis=1)
    assert np.abs(ps.x[nearest] - points).max() < 1e-12
    return res.T[0, nearest].reshape(len(case1.grid_y), len(case1.grid_x))


def test_iso_10211_case_1_is_within_the_tolerance_at_a_coarse_resolution():
    """Eight particles across the column's half (dx = 62.5 mm): within 0.1 K of the standard's table."""
    T = case1_temperatures(case1.AB / 8)
    assert np.abs(T - np.array(case1.T_ref_standard)).max() <= case1.tolerance_K


def test_iso_10211_case_1_converges_at_second_order_to_the_series():
    errors = [np.abs(case1_temperatures(case1.AB / m) - np.array(case1.T_series_4dp)).max() for m in (8, 16, 32)]
    orders = [math.log2(a / b) for a, b in zip(errors, errors[1:])]
    assert min(orders) > 1.8 and errors[-1] < 5e-4


@pytest.mark.slow
def test_iso_10211_case_2_is_within_the_tolerances_with_the_conservative_operator():
    """dx = 0.5 mm (three particles across the 1.5 mm aluminium; points where three materials meet): every
    temperature within 0.1 K of the standard's table and the heat flow within 0.1 W/m, heat in = heat out."""
    ps, res, _ = solve_section(standards.aluminium_profile, 0.5e-3, laplacian="voronoi")
    for name, point in case2.points.items():
        at = np.linalg.norm(ps.x - point, axis=1) < 1e-9 * ps.dx       # one particle per material there
        assert at.any() and np.ptp(res.T[0, at]) < 1e-12
        assert abs(res.T[0, at].mean() - case2.T_ref[name]) <= case2.tolerance["T_K"], name
    heat_in, heat_out = -res.heat_rate("inside")[0], res.heat_rate("outside")[0]
    assert abs(heat_in - case2.heat_flow_ref_W_per_m) <= case2.tolerance["heat_flow_W_per_m"]
    assert abs(heat_in - heat_out) <= 1e-10 * heat_in


def test_iso_10077_d4_window_frame_is_within_0_3_percent_of_the_finite_element_reference():
    """Ten parts of four materials (wood, EPDM, an insulation panel, three air cavities of equivalent
    conductivity), points where three parts meet, the increased internal surface resistance in the corners, at
    dx = 1 mm: the heat flow within 0.3 % of a converged finite-element reference, heat in = heat out."""
    ps, res, _ = solve_section(standards.window_frame, 1e-3, laplacian="voronoi")
    heat_in, heat_out = -res.heat_rate("internal")[0], res.heat_rate("external")[0]
    assert abs(heat_in - d4.reference_heat_flow_W_per_m) <= 3e-3 * d4.reference_heat_flow_W_per_m
    assert abs(heat_in - heat_out) <= 1e-10 * heat_in and abs(res.heat_rate("cut")[0]) <= 1e-12 * heat_in


@pytest.mark.slow
def test_sphbc_verify_iso10211_prints_a_passing_conformity_table(capsys):
    from sphbc.cli.commands import main
    assert main(["verify", "--suite", "iso10211"]) == 0
    out = capsys.readouterr().out
    assert "25 passed, 0 failed" in out and out.count(" pass\n") == 25
    assert "T at D, C" in out and "heat flow, W/m (FEM reference)" in out
