"""The standards' validation cases as acceptance tests: ISO 10211 case 1 (tests/iso10211_case1.py, data only)."""
import math

import numpy as np

import sphbc
import iso10211_case1 as case1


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
