"""Runs of the distributed tests: ``python tests/mpi_runs.py NAME OUT.npz`` under mpiexec (or alone, serial).

Rank 0 writes the gathered temperatures to OUT.npz; tests/test_distributed.py compares them with the serial
run of the same problem (:func:`problem` and :func:`run`, imported there).
"""
import sys

import numpy as np

import sphbc

RTOL = 1e-13       # PETSc's relative residual in these tests: the answers agree to 1e-8 with the serial LU


def disc(linear_solver):
    """2D disc (curved boundary), disordered, Robin with a position-dependent h, lsq2."""
    ps = sphbc.geometry.disc([0.1, -0.2], 1.0, 0.08).perturbed(0.2, seed=4)
    return sphbc.HeatProblem(ps, initial=lambda x: 1.0 + x[:, 0] * x[:, 1], closure="lsq2",
                             boundary={t: sphbc.Robin(h=lambda x, t: 2.0 + x[:, 0], T_inf=0.3) for t in ps.tag_names},
                             linear_solver=linear_solver)


def cube(linear_solver):
    """3D box, disordered, Robin on two faces and insulated elsewhere, esmaili (the default closure)."""
    ps = sphbc.geometry.box([0.0] * 3, [1.0, 0.8, 0.6], 0.1).perturbed(0.2, seed=2)
    boundary = {t: sphbc.Neumann(q=0.0) for t in ps.tag_names}
    boundary.update({t: sphbc.Robin(h=3.0, T_inf=0.0) for t in ps.tag_names[:2]})
    return sphbc.HeatProblem(ps, initial=lambda x: 1.0 + x[:, 0], boundary=boundary, linear_solver=linear_solver)


def ball(linear_solver):
    """3D ball (curved), Robin, lsq2, a source."""
    ps = sphbc.geometry.ball([0.0] * 3, 0.5, 0.1)
    return sphbc.HeatProblem(ps, initial=0.5, source=lambda x: 1.0 + x[:, 2], closure="lsq2",
                             boundary={t: sphbc.Robin(h=1.0, T_inf=0.2) for t in ps.tag_names},
                             linear_solver=linear_solver)


def wall(linear_solver):
    """2D wall of two materials (an interface with contact resistance across the cut), Robin outside."""
    a = sphbc.geometry.box([0.0, 0.0], [1.0, 1.0], 0.05, material="copper")
    b = sphbc.geometry.box([1.0, 0.0], [1.5, 1.0], 0.05, material="steel")
    ps = sphbc.geometry.bodies(a, b)
    return sphbc.HeatProblem(ps, conductivity={"copper": 5.0, "steel": 1.0}, initial=lambda x: 1.0 + x[:, 1],
                             closure="lsq2", interfaces={("copper", "steel"): sphbc.ContactResistance(0.05)},
                             boundary={t: sphbc.Robin(h=2.0, T_inf=0.0) for t in ps.tag_names},
                             linear_solver=linear_solver)


def junction(linear_solver):
    """2D, three materials meeting at a point, disordered, control volumes (laplacian="voronoi"): Dirichlet below,
    Robin above, insulated sides."""
    a = sphbc.geometry.box([0.0, 0.0], [1.0, 0.5], 0.05, material="a")
    b = sphbc.geometry.box([0.0, 0.5], [0.5, 1.0], 0.05, material="b")
    c = sphbc.geometry.box([0.5, 0.5], [1.0, 1.0], 0.05, material="c")
    ps = sphbc.geometry.bodies(a, b, c).perturbed(0.2, seed=2)
    boundary = {t: sphbc.Neumann(q=0.0) for t in ps.tag_names}
    boundary.update(ymin=sphbc.Dirichlet(1.0), ymax=sphbc.Robin(h=2.0, T_inf=lambda x: x[:, 0]))
    return sphbc.HeatProblem(ps, conductivity={"a": 1.0, "b": 10.0, "c": 3.0}, initial=0.5, boundary=boundary,
                             laplacian="voronoi", linear_solver=linear_solver)


def block(linear_solver):
    """3D box, disordered, control volumes: Robin on two faces, insulated elsewhere, a source."""
    ps = sphbc.geometry.box([0.0] * 3, [1.0, 0.8, 0.6], 0.1).perturbed(0.2, seed=2)
    boundary = {t: sphbc.Neumann(q=0.0) for t in ps.tag_names}
    boundary.update({t: sphbc.Robin(h=3.0, T_inf=0.0) for t in ps.tag_names[:2]})
    return sphbc.HeatProblem(ps, initial=1.0, source=lambda x: 1.0 + x[:, 2], boundary=boundary,
                             laplacian="voronoi", linear_solver=linear_solver)


PROBLEMS = {"disc": disc, "cube": cube, "ball": ball, "wall": wall, "junction": junction, "block": block}
RUNS = {  # name -> (problem, how it is solved)
    "disc_bdf2": ("disc", dict(t_end=0.05, integrator="bdf2", dt=0.005, output_times=[0.01, 0.05])),
    "disc_adaptive": ("disc", dict(t_end=0.05, integrator="bdf2", rtol=1e-3)),
    "disc_rk2": ("disc", dict(t_end=0.02, integrator="rk2")),
    "cube_crank_nicolson": ("cube", dict(t_end=0.05, integrator="crank_nicolson", dt=0.01)),
    "ball_bdf2": ("ball", dict(t_end=0.04, integrator="bdf2", dt=0.01)),
    "ball_steady": ("ball", None),
    "wall_bdf2": ("wall", dict(t_end=0.05, integrator="bdf2", dt=0.01)),
    "junction_bdf2": ("junction", dict(t_end=0.05, integrator="bdf2", dt=0.01)),
    "junction_rk2": ("junction", dict(t_end=0.01, integrator="rk2")),
    "block_steady": ("block", None),
}


def run(name, linear_solver):
    """The Result of run ``name`` (on a run of several ranks, this rank's)."""
    problem_name, options = RUNS[name]
    problem = PROBLEMS[problem_name](linear_solver)
    return sphbc.solve_steady(problem) if options is None else sphbc.solve(problem, **options)


if __name__ == "__main__":
    name, out = sys.argv[1:3]
    result = run(name, sphbc.get("linear_solver", "petsc", rtol=RTOL)).gather()
    if result is not None:
        np.savez(out, T=result.T, times=result.times, steps=result.stats.get("steps", 0),
                 n_ranks=result.stats["n_ranks"])
