"""The sphbc command, TOML case files, outputs, checkpoints and restarts."""
import csv
import json
import os
import pathlib
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from xml.etree import ElementTree

import meshio
import numpy as np
import pytest
from numpy.testing import assert_allclose

import sphbc
from sphbc import case as casefile
from sphbc import cli, io

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "examples"

SLAB = """
name = "slab"
initial = 1.0
[geometry]
type = "line"
x0 = 0.0
x1 = 1.0
dx = 0.05
[material]
conductivity = 1.0
density = 1.0
heat_capacity = 1.0
[boundary.xmin]
type = "neumann"
q = 0.0
[boundary.xmax]
type = "robin"
h = 1.0
T_inf = 0.0
[numerics]
closure = "lsq2"
integrator = "{integrator}"
dt = {dt}
[time]
t_end = {t_end}
n_outputs = 4
[output]
probes = [[0.0], [1.0]]
[reference]
solution = "slab_robin"
Bi = 1.0
"""


def write_case(tmp_path, integrator="bdf2", dt=0.001, t_end=0.1, text=SLAB):
    path = tmp_path / "slab.toml"
    path.write_text(text.format(integrator=integrator, dt=dt, t_end=t_end))
    return path


def test_default_run_writes_outputs_that_read_back(tmp_path, capsys):
    assert cli.main(["run", "-o", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "plate_robin" in out and "lsq2" in out and "max error" in out
    data = np.load(tmp_path / "plate_robin.npz")
    # the same case through the Python API, independently of the command
    ps = sphbc.geometry.box([0, 0], [1, 1], 0.025)
    pb = sphbc.HeatProblem(ps, initial=1.0, closure="lsq2", boundary={t: sphbc.Robin(h=2.0, T_inf=0.0) for t in ps.tag_names})
    times = np.linspace(0.0, 0.1, 11)                    # the initial state, then n_outputs = 10
    ref = sphbc.solve(pb, 0.1, integrator="bdf2", dt=0.0005, output_times=times)
    assert_allclose(data["T"], ref.T, rtol=0, atol=1e-13)
    assert_allclose(data["times"], times)
    exact = sphbc.analytic.box_robin(ps.x, 0.1, [0, 0], [1, 1], h=2.0)
    assert np.abs(data["T"][-1] - exact).max() < 1e-3
    entries = ElementTree.parse(tmp_path / "plate_robin.pvd").getroot().findall("Collection/DataSet")
    assert [float(e.get("timestep")) for e in entries] == pytest.approx(times, abs=1e-15)
    assert [e.get("file") for e in entries] == [f"plate_robin_{k:04d}.vtu" for k in range(11)]
    for k in (0, 10):
        mesh = meshio.read(tmp_path / f"plate_robin_{k:04d}.vtu")
        assert_allclose(mesh.points[:, :2], ps.x)
        assert np.array_equal(mesh.point_data["T"], data["T"][k])
        assert_allclose(mesh.point_data["error"], data["T"][k] - data["T_exact"][k], atol=1e-15)
    meta = json.loads(str(data["metadata"]))
    assert meta["sphbc_version"] == sphbc.__version__ and 'name = "plate_robin"' in meta["case"]
    assert meta["stats"]["integrator"] == "bdf2" and meta["errors"][0] < 1e-3
    with open(tmp_path / "plate_robin_probes.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0][0] == "t" and len(rows) - 1 == 201     # the initial state, then one row a step (dt = 0.0005)
    centre = int(np.argmin(((ps.x - 0.5) ** 2).sum(axis=1)))
    assert float(rows[-1][1]) == data["T"][-1][centre]
    assert rows[0][3:] == [f"heat_rate({tag})" for tag in ps.tag_names]
    for k in (1, -1):                                    # the rates at t = 0 and t_end, as the npz has them
        assert [float(v) for v in rows[k][3:]] == pytest.approx(
            [data[f"heat_rate_{tag}"][k if k < 0 else 0] for tag in ps.tag_names], rel=1e-12)
    assert data["heat_flux"].shape == (11, ps.n, 2) and mesh.point_data["heat_flux"].shape == (ps.n, 3)
    for png in ("plate_robin_T.png", "plate_robin_error.png"):
        assert (tmp_path / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".*tmp*"))


CASE_BOUNDS = {"slab_robin": 1e-4, "plate_robin": 2e-2, "disc_robin": 1e-3, "insulated_square": 1e-3,
               "custom_bc": 1e-5}


@pytest.mark.parametrize("name", sorted(CASE_BOUNDS))
def test_example_cases(name, tmp_path, capsys):
    assert cli.main(["run", str(EXAMPLES / f"{name}.toml"), "-o", str(tmp_path), "-q"]) == 0
    case = casefile.Case(casefile.read(EXAMPLES / f"{name}.toml"))
    data = np.load(tmp_path / f"{case.name}.npz")
    scale = max(1.0, np.ptp(data["T_exact"]))            # custom_bc runs from 900 K to 300 K
    assert np.abs(data["T"][-1] - data["T_exact"][-1]).max() / scale < CASE_BOUNDS[name]


def test_constant_expressions_fold_to_numbers():
    case = base_case()
    case["boundary"]["xmin"] = {"type": "robin", "h": "4 * 0.5", "T_inf": "1 + x"}
    c = casefile.Case(case)
    bc = c.problem.boundary["xmin"]
    assert bc.h == 2.0 and not bc.time_dependent and callable(bc.T_inf)


def test_restart_is_bit_identical(tmp_path):
    path = write_case(tmp_path)
    full, part = tmp_path / "full", tmp_path / "part"
    assert cli.main(["run", str(path), "-o", str(full), "-q"]) == 0
    assert cli.main(["run", str(path), "-o", str(part), "-q", "--stop-after-steps", "37"]) == 0
    checkpoint = part / "slab.checkpoint.npz"
    assert checkpoint.is_file() and not (part / "slab.npz").exists()
    assert cli.main(["run", str(path), "-o", str(part), "-q", "--restart", str(checkpoint)]) == 0
    a, b = np.load(full / "slab.npz"), np.load(part / "slab.npz")
    assert np.array_equal(a["T"], b["T"]) and np.array_equal(a["times"], b["times"])
    assert (full / "slab_probes.csv").read_text() == (part / "slab_probes.csv").read_text()


def test_adaptive_case_runs_and_restarts_bit_identical(tmp_path):
    """[numerics] rtol without dt: adaptive steps, within the tolerance's error; a restart changes nothing."""
    path = write_case(tmp_path, text=SLAB.replace("dt = {dt}", "rtol = 1e-5"))
    full, part = tmp_path / "full", tmp_path / "part"
    assert cli.main(["run", str(path), "-o", str(full), "-q"]) == 0
    assert cli.main(["run", str(path), "-o", str(part), "-q", "--stop-after-steps", "9"]) == 0
    assert cli.main(["run", str(path), "-o", str(part), "-q", "--restart", str(part / "slab.checkpoint.npz")]) == 0
    a, b = np.load(full / "slab.npz", allow_pickle=False), np.load(part / "slab.npz", allow_pickle=False)
    assert np.array_equal(a["T"], b["T"]) and np.array_equal(a["times"], b["times"])
    assert np.abs(a["error"][-1]).max() < 1e-3


def test_restart_from_another_case_is_refused(tmp_path, capsys):
    path = write_case(tmp_path)
    assert cli.main(["run", str(path), "-o", str(tmp_path), "-q", "--stop-after-steps", "3"]) == 0
    other = write_case(tmp_path / "..", dt=0.002)
    code = cli.main(["run", str(other), "-o", str(tmp_path), "-q", "--restart", str(tmp_path / "slab.checkpoint.npz")])
    assert code == 2 and "different case" in capsys.readouterr().err


@pytest.mark.slow
def test_ctrl_c_checkpoints_and_the_restart_finishes_identically(tmp_path):
    """A real SIGINT: exit code 130, a checkpoint, no half-written file; the restart ends bit-identical."""
    path = write_case(tmp_path, dt=5e-6, t_end=0.1)       # 20000 steps: a few seconds
    env = dict(os.environ, SPHBC_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "sphbc", "run", str(path), "-q"]
    checkpoint = tmp_path / "a" / "slab.checkpoint.npz"
    proc = subprocess.Popen(cmd + ["-o", str(tmp_path / "a"), "--checkpoint-every", "0.3"], env=env,
                            stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    deadline = time.monotonic() + 60
    while not checkpoint.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)                                   # the run is stepping once it checkpoints
    proc.send_signal(signal.SIGINT)
    err = proc.communicate(timeout=60)[1]
    assert proc.returncode == 130, err
    printed = shlex.split(err.split("continue with: ")[1].strip())    # the printed command, run as printed
    assert printed[0] == "sphbc" and printed[-2:] == ["--restart", str(checkpoint)]
    assert printed[1:-2] == ["run", str(path), "-q", "-o", str(tmp_path / "a"), "--checkpoint-every", "0.3"]
    state = np.load(checkpoint)
    assert 0 < int(state["integrator_n_steps"]) < 50000
    assert not list((tmp_path / "a").glob(".*tmp*")) and not (tmp_path / "a" / "slab.npz").exists()
    subprocess.run([sys.executable, "-m"] + printed, env=env, check=True, timeout=120, cwd=tmp_path)
    subprocess.run(cmd + ["-o", str(tmp_path / "b")], env=env, check=True, timeout=120, cwd=tmp_path)
    assert np.array_equal(np.load(tmp_path / "a" / "slab.npz")["T"], np.load(tmp_path / "b" / "slab.npz")["T"])


def test_list_includes_entry_point_plugins(fake_plugin, capsys):
    assert cli.main(["list"]) == 0
    out = capsys.readouterr().out
    assert "fake_gaussian" in out and "fake_fixed_flux" in out and "lsq2" in out


def test_readme_plugin_section_names_every_group_and_base_class():
    """The group sphbc.linear_solvers was missing from the README's list."""
    from sphbc.registry import BASES, GROUPS
    readme = (EXAMPLES.parent / "README.md").read_text()
    section = readme[readme.index("## Plug-ins"):readme.index("\n## ", readme.index("## Plug-ins") + 3)]
    groups = section[section.index("Groups:"):section.index("`register`")]
    for kind, group in GROUPS.items():
        assert f"`{group}`" in groups and f"`sphbc.{BASES[kind]}`" in groups, kind


def test_verify(capsys, monkeypatch):
    assert cli.main(["verify"]) == 0
    assert "10 passed, 0 failed" in capsys.readouterr().out
    from sphbc import verify
    monkeypatch.setattr(verify, "CASES", [c[:-1] + (1e-9,) for c in verify.CASES[:2]])
    assert cli.main(["verify"]) == 1
    assert "FAIL" in capsys.readouterr().out


@pytest.mark.parametrize("argv", [["--help"], ["run", "--help"], ["list", "--help"], ["verify", "--help"],
                                  ["--version"]])
def test_help_and_version(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 0
    assert "sphbc" in capsys.readouterr().out


def test_python_dash_m(tmp_path):
    out = subprocess.run([sys.executable, "-m", "sphbc", "--version"], capture_output=True, text=True, check=True,
                         cwd=tmp_path)
    assert out.stdout.strip() == f"sphbc {sphbc.__version__}"


def test_missing_extras_are_named(tmp_path, monkeypatch, capsys):
    import importlib.util
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "meshio" else real(name, *a))
    assert cli.main(["run", "-o", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "meshio" in err and "pip install" in err


def test_atomic_write_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "out.npz"
    with pytest.raises(RuntimeError):
        with io.atomic(target) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("disk full")
    assert not target.exists() and not list(tmp_path.iterdir())


def test_expressions():
    f = casefile.expression("1 + 0.5*sin(pi*x) * exp(-t) + maximum(y, 0.2)", 2, "initial")
    x = np.array([[0.5, 0.1], [0.25, 0.7]])
    assert_allclose(f(x, 1.0), 1 + 0.5 * np.sin(np.pi * x[:, 0]) * np.exp(-1.0) + np.maximum(x[:, 1], 0.2))
    assert_allclose(casefile.expression("3", 1, "k")(np.zeros((4, 1))), 3.0)


@pytest.mark.parametrize("text,match", [
    ("__import__('os').system('echo hi')", "only the functions|not allowed"),
    ("x.__class__", "Attribute is not allowed"),
    ("[x for x in y]", "not allowed"),
    ("sin(x", "not a valid expression"),
    ("sinn(x)", "did you mean 'sin'"),
    ("z + 1", "unknown name 'z'"),
    ("'a' * 3", "only numbers"),
    ("lambda: 1", "not allowed"),
    ("10**10**10 + x", "not finite"),
    ("log(x - 5)", "not finite"),
])
def test_unsafe_or_bad_expressions(text, match):
    """Refused when read (CaseError) or, for values that are not finite, when evaluated (ValueError); the
    message names the key either way."""
    with pytest.raises(ValueError, match=match) as error:
        casefile.expression(text, 2, "source")(np.ones((3, 2)), 0.0)
    assert "source" in str(error.value)


def base_case():
    return {"initial": 0.0, "geometry": {"type": "box", "lower": [0, 0], "upper": [1, 1], "dx": 0.1},
            "material": {"conductivity": 1.0, "density": 1.0, "heat_capacity": 1.0},
            "boundary": {t: {"type": "robin", "h": 1.0, "T_inf": 0.0} for t in ("xmin", "xmax", "ymin", "ymax")},
            "time": {"t_end": 0.1}}


def edit(section, **values):
    """A change to the base case: update ``section`` (a dict) or, for a top-level key, set it."""
    def change(case):
        if isinstance(case.get(section), dict):
            case[section].update(values)
        else:
            case[section] = values["value"]
    return change


def replace(section, value):
    def change(case):
        case[section] = value
    return change


def drop(section, key):
    def change(case):
        del case[section][key]
    return change


CASE_ERRORS = [
    (edit("geometry", perturbb=0.1), "unknown key 'perturbb' in \\[geometry\\]; did you mean 'perturb'"),
    (replace("geometry", {"type": "boxx"}), "did you mean 'box'"),
    (drop("geometry", "upper"), "needs the key 'upper'"),
    (edit("geometry", dx=-0.1), "dx must be positive"),
    (edit("geometry", dx=1e-5), "about 1e\\+10 particles"),
    (edit("geometry", perturb=0.6), "eps"),
    (replace("material", {"conductivty": 1.0}), "did you mean 'conductivity'"),
    (replace("material", {"conductivity": -1.0, "density": 1.0, "heat_capacity": 1.0}), "positive everywhere"),
    (drop("boundary", "ymax"), "no condition for the tags \\['ymax'\\]"),
    (edit("boundary", xmn={"type": "robin"}), "no tag 'xmn'; did you mean 'xmin'"),
    (edit("boundary", xmin={"type": "robin", "T_inf": 0.0}), r"\[boundary.xmin\] needs the key 'h'"),
    (edit("boundary", xmin={"type": "robin", "h": 1.0}), r"\[boundary.xmin\] needs the key 'T_inf'"),
    (edit("boundary", xmin={"type": "dirichlet"}), r"\[boundary.xmin\] needs the key 'value'"),
    (edit("boundary", xmin={"type": "neumann"}), r"\[boundary.xmin\] needs the key 'q'"),
    (edit("boundary", xmin={"type": "robbin"}), "did you mean 'robin'"),
    (edit("boundary", xmin={"type": "robin", "H": 1.0, "T_inf": 0.0}), "unknown key 'H'"),
    (edit("boundary", xmin={"type": "robin", "h": -1.0, "T_inf": 0.0}), "h must be >= 0"),
    (edit("boundary", xmin={"h": 1.0}), "must be a table with a 'type'"),
    (edit("boundary", xmin={"type": "robin", "h": 1.0, "T_inf": 0.0, "closure": "lsq3"}), "closure 'lsq3' is unknown"),
    (replace("numerics", {"integrator": "bdf3"}), "did you mean 'bdf2'"),
    (replace("numerics", {"linear_solver": "amgg"}), "numerics.linear_solver 'amgg' is unknown; did you mean 'amg'"),
    (replace("numerics", {"hdx": "big"}), "hdx must be a finite number"),
    (replace("numerics", {"dt": 0.01, "rtol": 1e-3}), r"takes dt \(uniform steps\) or rtol/atol"),
    (replace("numerics", {"rtol": "tight"}), "numerics.rtol must be a finite number"),
    (replace("time", {"t_end": 0}), "t_end must be positive"),
    (replace("time", {}), "needs the key 't_end'"),
    (replace("time", {"t_end": 1.0, "output_times": [0.5, 0.2]}), "increasing"),
    (replace("time", {"t_end": 1.0, "n_outputs": 3.5}), "integer"),
    (replace("output", {"probes": [[0.5]]}), "2 entries"),
    (replace("reference", {"solution": "box_robbin"}), "did you mean 'box_robin'"),
    (replace("initial", "sin(pi*q)"), "unknown name 'q'"),
    (replace("initial", float("nan")), "finite number"),
    (replace("name", "../etc"), "name"),
]


@pytest.mark.parametrize("change,match", CASE_ERRORS)
def test_case_validation(change, match):
    case = base_case()
    change(case)
    with pytest.raises(ValueError, match=match):
        casefile.Case(case)


def test_unknown_top_level_section(tmp_path):
    with pytest.raises(casefile.CaseError, match="did you mean 'time'"):
        casefile.read(text="timee = 1\n[geometry]\ntype='line'\n[boundary]\n[time]\nt_end=1\n")


def test_toml_syntax_error(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[geometry\ntype = 'box'")
    assert cli.main(["run", str(bad), "-o", str(tmp_path)]) == 2
    assert "not valid TOML" in capsys.readouterr().err
    assert cli.main(["run", str(tmp_path / "none.toml")]) == 2


def test_particle_file_geometry(tmp_path):
    ps = sphbc.geometry.box([0, 0], [1, 1], 0.1)
    np.savez(tmp_path / "p.npz", x=ps.x, volume=ps.volume, boundary=ps.is_boundary, normal=ps.normal,
             tag=np.array([t if t else "" for t in ps.tag], dtype=str), dx=ps.dx)
    case = base_case()
    case["geometry"] = {"type": "file", "path": "p.npz"}
    case["_base"] = str(tmp_path)
    loaded = casefile.Case(case).particles
    assert_allclose(loaded.x, ps.x)
    assert set(loaded.tag_names) == {"xmin", "xmax", "ymin", "ymax"}
    with open(tmp_path / "p.csv", "w") as f:
        f.write("x,y,volume,boundary,nx,ny,tag\n")
        for i in range(ps.n):
            f.write(f"{ps.x[i,0]},{ps.x[i,1]},{ps.volume[i]},{int(ps.is_boundary[i])},{ps.normal[i,0]},"
                    f"{ps.normal[i,1]},{ps.tag[i].split('+')[0]}\n")
    case["geometry"] = {"type": "file", "path": "p.csv", "dx": 0.1}
    from_csv = casefile.Case(case).particles
    assert_allclose(from_csv.x, ps.x)
    assert np.array_equal(from_csv.is_boundary, ps.is_boundary) and from_csv.dx == 0.1


def test_running_from_an_unbuilt_source_folder_says_what_to_do(tmp_path):
    """``python -m sphbc`` in a source folder without the compiled core explains itself (not a bare ImportError)."""
    source = pathlib.Path(sphbc.__file__).parent
    shutil.copytree(source, tmp_path / "sphbc", ignore=shutil.ignore_patterns("*.so", "*.pyd", "__pycache__"))
    code = ("import sys; sys.meta_path[:] = [f for f in sys.meta_path if 'Editable' not in getattr(f, '__name__', '')]; "
            "import runpy; runpy.run_module('sphbc', run_name='__main__')")     # an editable install would serve it
    done = subprocess.run([sys.executable, "-c", code, "--help"], cwd=tmp_path, capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(tmp_path)})
    assert done.returncode != 0
    assert "compiled core is not built in" in done.stderr and "Run from another folder" in done.stderr


def test_unusable_output_folders_are_refused_before_computing(tmp_path, capsys, monkeypatch):
    path = write_case(tmp_path)
    (tmp_path / "file").write_text("not a folder")
    built = []
    command = sys.modules["sphbc.cli.commands"]          # where command_run finds Run
    monkeypatch.setattr(command, "Run", lambda *args, **kwargs: built.append(args))
    folders = {str(tmp_path / "file"): "is a file", str(tmp_path / "file" / "sub"): "cannot write to the output folder"}
    if pathlib.Path("/sys/kernel").is_dir():
        try:
            tempfile.TemporaryFile(dir="/sys/kernel").close()
        except OSError:                                # a folder that exists but takes no files, even for root
            folders["/sys/kernel"] = "cannot write to the output folder"
    for folder, match in folders.items():
        assert cli.main(["run", str(path), "-o", folder, "-q"]) == 2
        err = capsys.readouterr().err
        assert match in err and repr(folder) in err and "Traceback" not in err
    assert not built                                   # refused before the run was set up


def test_a_written_npz_reads_back_as_the_same_particles(tmp_path):
    """sphbc reads its own output: the face table keeps corner particles on both faces, so lsq2 runs and the
    run on the read-back particles repeats the original one exactly."""
    case = base_case()
    case["numerics"] = {"closure": "lsq2"}
    case["geometry"]["perturb"] = 0.2
    case["output"] = {"vtu": False, "png": False}
    original = casefile.Case(case)
    run = cli.Run(original, tmp_path, quiet=True)
    run.advance()
    run.write_outputs()
    case["geometry"] = {"type": "file", "path": "case.npz"}
    case["_base"] = str(tmp_path)
    again = casefile.Case(case)
    a, b = original.particles, again.particles
    assert np.array_equal(a.x, b.x) and np.array_equal(a.volume, b.volume) and a.dx == b.dx
    assert np.array_equal(a.face_particle, b.face_particle) and list(a.face_tag) == list(b.face_tag)
    assert np.array_equal(a.face_normal, b.face_normal)
    first = sphbc.solve(original.problem, 0.05, dt=0.01).T
    assert np.array_equal(first, sphbc.solve(again.problem, 0.05, dt=0.01).T)


def test_an_incomplete_face_table_is_refused(tmp_path):
    ps = sphbc.geometry.box([0, 0], [1, 1], 0.1)
    np.savez(tmp_path / "p.npz", x=ps.x, volume=ps.volume, boundary=ps.is_boundary, face_particle=ps.face_particle)
    case = base_case()
    case["geometry"] = {"type": "file", "path": "p.npz"}
    case["_base"] = str(tmp_path)
    with pytest.raises(casefile.CaseError, match="face_particle but not face_normal, face_tag"):
        casefile.Case(case)


def test_plots_centre_signed_fields_and_keep_tick_labels_apart():
    """The error plot uses a diverging map centred at 0; the disc's x tick labels do not overlap."""
    import matplotlib.pyplot as plt
    ps = sphbc.geometry.disc([0.0, 0.0], 1.0, 0.05)
    error = 1e-3 * ps.x[:, 0] + 2e-4
    fig = io.field_figure(ps, error, "error", "error", signed=True)
    scatter = fig.axes[0].collections[0]
    assert scatter.get_cmap().name == "RdBu_r" and scatter.get_clim() == pytest.approx((-1.2e-3, 1.2e-3))
    assert io.field_figure(ps, error, "T", "T").axes[0].collections[0].get_cmap().name == "inferno"
    fig.set_dpi(110)                                   # as written by plot_field
    fig.canvas.draw()
    boxes = [label.get_window_extent() for label in fig.axes[0].get_xticklabels() if label.get_text()]
    gap = min(b.x0 - a.x1 for a, b in zip(boxes, boxes[1:]))
    assert len(boxes) >= 3 and gap > 0.25 * np.mean([b.width for b in boxes])     # 11 labels touched before
    plt.close("all")
