"""The standards' quantities (ISO 10211) against plane walls, where they are known in closed form."""
import re

import numpy as np
import pytest

import sphbc
import sphbc.case
import sphbc.cli
from sphbc import quantities

R_SI, R_SE, K, D = 0.13, 0.04, 0.5, 0.2          # surface resistances (m^2 K/W), conductivity, wall thickness
U = 1.0 / (R_SI + D / K + R_SE)                    # the wall's thermal transmittance (W/(m^2 K))


def wall(dim, inside=20.0, outside=0.0, dx=0.025):
    """A plane wall: x across it (inside at x = 0, outside at x = D), the other faces adiabatic cut planes."""
    ps = sphbc.geometry.box([0.0] * dim, [D] + [1.0] * (dim - 1), dx).perturbed(eps=0.2, seed=2)
    boundary = {t: sphbc.Neumann(q=0.0) for t in ps.tag_names}
    boundary.update(xmin=sphbc.Robin(h=1 / R_SI, T_inf=inside), xmax=sphbc.Robin(h=1 / R_SE, T_inf=outside))
    return sphbc.solve_steady(sphbc.HeatProblem(ps, conductivity=K, boundary=boundary))


@pytest.mark.parametrize("dim", [2, 3])
def test_a_plane_wall_has_its_transmittance_and_no_bridge(dim):
    res = wall(dim)
    assert quantities.heat_flow(res, "xmin", "xmax") == pytest.approx(U * 20.0, rel=1e-10)   # per m (2D), m^2 (3D)
    L = quantities.coupling_coefficient(res, "xmin", "xmax")
    assert L == pytest.approx(U, rel=1e-10)
    if dim == 2:
        assert abs(quantities.linear_transmittance(L, [(U, 1.0)])) < 1e-10
    else:
        assert abs(quantities.point_transmittance(L, [(U, 1.0)])) < 1e-10
    assert quantities.temperature_factor(res, "xmin", "xmin", "xmax") == pytest.approx(1 - R_SI * U, rel=1e-10)
    T, x = quantities.surface_minimum(res, "xmin")
    assert T == pytest.approx(20.0 - 20.0 * R_SI * U, rel=1e-10) and x[0] == 0.0


def test_the_quantities_do_not_depend_on_the_offset_and_unit_of_temperature():
    celsius, kelvin = wall(2), wall(2, inside=293.15, outside=273.15)
    fahrenheit = wall(2, inside=68.0, outside=32.0)          # 1.8 degrees a kelvin
    couplings = [quantities.coupling_coefficient(r, "xmin", "xmax") for r in (celsius, kelvin, fahrenheit)]
    np.testing.assert_allclose(couplings, couplings[0], rtol=1e-9)
    factors = [quantities.temperature_factor(r, "xmin", "xmin", "xmax") for r in (celsius, kelvin, fahrenheit)]
    np.testing.assert_allclose(factors, factors[0], rtol=1e-9)


def test_the_transmittances_subtract_the_one_dimensional_parts():
    assert quantities.linear_transmittance(1.0, [(0.3, 2.0), (0.2, 1.0)]) == pytest.approx(0.2)
    assert quantities.point_transmittance(2.0, [(0.3, 4.0)], [(0.1, 3.0)]) == pytest.approx(0.5)


def test_bad_environments_are_refused_with_what_to_do():
    res = wall(2)
    pb = res.problem
    for inside, outside, message in (("inside", "xmax", "must name each of its tags once"),
                                     (["xmin", "xmin"], "xmax", "must name each of its tags once"),
                                     (3, "xmax", "must be a boundary tag or a list of tags"),
                                     (["xmin", "xmax"], "xmax", "share the tags .* give the two environments"),
                                     ("ymin", "xmax", "tag 'xmin' is neither inside, outside nor adiabatic")):
        with pytest.raises(ValueError, match=message):
            quantities.coupling_coefficient(res, inside, outside)
    variants = {
        "is neither inside, outside nor adiabatic": {"ymin": sphbc.Robin(h=1.0, T_inf=5.0)},
        "radiates to T_env 263.15 and convects to T_inf 273.15": {
            "xmax": sphbc.Radiation(emissivity=0.9, T_env=263.15, T_inf=273.15, h=25.0)},
        "same temperature": {"xmin": sphbc.Robin(h=1 / R_SI, T_inf=0.0)}}
    for message, change in variants.items():
        with pytest.raises(ValueError, match=message):
            quantities.environments(pb.replace(boundary={**pb.boundary, **change}), "xmin", "xmax")
    with pytest.raises(ValueError, match="has a source"):
        quantities.environments(pb.replace(source=1.0), "xmin", "xmax")
    with pytest.raises(ValueError, match="must be an internal surface: one of the inside tags"):
        quantities.temperature_factor(res, "xmax", "xmin", "xmax")
    with pytest.raises(ValueError, match=r"must be a list of pairs, e.g. \[\(0.35, 1.2\)\]"):
        quantities.linear_transmittance(1.0, [(1.0,)])
    with pytest.raises(ValueError, match="positive lengths or areas"):
        quantities.point_transmittance(1.0, [(1.0, -2.0)])
    transient = sphbc.solve(pb, 0.01, dt=0.005)
    with pytest.raises(ValueError, match="steady states: pass the result of sphbc.solve_steady"):
        quantities.coupling_coefficient(transient, "xmin", "xmax")


