"""Face areas of bodies of several materials, the tags of coincident CSG edges, units of length and the
particle-count guard of the geometry builders."""
import itertools
import math
import time

import numpy as np
import pytest

from sphbc import geometry as G

shapely = pytest.importorskip("shapely")
trimesh = pytest.importorskip("trimesh")
meshio = pytest.importorskip("meshio")

AXES = "xyz"


def tag_sums(ps, material=None):
    """Total face area of every tag (of the rows of one material's particles if given)."""
    rows = np.ones(len(ps.face_tag), bool) if material is None else ps.material[ps.face_particle] == material
    return {t: float(ps.face_area[rows & (ps.face_tag == t)].sum()) for t in set(ps.face_tag[rows])}


def exposed(boxes):
    """Closed form for axis-aligned boxes (lower, upper, material) that touch face to face: per tag, the area
    of the faces minus the parts pressed against an opposite face of another box (those are the interface,
    counted once per side)."""
    sums = {}
    for (lo, up, m), a, side in itertools.product(boxes, range(len(boxes[0][0])), (0, 1)):
        plane = (lo, up)[side][a]
        face = [(lo[b], up[b]) for b in range(len(lo)) if b != a]
        pressed = 0.0
        for lo2, up2, m2 in boxes:
            if m2 != m and (lo2, up2)[1 - side][a] == plane:
                other = [(lo2[b], up2[b]) for b in range(len(lo)) if b != a]
                pressed += math.prod(max(0.0, min(f[1], o[1]) - max(f[0], o[0])) for f, o in zip(face, other))
        whole = math.prod(f[1] - f[0] for f in face)
        tag = AXES[a] + ("min", "max")[side]
        sums[tag] = sums.get(tag, 0.0) + whole - pressed
        sums["a|b"] = sums.get("a|b", 0.0) + pressed
    return sums


BODIES = {
    "T (the issue's case)": ([([0, 0], [2, 1], "a"), ([0, 1], [1, 2], "b")], 0.1),
    "a box centred on a longer one": ([([0, 0], [2, 1], "a"), ([0.5, 1], [1.5, 2], "b")], 0.1),
    "two layers": ([([0, 0], [0.4, 0.5], "a"), ([0.4, 0], [1, 0.5], "b")], 0.05),
    "3D: crossing edges": ([([0, 0, 0], [2, 1, 1], "a"), ([0, 0, 1], [1, 2, 2], "b")], 0.1),
    "3D: a block inside a top face": ([([0, 0, 0], [2, 1, 1], "a"), ([0.5, 0.3, 1], [1.5, 0.8, 2], "b")], 0.1),
    "3D: flush on one side": ([([0, 0, 0], [2, 1, 1], "a"), ([0, 0, 1], [1, 1, 2], "b")], 0.1),
}


@pytest.mark.parametrize("boxes,dx", BODIES.values(), ids=BODIES.keys())
def test_bodies_keep_the_area_of_every_tag(boxes, dx):
    """Every tag's face areas sum to the closed form, and each side's interface rows to the contact's area."""
    ps = G.bodies(*[G.box(lo, up, dx, material=m) for lo, up, m in boxes])
    sums, expected = tag_sums(ps), exposed(boxes)
    assert set(sums) == set(expected)
    for tag, value in expected.items():
        assert sums[tag] == pytest.approx(value, rel=1e-12), tag
    for m in ("a", "b"):
        assert tag_sums(ps, m)["a|b"] == pytest.approx(expected["a|b"] / 2, rel=1e-12)


def test_csg_bodies_keep_the_area_of_every_tag():
    boxes = BODIES["T (the issue's case)"][0]
    ps = (G.Box(*boxes[0][:2]).of("a") | G.Box(*boxes[1][:2]).of("b")).particles(0.1)
    sums = tag_sums(ps)
    for tag, value in exposed(boxes).items():
        assert sums[tag] == pytest.approx(value, rel=1e-12), tag


def test_bodies_that_touch_at_a_corner_only_are_refused():
    with pytest.raises(ValueError, match=r"coincide at \[1.0, 1.0\] but their bodies share no face"):
        G.bodies(G.box([0, 0], [1, 1], 0.1, material="a"), G.box([1, 1], [2, 2], 0.1, material="b"))


# --- tags where the edges of CSG parts coincide ------------------------------------------------------------------

def lengths(shape, dx=0.1):
    return {t: round(v, 9) for t, v in tag_sums(shape.particles(dx)).items()}


def test_coincident_edges_take_the_tag_of_the_part_named_last():
    """A = [0, 2] x [0, 1], B = [0, 1] x [0, 2]: the union's edges on x = 0, y in [0, 1] and on y = 0, x in
    [0, 1] lie on both; the part named last gives them its tag, so the lengths follow from the outline."""
    a, b = G.Box([0, 0], [2, 1], tag="A"), G.Box([0, 0], [1, 2], tag="B")
    assert lengths(a | b) == {"A": 3.0, "B": 5.0}
    assert lengths(b | a) == {"A": 5.0, "B": 3.0}
    assert lengths(a & G.Box([1, 0], [3, 1], tag="B")) == {"A": 1.0, "B": 3.0}     # bottom and top: B's
    # in a difference an edge bounding a part from its inside wins over an edge of the part taken away
    assert lengths(a - G.Box([0, 1], [1, 2], tag="B")) == {"A": 6.0}


