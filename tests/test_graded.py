"""Graded particle spacing (sphbc.geometry.graded): the size field, interfaces that coincide, volumes that tile the
shape, exact linear fields, second order and the heat balance with the conservative operator, the ISO 10211 case 2
target, and what graded sets refuse."""
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial import cKDTree

import sphbc
from sphbc import geometry as G
from sphbc.geometry.graded import Grading

shapely = pytest.importorskip("shapely")
VORONOI = sphbc.Discretisation(laplacian="voronoi")


def strip(sizes, grading=1.3):
    """A 1 x 0.5 plate: a 0.1 wide strip of "metal" at x in [0.45, 0.55] in "foam", at the spacings ``sizes``."""
    shape = G.csg.Box([0.0, 0.0], [1.0, 0.5]).of("foam") | G.csg.Box([0.45, 0.0], [0.55, 0.5]).of("metal")
    return shape.particles(sizes, grading=grading)


def test_size_field_is_the_graded_minimum():
    """h = min_m (h_m + (g - 1) d_m): the spacing of each material inside it, growing at g - 1 away from it."""
    pieces = {"a": shapely.box(0, 0, 1, 1), "b": shapely.box(1, 0, 2, 1)}
    grading = Grading({"a": 0.01, "b": 0.1}, pieces, grading=1.5)
    x = np.array([[0.5, 0.5], [1.05, 0.5], [1.9, 0.5]])
    assert grading.h0 == 0.01
    assert_allclose(grading.h(x), [0.01, 0.01 + 0.5 * 0.05, 0.1])          # in a; 0.05 from a in b; deep in b
    function = Grading(lambda p: 0.01 + 0.02 * p[:, 0], pieces)
    assert function.h0 == pytest.approx(0.01) and function.h(x) == pytest.approx(0.01 + 0.02 * x[:, 0])
    for bad, match in [({"a": 0.01}, "one spacing for each material"), ({"a": 0.01, "c": 1, "b": 1}, "no material 'c'"),
                       (lambda p: -p[:, 0], "positive and finite"), ([0.1], "a function of the points or a table")]:
        with pytest.raises(ValueError, match=match):
            Grading(bad, pieces).h(x)
    with pytest.raises(ValueError, match="grading"):
        Grading({"a": 0.01, "b": 0.1}, pieces, grading=0.9)


def test_a_graded_set_tiles_the_shape_and_its_interfaces_coincide():
    """Volumes (the control volumes) sum to the area; the interface particles pair up one of each material at one
    point; boundary spacings follow h and neighbours differ by at most about the grading; fewer particles than one
    spacing everywhere."""
    ps = strip({"metal": 0.01, "foam": 0.05}, grading=1.3)
    assert ps.graded and ps.dx == 0.01 and ps.spacing.max() == pytest.approx(0.05)
    assert ps.volume.sum() == pytest.approx(0.5, rel=1e-12)
    assert ps.interfaces == (("foam", "metal"),)
    pairs = ps.interface_pairs
    assert len(pairs) == 2 * (round(0.5 / 0.01) + 1)          # two interfaces at the metal's spacing, ends included
    assert_allclose(ps.x[pairs[:, 0]], ps.x[pairs[:, 1]], atol=1e-15)
    wall = np.flatnonzero(ps.is_boundary & (np.abs(ps.x[:, 1]) < 1e-12))      # the bottom wall, left to right
    wall = wall[np.argsort(ps.x[wall, 0])]
    steps = np.diff(np.unique(np.round(ps.x[wall, 0], 12)))
    assert steps.min() > 0.8 * 0.01 and steps.max() < 1.2 * 0.05 and (steps[1:] / steps[:-1]).max() < 1.3 * 1.15
    uniform = G.csg.Box([0.0, 0.0], [1.0, 0.5]).particles(0.01)
    assert ps.n < uniform.n / 3


