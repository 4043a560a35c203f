import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

import sphbc


def cases():
    yield "line", sphbc.geometry.line(0.0, 2.0, 0.1), 2.0
    yield "box2d", sphbc.geometry.box([0, -1], [1, 1], 0.05), 2.0
    yield "box3d", sphbc.geometry.box([0, 0, 0], [1, 2, 1], 0.1), 2.0
    yield "disc", sphbc.geometry.disc([0.5, -1.0], 1.5, 0.05), math.pi * 1.5**2
    yield "annulus", sphbc.geometry.annulus([0, 0], 0.5, 1.0, 0.05), math.pi * 0.75
    yield "ball", sphbc.geometry.ball([0, 0, 0], 1.0, 0.1), 4 / 3 * math.pi


CASES = list(cases())


@pytest.mark.parametrize("name,ps,measure", CASES, ids=[c[0] for c in CASES])
def test_volumes_tile_the_domain(name, ps, measure):
    assert_allclose(ps.volume.sum(), measure, rtol=1e-12)


@pytest.mark.parametrize("name,ps,measure", CASES, ids=[c[0] for c in CASES])
def test_unit_normals_and_tags(name, ps, measure):
    nb = ps.normal[ps.is_boundary]
    assert_allclose(np.linalg.norm(nb, axis=1), 1, atol=1e-14)
    assert all(ps.tag[i] for i in ps.boundary) and not any(ps.tag[i] for i in ps.interior)


def test_box_faces_corners_and_tags():
    ps = sphbc.geometry.box([0, 0], [1, 2], 0.1)
    assert ps.tag_names == ("xmax", "xmin", "ymax", "ymin")
    corner = int(np.flatnonzero(np.all(ps.x == [0, 0], axis=1))[0])
    tags, normals = ps.faces_of(corner)
    assert set(tags) == {"xmin", "ymin"} and ps.tag[corner] in ("xmin+ymin", "ymin+xmin")
    assert_allclose(ps.normal[corner], [-1 / math.sqrt(2), -1 / math.sqrt(2)])
    assert_allclose(ps.volume[corner], 0.01 / 4)
    on_face = ps.x[:, 0] == 1.0
    assert np.all(ps.is_boundary[on_face]) and np.all(ps.normal[on_face & (ps.x[:, 1] > 0) & (ps.x[:, 1] < 2)] == [1, 0])
    ps3 = sphbc.geometry.box([0, 0, 0], [1, 1, 1], 0.25)
    c = int(np.flatnonzero(np.all(ps3.x == [1, 1, 1], axis=1))[0])
    assert len(ps3.faces_of(c)[0]) == 3
    assert_allclose(ps3.volume[c], 0.25**3 / 8)


@pytest.mark.parametrize("make,center,radius,tag", [
    (lambda: sphbc.geometry.disc([0.5, -1.0], 1.5, 0.05), [0.5, -1.0], 1.5, "outer"),
    (lambda: sphbc.geometry.ball([0, 0, 0], 1.0, 0.1), [0, 0, 0], 1.0, "outer"),
])
def test_curved_boundaries(make, center, radius, tag):
    ps = make()
    rel = ps.x - center
    r = np.linalg.norm(rel, axis=1)
    b = ps.is_boundary
    assert_allclose(r[b], radius, rtol=1e-13)                       # boundary particles on the boundary
    assert_allclose(ps.normal[b], rel[b] / r[b, None], atol=1e-13)  # exact outward normals
    assert (radius - r[~b]).min() > 0.5 * ps.dx * 0.99               # no interior particle crowds the wall
    idx, nbr = sphbc.find_neighbours(ps.x[b], 1.6 * ps.dx)
    nearest = np.array([np.min(np.linalg.norm(ps.x[b][nbr[idx[i]:idx[i + 1]]] - ps.x[b][i], axis=1))
                        for i in range(b.sum())])
    assert 0.7 * ps.dx < nearest.min() and nearest.max() < 1.3 * ps.dx  # evenly spaced, close to dx
    assert ps.tag_names == (tag,)


def test_annulus_normals_point_out_of_the_domain():
    ps = sphbc.geometry.annulus([1, 1], 0.5, 1.0, 0.05)
    rel = ps.x - 1
    inner = np.array([t == "inner" for t in ps.tag])
    assert np.all(np.einsum("nd,nd->n", ps.normal[inner], rel[inner]) < 0)
    assert np.all(np.einsum("nd,nd->n", ps.normal[~inner & ps.is_boundary], rel[~inner & ps.is_boundary]) > 0)


