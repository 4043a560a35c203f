"""The equivalent conductivity of air cavities (ISO 10077-2:2012 section 6.4): the formula's limits and its edition
of 2000, irregular and ventilated cavities, cavities measured from their particles, and case files."""
import math

import numpy as np
import pytest

import sphbc
from sphbc.cavities import cavity_conductivity, cavity_of

SIGMA, T_M = 5.670374419e-8, 283.15


@pytest.mark.parametrize("b, d", [(0.006, 0.054), (0.02, 0.02), (0.05, 0.005), (0.004, 0.03)])
def test_emissivity_0_9_is_the_edition_of_2000(b, d):
    """With both emissivities 0.9 the radiative part is C4 (1 - d/b + sqrt(1 + (d/b)^2)), C4 = 2.11 W/(m2 K)
    (three figures: 0.3 %); h_a = C1 / d below 5 mm, else at least C2 (10 K)^(1/3) = 1.57 W/(m2 K)."""
    h_a = 0.025 / d if b < 0.005 else max(0.025 / d, 1.57)
    h_r = 2.11 * (1 - d / b + math.sqrt(1 + (d / b) ** 2))
    assert cavity_conductivity(b, d) == pytest.approx(d * (h_a + h_r), rel=3e-3)


def test_thin_black_slot_and_narrow_cavity():
    """d << b between black surfaces: h_r = 4 sigma T^3 (parallel plates); a cavity narrower than 5 mm keeps
    h_a = C1 / d; grey surfaces exchange E = 1 / (1/e1 + 1/e2 - 1) of it."""
    d, b = 1e-5, 1.0
    assert cavity_conductivity(b, d, emissivity=1.0) == pytest.approx(d * (max(0.025 / d, 0.73 * 10 ** (1 / 3))
                                                                          + 4 * SIGMA * T_M**3), rel=1e-5)
    narrow = cavity_conductivity(0.004, 0.002, emissivity=1.0, T_mean=1e-3)      # radiation off: conduction only
    assert narrow == pytest.approx(0.025, rel=1e-12)
    E = 1 / (1 / 0.9 + 1 / 0.3 - 1)
    grey = cavity_conductivity(b, d, emissivity=(0.9, 0.3)) - cavity_conductivity(b, d, emissivity=1.0)
    assert grey == pytest.approx(d * 4 * SIGMA * T_M**3 * (E - 1), rel=1e-5)


def test_irregular_and_slightly_ventilated():
    """A cavity that is not a rectangle is the rectangle of its area with its bounding rectangle's ratio of sides;
    a slightly ventilated one conducts twice as much."""
    b, d, A = 0.008, 0.032, 0.8 * 0.008 * 0.032
    s = math.sqrt(A / (b * d))
    assert cavity_conductivity(b, d, area=A) == pytest.approx(cavity_conductivity(s * b, s * d), rel=1e-14)
    assert cavity_conductivity(b, d, ventilation="slightly ventilated") == pytest.approx(
        2 * cavity_conductivity(b, d), rel=1e-14)


@pytest.mark.parametrize("kwargs, match", [
    (dict(width=-0.01), "width must be a positive number"),
    (dict(emissivity=1.2), "an emissivity is a number in"),
    (dict(ventilation="well ventilated"), "a well-ventilated cavity"),
    (dict(area=1.0), "exceeds the bounding rectangle"),
])
def test_bad_input_says_what_to_give(kwargs, match):
    given = dict(width=0.01, depth=0.02) | kwargs
    with pytest.raises(ValueError, match=match):
        cavity_conductivity(**given)


def section(dx=0.001):
    """A 20 x 40 mm cavity in a 40 x 60 mm block of wood, heat across y."""
    pytest.importorskip("shapely")
    wood = sphbc.geometry.Box([0.0, 0.0], [0.04, 0.06], tag="wall").of("wood")
    air = sphbc.geometry.Box([0.01, 0.01], [0.03, 0.05]).of("air")
    return (wood | air).particles(dx)


def test_cavity_of_measures_the_particles():
    ps = section()
    assert cavity_of(ps, "air", "y") == pytest.approx(cavity_conductivity(0.02, 0.04), rel=1e-12)
    assert cavity_of(ps, "air", "x") == pytest.approx(cavity_conductivity(0.04, 0.02), rel=1e-12)
    with pytest.raises(ValueError, match="no material 'glass'"):
        cavity_of(ps, "glass", "y")
    with pytest.raises(ValueError, match="heat_flow is the axis"):
        cavity_of(ps, "air", "z")


CASE = """
[geometry]
type = "csg"
dx = 0.001
expression = "wood | air"
[geometry.parts]
wood = { type = "box", lower = [0.0, 0.0], upper = [0.04, 0.06], tag = "wall", material = "wood" }
air = { type = "box", lower = [0.01, 0.01], upper = [0.03, 0.05], material = "air" }
[material]
conductivity = { wood = 0.13, air = { cavity = "slightly ventilated", heat_flow = "y", emissivity = [0.9, 0.3] } }
[boundary.wall]
type = "robin"
h = 7.7
T_inf = 20.0
[time]
steady = true
"""


def test_case_files_enter_cavities_as_published():
    from sphbc import case as casefile
    pytest.importorskip("shapely")
    options = dict(emissivity=(0.9, 0.3), ventilation="slightly ventilated")
    case = casefile.Case(casefile.read(text=CASE))
    air = case.particles.material == "air"
    k = case.problem.conductivity[air]
    assert np.ptp(k) == 0 and k[0] == pytest.approx(cavity_conductivity(0.02, 0.04, **options), rel=1e-12)
    sized = CASE.replace('heat_flow = "y"', "width = 0.02, depth = 0.04, area = 6e-4")
    k = casefile.Case(casefile.read(text=sized)).problem.conductivity[air]
    assert k[0] == pytest.approx(cavity_conductivity(0.02, 0.04, area=6e-4, **options), rel=1e-12)
    for old, new, match in [('heat_flow = "y"', "width = 1.0", "takes heat_flow"),
                            ('cavity = "slightly ventilated", ', "", "cavity"),
                            ("[0.9, 0.3]", "2", "emissivity"), ('"y"', '"z"', "'x' or 'y'")]:
        with pytest.raises(casefile.CaseError, match=match):
            casefile.Case(casefile.read(text=CASE.replace(old, new)))