@pytest.mark.parametrize("grading, tolerance", [(2.0, 1e-9), (3.0, 5e-3)])
def test_the_cells_of_a_steep_grading_tile_each_material(grading, tolerance):
    """Spacings 0.005 | 0.08 at grading 2 and 3: each material's cells sum to its area (the wall particles mirror
    the particles within DEPTH times the larger of their spacing and their nearest inner particle's; within
    DEPTH h alone, material a was 7 % over at grading 2 and 6 % at 3). At grading 3, 0.22 % under is left."""
    ps = strip({"metal": 0.005, "foam": 0.08}, grading=grading)
    volume = sphbc.voronoi.control_volumes(ps).volume
    assert volume[ps.material == "metal"].sum() == pytest.approx(0.05, rel=1e-9)
    assert volume[ps.material == "foam"].sum() == pytest.approx(0.45, rel=tolerance)


def test_linear_fields_are_exact_and_heat_balances_on_graded_sets():
    """T = 1 + 2 x - y with k 1 | 10 and a graded spacing (flux continuous: T piecewise linear), exact to round-off;
    the heat through every face the closed form."""
    ps = strip({"metal": 0.01, "foam": 0.04})

    def field(x):
        return 1.0 + np.where(x[:, 0] < 0.45, 2 * x[:, 0], np.where(x[:, 0] <= 0.55, 0.9 + 0.2 * (x[:, 0] - 0.45),
                                                                      0.92 + 2 * (x[:, 0] - 0.55)))

    boundary = {"xmin": sphbc.Dirichlet(lambda x: field(x)), "xmax": sphbc.Dirichlet(lambda x: field(x)),
                "ymin": sphbc.Neumann(q=0.0), "ymax": sphbc.Neumann(q=0.0)}
    res = sphbc.solve_steady(sphbc.HeatProblem(ps, conductivity={"metal": 10.0, "foam": 1.0}, boundary=boundary,
                                               discretisation=VORONOI))
    assert_allclose(res.T[0], field(ps.x), atol=1e-10)
    rates = res.heat_rates()
    assert_allclose([rates["xmin"][0], rates["xmax"][0]], [2.0 * 0.5, -2.0 * 0.5], rtol=1e-10)
    assert abs(res.stats["heat_balance"]["imbalance"]) < 1e-12


def exact(x):
    return np.sin(2.0 * x[:, 0]) * np.cosh(x[:, 1]) + x[:, 0] * x[:, 1]


def gradient(x):
    return np.stack([2 * np.cos(2 * x[:, 0]) * np.cosh(x[:, 1]) + x[:, 1],
                     np.sin(2 * x[:, 0]) * np.sinh(x[:, 1]) + x[:, 0]], axis=1)


def source(x):
    return 3.0 * np.sin(2.0 * x[:, 0]) * np.cosh(x[:, 1])          # -lap T


@pytest.mark.parametrize("discretisation", [VORONOI, sphbc.Discretisation()], ids=["voronoi", "consistent_lsq2"])
def test_second_order_on_graded_sets_with_dirichlet_neumann_and_robin(discretisation):
    """A size function h = s (1 + 4 x) (spacings 1 : 5 across the plate), halved twice: observed order > 1.8 over
    the three with Dirichlet (xmin), Neumann (ymin) and Robin (xmax, ymax); the conservative operator's balance to
    round-off at each, the kernel Laplacian's (pair smoothing lengths h_ij) closing as the error shrinks."""
    shape = G.csg.Box([0.0, 0.0], [1.0, 0.5])
    errors, imbalances = [], []
    for s in (0.04, 0.02, 0.01):
        ps = shape.particles(lambda p, s=s: s * (1 + 4 * p[:, 0]))
        h = 2.0
        boundary = {"xmin": sphbc.Dirichlet(lambda x: exact(x)),
                    "ymin": sphbc.Neumann(q=lambda x: gradient(x)[:, 1]),
                    "xmax": sphbc.Robin(h=h, T_inf=lambda x: exact(x) + gradient(x)[:, 0] / h),
                    "ymax": sphbc.Robin(h=h, T_inf=lambda x: exact(x) + gradient(x)[:, 1] / h)}
        res = sphbc.solve_steady(sphbc.HeatProblem(ps, boundary=boundary, source=lambda x: source(x),
                                                   discretisation=discretisation))
        errors.append(np.abs(res.T[0] - exact(ps.x)).max())
        balance = res.stats["heat_balance"]
        imbalances.append(abs(balance["imbalance"] / balance["source"]))
    order = math.log2(errors[0] / errors[-1]) / 2
    assert order > 1.8, errors
    if discretisation.laplacian.control_volumes:
        assert max(imbalances) <= 1e-11, imbalances
    else:
        assert imbalances[-1] < 0.25 * imbalances[0] and imbalances[-1] < 1e-3, imbalances


