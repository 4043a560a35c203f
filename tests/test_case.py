"""Case files name what they use, ask for steady states, give lengths in a unit; what a run writes and advises."""
import csv
import json
import pathlib
import re
from xml.etree import ElementTree

import numpy as np
import pytest
from numpy.testing import assert_allclose

import sphbc
from sphbc import case as casefile
from sphbc import cli, io, parallel

# -k T'' = Q on [0, 1], T(0) = 0, -k T'(1) = h T(1) (k = h = 1, Q = 2): T = 1.5 x - x^2; heat out through xmin
# k T'(0) = 1.5, through xmax h T(1) = 0.5, together the source's 2. lsq2 is exact for quadratics.
LINE = """[geometry]
type = "line"
x0 = 0.0
x1 = 1.0
dx = 0.05
[material]
conductivity = 1.0
"""
STEADY = """
name = "steady_slab"
source = 2.0
""" + LINE + """[boundary.xmin]
type = "dirichlet"
value = 0.0
[boundary.xmax]
type = "robin"
h = 1.0
T_inf = 0.0
[numerics]
closure = "lsq2"
[time]
steady = true
[output]
probes = [[0.52]]
"""

TRANSIENT = """
name = "slab"
initial = 1.0
""" + LINE + """density = 2.0
heat_capacity = 3.0
[boundary.xmin]
type = "neumann"
q = 0.0
[boundary.xmax]
type = "robin"
h = 1.0
T_inf = 0.0
[time]
t_end = 0.1
"""


def case_of(text):
    return casefile.Case(casefile.read(text=text))


@pytest.mark.parametrize("old,new,match", [
    ("[material]\nconductivity = 1.0\ndensity = 2.0\nheat_capacity = 3.0\n", "", r"no \[material\].*density"),
    ("heat_capacity = 3.0\n", "", r"\[material\] needs 'heat_capacity' \(J/\(kg K\)\): a transient case"),
    ("density = 2.0\n", "", r"\[material\] needs 'density'"),
    ("conductivity = 1.0\n", "", r"\[material\] needs 'conductivity'"),
    ("initial = 1.0\n", "", "no 'initial'.*a transient case needs it"),
])
def test_a_transient_case_names_its_material_and_initial_field(old, new, match):
    """Nothing defaults silently to k = rho = c = 1 or T = 0 (they did: the case ran)."""
    assert case_of(TRANSIENT).problem.properties["density"](0.0, None) is not None
    with pytest.raises(casefile.CaseError, match=match):
        case_of(TRANSIENT.replace(old, new))


def test_a_steady_case_needs_only_the_conductivity():
    with pytest.raises(casefile.CaseError, match=r"no \[material\]: a steady case needs conductivity"):
        case_of(STEADY.replace("[material]\nconductivity = 1.0\n", ""))
    for extra in ("t_end = 1.0", "n_outputs = 3"):
        with pytest.raises(casefile.CaseError, match="a steady case .* has no time steps: remove"):
            case_of(STEADY.replace("steady = true", f"steady = true\n{extra}"))
    with pytest.raises(casefile.CaseError, match="numerics.integrator"):
        case_of(STEADY.replace('closure = "lsq2"', 'closure = "lsq2"\nintegrator = "bdf2"'))
    with pytest.raises(casefile.CaseError, match="time.steady must be true or false"):
        case_of(STEADY.replace("steady = true", 'steady = "yes"'))


