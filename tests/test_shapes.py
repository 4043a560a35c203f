"""Any geometry: polygons with holes, CSG, surface meshes (STL, .msh) and point clouds as particle sets.

"Exact" for the quadratic manufactured solutions means within 1e-10 of the field's range: round-off grown
by the condition of lsq2's local fits, which it accepts up to 1e5 (the augmented system's 1e10).
"""
import math
import pathlib

import numpy as np
import pytest
from numpy.testing import assert_allclose

import sphbc
from sphbc import geometry as G

from manufactured import near_wall_spread, steady_error

shapely = pytest.importorskip("shapely")
trimesh = pytest.importorskip("trimesh")
meshio = pytest.importorskip("meshio")

HEAT_SINK = pathlib.Path(__file__).resolve().parents[1] / "examples" / "data" / "heat_sink.stl"
OUTER = [[0, 0], [2, 0], [2, 1], [0, 1]]
HOLES = [[[0.5, 0.3], [0.8, 0.3], [0.8, 0.6], [0.5, 0.6]], [[1.2, 0.5], [1.6, 0.2], [1.5, 0.7]]]
EDGE_TAGS = [[f"o{k}" for k in range(4)], [f"a{k}" for k in range(4)], [f"b{k}" for k in range(3)]]
L_SHAPE = [[0, 0], [1, 0], [1, 0.4], [0.4, 0.4], [0.4, 1], [0, 1]]


def by_normal(centroids, normals):
    """One tag per planar face of an axis-aligned part: its axis, side and position (e.g. "y+60")."""
    axis = np.argmax(np.abs(normals), axis=1)
    rows = np.arange(len(axis))
    side = np.where(normals[rows, axis] > 0, "+", "-")
    return np.array([f"{'xyz'[a]}{s}{round(c * 1e4)}" for a, s, c in zip(axis, side, centroids[rows, axis])],
                    dtype=object)


def unit_scaled(ps, length):
    """The set with lengths divided by ``length`` (the manufactured fields are of order 1 on the unit)."""
    return sphbc.ParticleSet(ps.x / length, ps.volume / length**ps.dim, ps.is_boundary, dx=ps.dx / length,
                             faces=(ps.face_particle, ps.face_tag, ps.face_normal))


def stl(mesh, tmp_path, name):
    path = tmp_path / f"{name}.stl"
    mesh.export(path)
    return path


# --- areas, volumes and normals ----------------------------------------------------------------------------------

def shapes_2d():
    yield "polygon with two holes", G.polygon(OUTER, 0.05, holes=HOLES), 2 - 0.09 - 0.5 * abs(
        (1.6 - 1.2) * (0.7 - 0.5) - (1.5 - 1.2) * (0.2 - 0.5))
    yield "L-shape", G.polygon(L_SHAPE, 0.025), 1 - 0.36
    yield "box minus disc", (G.Box([0, 0], [2, 1]) - G.Disc([1, 0.5], 0.3, tag="hole")).particles(0.05), \
        2 - math.pi * 0.09
    yield "box minus a disc through an edge", (G.Box([0, 0], [2, 1]) - G.Disc([1, 0], 0.3)).particles(0.05), \
        2 - math.pi * 0.09 / 2


@pytest.mark.parametrize("name,ps,area", list(shapes_2d()), ids=lambda v: v if isinstance(v, str) else "")
def test_areas_within_one_percent(name, ps, area):
    assert abs(ps.volume.sum() / area - 1) < 0.01
    assert all(ps.tag[i] for i in ps.boundary)


def test_volumes_within_two_percent(tmp_path):
    sphere = trimesh.creation.icosphere(4)
    cases = [(G.from_mesh(HEAT_SINK, 0.001), 9.28e-6),
             (G.from_mesh(stl(sphere, tmp_path, "sphere"), 2 / 20), sphere.volume),
             ((G.Box([0, 0, 0], [1, 1, 1]) - G.Cylinder([0.5, 0.5, -1], [0.5, 0.5, 2], 0.2)).particles(0.05),
              1 - math.pi * 0.04),
             ((G.Box([0, 0, 0], [1, 1, 1]) | G.Sphere([1, 0.5, 0.5], 0.3)).particles(0.05),
              1 + 2 / 3 * math.pi * 0.027)]
    for ps, volume in cases:
        assert abs(ps.volume.sum() / volume - 1) < 0.02, ps