@pytest.mark.parametrize("dim", [2, pytest.param(3, marks=pytest.mark.slow)])
def test_the_kernel_laplacian_is_exact_for_quadratics_on_graded_sets(dim):
    """consistent + lsq2 with the pair smoothing lengths h_ij on two materials at spacings 1 : 4 (k 1 | 1): a
    quadratic with Dirichlet, Neumann and Robin walls exact to round-off, in 2D and 3D."""
    upper = [1.0, 0.5, 0.5][:dim]
    shape = G.csg.Box([0.0] * dim, upper).of("coarse") | G.csg.Box([0.4] + [0.0] * (dim - 1),
                                                                     [0.5] + upper[1:]).of("fine")
    ps = shape.particles({"coarse": 0.1 if dim == 3 else 0.08, "fine": 0.025 if dim == 3 else 0.02}, grading=1.3)
    assert ps.graded
    A = np.array([[2.0, 0.3, -0.2], [0.3, -1.0, 0.4], [-0.2, 0.4, 0.5]])[:dim, :dim]
    b = np.array([0.5, -1.0, 0.7])[:dim]
    field = lambda x: 1.0 + x @ b + 0.5 * np.einsum("ni,ij,nj->n", x, A, x)
    flux = lambda x, axis: -(b[axis] + x @ A[axis])                   # -k dT/dx_axis, k = 1
    boundary = {"xmin": sphbc.Dirichlet(lambda x: field(x)), "xmax": sphbc.Robin(h=3.0, T_inf=lambda x: field(x) -
                                                                                  flux(x, 0) / 3.0)}
    for tag, axis, sign in [(f"{c}{end}", a, s) for a, c in list(enumerate("xyz"))[1:dim]
                            for end, s in (("min", -1), ("max", 1))]:
        boundary[tag] = sphbc.Neumann(q=lambda x, a=axis, s=sign: s * flux(x, a))
    res = sphbc.solve_steady(sphbc.HeatProblem(ps, conductivity={"coarse": 1.0, "fine": 1.0}, boundary=boundary,
                                               source=-np.trace(A)))
    assert_allclose(res.T[0], field(ps.x), atol=1e-10)


def test_results_do_not_depend_on_the_unit_of_length():
    """The same strip in mm with the spacings in mm: the same particles (scaled) and the same temperatures."""
    metres = strip({"metal": 0.01, "foam": 0.05})
    shape = G.csg.Box([0.0, 0.0], [1e3, 500.0]).of("foam") | G.csg.Box([450.0, 0.0], [550.0, 500.0]).of("metal")
    millimetres = shape.particles({"metal": 10.0, "foam": 50.0})
    assert millimetres.n == metres.n
    assert_allclose(millimetres.x, 1e3 * metres.x, atol=1e-9)
    boundary = {"xmin": sphbc.Robin(h=5.0, T_inf=20.0), "xmax": sphbc.Dirichlet(0.0),
                "ymin": sphbc.Neumann(q=0.0), "ymax": sphbc.Neumann(q=0.0)}
    k = {"metal": 10.0, "foam": 0.5}
    T_m = sphbc.solve_steady(sphbc.HeatProblem(metres, conductivity=k, boundary=boundary, discretisation=VORONOI)).T[0]
    boundary["xmin"] = sphbc.Robin(h=5e-6, T_inf=20.0)                 # W/(mm2 K) with k in W/(mm K)
    k = {"metal": 10e-3, "foam": 0.5e-3}
    T_mm = sphbc.solve_steady(sphbc.HeatProblem(millimetres, conductivity=k, boundary=boundary,
                                                discretisation=VORONOI)).T[0]
    order = np.lexsort(metres.x.T[::-1]), np.lexsort(millimetres.x.T[::-1])
    assert_allclose(T_mm[order[1]], T_m[order[0]], rtol=1e-9)


