"""Distributed runs: the same answer on 1, 2 and 3 ranks as the serial run, outputs, restarts and bad input.

The runs on several ranks start ``mpiexec`` (oversubscribed on 2 cores) on tests/mpi_runs.py or ``sphbc run``;
the serial reference runs here with the sparse LU. The partition, halo and subset pieces are tested serially.
"""
import importlib.util
import os
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

import sphbc
from sphbc import communicator, distributed

HERE = pathlib.Path(__file__).parent
sys.path.insert(0, str(HERE))
import mpi_runs  # noqa: E402

HAVE_MPI = all(importlib.util.find_spec(m) for m in ("mpi4py", "petsc4py")) and shutil.which("mpiexec")
needs_mpi = pytest.mark.skipif(not HAVE_MPI, reason="needs the extra 'mpi' (mpi4py, petsc4py) and mpiexec")
pytestmark = pytest.mark.xdist_group("mpi")      # the runs on several ranks share one test worker, in turn
ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
           OMPI_MCA_rmaps_base_oversubscribe="1")


def mpiexec(ranks, *command, cwd, timeout=300):
    """Run ``command`` on ``ranks`` ranks in the folder ``cwd`` (not the source tree, whose sphbc has no compiled
    core); the finished process (a hang fails the test by its timeout)."""
    return subprocess.run(["mpiexec", "-n", str(ranks), *command], cwd=cwd, env=ENV, capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def serial():
    """Serial results of every run of tests/mpi_runs.py with the sparse LU."""
    return {name: mpi_runs.run(name, "direct") for name in mpi_runs.RUNS}


@needs_mpi
@pytest.mark.parametrize("name", list(mpi_runs.RUNS))
@pytest.mark.parametrize("ranks", [pytest.param(1, marks=pytest.mark.slow), 2,        # 1 and 3 with the slow checks
                                   pytest.param(3, marks=pytest.mark.slow)])
def test_the_serial_answer_on_any_number_of_ranks(name, ranks, serial, tmp_path):
    """2D disc and 3D ball (curved walls, Robin closures across the cuts), a disordered box, and control volumes
    (three materials meeting at a point, a disordered 3D box; conjugate gradients with GAMG): implicit, adaptive,
    explicit and steady runs agree with the serial run to 1e-8 (relative) on 1, 2 and 3 ranks."""
    out = tmp_path / "T.npz"
    done = mpiexec(ranks, sys.executable, str(HERE / "mpi_runs.py"), name, str(out), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    with np.load(out) as got:
        expected = serial[name]
        assert int(got["n_ranks"]) == ranks
        assert_array_equal(got["times"], expected.times)
        assert int(got["steps"]) == expected.stats.get("steps", 0)
        assert_allclose(got["T"], expected.T, rtol=1e-8, atol=1e-8 * np.abs(expected.T).max())


CASE = """
name = "plate"
initial = "1 + x*y"
[geometry]
type = "disc"
center = [0.0, 0.0]
radius = 1.0
dx = 0.1
perturb = 0.2
[material]
conductivity = 1.0
density = 1.0
heat_capacity = 1.0
[boundary.outer]
type = "robin"
h = 2.0
T_inf = 0.25
[numerics]
closure = "lsq2"
integrator = "bdf2"
dt = 0.01
[time]
t_end = 0.1
output_times = [0.05, 0.1]
[output]
png = false
probes = [[0.0, 0.0], [0.5, 0.0]]
"""


def sphbc_run(ranks, folder, *extra):
    command = ["sphbc", "run", "case.toml", "-q", "-o", "out", *extra]
    return mpiexec(ranks, *command, cwd=folder) if ranks else subprocess.run(command, cwd=folder, env=ENV,
                                                                              capture_output=True, text=True)


@pytest.fixture(scope="module")
def case_folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("case")
    (folder / "case.toml").write_text(CASE)
    return folder


@needs_mpi
def test_sphbc_run_on_two_ranks(case_folder, tmp_path):
    """``mpiexec -n 2 sphbc run``: the npz (gathered on rank 0, n_ranks recorded) holds the serial answer and
    probes, the VTU pieces of each rank join in a .pvtu per output time, and the .pvd lists those; PETSc options
    pass through."""
    serial, two = tmp_path / "serial", tmp_path / "two"
    for folder, ranks in ((serial, 0), (two, 2)):
        shutil.copytree(case_folder, folder)
        done = sphbc_run(ranks, folder, *(["-ksp_type", "bcgs"] if ranks else []))
        assert done.returncode == 0, done.stderr
    with np.load(serial / "out/plate.npz") as a, np.load(two / "out/plate.npz") as b:
        assert_allclose(b["T"], a["T"], rtol=1e-8)
        assert_allclose(b["x"], a["x"], rtol=0)
        assert '"n_ranks": 2' in str(b["metadata"]) and '"n_ranks": 1' in str(a["metadata"])
    assert (serial / "out/plate_probes.csv").read_text().splitlines()[0] == \
        (two / "out/plate_probes.csv").read_text().splitlines()[0]
    assert_allclose(np.loadtxt(two / "out/plate_probes.csv", delimiter=",", skiprows=1),
                    np.loadtxt(serial / "out/plate_probes.csv", delimiter=",", skiprows=1), rtol=1e-8)
    pvd = (two / "out/plate.pvd").read_text()
    assert "plate_0001.pvtu" in pvd and ".vtu" not in pvd.replace(".pvtu", "")
    meshio = pytest.importorskip("meshio")
    for k in range(2):
        pieces = [meshio.read(two / f"out/plate_{k:04d}_{r}.vtu") for r in range(2)]
        assert f"plate_{k:04d}_1.vtu" in (two / f"out/plate_{k:04d}.pvtu").read_text()
        whole = meshio.read(serial / f"out/plate_{k:04d}.vtu")
        joined = np.concatenate([p.points for p in pieces])
        order = np.lexsort(joined.T[::-1])
        assert_allclose(joined[order], whole.points[np.lexsort(whole.points.T[::-1])], rtol=0, atol=0)
        T = np.concatenate([p.point_data["T"] for p in pieces])[order]
        assert_allclose(T, whole.point_data["T"][np.lexsort(whole.points.T[::-1])], rtol=1e-8)


@needs_mpi
def test_a_restart_on_as_many_ranks_is_bit_identical(case_folder, tmp_path):
    """Checkpoints per rank; continued on 2 ranks the run ends bit for bit as the uninterrupted one; on another
    rank count the restart is refused with the count to use."""
    whole, parted = tmp_path / "whole", tmp_path / "parted"
    for folder in (whole, parted):
        shutil.copytree(case_folder, folder)
    assert sphbc_run(2, whole).returncode == 0
    stopped = sphbc_run(2, parted, "--stop-after-steps", "4")
    assert stopped.returncode == 0, stopped.stderr
    assert sorted(p.name for p in (parted / "out").glob("*.checkpoint*")) == \
        ["plate.checkpoint.rank0-of-2.npz", "plate.checkpoint.rank1-of-2.npz"]
    wrong = sphbc_run(3, parted, "--restart", "out/plate.checkpoint.npz")
    assert wrong.returncode == 2 and "rank0-of-2" in wrong.stderr and wrong.stderr.count("error") == 1
    done = sphbc_run(2, parted, "--restart", "out/plate.checkpoint.npz")
    assert done.returncode == 0, done.stderr
    with np.load(whole / "out/plate.npz") as a, np.load(parted / "out/plate.npz") as b:
        assert_array_equal(b["T"], a["T"])


@needs_mpi
def test_bad_input_stops_every_rank_with_one_message(case_folder, tmp_path):
    """A case file that differs between ranks, more ranks than particles, a subdomain without interior
    particles, under control volumes a subdomain without unknowns and a nonlinear problem: every rank exits (no
    hang), the error is printed once."""
    shutil.copytree(case_folder, tmp_path / "case")
    folder = tmp_path / "case"
    (folder / "other.toml").write_text(CASE.replace("h = 2.0", "h = 3.0"))
    script = 'import os, sys; from sphbc.cli import main; sys.exit(main(["run", "case.toml" if ' \
             'os.environ["OMPI_COMM_WORLD_RANK"] == "0" else "other.toml", "-q", "-o", "out"]))'
    differ = mpiexec(2, sys.executable, "-c", script, cwd=folder, timeout=120)
    assert differ.returncode == 2 and "different case files" in differ.stderr
    assert differ.stderr.count("sphbc: error") == 1
    line = ("import sys, sphbc; ps = sphbc.geometry.line(0.0, 1.0, {dx}); "
            "pb = sphbc.HeatProblem(ps, boundary={{t: sphbc.Robin(h=1.0, T_inf=0.0) for t in ps.tag_names}}); "
            "sphbc.solve(pb, 0.1, dt=0.05)")
    for dx, ranks, message in ((0.5, 4, "4 ranks for 3 particles"), (0.5, 3, "no interior particles")):
        done = mpiexec(ranks, sys.executable, "-c", line.format(dx=dx), cwd=tmp_path, timeout=120)
        assert done.returncode != 0 and message in done.stderr, done.stderr
    cells = ("import sys, sphbc; ps = sphbc.geometry.line(0.0, 1.0, 0.5); "
             "pb = sphbc.HeatProblem(ps, boundary={{t: {condition} for t in ps.tag_names}}, laplacian='voronoi'); "
             "sphbc.solve_steady(pb)")
    for condition, message in (("sphbc.Dirichlet(1.0)", "has no unknowns (1 unknowns on 2 ranks)"),
                               ("sphbc.Radiation(emissivity=0.5, T_env=300.0)", "take linear problems")):
        done = mpiexec(2, sys.executable, "-c", cells.format(condition=condition), cwd=tmp_path, timeout=120)
        assert done.returncode != 0 and message in done.stderr, done.stderr


def test_without_the_extra_mpi_says_what_to_install(monkeypatch):
    """Started on several ranks without mpi4py, a run stops with the install command."""
    monkeypatch.setenv("OMPI_COMM_WORLD_SIZE", "2")
    monkeypatch.setitem(sys.modules, "mpi4py", None)
    with pytest.raises(ImportError, match="mpi4py is not installed.*sphbc\\[mpi\\]"):
        communicator.world()
    monkeypatch.delenv("OMPI_COMM_WORLD_SIZE")
    assert communicator.world() is communicator.SERIAL          # serial: nothing MPI is imported


@pytest.mark.parametrize("parts", [1, 2, 3, 5, 8])
def test_bisection_balances_counts_and_ignores_the_order(parts):
    """Subdomain sizes differ by at most one particle per cut level; the same split for shuffled particles;
    each subdomain is the set of points within a box (no interleaving)."""
    x = sphbc.geometry.disc([0.0, 0.0], 1.0, 0.05).perturbed(0.2, seed=1).x
    owner = distributed.bisection(x, parts)
    counts = np.bincount(owner, minlength=parts)
    assert counts.sum() == len(x) and counts.max() - counts.min() <= np.ceil(np.log2(parts)) + 1
    assert abs(counts.max() - len(x) / parts) <= np.ceil(np.log2(parts)) + 1
    shuffle = np.random.default_rng(0).permutation(len(x))
    assert_array_equal(distributed.bisection(x[shuffle], parts), owner[shuffle])
    for r in range(parts):
        lo, hi = x[owner == r].min(axis=0), x[owner == r].max(axis=0)
        inside = ((x > lo + 1e-12) & (x < hi - 1e-12)).all(axis=1)
        assert (owner[inside] == r).all()


def test_the_halo_rows_are_the_rows_of_the_whole_set():
    """The rows of a subdomain's own unknowns built from the subdomain and its halo (a restricted problem)
    are those of the whole set, closure rows of boundary neighbours included, and so are the temperatures of
    its particles, to round-off (the least-squares
    closures see their neighbours in another order: 1e-10 of the largest entry)."""
    pb = mpi_runs.wall("direct")                 # an interface: closures coupled across it (on 3 ranks, the cuts)
    whole = sphbc.assemble(pb)
    ps = pb.particles
    whole_y = pb.initial[ps.interior] * (1.0 + ps.x[ps.interior, 0])
    whole_T = whole.expand(whole_y, 0.0)
    owner = distributed.bisection(ps.x, 3)
    for rank in range(3):
        local = distributed.halo(ps, np.flatnonzero(owner == rank), *distributed.reach(pb, pb.discretisation))
        mine = np.flatnonzero((owner[local] == rank) & ~ps.is_boundary[local])
        part = sphbc.system.LinearSystem(pb.restricted(local), rows=mine)
        columns = np.searchsorted(ps.interior, local[part.interior])
        rows = np.searchsorted(ps.interior, local[mine])
        expected = whole.matrix(0.0)[rows].toarray()
        got = np.zeros_like(expected)
        got[:, columns] = part.matrix(0.0).toarray()
        assert_allclose(got, expected, rtol=0, atol=1e-10 * np.abs(expected).max())
        assert_allclose(part.forcing(0.0), whole.forcing(0.0)[rows], rtol=1e-10, atol=1e-10)
        assert_allclose(part.expand(whole_y[columns], 0.0)[owner[local] == rank], whole_T[owner == rank],
                        rtol=1e-10)


def test_subset_keeps_faces_interfaces_and_numbers():
    """A subset carries its particles' faces and the interfaces within it, and their numbers in the whole set."""
    a = sphbc.geometry.box([0.0, 0.0], [1.0, 1.0], 0.25, material="a")
    b = sphbc.geometry.box([1.0, 0.0], [2.0, 1.0], 0.25, material="b")
    ps = sphbc.geometry.bodies(a, b)
    keep = np.flatnonzero(ps.x[:, 0] >= 0.75)
    sub = ps.subset(keep)
    assert_array_equal(sub.index, keep)
    assert_array_equal(sub.x, ps.x[keep])
    faces = np.isin(ps.face_particle, keep)
    assert_array_equal(keep[sub.face_particle], ps.face_particle[faces])
    assert_array_equal(sub.face_area, ps.face_area[faces])
    assert len(sub.interface_pairs) == len(ps.interface_pairs) > 0
    assert_array_equal(np.sort(keep[sub.interface_pairs], axis=1), np.sort(ps.interface_pairs, axis=1))