def test_analytic_normals_are_exact():
    ps = (G.Box([0, 0], [2, 1]) - G.Disc([1, 0.5], 0.3, tag="hole")).particles(0.05)
    rows = ps.face_tag == "hole"
    rel = ps.x[ps.face_particle[rows]] - [1, 0.5]
    r = np.linalg.norm(rel, axis=1)
    assert_allclose(r, 0.3, rtol=1e-12)
    assert_allclose(ps.face_normal[rows], -rel / r[:, None], atol=1e-12)          # radial, out of the domain
    ps = (G.Box([0, 0, 0], [1, 1, 1]) - G.Cylinder([0.5, 0.5, -1], [0.5, 0.5, 2], 0.2, tag="bore")).particles(0.1)
    rows = ps.face_tag == "bore"
    rel = (ps.x[ps.face_particle[rows]] - [0.5, 0.5, 0])[:, :2]
    r = np.linalg.norm(rel, axis=1)
    assert_allclose(r, 0.2, rtol=1e-12)
    assert_allclose(ps.face_normal[rows][:, :2], -rel / r[:, None], atol=1e-12)
    assert_allclose(ps.face_normal[rows][:, 2], 0, atol=1e-12)
    ps = (G.Box([0, 0, 0], [1, 1, 1]) | G.Sphere([1, 0.5, 0.5], 0.3)).particles(0.1)
    rows = ps.face_tag == "sphere"
    rel = ps.x[ps.face_particle[rows]] - [1, 0.5, 0.5]
    assert_allclose(np.linalg.norm(rel, axis=1), 0.3, rtol=1e-12)
    assert_allclose(ps.face_normal[rows], rel / 0.3, atol=1e-12)


def test_mesh_normals_are_the_face_normals(tmp_path):
    sphere = trimesh.creation.icosphere(3)
    ps = G.from_mesh(stl(sphere, tmp_path, "sphere"), 0.1)
    b = ps.boundary
    _, distance, triangle = trimesh.proximity.closest_point(sphere, ps.x[b])
    assert distance.max() < 1e-6                                    # on the surface (float32 STL)
    assert_allclose(ps.normal[b], sphere.face_normals[triangle], atol=1e-6)
    sink = G.from_mesh(HEAT_SINK, 0.001, tags=by_normal)
    for tag in sink.tag_names:                                      # planar faces: one normal each
        normals = sink.face_normal[sink.face_tag == tag]
        axis = "xyz".index(tag[0])
        assert_allclose(normals, np.broadcast_to(np.eye(3)[axis] * (1 if tag[1] == "+" else -1), normals.shape),
                        atol=1e-6)


def test_corners_and_sharp_edges_belong_to_every_face():
    ps = G.polygon(L_SHAPE, 0.1, tags=[[f"e{k}" for k in range(6)]])
    for k, vertex in enumerate(L_SHAPE):
        i = int(np.argmin(np.linalg.norm(ps.x - vertex, axis=1)))
        assert set(ps.faces_of(i)[0]) == {f"e{k - 1 if k else 5}", f"e{k}"}
    sink = G.from_mesh(HEAT_SINK, 0.001, tags=by_normal)
    corner = int(np.argmin(np.linalg.norm(sink.x - [0.004, 0.02, 0.02], axis=1)))
    tags, normals = sink.faces_of(corner)
    assert len(tags) == 3
    assert_allclose(np.abs(normals[np.argsort(np.argmax(np.abs(normals), axis=1))]), np.eye(3), atol=1e-6)
    edge = np.flatnonzero((np.abs(sink.x[:, 0]) < 1e-9) & (np.abs(sink.x[:, 2]) < 1e-9)
                          & (sink.x[:, 1] > 0.001) & (sink.x[:, 1] < 0.019))
    assert len(edge) and all(len(sink.faces_of(i)[0]) == 2 for i in edge)