def test_iso_10211_case_2_within_its_tolerances_with_at_most_30000_particles():
    """The standard's case 2 with 0.5 mm in the aluminium and the wood, 3 and 6 mm in the concrete and the insulation
    (grading 1.5): every temperature within 0.1 K and the heat flow within 0.1 W/m of the standard's values, heat
    in = heat out to 1e-10, with at most 30,000 particles (0.5 mm everywhere takes 98,233)."""
    from sphbc import standards, verify
    from sphbc.standards import iso10211_case2 as case
    ps, res, _ = verify.solve_section(standards.aluminium_profile, standards.GRADED, laplacian="voronoi")
    assert ps.n <= 30_000
    for name, point in case.points.items():
        assert abs(standards.temperature_at(ps, res.T[0], point) - case.T_ref[name]) <= case.tolerance["T_K"], name
    heat_in, heat_out = -float(res.heat_rate("inside")[0]), float(res.heat_rate("outside")[0])
    assert abs(heat_in - case.heat_flow_ref_W_per_m) <= case.tolerance["heat_flow_W_per_m"]
    assert abs(heat_in - heat_out) <= 1e-10 * heat_in


def test_the_laplacian_helper_takes_graded_sets():
    """sphbc.laplacian on a graded set (h_i = hdx times each particle's spacing): a quadratic's Laplacian exact at
    every particle; a Laplacian not fit for graded sets refused."""
    ps = G.csg.Box([0.0, 0.0], [1.0, 0.5]).particles(lambda p: 0.02 * (1 + 2 * p[:, 0]))
    field = 1.0 + ps.x[:, 0] ** 2 - 3.0 * ps.x[:, 1] ** 2 + ps.x[:, 0] * ps.x[:, 1]
    assert_allclose(sphbc.laplacian(ps, field), -4.0, atol=1e-8)
    with pytest.raises(ValueError, match="not fit for graded sets"):
        sphbc.laplacian(ps, field, kind="fatehi_manzari")


def test_graded_sets_refuse_what_they_cannot_do():
    ps = strip({"metal": 0.02, "foam": 0.05})
    with pytest.raises(ValueError, match="graded spacing.*'fatehi_manzari' is not fit for graded sets.*'consistent'"):
        sphbc.HeatProblem(ps, boundary=dict.fromkeys(ps.tag_names, sphbc.Dirichlet(0.0)),
                          discretisation=sphbc.Discretisation(laplacian="fatehi_manzari"))
    for material in ("metal", "foam"):                                # no two particles crowd each other
        x = ps.x[ps.material == material]
        assert cKDTree(x).query(x, k=2)[0][:, 1].min() > 0.3 * ps.dx


def test_relaxed_graded_sets():
    """relax=True on a graded plate with two holes (h = s (1 + x)): as many particles, each interior one at least
    h / 2 inside (of the circles' polygons), more even next to the walls, the volumes the area within 1 % (the
    cells end on the tangent lines of the circles: an excess of O(h^2), 0.7 % here), quadratics
    exact with consistent + lsq2, second order with it and with the conservative operator."""
    from manufactured import near_wall_spread
    holes = [([0.7, 0.5], 0.3), ([1.4, 0.5], 0.25)]
    shape = G.csg.Box([0.0, 0.0], [2.0, 1.0]) - G.csg.Disc(*holes[0], tag="hole") - G.csg.Disc(*holes[1], tag="hole")
    size = lambda p, s=0.04: s * (1 + p[:, 0])
    lattice, relaxed = (shape.particles(size, relax=relax) for relax in (False, True))
    assert relaxed.n == lattice.n and relaxed.graded and not np.allclose(relaxed.x, lattice.x)
    assert_allclose(relaxed.spacing, size(relaxed.x), rtol=1e-12)
    inner = relaxed.x[relaxed.interior]
    wall = np.min([np.minimum(inner, [2.0, 1.0] - inner).min(axis=1)]
                  + [np.linalg.norm(inner - centre, axis=1) - radius for centre, radius in holes], axis=0)
    assert (wall >= 0.49 * size(inner)).all()
    assert near_wall_spread(relaxed) < 0.8 * near_wall_spread(lattice)
    assert relaxed.volume.sum() == pytest.approx(2.0 - math.pi * (0.3 ** 2 + 0.25 ** 2), rel=1e-2)
    field = lambda x: 1.0 + x[:, 0] ** 2 - 0.5 * x[:, 1] ** 2 + 0.3 * x[:, 0] * x[:, 1]
    boundary = {tag: sphbc.Dirichlet(lambda x: field(x)) for tag in relaxed.tag_names}
    res = sphbc.solve_steady(sphbc.HeatProblem(relaxed, boundary=boundary, source=-1.0))
    assert_allclose(res.T[0], field(relaxed.x), atol=1e-10)
    sets = [shape.particles(lambda p, s=s: size(p, s), relax=True) for s in (0.08, 0.04, 0.02)]
    boundary = {tag: sphbc.Dirichlet(lambda x: exact(x)) for tag in relaxed.tag_names}
    for discretisation in (VORONOI, sphbc.Discretisation()):
        errors = [np.abs(sphbc.solve_steady(sphbc.HeatProblem(ps, boundary=boundary, source=lambda x: source(x),
                                                              discretisation=discretisation)).T[0]
                         - exact(ps.x)).max() for ps in sets]
        assert math.log2(errors[0] / errors[-1]) / 2 > 1.8, errors