def test_coincident_slanted_edges_are_not_a_floating_point_tie():
    """The same outlines turned by 0.3 rad (the distances to the coincident edges differ by round-off) and
    given in either orientation: per-edge tags of polygon parts follow the same rule."""
    turn = np.array([[math.cos(0.3), -math.sin(0.3)], [math.sin(0.3), math.cos(0.3)]])
    a = np.array([[0, 0], [2, 0], [2, 1], [0, 1]]) @ turn.T          # edges: bottom, right, top, left
    b = np.array([[0, 0], [1, 0], [1, 2], [0, 2]]) @ turn.T
    tags_a, tags_b = [["a_bottom", "a_right", "a_top", "a_left"]], [["b_bottom", "b_right", "b_top", "b_left"]]
    expected = {"a_bottom": 1.0, "a_right": 1.0, "a_top": 1.0, "b_bottom": 1.0, "b_right": 1.0, "b_top": 1.0,
                "b_left": 2.0}
    assert lengths(G.Polygon(a, tag=tags_a) | G.Polygon(b, tag=tags_b)) == expected
    clockwise = [[tags_a[0][k] for k in (2, 1, 0, 3)]]             # a[::-1]: edges top, right, bottom, left
    assert lengths(G.Polygon(a[::-1], tag=clockwise) | G.Polygon(b, tag=tags_b)) == expected


def test_polygon_parts_take_per_edge_tags():
    outer = [[0, 0], [2, 0], [2, 1], [0, 1]]
    shape = G.Polygon(outer, tag=[["bottom", "right", "top", "left"]]) - G.Disc([1, 0.5], 0.2, tag="pipe")
    sums = lengths(shape, 0.05)
    assert {k: sums[k] for k in ("bottom", "right", "top", "left")} == {"bottom": 2.0, "right": 1.0, "top": 2.0,
                                                                        "left": 1.0}
    assert sums["pipe"] == pytest.approx(2 * math.pi * 0.2, rel=1e-3)


# --- units of length and the particle-count guard ----------------------------------------------------------------

def test_a_mesh_in_millimetres_becomes_metres(tmp_path):
    path = tmp_path / "plate_mm.stl"
    trimesh.creation.box(bounds=[[0, 0, 0], [60, 40, 5]]).export(path)
    ps = G.from_mesh(path, 1e-3, unit="mm")
    assert ps.volume.sum() == pytest.approx(60e-3 * 40e-3 * 5e-3, rel=1e-9)
    np.testing.assert_allclose([ps.x.min(axis=0), ps.x.max(axis=0)], [[0, 0, 0], [0.06, 0.04, 0.005]], atol=1e-15)
    assert ps.n == 61 * 41 * 6                       # the lattice of geometry.box at 1 mm
    part = G.Mesh(path, tag="plate", unit="mm") - G.Cylinder([0.03, 0.02, -1], [0.03, 0.02, 1], 0.01, tag="bore")
    assert part.particles(2.5e-3).volume.sum() == pytest.approx(1.2e-5 - math.pi * 1e-4 * 5e-3, rel=0.03)
    square = meshio.Mesh(np.array([[0, 0, 0], [30, 0, 0], [30, 20, 0], [0, 20, 0]], float),
                         [("line", np.array([[0, 1], [1, 2], [2, 3], [3, 0]]))])
    assert G.from_mesh(square, 1e-3, unit="mm").volume.sum() == pytest.approx(6e-4, rel=1e-9)
    assert G.metres_per("in") == 0.0254
    with pytest.raises(ValueError, match="unit='furlong' is not a unit of length.*mm"):
        G.from_mesh(path, 1e-3, unit="furlong")


GUARDED = [
    ("box", lambda: G.box([0, 0, 0], [60, 40, 5], 1e-3), 60 * 40 * 5 / 1e-9),
    ("disc", lambda: G.disc([0, 0], 60.0, 1e-3), math.pi * 3600 / 1e-6),
    ("ball", lambda: G.ball([0, 0, 0], 6.0, 1e-3), 4 / 3 * math.pi * 216 / 1e-9),
    ("polygon", lambda: G.polygon([[0, 0], [600, 0], [600, 400], [0, 400]], 1e-3), 600 * 400 / 1e-6),
    ("csg", lambda: (G.Box([0, 0, 0], [60, 40, 5]) - G.Sphere([0, 0, 0], 1.0)).particles(1e-3),
     (12000 - 4 / 3 * math.pi / 8) / 1e-9),
    ("mesh read in metres", lambda: G.from_mesh(trimesh.creation.box(bounds=[[0, 0, 0], [60, 40, 5]]), 1e-3),
     12000 / 1e-9),
]


@pytest.mark.parametrize("make,estimate", [g[1:] for g in GUARDED], ids=[g[0] for g in GUARDED])
def test_too_many_particles_are_refused_before_they_are_made(make, estimate):
    start = time.perf_counter()
    with pytest.raises(ValueError, match=r"would make about (\S+) particles at dx=0.001, more than 2e\+07") as error:
        make()
    assert time.perf_counter() - start < 5.0
    assert float(error.value.args[0].split("about ")[1].split()[0]) == pytest.approx(estimate, rel=5e-3)
    assert 'use dx >= ' in str(error.value) and 'unit="mm"' in str(error.value)


# --- positions in the messages about particles -------------------------------------------------------------------

def test_messages_about_particles_give_their_positions():
    cloud = G.box([0, 0], [1, 1], 0.1).x
    with pytest.raises(ValueError, match=r"particles 5 and 121 of x coincide at \[0.0, 0.5\]"):
        G.from_points(np.concatenate([cloud, cloud[5:6]]))
    box = trimesh.creation.box()
    with pytest.raises(ValueError, match=r"3 edges belong to one triangle only \(one at \["):
        G.from_mesh(trimesh.Trimesh(box.vertices, box.faces[:-1], process=False), 0.1)
