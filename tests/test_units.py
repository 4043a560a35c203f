"""Every computed temperature is independent of the unit of length (x -> L x, t -> L^2 t, h -> h / L) and of
the order of the particles."""
import warnings

import numpy as np
import pytest
from numpy.testing import assert_allclose

import sphbc

SCALES = (1e-3, 1e5)
SIZES = {1: 20, 2: 10, 3: 6}


FOURTH_ORDER = {"consistent4", "lsq4"}
CONTROL_VOLUMES = [k for k in sphbc.available("laplacian") if sphbc.get("laplacian", k).control_volumes]
SECOND_ORDER_LAPLACIANS = [k for k in sphbc.available("laplacian") if k not in FOURTH_ORDER | set(CONTROL_VOLUMES)]
SECOND_ORDER_CLOSURES = [c for c in sphbc.available("closure") if c not in FOURTH_ORDER]
COMBINATIONS = ([(k, c) for k in SECOND_ORDER_LAPLACIANS for c in SECOND_ORDER_CLOSURES]
                + [("consistent4", "lsq4"), ("consistent4", "lsq2"), ("consistent", "lsq4")]
                + [(k, None) for k in CONTROL_VOLUMES])                     # they take no closure


def robin_box(dim, L, n, laplacian="consistent", closure="lsq2", eps=0.2):
    """Unit box (or slab) scaled by L, 20 % disorder, Robin at Bi = 1 on every face; the fourth-order
    plug-ins with their support (hdx = 1.75)."""
    dx = L / n
    ps = sphbc.geometry.line(0.0, L, dx) if dim == 1 else sphbc.geometry.box([0.0] * dim, [L] * dim, dx)
    ps = ps.perturbed(eps, seed=3)
    boundary = {tag: sphbc.Robin(h=1.0 / L, T_inf=0.25) for tag in ps.tag_names}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")        # brookshaw warns about walls; not the point here
        return sphbc.HeatProblem(ps, initial=lambda x: 1.0 + 0.5 * np.cos(np.pi * x[:, 0] / L),
                                 boundary=boundary, laplacian=laplacian, closure=closure,
                                 hdx=1.75 if FOURTH_ORDER & {laplacian, closure} else 1.2)


def temperatures(dim, L, laplacian, closure, n=None, integrator="backward_euler"):
    pb = robin_box(dim, L, n or SIZES[dim], laplacian, closure)
    t_end = 0.02 * L**2
    return sphbc.solve(pb, t_end, integrator=integrator, dt=t_end / 4, output_times=[0.5 * t_end, t_end]).T


@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("laplacian,closure", COMBINATIONS)
def test_temperatures_do_not_depend_on_the_unit_of_length(dim, laplacian, closure):
    reference = temperatures(dim, 1.0, laplacian, closure)
    for L in SCALES:
        assert_allclose(temperatures(dim, L, laplacian, closure), reference, rtol=1e-8, atol=0,
                        err_msg=f"L = {L}")


@pytest.mark.parametrize("dim,n,L", [(2, 20, 1e5), (3, 8, 1e4)])
def test_lsq2_at_large_lengths(dim, n, L):
    """The review's cases: 2D n = 20 at L = 1e5 was 11x less accurate, 3D n = 8 at L = 1e4 refused to run."""
    assert_allclose(temperatures(dim, L, "consistent", "lsq2", n, "exponential"),
                    temperatures(dim, 1.0, "consistent", "lsq2", n, "exponential"), rtol=1e-9, atol=0)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("laplacian,closure,order", [("consistent", "lsq2", 2), ("brookshaw", "esmaili", 2),
                                                     ("fatehi_manzari", "mls1d", 2), ("consistent", "ghost", 2),
                                                     ("consistent", "esmaili_corrected", 2), (None, None, 4)])
def test_temperatures_do_not_depend_on_the_order_of_the_particles(dim, laplacian, closure, order):
    """A shuffled copy of a disordered box (face table permuted with it) gives the same temperatures; only the
    summation order changes, amplified to about 1e-9 by the conditioning of the least-squares closures."""
    ps = sphbc.geometry.box([0.0] * dim, [1.0] * dim, 1 / 10 if dim == 2 else 1 / 6).perturbed(0.2, seed=1)
    perm = np.random.default_rng(0).permutation(ps.n)
    shuffled = sphbc.ParticleSet(ps.x[perm], ps.volume[perm], boundary=ps.is_boundary[perm], dx=ps.dx,
                                 faces=(np.argsort(perm)[ps.face_particle], ps.face_tag, ps.face_normal))
    runs = []
    for particles in (ps, shuffled):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")        # brookshaw warns about walls
            pb = sphbc.HeatProblem(particles, initial=lambda x: 1 + x[:, 0], laplacian=laplacian, closure=closure,
                                   order=order, boundary={t: sphbc.Robin(h=2.0, T_inf=0.1) for t in ps.tag_names})
        runs.append(sphbc.solve(pb, 0.05, dt=0.01).T[-1])
    assert_allclose(runs[1], runs[0][perm], rtol=1e-8, atol=0)