CASE = """
[geometry]
type = "csg"
expression = "foam | metal"
dx = { foam = 0.05, metal = 0.01 }
grading = 1.3
[geometry.parts.foam]
type = "box"
lower = [0.0, 0.0]
upper = [1.0, 0.5]
material = "foam"
[geometry.parts.metal]
type = "polygon"
outer = [[0.45, 0.0], [0.55, 0.0], [0.55, 0.5], [0.45, 0.5]]
tag = [["ymin", "xmax", "ymax", "xmin"]]
material = "metal"
[material]
conductivity = { foam = 1.0, metal = 10.0 }
[boundary.xmin]
type = "dirichlet"
value = 1.0
[boundary.xmax]
type = "dirichlet"
value = 0.0
[boundary.ymin]
type = "neumann"
q = 0.0
[boundary.ymax]
type = "neumann"
q = 0.0
[numerics]
laplacian = "voronoi"
[time]
steady = true
"""


def test_case_files_take_a_graded_dx():
    """A table of materials or an expression of x and y as [geometry] dx of a csg shape, with its grading: the
    particles the Python API makes; a polygon part with a tag per edge."""
    from sphbc import case as casefile
    from sphbc.case.geometry import build_particles
    ps = casefile.Case(casefile.read(text=CASE)).particles
    assert_allclose(np.sort(ps.x, axis=0), np.sort(strip({"metal": 0.01, "foam": 0.05}).x, axis=0), atol=1e-12)
    text = CASE.replace("dx = { foam = 0.05, metal = 0.01 }", 'dx = "0.002 + 0.05 * abs(x - 0.5)"')
    expression = casefile.Case(casefile.read(text=text)).particles
    shape = G.csg.Box([0.0, 0.0], [1.0, 0.5]).of("foam") | G.csg.Box([0.45, 0.0], [0.55, 0.5]).of("metal")
    direct = shape.particles(lambda p: 0.002 + 0.05 * np.abs(p[:, 0] - 0.5), grading=1.3)
    assert expression.n == direct.n and expression.graded
    for old, new, match in [("grading = 1.3", "grading = 5.0", "grading"),
                            ("dx = { foam = 0.05, metal = 0.01 }", "dx = 0.05", "geometry.grading is the growth"),
                            ("metal = 0.01 }", "steel = 0.01 }", "one spacing for each material")]:
        with pytest.raises(casefile.CaseError, match=match):
            casefile.Case(casefile.read(text=CASE.replace(old, new)))
    with pytest.raises(casefile.CaseError, match="is for \\[geometry\\] type"):
        build_particles({"type": "box", "lower": [0.0, 0.0], "upper": [1.0, 1.0], "dx": {"a": 0.1}})


@pytest.mark.slow
def test_the_case_2_example_reports_the_standards_values(tmp_path):
    """examples/iso10211_case2.toml (graded, with quantities and a resolution study): the heat flow of its report
    within 0.1 W/m of the standard's at both resolutions."""
    import pathlib
    import re
    from sphbc import cli
    example = pathlib.Path(__file__).resolve().parents[1] / "examples" / "iso10211_case2.toml"
    assert cli.main(["run", str(example), "-o", str(tmp_path), "-q"]) == 0
    page = (tmp_path / "iso10211_case2_report.html").read_text(encoding="utf-8")
    study = page[page.index("Resolution study"):]
    flows = [float(v) for v in re.findall(r"<tr><td>[0-9.e-]+</td><td>\d+</td><td>([0-9.]+)", study)]
    assert len(flows) == 2 and all(abs(q - 9.5) <= 0.1 for q in flows)