def test_a_thermal_bridge_takes_the_mean_of_heat_in_and_out_and_says_how_far_apart():
    """A steel stud through insulation: today's operator does not conserve heat, so the inside and outside heat
    rates differ; the heat flow is their mean (symmetric in the two environments) and a warning gives the gap."""
    from sphbc.geometry import csg
    body = csg.Box([0.0, 0.0], [0.1, 0.2]).of("insulation") | csg.Box([0.0, 0.09], [0.1, 0.11]).of("steel")
    ps = body.particles(0.005)
    boundary = {t: sphbc.Neumann(q=0.0) for t in ps.tag_names}
    outer = {tag for tag in ps.tag_names if tag.startswith("xmin")}, {t for t in ps.tag_names if t.startswith("xmax")}
    boundary.update({t: sphbc.Robin(h=1 / R_SI, T_inf=20.0) for t in outer[0]})
    boundary.update({t: sphbc.Robin(h=1 / R_SE, T_inf=0.0) for t in outer[1]})
    res = sphbc.solve_steady(sphbc.HeatProblem(ps, conductivity={"insulation": 0.04, "steel": 50.0},
                                               boundary=boundary))
    inside, outside = sorted(outer[0]), sorted(outer[1])
    rates = res.heat_rates()
    entering, leaving = -sum(rates[t][0] for t in inside), sum(rates[t][0] for t in outside)
    assert abs(entering - leaving) > 1e-4 * entering
    with pytest.warns(UserWarning, match="differ by .* % of the heat flow"):
        forward = quantities.coupling_coefficient(res, inside, outside)
    with pytest.warns(UserWarning):
        backward = quantities.coupling_coefficient(res, outside, inside)
    assert forward == pytest.approx(backward, rel=1e-12)
    assert forward == pytest.approx(0.5 * (entering + leaving) / 20.0, rel=1e-12)


WALL_CASE = """
name = "wall"
[geometry]
type = "box"
lower = [0.0, 0.0]
upper = [0.2, 1.0]
dx = 0.025
[material]
conductivity = 0.5
density = 1.0
heat_capacity = 1.0
[boundary.xmin]
type = "robin"
h = 7.6923076923076925
T_inf = 20.0
[boundary.xmax]
type = "robin"
h = 25.0
T_inf = 0.0
[boundary.ymin]
type = "neumann"
q = 0.0
[boundary.ymax]
type = "neumann"
q = 0.0
[time]
steady = true
[output]
vtu = false
png = false
temperature_unit = "°C"
[quantities]
inside = "xmin"
outside = ["xmax"]
surface = "xmin"
parts = [[1.7543859649122806, 1.0]]
"""


def test_sphbc_run_prints_the_quantities_of_a_case(tmp_path, capsys):
    path = tmp_path / "wall.toml"
    path.write_text(WALL_CASE)
    assert sphbc.cli.main(["run", str(path), "-o", str(tmp_path / "out")]) == 0
    rows = re.findall(r"^  (\S.*?) +(-?[0-9][0-9.e+-]*)(?: .*)?$", capsys.readouterr().out, flags=re.M)
    value = {name: float(number) for name, number in rows}
    assert value["thermal coupling coefficient L2D"] == pytest.approx(U, rel=1e-5)
    assert abs(value["linear thermal transmittance psi"]) < 1e-5
    assert value["temperature factor f_Rsi"] == pytest.approx(1 - R_SI * U, rel=1e-5)


@pytest.mark.parametrize("old, new, message", [
    ('inside = "xmin"', 'inside = "inner"', r"\[quantities\]: inside must name each of its tags once"),
    ('outside = ["xmax"]', 'outside = ["xmax", "ymin"]', r"\[quantities\]: tag 'ymin' has .*Neumann"),
    ("parts = [[1.7543859649122806, 1.0]]", "areas = [[1.0, 1.0]]", "quantities.areas is for 3D"),
    ('surface = "xmin"', 'surface = "xmax"', r"quantities.surface must be one tag of inside \['xmin'\]"),
    ("parts = [[1.7543859649122806, 1.0]]", "parts = [[1.75, -1.0]]", "its length or area"),
])
def test_bad_quantities_in_a_case_are_refused(old, new, message):
    assert old in WALL_CASE
    with pytest.raises(sphbc.case.CaseError, match=message):
        sphbc.case.Case(sphbc.case.read(text=WALL_CASE.replace(old, new)))


def test_the_quantities_need_a_steady_case():
    transient = WALL_CASE.replace('name = "wall"', 'name = "wall"\ninitial = 0.0').replace("steady = true",
                                                                                          "t_end = 1.0")
    with pytest.raises(sphbc.case.CaseError, match="add steady = true to"):
        sphbc.case.Case(sphbc.case.read(text=transient))