# --- manufactured solutions --------------------------------------------------------------------------------------

def test_quadratic_is_exact_on_a_polygon_with_two_holes():
    ps = G.polygon(OUTER, 0.05, holes=HOLES, tags=EDGE_TAGS)
    assert steady_error(ps, dirichlet=("o0", "a1", "b2")) < 1e-10


def test_quadratic_is_exact_on_an_l_shape_and_on_csg():
    ps = G.polygon(L_SHAPE, 0.025, tags=[[f"e{k}" for k in range(6)]])
    assert steady_error(ps, dirichlet=("e0", "e3")) < 1e-10
    ps = (G.Box([0, 0], [2, 1]) - G.Disc([1, 0.5], 0.3, tag="hole")).particles(0.05)
    assert steady_error(ps, dirichlet=("xmin",)) < 1e-10
    ps = (G.Box([0, 0, 0], [1, 1, 1]) - G.Cylinder([0.5, 0.5, -1], [0.5, 0.5, 2], 0.2, tag="bore")).particles(0.1)
    assert steady_error(ps, dirichlet=("xmin",), linear_solver="direct") < 1e-10


def test_quadratic_is_exact_on_the_heat_sink_and_an_stl_sphere(tmp_path):
    sink = unit_scaled(G.from_mesh(HEAT_SINK, 0.001, tags=by_normal), 0.04)
    assert steady_error(sink, dirichlet=("y-0",), linear_solver="direct") < 1e-10
    sphere = G.from_mesh(stl(trimesh.creation.icosphere(3), tmp_path, "sphere"), 0.1)
    assert steady_error(sphere, linear_solver="direct") < 1e-10


def test_lsq2_is_exact_for_quadratics_with_robin_everywhere_on_disordered_boxes():
    """The constrained fit is solved through QR factors; by normal equations this case lost 5 digits (4.7e-9)."""
    ps = G.box([0, 0, 0], [1, 1, 1], 0.05).perturbed(0.2)
    assert steady_error(ps, linear_solver="direct") < 1e-10


def order(errors, ratio=2.0):
    return math.log(errors[0] / errors[1]) / math.log(ratio)


def test_smooth_solution_converges_at_second_order_on_the_polygon_with_holes():
    errors = [steady_error(G.polygon(OUTER, dx, holes=HOLES, tags=EDGE_TAGS), "smooth", dirichlet=("o0", "a1", "b2"))
              for dx in (0.05, 0.025)]
    assert order(errors) >= 1.8, errors


@pytest.mark.slow
def test_smooth_solution_converges_at_second_order_on_the_heat_sink():
    errors = [steady_error(unit_scaled(G.from_mesh(HEAT_SINK, dx, tags=by_normal), 0.04), "smooth", dirichlet=("y-0",))
              for dx in (0.001, 0.0005)]
    assert order(errors) >= 1.8, errors


def test_robin_cube_from_an_stl_matches_the_box(tmp_path):
    cube = stl(trimesh.creation.box(bounds=[[0, 0, 0], [1, 1, 1]]), tmp_path, "cube")
    assert len(trimesh.load(cube).faces) == 12
    errors = []
    for ps in (G.from_mesh(cube, 0.1), G.box([0, 0, 0], [1, 1, 1], 0.1)):
        pb = sphbc.HeatProblem(ps, initial=1.0, closure="lsq2",
                               boundary={t: sphbc.Robin(h=2.0, T_inf=0.0) for t in ps.tag_names})
        T = sphbc.solve(pb, 0.05, integrator="bdf2", dt=0.0025).T[-1]
        errors.append(np.abs(T - sphbc.analytic.box_robin(ps.x, 0.05, [0] * 3, [1] * 3, h=2.0)).max())
    assert errors[0] / errors[1] < 1.5 and errors[1] / errors[0] < 1.5, errors