@pytest.mark.slow                      # 10 s
def test_3d_graded_sets_are_exact_for_piecewise_linear_fields():
    """Two layers (k 1 | 10) of a 3D box at 0.02 in the thin one, 0.1 in the other, grading 1.3: T piecewise linear
    (the flux continuous) exact to round-off, the heat through the ends the closed form, the balance to round-off."""
    shape = G.csg.Box([0, 0, 0], [1.0, 0.5, 0.5]).of("a") | G.csg.Box([0.4, 0, 0], [0.5, 0.5, 0.5]).of("b")
    ps = shape.particles({"a": 0.1, "b": 0.02}, grading=1.3)
    assert ps.graded and ps.spacing.min() == 0.02 and ps.spacing.max() == pytest.approx(0.1)
    uniform = G.csg.Box([0, 0, 0], [1.0, 0.5, 0.5]).particles(0.02)
    assert ps.n < uniform.n / 2.5

    def field(x):
        return np.where(x[:, 0] < 0.4, x[:, 0], np.where(x[:, 0] <= 0.5, 0.4 + 0.1 * (x[:, 0] - 0.4),
                                                       0.41 + (x[:, 0] - 0.5)))

    boundary = {tag: sphbc.Neumann(q=0.0) for tag in ps.tag_names}
    boundary.update(xmin=sphbc.Dirichlet(lambda x: field(x)), xmax=sphbc.Dirichlet(lambda x: field(x)))
    res = sphbc.solve_steady(sphbc.HeatProblem(ps, conductivity={"a": 1.0, "b": 10.0}, boundary=boundary,
                                               discretisation=VORONOI))
    assert_allclose(res.T[0], field(ps.x), atol=1e-9)
    rates = res.heat_rates()
    assert_allclose([rates["xmin"][0], rates["xmax"][0]], [0.25, -0.25], rtol=1e-9)      # k dT/dx = 1 over 0.25
    assert abs(res.stats["heat_balance"]["imbalance"]) < 1e-12


@pytest.mark.slow
def test_3d_relaxed_graded_sets():
    """relax=True on a graded cube with a spherical hole: as many particles, the interior ones at least h / 2 inside
    (of the sphere's triangles), quadratics exact with consistent + lsq2."""
    shape = G.csg.Box([0, 0, 0], [1.0, 1.0, 1.0]) - G.csg.Sphere([0.5, 0.5, 0.5], 0.25)
    size = lambda p: 0.1 * (1 + p[:, 0])
    lattice, relaxed = (shape.particles(size, relax=relax) for relax in (False, True))
    assert relaxed.n == lattice.n and not np.allclose(relaxed.x, lattice.x)
    inner = relaxed.x[relaxed.interior]
    wall = np.minimum(np.minimum(inner, 1.0 - inner).min(axis=1), np.linalg.norm(inner - 0.5, axis=1) - 0.25)
    assert (wall >= 0.45 * size(inner)).all()
    field = lambda x: 1.0 + x[:, 0] ** 2 - 0.5 * x[:, 1] ** 2 + 0.3 * x[:, 0] * x[:, 2] - x[:, 2]
    boundary = {tag: sphbc.Dirichlet(lambda x: field(x)) for tag in relaxed.tag_names}
    res = sphbc.solve_steady(sphbc.HeatProblem(relaxed, boundary=boundary, source=-1.0))
    assert_allclose(res.T[0], field(relaxed.x), atol=1e-10)


