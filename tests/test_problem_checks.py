"""Checks made when a problem is made: boundary normals must point outwards."""
import numpy as np
import pytest

import sphbc


def flipped(ps, tag):
    """``ps`` with the normals of the faces of ``tag`` pointing inwards."""
    particle, tags, normal, area = ps.faces
    normal = np.where((tags == tag)[:, None], -normal, normal)
    return sphbc.ParticleSet(ps.x, ps.volume, ps.is_boundary, dx=ps.dx, faces=(particle, tags, normal, area),
                             material=ps.material, interface_pairs=ps.interface_pairs)


@pytest.mark.parametrize("ps, tag", [(sphbc.geometry.line(0.0, 1.0, 0.05), "xmax"),
                                     (sphbc.geometry.box([0, 0], [1, 1], 0.1).perturbed(0.2, seed=1), "ymin"),
                                     (sphbc.geometry.disc([0, 0], 1.0, 0.1), "outer")])
def test_a_normal_pointing_inwards_is_refused_with_its_position(ps, tag):
    """The xmax slab with its normal flipped gave T(1) = 4.7e14 with no error."""
    bad = flipped(ps, tag)
    boundary = {t: sphbc.Robin(h=1.0, T_inf=0.0) for t in ps.tag_names}
    sphbc.HeatProblem(ps, boundary=boundary)                      # the outward normals pass
    first = int(bad.face_particle[np.flatnonzero(bad.face_tag == tag)[0]])
    with pytest.raises(ValueError, match=rf"near boundary particle {first} at \[.*outer side of its face '{tag}'.*"
                                         rf"flip it"):
        sphbc.HeatProblem(bad, boundary=boundary)


def test_a_wall_too_thin_for_dx_is_refused_with_its_position():
    """A frame whose walls hold no interior particle of their own: the interior particles a wall particle would
    take lie around the corner, on the outer side of its face (such sets gave operators with growing modes)."""
    shape = sphbc.geometry.Box([0, 0], [2, 1]) - sphbc.geometry.Box([0.22, 0.22], [1.78, 0.78])
    with pytest.raises(ValueError, match=r"too thin there for dx = 0.11"):
        sphbc.HeatProblem(shape.particles(0.11), boundary={"xmin": sphbc.Dirichlet(1.0), "xmax": sphbc.Dirichlet(0.0),
                                                           "ymin": sphbc.Neumann(0.0), "ymax": sphbc.Neumann(0.0)})