# --- layout: no slivers, relaxation, invariance ------------------------------------------------------------------

def test_no_interior_particle_crowds_the_boundary():
    region = shapely.Polygon(OUTER, HOLES)
    ps = G.polygon(OUTER, 0.05, holes=HOLES)
    gap = shapely.distance(region.boundary, shapely.points(ps.x[ps.interior]))
    assert gap.min() >= 0.5 * ps.dx * (1 - 1e-9)
    sink = G.from_mesh(HEAT_SINK, 0.001)
    mesh = trimesh.load(HEAT_SINK)
    depth = trimesh.proximity.signed_distance(mesh, sink.x[sink.interior])
    assert depth.min() >= 0.5 * sink.dx * (1 - 1e-4)                # inside (> 0) and half a spacing deep


def test_relaxation_makes_the_layout_more_uniform():
    shape = G.Box([0, 0], [2, 1]) - G.Disc([0.7, 0.5], 0.3) - G.Disc([1.4, 0.5], 0.25)
    plain_set, relaxed = shape.particles(0.05), shape.particles(0.05, relax=True)
    assert near_wall_spread(relaxed) < 0.9 * near_wall_spread(plain_set)
    assert_allclose(relaxed.volume.sum(), plain_set.volume.sum(), rtol=2e-3)
    assert steady_error(relaxed) < 1e-10                         # still exact for quadratics


@pytest.mark.parametrize("length", [1e-3, 1e4])
def test_layouts_do_not_depend_on_the_unit_of_length(length, tmp_path):
    ps = G.polygon(OUTER, 0.05, holes=HOLES)
    scaled = G.polygon(np.multiply(OUTER, length), 0.05 * length, holes=[np.multiply(h, length) for h in HOLES])
    assert scaled.n == ps.n
    assert_allclose(scaled.x / length, ps.x, atol=1e-12)
    assert_allclose(scaled.volume / length**2, ps.volume, rtol=1e-9)
    box = trimesh.creation.box(bounds=[[0, 0, 0], [1, 0.6, 0.4]])
    small = G.from_mesh(box, 0.1)
    big = G.from_mesh(box.copy().apply_scale(length), 0.1 * length)
    assert big.n == small.n
    assert_allclose(big.x / length, small.x, atol=1e-12)


# --- meshes: .msh physical groups, 2D line meshes, bad input -----------------------------------------------------

def msh_box(tmp_path, groups=("bottom", "rest")):
    box = trimesh.creation.box(bounds=[[0, 0, 0], [1, 1, 1]])
    bottom = box.face_normals[:, 2] < -0.5
    mesh = meshio.Mesh(box.vertices, [("triangle", box.faces)],
                       cell_data={"gmsh:physical": [np.where(bottom, 1, 2)]},
                       field_data={groups[0]: np.array([1, 2]), groups[1]: np.array([2, 2])})
    path = tmp_path / "box.msh"
    meshio.write(path, mesh, file_format="gmsh22", binary=False)
    return path


def test_msh_physical_groups_become_tags(tmp_path):
    ps = G.from_mesh(msh_box(tmp_path), 0.1, tags={"bottom": "cold", "rest": "hot"})
    assert ps.tag_names == ("cold", "hot")
    cold = ps.face_particle[ps.face_tag == "cold"]
    assert len(cold) == 121
    assert_allclose(ps.x[cold, 2], 0, atol=1e-12)


def line_mesh():
    """A unit square with a square hole as Gmsh lines, physical groups "wall" and "pipe"."""
    square = [[0, 0], [1, 0], [1, 1], [0, 1]]
    hole = [[0.4, 0.4], [0.6, 0.4], [0.6, 0.6], [0.4, 0.6]]
    points = np.array(square + hole, float)
    lines = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4]])
    mesh = meshio.Mesh(np.column_stack([points, np.zeros(8)]), [("line", lines)],
                       cell_data={"gmsh:physical": [np.array([1] * 4 + [2] * 4)]},
                       field_data={"wall": np.array([1, 1]), "pipe": np.array([2, 1])})
    return mesh