@pytest.mark.slow
def test_3d_graded_sets_converge_at_second_order():
    """A cube at h = s (1 + x), s halved: observed order above 1.6 with Dirichlet, Neumann and Robin walls (1.68
    seen; the largest error on the edge of two Robin walls where the spacing is coarsest)."""
    errors = []
    for s in (0.1, 0.05):
        ps = G.csg.Box([0, 0, 0], [1.0, 1.0, 1.0]).particles(lambda p, s=s: s * (1 + p[:, 0]))
        g = lambda x: np.stack([2 * np.cos(2 * x[:, 0]) * np.cosh(x[:, 1]) + x[:, 2],
                                np.sin(2 * x[:, 0]) * np.sinh(x[:, 1]), x[:, 0]], axis=1)
        T = lambda x: np.sin(2 * x[:, 0]) * np.cosh(x[:, 1]) + x[:, 0] * x[:, 2]
        boundary = {"xmin": sphbc.Dirichlet(lambda x: T(x)), "ymin": sphbc.Neumann(q=lambda x: g(x)[:, 1]),
                    "zmin": sphbc.Neumann(q=lambda x: g(x)[:, 2])}
        for tag, axis in (("xmax", 0), ("ymax", 1), ("zmax", 2)):
            boundary[tag] = sphbc.Robin(h=2.0, T_inf=lambda x, a=axis: T(x) + g(x)[:, a] / 2.0)
        res = sphbc.solve_steady(sphbc.HeatProblem(ps, boundary=boundary, discretisation=VORONOI,
                                                   source=lambda x: 3.0 * np.sin(2 * x[:, 0]) * np.cosh(x[:, 1])))
        errors.append(np.abs(res.T[0] - T(ps.x)).max())
        assert abs(res.stats["heat_balance"]["imbalance_percent"]) < 1e-8
    assert math.log2(errors[0] / errors[1]) > 1.6, errors


def test_a_graded_set_with_a_curved_part():
    """A disc in a square at 0.01 | 0.04: the circle's polygon vertices are not corners, so the interface particles
    follow h; they pair up, the volumes sum to the area within 1e-3, and a linear field is met within 1e-3 (curved
    interfaces are not exact for linear fields with the control volumes, on uniform sets neither: 1.3e-4 at
    dx = 0.04, 6.7e-4 at 0.02)."""
    shape = G.csg.Box([0, 0], [1, 1]).of("a") | G.csg.Disc([0.4, 0.4], 0.1).of("b")
    ps = shape.particles({"a": 0.04, "b": 0.01})
    assert ps.interfaces == (("a", "b"),) and ps.graded
    assert ps.volume.sum() == pytest.approx(1.0, rel=1e-3)
    field = lambda x: 1.0 + 0.3 * x[:, 0] - 0.2 * x[:, 1]
    boundary = {tag: sphbc.Dirichlet(lambda x: field(x)) for tag in ps.tag_names}
    res = sphbc.solve_steady(sphbc.HeatProblem(ps, conductivity={"a": 1.0, "b": 1.0}, boundary=boundary,
                                               discretisation=VORONOI))
    assert_allclose(res.T[0], field(ps.x), atol=1e-3)


def test_a_graded_body_keeps_its_spacing_in_a_bodies_case(tmp_path):
    """[geometry] type = "bodies" with a graded csg body: the joined set keeps the body's local spacing (the
    kernel Laplacians then refuse it)."""
    from sphbc import case as casefile
    from sphbc.case.geometry import build_particles
    table = {"type": "bodies",
             "bodies": {"wall": {"type": "csg", "expression": "w", "dx": {"body": 0.05}, "grading": 1.3,
                                 "parts": {"w": {"type": "box", "lower": [0.0, 0.0], "upper": [1.0, 0.5]}}},
                        "plate": {"type": "box", "lower": [1.0, 0.0], "upper": [1.5, 0.5], "dx": 0.05}}}
    table["bodies"]["wall"]["dx"] = "0.05 + 0.05 * x"
    ps = build_particles(table)
    assert ps.graded and ps.spacing.max() == pytest.approx(0.1, rel=0.05)
    with pytest.raises(casefile.CaseError, match="report.resolutions|graded"):
        casefile.geometry.resampled(table["bodies"]["wall"], 0.02)


def test_the_report_of_a_graded_section_masks_no_more_than_holes():
    """The report's triangulation of a graded set masks the triangles that bridge the metal between the two pieces of
    foam, and no others (their edges are judged against their own particles' spacing, not the finest)."""
    from sphbc.report import _triangulations
    ps = strip({"metal": 0.01, "foam": 0.05})
    for index, tri in _triangulations(ps):
        centre = ps.x[index][tri.triangles].mean(axis=1)
        across = (centre[:, 0] > 0.45) & (centre[:, 0] < 0.55) & (ps.material[index[0]] == "foam")
        assert np.array_equal(tri.mask, across)
