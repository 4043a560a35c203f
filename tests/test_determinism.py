"""Runs are deterministic: the same 3D case twice, with 1 or 2 threads, or restarted, gives bit-identical fields.

The caller's numpy random stream is set differently before every run: a run must depend on it not at all (pyamg's
hierarchy estimates spectral radii from a random start; sphbc fixes that start).
"""
import numpy as np
import pytest

import sphbc
from sphbc import cli

BOX_CASE = """
name = "cube"
initial = 1.0
[geometry]
type = "box"
lower = [0.0, 0.0, 0.0]
upper = [1.0, 1.0, 1.0]
dx = 0.125
perturb = 0.2
seed = 3
[material]
conductivity = 1.0
density = 1.0
heat_capacity = 1.0
[numerics]
closure = "lsq2"
integrator = "bdf2"
linear_solver = "amg"
dt = 0.01
[time]
t_end = 0.06
n_outputs = 3
""" + "".join(f'[boundary.{tag}]\ntype = "robin"\nh = 2.0\nT_inf = 0.0\n'
              for tag in ("xmin", "xmax", "ymin", "ymax", "zmin", "zmax"))


def shapes():
    return {"box": sphbc.geometry.box([0, 0, 0], [1, 1, 1], 0.125).perturbed(0.2, seed=3),
            "ball": sphbc.geometry.ball([0, 0, 0], 0.5, 0.1).perturbed(0.2, seed=3)}


@pytest.mark.parametrize("linear_solver", ["amg", "auto"])
@pytest.mark.parametrize("shape", ["box", "ball"])
def test_3d_robin_bdf2_twice_and_with_one_or_two_threads_is_bit_identical(shape, linear_solver):
    ps = shapes()[shape]
    if linear_solver == "auto":          # above the 3D crossover, where auto takes amg
        ps = sphbc.geometry.box([0, 0, 0], [1, 1, 1], 1 / 16).perturbed(0.2, seed=3)
        assert sphbc.get("linear_solver", "auto", dim=3).choice(int((~ps.is_boundary).sum())).name == "amg"
    fields = []
    for seed, threads in enumerate((1, 1, 2, 2)):
        pb = sphbc.HeatProblem(ps, initial=1.0, boundary={t: sphbc.Robin(h=2.0, T_inf=0.0) for t in ps.tag_names},
                               closure="lsq2", linear_solver=linear_solver, n_threads=threads)
        np.random.seed(seed)
        fields.append(sphbc.solve(pb, 0.04, integrator="bdf2", dt=0.01).T)
    assert all(np.array_equal(fields[0], f) for f in fields[1:])
    assert 0 < fields[0][-1].min() < fields[0][-1].max() < 1          # it cooled: a real run was compared


def test_an_amg_solve_leaves_the_callers_random_stream_alone():
    ps = shapes()["box"]
    pb = sphbc.HeatProblem(ps, initial=1.0, boundary={t: sphbc.Robin(h=2.0, T_inf=0.0) for t in ps.tag_names},
                           linear_solver="amg")
    np.random.seed(7)
    sphbc.solve(pb, 0.02, integrator="bdf2", dt=0.01)
    drawn = np.random.rand(3)
    np.random.seed(7)
    assert np.array_equal(drawn, np.random.rand(3))


def test_3d_case_through_the_command_twice_with_threads_and_restarted_is_bit_identical(tmp_path):
    path = tmp_path / "cube.toml"
    path.write_text(BOX_CASE)
    runs = {"one": ["--threads", "1"], "two": ["--threads", "2"], "again": ["--threads", "2"]}
    for seed, (name, extra) in enumerate(runs.items()):
        np.random.seed(seed)
        assert cli.main(["run", str(path), "-o", str(tmp_path / name), "-q"] + extra) == 0
    part = tmp_path / "part"
    assert cli.main(["run", str(path), "-o", str(part), "-q", "--stop-after-steps", "3"]) == 0
    np.random.seed(len(runs))
    assert cli.main(["run", str(path), "-o", str(part), "-q", "--restart", str(part / "cube.checkpoint.npz")]) == 0
    first = np.load(tmp_path / "one" / "cube.npz")
    assert first["T"].shape[0] == 4 and first["T"].min() < 1
    for name in ("two", "again", "part"):
        other = np.load(tmp_path / name / "cube.npz")
        assert np.array_equal(first["T"], other["T"]) and np.array_equal(first["times"], other["times"]), name