def test_steady_case_writes_the_exact_field_and_balances_its_heat_rates(tmp_path, capsys):
    path = tmp_path / "steady.toml"
    path.write_text(STEADY)
    assert cli.main(["run", str(path), "-o", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    data = np.load(tmp_path / "steady_slab.npz")
    x = data["x"][:, 0]
    assert data["T"].shape == (1, len(x))
    assert_allclose(data["T"][0], 1.5 * x - x**2, atol=1e-10)
    assert_allclose([data["heat_rate_xmin"][0], data["heat_rate_xmax"][0]], [1.5, 0.5], atol=1e-9)
    balance = json.loads(str(data["metadata"]))["heat_balance"]
    assert balance["source"] == pytest.approx(2.0, abs=1e-12) and balance["stored"] == 0.0
    assert balance["out"] == pytest.approx({"xmin": 1.5, "xmax": 0.5}, abs=1e-9)
    assert abs(balance["imbalance"]) < 1e-9
    assert "heat balance of the steady state (heat rates, W/m^2)" in out
    assert re.search(r"out through xmin\s+1\.5\b", out) and "stored heat" not in out
    assert "the steady state" in out.splitlines()[0]
    with open(tmp_path / "steady_slab_probes.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["t", "T(0.52)", "heat_rate(xmax)", "heat_rate(xmin)"]     # the probe's position
    assert len(rows) == 2 and float(rows[1][1]) == pytest.approx(1.5 * 0.5 - 0.25, abs=1e-10)   # particle 0.5
    with pytest.raises(casefile.CaseError, match="has no checkpoints"):
        cli.command_run(cli.parser().parse_args(["run", str(path), "-o", str(tmp_path), "--restart", "x.npz"]))


def test_solve_steady_reports_its_heat_balance():
    case = case_of(STEADY)
    res = sphbc.solve_steady(case.problem)
    b = res.stats["heat_balance"]
    assert b["source"] == pytest.approx(2.0, abs=1e-12)
    assert b["out"] == pytest.approx({"xmin": 1.5, "xmax": 0.5}, abs=1e-9) and abs(b["imbalance"]) < 1e-9


def test_pvd_times_are_written_without_float_noise(tmp_path):
    times = np.linspace(0.3 / 3, 0.3, 3)                                # the output times of n_outputs = 3
    assert repr(float(times[0])) == "0.09999999999999999"              # what the .pvd held before
    assert io.time_labels([0.0, *times]) == ["0", "0.1", "0.2", "0.3"]
    assert io.time_labels([0.0, 1 / 3, 2 / 3]) == ["0", "0.333333333", "0.6666666667"]
    assert io.time_labels([0.0, 0.1 * 0.2]) == ["0", "0.02"]
    path = tmp_path / "slab.toml"
    path.write_text(TRANSIENT.replace("t_end = 0.1", "t_end = 0.3\nn_outputs = 3"))
    assert cli.main(["run", str(path), "-o", str(tmp_path), "-q"]) == 0
    stamps = [e.get("timestep") for e in ElementTree.parse(tmp_path / "slab.pvd").getroot().iter("DataSet")]
    assert stamps == ["0", "0.1", "0.2", "0.3"]


def test_header_gives_the_bounding_box_in_metres():
    case = case_of(TRANSIENT.replace("x1 = 1.0", "x1 = 0.25"))
    assert cli.header(case).startswith("slab: 1D, 6 particles (2 on the boundary), dx = 0.05 m, within [0, 0.25] m; "
                                       "from t = 0 to 0.1 s")


@pytest.fixture
def bar_stl(tmp_path):
    """A 10 mm x 20 mm x 5 mm bar written in millimetres."""
    trimesh = pytest.importorskip("trimesh")
    mesh = trimesh.creation.box(extents=[10.0, 20.0, 5.0])
    mesh.apply_translation([5.0, 10.0, 2.5])
    mesh.export(tmp_path / "bar.stl")
    return tmp_path


BAR = """
initial = 20.0
[geometry]
type = "mesh"
path = "bar.stl"
dx = 0.001
{unit}
[material]
conductivity = 200.0
density = 2700.0
heat_capacity = 900.0
[boundary.surface]
type = "robin"
h = 10.0
T_inf = 20.0
[time]
t_end = 1.0
"""


def test_a_mesh_in_millimetres_is_read_with_its_unit(bar_stl):
    case_file = bar_stl / "bar.toml"
    case_file.write_text(BAR.format(unit='unit = "mm"'))
    case = casefile.Case(casefile.read(case_file))
    ps = case.particles
    assert_allclose(ps.x.min(axis=0), [0, 0, 0], atol=1e-12) and assert_allclose(ps.x.max(axis=0), [0.01, 0.02, 0.005])
    assert ps.volume.sum() == pytest.approx(1e-6, rel=1e-3)                 # 10 x 20 x 5 mm^3 in m^3
    assert "within [0, 0.01] x [0, 0.02] x [0, 0.005] m" in cli.header(case)
    case_file.write_text(BAR.format(unit=""))                                # read as metres: a bar of 1000 m^3
    with pytest.raises(casefile.CaseError, match=r'about 1e\+12 particles.*unit="mm"'):
        casefile.Case(casefile.read(case_file))
    case_file.write_text(BAR.format(unit='unit = "milimetre"'))
    with pytest.raises(casefile.CaseError, match="unit='milimetre' is not a unit of length"):
        casefile.Case(casefile.read(case_file))


@pytest.mark.parametrize("dx", [0.02, 0.006])
def test_advice_on_dx_for_a_thin_part_is_followed_by_a_set(dx):
    """A 5 mm strip: "use dx <= 0.009999999999999998" was followed by "leaves no interior particle" at 0.006."""
    text = """
[geometry]
type = "polygon"
outer = [[0.0, 0.0], [0.2, 0.0], [0.2, 0.005], [0.0, 0.005]]
dx = {dx}
[material]
conductivity = 1.0
[boundary.outer]
type = "dirichlet"
value = 0.0
[time]
steady = true
"""
    with pytest.raises(casefile.CaseError, match=r"use dx <= ") as error:
        case_of(text.format(dx=dx))
    advised = re.search(r"use dx <= ([0-9.e-]+)", str(error.value)).group(1)
    assert len(advised) <= 6                                                  # no float noise
    ps = case_of(text.format(dx=advised)).particles
    assert (~ps.is_boundary).sum() > 0


def test_threads_are_shared_by_the_ranks_on_a_node(monkeypatch):
    monkeypatch.delenv("SPHBC_NUM_THREADS", raising=False)
    monkeypatch.setattr(parallel.os, "cpu_count", lambda: 8)
    monkeypatch.setattr(parallel.os, "sched_getaffinity", lambda pid: set(range(8)), raising=False)
    for name in ("OMPI_COMM_WORLD_LOCAL_SIZE", "MPI_LOCALNRANKS"):              # Open MPI's, MPICH's
        monkeypatch.delenv(name, raising=False)
    assert parallel.resolve_threads() == 8
    monkeypatch.setenv("OMPI_COMM_WORLD_LOCAL_SIZE", "2")
    assert parallel.resolve_threads() == 4
    monkeypatch.setenv("OMPI_COMM_WORLD_LOCAL_SIZE", "16")
    assert parallel.resolve_threads() == 1 and parallel.resolve_threads(3) == 3


def test_3d_picture_shows_the_surface_with_the_whole_colour_range():
    """A plate hot on its top face: the picture had a slice at the median z (no top face, colours to 50 of 80)."""
    ps = sphbc.geometry.box([0, 0, 0], [0.06, 0.04, 0.01], 0.002)
    T = 20 + 6e3 * ps.x[:, 2]
    fig = io.field_figure(ps, T, "plate: T, t = 1 s", "T (°C)")
    panels = [ax for ax in fig.axes if ax.name == "3d"]
    assert len(panels) == 2
    assert [ax.get_title() for ax in panels] == ["surface seen from +x -y +z", "surface seen from -x +y -z"]
    for ax in panels:
        scatter = ax.collections[0]
        assert scatter.get_clim() == pytest.approx((20.0, 80.0))
        assert len(scatter.get_array()) == ps.is_boundary.sum()
        assert np.max(scatter.get_array()) == pytest.approx(80.0)                # the hot face is drawn
    assert fig.axes[-1].get_ylabel() == "T (°C)" and fig._suptitle.get_text() == "plate: T, t = 1 s"
    import matplotlib.pyplot as plt
    plt.close("all")


README = (pathlib.Path(__file__).resolve().parents[1] / "README.md").read_text()


def test_readme_case_block_is_a_valid_case():
    """The README's example case names its material (it ran on the silent defaults k = rho = c = 1)."""
    block = next(b for b in re.findall(r"```toml\n(.*?)```", README, re.S) if 'name = "disc_robin"' in b)
    case = case_of(block)
    assert case.problem.properties["heat_capacity"](0.0, None) is not None and case.reference is not None


def test_set_up_runs_in_a_new_environment_and_ci_runs_exactly_its_commands():
    """A new venv lacks petsc4py's build tools; ".[test]" after ".[all]" built sphbc again; CI used no venv."""
    start = README.index("\n## Set up\n")
    commands = "".join(re.findall(r"^```\n(.*?)^```$", README[start:README.index("\n## ", start + 1)], re.S | re.M))
    lines = commands.splitlines()
    assert lines[0] == "python3 -m venv .venv && . .venv/bin/activate"
    petsc4py = next(k for k, line in enumerate(lines) if "petsc4py==" in line)
    assert lines[petsc4py - 1] == "python -m pip install Cython setuptools wheel numpy"
    assert '".[test]"' not in commands and lines[-2:] == ["pytest", "pytest -m slow"]
    ci = (pathlib.Path(__file__).resolve().parents[1] / ".ci" / "run").read_text()
    assert "pip install" not in ci and "python3 - README.md" in ci and "rm -rf .venv" in ci


def test_a_csg_mesh_part_in_millimetres_is_read_with_its_unit(bar_stl):
    """[geometry.parts.NAME] of type mesh takes unit as [geometry] does: the bar with a 2 mm hole through it."""
    geometry = ('[geometry]\ntype = "csg"\nexpression = "bar - hole"\ndx = 0.001\n'
                '[geometry.parts.bar]\ntype = "mesh"\npath = "bar.stl"\nunit = "mm"\n'
                '[geometry.parts.hole]\ntype = "cylinder"\np0 = [0.005, 0.01, -0.001]\np1 = [0.005, 0.01, 0.006]\n'
                'radius = 0.002\n')
    text = BAR.format(unit="").replace('[geometry]\ntype = "mesh"\npath = "bar.stl"\ndx = 0.001\n', geometry)
    text = text.replace("[boundary.surface]", "[boundary.cylinder]\ntype = \"neumann\"\nq = 0.0\n[boundary.surface]")
    (bar_stl / "bar.toml").write_text(text)
    ps = casefile.Case(casefile.read(bar_stl / "bar.toml")).particles
    assert_allclose(ps.x.max(axis=0), [0.01, 0.02, 0.005], atol=1e-12)
    assert ps.volume.sum() == pytest.approx(1e-6 - np.pi * 0.002**2 * 0.005, rel=2e-2)