def test_a_2d_line_mesh_becomes_a_polygon(tmp_path):
    ps = G.from_mesh(line_mesh(), 0.05, tags={"wall": "wall", "pipe": "pipe"})
    assert ps.dim == 2 and ps.tag_names == ("pipe", "wall")
    assert_allclose(ps.volume.sum(), 1 - 0.04, rtol=1e-2)


@pytest.mark.parametrize("make,match", [
    (lambda: G.polygon([[0, 0], [1, 1], [1, 0], [0, 1]], 0.1), "not a simple ring"),
    (lambda: G.polygon(OUTER, 0.1, holes=[[[3, 3], [4, 3], [4, 4]]]), "hole0 is not inside"),
    (lambda: G.polygon(OUTER, 0.1, holes=[HOLES[0], [[0.6, 0.4], [0.9, 0.4], [0.9, 0.7]]]), "overlap"),
    (lambda: G.polygon([[0, 0], [1, 0], [1, 0.02], [0, 0.02]], 0.1), "thinnest feature near"),
    (lambda: G.polygon(OUTER, 0.1, tags=["a", "b"]), "one entry per ring"),
    (lambda: G.polygon(OUTER, 0.1, tags=[["a", "b"]]), "4 non-empty strings"),
])
def test_bad_polygons_are_refused(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_bad_meshes_are_refused(tmp_path):
    box = trimesh.creation.box()
    open_box = trimesh.Trimesh(box.vertices, box.faces[:-1], process=False)
    with pytest.raises(ValueError, match="not closed"):
        G.from_mesh(open_box, 0.1)
    projective_plane = [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5], [0, 5, 1], [1, 2, 4], [2, 3, 5], [3, 4, 1],
                        [4, 5, 2], [5, 1, 3]]              # closed, each edge in two triangles, and one-sided
    with pytest.raises(ValueError, match="one-sided"):
        G.from_mesh(trimesh.Trimesh(np.random.default_rng(0).random((6, 3)), projective_plane, process=False), 0.1)
    with pytest.raises(ValueError, match=r"physical groups \['top'\], which the mesh lacks"):
        G.from_mesh(msh_box(tmp_path), 0.1, tags={"top": "hot"})
    with pytest.raises(ValueError, match="triangles get no tag"):
        G.from_mesh(msh_box(tmp_path), 0.1, tags={"bottom": "cold"})
    with pytest.raises(ValueError, match=r"dx = 0.1 m is larger than the thinnest feature near .* come within "
                                         r"0.03 m of each other there; use dx <= [0-9.e-]+ m \(sphbc's lengths"):
        G.from_mesh(trimesh.creation.box(bounds=[[0, 0, 0], [1, 1, 0.03]]), 0.1)
    with pytest.raises(ValueError, match="does not exist"):
        G.from_mesh(tmp_path / "missing.stl", 0.1)


@pytest.mark.parametrize("name", ["box", "box with a ball's cavity", "two boxes"])
def test_meshes_wound_any_way_give_the_same_particles(name):
    """A CAD kernel winds each surface by its own parametrisation: the same closed mesh with 40 % of its triangles
    turned, with its first shell turned inside out, and with all of them, gives the same particles as the mesh wound
    outward (a cavity's shell faces into it)."""
    box = trimesh.creation.box(extents=[1, 1, 1])
    cavity = trimesh.creation.icosphere(subdivisions=2, radius=0.25)
    cavity.invert()
    mesh = {"box": box, "box with a ball's cavity": trimesh.util.concatenate([box, cavity]),
            "two boxes": trimesh.util.concatenate([box, box.copy().apply_translation([1.5, 0, 0])])}[name]
    reference = G.from_mesh(mesh, 0.1)
    turned = np.random.default_rng(1).random(len(mesh.faces)) < 0.4
    first = np.arange(len(mesh.faces)) < len(box.faces)             # the first shell turned inside out
    for turn in (turned, first, np.ones(len(mesh.faces), bool)):
        faces = np.where(turn[:, None], mesh.faces[:, ::-1], mesh.faces)
        ps = G.from_mesh(trimesh.Trimesh(mesh.vertices, faces, process=False), 0.1)
        assert_allclose(ps.x, reference.x, atol=1e-12)
        assert_allclose(ps.face_normal, reference.face_normal, atol=1e-12)
    assert reference.volume.sum() == pytest.approx(mesh.volume, rel=0.05)