def test_perturbed_moves_interior_only():
    ps = sphbc.geometry.box([0, 0], [1, 1], 0.1)
    p2 = ps.perturbed(eps=0.2, seed=3)
    move = np.abs(p2.x - ps.x)
    assert np.all(move[ps.is_boundary] == 0) and 0.15 * ps.dx < move.max() <= 0.2 * ps.dx
    assert np.array_equal(p2.x, ps.perturbed(eps=0.2, seed=3).x)
    with pytest.raises(ValueError, match="eps"):
        ps.perturbed(eps=0.7)


def test_particle_set_from_user_arrays():
    x = np.array([[0.0], [0.5], [1.0]])
    ps = sphbc.ParticleSet(x, [0.25, 0.5, 0.25], boundary=[True, False, True], normals=[[-2.0], [0], [3.0]],
                           tags=["left", "", "right"], dx=0.5)
    assert_allclose(ps.normal[[0, 2], 0], [-1, 1])
    assert ps.tag_names == ("left", "right")


@pytest.mark.parametrize("kwargs,match", [
    (dict(positions=np.zeros((0, 2)), volumes=1.0), "empty"),
    (dict(positions=[[0.0], [np.inf]], volumes=1.0), "non-finite"),
    (dict(positions=[[0.0], [1.0]], volumes=[1.0, -1.0]), "volumes"),
    (dict(positions=[[0.0], [0.0]], volumes=1.0), "coincide"),
    (dict(positions=[[0.0], [1.0]], volumes=1.0, boundary=[True, False]), "normals"),
    (dict(positions=[[0.0], [1.0]], volumes=1.0, boundary=[True, False], normals=[[0.0], [0.0]],
          tags=["a", ""]), "normal"),
    (dict(positions=[[0.0], [1.0]], volumes=1.0, boundary=[True, False], normals=[[1.0], [0.0]],
          tags=["", ""]), "no tag"),
    (dict(positions=[[0.0], [1.0]], volumes=1.0, dx=-1), "dx"),
])
def test_bad_particle_sets(kwargs, match):
    with pytest.raises(ValueError, match=match):
        sphbc.ParticleSet(**kwargs)


@pytest.mark.parametrize("call,match", [
    (lambda: sphbc.geometry.line(0, 1, 0.7), "fewer than 2 cells"),
    (lambda: sphbc.geometry.line(0, 1, -0.1), "dx"),
    (lambda: sphbc.geometry.box([0, 0], [1], 0.1), "equal length"),
    (lambda: sphbc.geometry.disc([0, 0, 0], 1, 0.1), "2D"),
    (lambda: sphbc.geometry.annulus([0, 0], 1.0, 0.5, 0.1), "r_inner < r_outer"),
    (lambda: sphbc.geometry.ball([0, 0], 1, 0.1), "3D"),
])
def test_bad_geometry(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_user_face_table_as_the_readme_documents_it():
    """``faces=(particle, tag, normal)``: a corner on two faces keeps each face's normal (a disordered box
    rebuilt from its own table, and the README's one-corner example)."""
    box = sphbc.geometry.box([0, 0], [1, 1], 0.1).perturbed(0.2, seed=2)
    ps = sphbc.ParticleSet(box.x, box.volume, boundary=box.is_boundary, dx=box.dx,
                           faces=(box.face_particle, box.face_tag, box.face_normal))
    corner = int(np.flatnonzero((box.x == 0).all(axis=1))[0])
    tags, normals = ps.faces_of(corner)
    assert sorted(tags) == ["xmin", "ymin"] and {tuple(n) for n in normals} == {(-1.0, 0.0), (0.0, -1.0)}
    assert ps.tag[corner] in ("xmin+ymin", "ymin+xmin")
    np.testing.assert_allclose(ps.normal[corner], [-2 ** -0.5, -2 ** -0.5])
    single = sphbc.ParticleSet([[0.0, 0.0], [0.1, 0.1]], 0.01, boundary=[True, False], dx=0.1,
                               faces=([0, 0], ["xmin", "ymin"], [[-1, 0], [0, -1]]))
    assert single.tag_names == ("xmin", "ymin")