def test_shells_three_deep_are_wound_by_their_nesting_and_touching_ones_are_refused():
    """A box with a ball's cavity holding a smaller ball (three shells: out, into the cavity, out), its
    triangles turned at random, is wound as it should be, and so is a tetrahedron whose apex touches a box (its
    apex lies on the box); two boxes that overlap are refused (a shell is neither inside nor outside the other)."""
    from sphbc.geometry.mesh import checked
    cavity, ball = trimesh.creation.icosphere(2, radius=0.35), trimesh.creation.icosphere(2, radius=0.2)
    cavity.invert()
    nested = trimesh.util.concatenate([trimesh.creation.box(extents=[1, 1, 1]), cavity, ball])
    turned = np.random.default_rng(2).random(len(nested.faces)) < 0.5
    got = checked(trimesh.Trimesh(nested.vertices, np.where(turned[:, None], nested.faces[:, ::-1], nested.faces),
                                  process=False))
    assert_allclose(got.face_normals, nested.face_normals, atol=1e-12)
    overlapping = trimesh.util.concatenate([trimesh.creation.box(), trimesh.creation.box().apply_translation(
        [0.5, 0.5, 0.5])])
    tetrahedron = trimesh.Trimesh([[0, 0, 0.5], [0.1, 0, 1], [0, 0.1, 1], [-0.1, -0.1, 1]],
                                  [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    touching = trimesh.util.concatenate([trimesh.creation.box(), tetrahedron])
    got = checked(trimesh.Trimesh(touching.vertices, touching.faces[::-1, ::-1], process=False))
    assert got.volume == pytest.approx(1 + tetrahedron.volume) and tetrahedron.volume > 0
    with pytest.raises(ValueError, match="closed surfaces touch or cross each other"):
        checked(overlapping)


# --- point clouds ------------------------------------------------------------------------------------------------

CLOUDS = [("box", lambda: G.box([0, 0], [1, 1], 0.025)), ("disc", lambda: G.disc([0, 0], 1.0, 0.05)),
          ("ball", lambda: G.ball([0, 0, 0], 1.0, 0.1)), ("cube", lambda: G.box([0, 0, 0], [1, 1, 1], 0.05))]


@pytest.mark.parametrize("eps", [0.0, 0.2])
@pytest.mark.parametrize("name,make", CLOUDS, ids=[c[0] for c in CLOUDS])
def test_from_points_recovers_the_boundary_and_its_normals(name, make, eps):
    truth = make()
    truth = truth.perturbed(eps, seed=1) if eps else truth
    found = G.from_points(truth.x)
    assert np.mean(found.is_boundary == truth.is_boundary) >= 0.99
    both = np.flatnonzero(found.is_boundary & truth.is_boundary)
    corner_free = [i for i in both if len(truth.faces_of(i)[0]) == 1
                   and (name not in ("box", "cube") or np.all(np.minimum(truth.x[i], 1 - truth.x[i])[
                       np.abs(truth.normal[i]) < 0.5] > 2 * truth.dx))]
    cosine = np.einsum("nd,nd->n", found.normal[corner_free], truth.normal[corner_free])
    assert np.degrees(np.arccos(np.clip(cosine, -1, 1))).max() < 5


def test_from_points_tags_and_volumes():
    truth = G.disc([0, 0], 1.0, 0.05)
    found = G.from_points(truth.x, tags=lambda x, n: np.where(x[:, 0] > 0, "east", "west"))
    assert found.tag_names == ("east", "west")
    assert abs(found.volume.sum() / math.pi - 1) < 0.01
    with pytest.raises(ValueError, match="one tag per boundary particle"):
        G.from_points(truth.x, tags=lambda x, n: ["a"])


# --- case files --------------------------------------------------------------------------------------------------

def build(geometry, base=pathlib.Path(".")):
    from sphbc import case
    return case.build_particles(geometry, base)


def test_case_file_shapes(tmp_path):
    from sphbc import case
    ps = build({"type": "polygon", "outer": OUTER, "holes": HOLES, "dx": 0.05, "tags": ["wall", "a", "b"]})
    assert ps.tag_names == ("a", "b", "wall") and ps.n == G.polygon(OUTER, 0.05, holes=HOLES).n
    ps = build({"type": "csg", "dx": 0.05, "expression": "plate - (hole1 | hole2)",
                "parts": {"plate": {"type": "box", "lower": [0, 0], "upper": [2, 1], "tag": "edge"},
                          "hole1": {"type": "disc", "center": [0.6, 0.5], "radius": 0.2, "tag": "pipe"},
                          "hole2": {"type": "disc", "center": [1.4, 0.5], "radius": 0.25, "tag": "pipe"}}})
    assert ps.tag_names == ("edge", "pipe")
    assert abs(ps.volume.sum() / (2 - math.pi * (0.04 + 0.0625)) - 1) < 0.01
    ps = build({"type": "mesh", "path": HEAT_SINK.name, "dx": 0.001,
                "tag_where": {"base": "y < 1e-6", "fins": "y >= 1e-6"}}, HEAT_SINK.parent)
    assert ps.tag_names == ("base", "fins")
    assert_allclose(ps.x[ps.face_particle[ps.face_tag == "base"], 1], 0, atol=1e-9)
    meshio.write(tmp_path / "plate.msh", line_mesh(), file_format="gmsh22", binary=False)
    ps = build({"type": "mesh", "path": "plate.msh", "dx": 0.05, "tags": {"wall": "wall", "pipe": "pipe"}}, tmp_path)
    assert ps.dim == 2 and ps.tag_names == ("pipe", "wall")
    cloud = G.disc([0, 0], 1, 0.05)
    np.savez(tmp_path / "cloud.npz", x=cloud.x)
    ps = build({"type": "points", "path": "cloud.npz"}, tmp_path)
    assert np.array_equal(ps.is_boundary, cloud.is_boundary)
    with pytest.raises(case.CaseError, match="the part 'hole3', which is not in"):
        build({"type": "csg", "dx": 0.1, "expression": "plate - hole3",
               "parts": {"plate": {"type": "box", "lower": [0, 0], "upper": [1, 1]},
                         "hole1": {"type": "disc", "center": [0.5, 0.5], "radius": 0.2}}})
    with pytest.raises(case.CaseError, match="part names, |, &, - and parentheses only"):
        build({"type": "csg", "dx": 0.1, "expression": "plate * 2",
               "parts": {"plate": {"type": "box", "lower": [0, 0], "upper": [1, 1]}}})
    with pytest.raises(case.CaseError, match=r"geometry.parts.plate.type 'bx' is unknown; did you mean 'box'"):
        build({"type": "csg", "dx": 0.1, "expression": "plate", "parts": {"plate": {"type": "bx"}}})
    with pytest.raises(case.CaseError, match="hole0 is not inside"):
        build({"type": "polygon", "outer": OUTER, "holes": [[[3, 3], [4, 3], [4, 4]]], "dx": 0.1})
    with pytest.raises(case.CaseError, match="not both"):
        build({"type": "mesh", "path": HEAT_SINK.name, "dx": 0.001, "tags": {"a": "b"}, "tag_where": {"a": "1"}},
              HEAT_SINK.parent)
    with pytest.raises(case.CaseError, match="triangles get no tag"):
        build({"type": "mesh", "path": HEAT_SINK.name, "dx": 0.001, "tag_where": {"base": "y < 1e-6"}},
              HEAT_SINK.parent)


def test_plate_with_holes_case_runs(tmp_path):
    from sphbc import cli
    example = pathlib.Path(__file__).resolve().parents[1] / "examples" / "plate_with_holes.toml"
    assert cli.main(["run", str(example), "-o", str(tmp_path), "-q"]) == 0
    data = np.load(tmp_path / "plate_with_holes.npz")
    T = data["T"][-1]
    assert T.min() >= 20 - 1e-9 and T.max() <= 80 + 1e-9          # the maximum principle
    assert (tmp_path / "plate_with_holes.pvd").is_file()


@pytest.mark.parametrize("make", [lambda: G.ball([0, 0, 0], 1.0, 0.1).perturbed(0.3, seed=2),
                                  lambda: G.annulus([0, 0], 0.5, 1.0, 0.05).perturbed(0.3, seed=2)])
def test_from_points_prefilter_skips_interior_particles_only(make, monkeypatch):
    """Particles reached far enough in every direction of a covering set skip the hull: the same boundary."""
    from sphbc.geometry import points
    x = make().x
    fast = G.from_points(x)
    monkeypatch.setattr(points, "_surely_interior", lambda x, i, j, dx: np.zeros(len(x), bool))
    assert np.array_equal(G.from_points(x).is_boundary, fast.is_boundary)


def test_a_mesh_part_in_csg_and_flush_faces():
    block = trimesh.creation.box(bounds=[[0, 0, 0], [1, 0.6, 0.5]])
    bore = G.Cylinder([0.5, 0.3, -1], [0.5, 0.3, 2], 0.15, tag="bore")
    shape = G.Mesh(block, tag="block") - bore | G.Box([0.8, 0, 0], [1.2, 0.6, 0.5], tag="block")
    ps = shape.particles(0.05)
    assert ps.tag_names == ("block", "bore")
    assert abs(ps.volume.sum() / (0.36 - math.pi * 0.15**2 * 0.5) - 1) < 0.02
    assert steady_error(ps, dirichlet=("block",), linear_solver="direct") < 1e-10
    flush = G.Mesh(block, tag="block") | G.Box([0.8, 0, 0], [1.2, 0.6, 0.5], tag="ext")
    with pytest.raises(ValueError, match="'block' and 'ext' have flush faces"):
        flush.particles(0.05)


def random_polygons(count, seed=5):
    """Random star-shaped polygons (3 to 8 vertices, corners down to about 25 degrees) with a random dx."""
    rng = np.random.default_rng(seed)
    while count:
        k = rng.integers(3, 9)
        angle, radius = np.sort(rng.uniform(0, 2 * np.pi, k)), rng.uniform(0.6, 1.0, k)
        outer = np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=1) * rng.uniform(0.5, 3)
        region = shapely.Polygon(outer)
        if region.is_valid and region.area > 0.1 * np.ptp(outer, axis=0).prod():
            count -= 1
            yield outer, region, math.sqrt(region.area) / rng.uniform(15, 40)


def test_random_polygons():
    """On every polygon that dx resolves: boundary particles on the edges, interior ones about half a spacing
    inside (the distance is estimated from boundary samples dx/8 apart: >= 0.49 dx), area within 1 %, and
    quadratics exact (acute corners need lsq2's widest supports); the others are refused as too thin."""
    made = 0
    for outer, region, dx in random_polygons(30):
        try:
            ps = G.Polygon(outer, tag=[[f"e{i}" for i in range(len(outer))]]).particles(dx)
        except ValueError as exc:
            assert "thinnest feature" in str(exc)
            continue
        made += 1
        assert shapely.distance(region.boundary, shapely.points(ps.x[ps.boundary])).max() < 1e-9
        assert shapely.distance(region.boundary, shapely.points(ps.x[ps.interior])).min() >= 0.49 * dx
        assert abs(ps.volume.sum() / region.area - 1) < 0.01
        assert steady_error(ps, dirichlet=("e0",)) < 1e-10
    assert made >= 20
