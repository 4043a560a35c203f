"""Every example runs (quickly) and reports errors that agree with the verification tests."""
import pathlib
import runpy

import numpy as np
import pytest

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "examples"
BOUNDS = {"slab_robin": 2e-2, "plate_robin": 5e-2, "disc_robin": 5e-2, "insulated_square": 0.1}


@pytest.mark.parametrize("name", sorted(BOUNDS))
def test_case_examples(name, capsys):
    errors = runpy.run_path(str(EXAMPLES / f"{name}.py"))["main"](quick=True)
    assert errors and max(errors.values()) < BOUNDS[name]
    lsq2 = [e for (n, closure), e in errors.items() if closure == "lsq2"]
    esmaili = [e for (n, closure), e in errors.items() if closure == "esmaili"]
    assert max(lsq2) < min(esmaili)
    assert "max error" in capsys.readouterr().out


def test_custom_bc_example():
    out = runpy.run_path(str(EXAMPLES / "custom_bc.py"))["main"](quick=True)
    assert out["radiation_error"] < 1e-3 and out["balance_error"] < 2e-2


@pytest.mark.slow                       # 125 runs of the Robin slab and square
def test_disorder_study_example(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    module = runpy.run_path(str(EXAMPLES / "disorder_study.py"))
    rows = module["main"](quick=True)
    assert len(rows) == (3 + 2) * len(module["CLOSURES"]) * len(module["EPS"])   # quick: 3 1D + 2 2D resolutions
    ratios = module["sensitivity"](rows)
    assert all(r < 3 for (dim, n, closure), r in ratios.items() if closure == "lsq2")


def test_slab_example_prints_the_readme_rows(capsys):
    """The README's 1D table (dx = 1/20 and 1/40 in quick mode), ghost rows included, prints from the example."""
    errors = runpy.run_path(str(EXAMPLES / "slab_robin.py"))["main"](quick=True)
    readme = {"esmaili": (1.44e-2, 7.28e-3), "mls1d": (1.31e-2, 6.61e-3), "ghost": (1.30e-2, 6.60e-3),
              "lsq2": (3.95e-4, 1.00e-4)}
    for closure, figures in readme.items():
        for n, figure in zip((20, 40), figures):
            assert errors[n, closure] == pytest.approx(figure, rel=5e-3)
    assert "ghost" in capsys.readouterr().out


def test_fourth_order_example(capsys):
    errors = runpy.run_path(str(EXAMPLES / "fourth_order.py"))["main"](quick=True)
    for case in ("square, h = 2", "disc, Bi = 1"):
        second = [e for (name, order, n), e in sorted(errors.items()) if name == case and order == 2]
        fourth = [e for (name, order, n), e in sorted(errors.items()) if name == case and order == 4]
        assert np.log2(fourth[0] / fourth[1]) > 3.6 and np.log2(second[0] / second[1]) > 1.7
        assert all(f < 0.15 * s for f, s in zip(fourth, second))
    assert "nnz/row" in capsys.readouterr().out


def test_heat_sink_example_balances_the_heat(capsys):
    """Nearly isothermal (Biot 0.0025): the sink sits at T_air + Q A_base / (h A_convective) within 6 %."""
    trimesh = pytest.importorskip("trimesh")
    module = runpy.run_path(str(EXAMPLES / "heat_sink.py"))
    t_max = module["main"]()
    mesh = trimesh.load(EXAMPLES / "data" / "heat_sink.stl")
    base = 0.040 * 0.020
    lumped = module["T_AIR"] + module["Q"] * base / (module["H"] * (mesh.area - base))
    assert abs(t_max - lumped) / (lumped - module["T_AIR"]) < 0.06
    assert "maximum temperature" in capsys.readouterr().out


def test_radiating_fin_example_balances_its_heat(capsys):
    """Steady: the heat through the base (consistent gradient) is the heat the faces dissipate (their
    conditions' data) within 1 %, and the efficiency lies near the classical fin's."""
    out = runpy.run_path(str(EXAMPLES / "radiating_fin.py"))["main"](quick=True)
    assert out["base"] == pytest.approx(out["out"], rel=1e-2)
    assert 0 < out["efficiency"] < 1 and out["efficiency"] == pytest.approx(out["classical"], rel=0.03)
    assert 300 < out["tip"] < 500 and "fin efficiency" in capsys.readouterr().out


def balance_line(line):
    """("stored heat change", 90628.7) from a line of the printed heat balance."""
    words = line.split("(")[0].split()
    return " ".join(words[:-1]), float(words[-1])


def run_fin_case(tmp_path, capsys, t_end):
    """``sphbc run`` on examples/radiating_fin.toml up to t_end, with checks of its printed balance against
    the written field; returns the balance's lines and the imbalance in % of the largest term."""
    from sphbc import cli
    text = (EXAMPLES / "radiating_fin.toml").read_text().replace("t_end = 60.0", f"t_end = {t_end}")
    case = tmp_path / "fin.toml"
    case.write_text(text)
    assert cli.main(["run", str(case), "-o", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    lines = out[out.index("heat balance from"):].splitlines()[1:8]
    terms = dict(balance_line(line) for line in lines)
    percent = float(lines[-1].split("(")[1].split()[0])
    through = np.array([terms[f"out through {tag}"] for tag in ("xmax", "xmin", "ymax", "ymin")])
    stored = terms["stored heat change"]
    # the balance closes on its own terms (printed to 6 digits), and the stored heat is sum V rho c (T_end - T_0)
    # of the written field
    assert terms["released by the source"] == 0
    assert terms["imbalance"] == pytest.approx(stored + through.sum(), abs=1e-5 * np.abs(through).max())
    assert percent == pytest.approx(100 * abs(terms["imbalance"]) / max(np.abs(through).max(), stored), rel=5e-3)
    data = np.load(tmp_path / "radiating_fin.npz")
    assert stored == pytest.approx((data["T"][-1] - data["T"][0]) @ data["volume"] * 2700.0 * 900.0, rel=1e-5)
    assert through[1] < 0 and np.delete(through, 1).min() > 0 and data["heat_rate_xmin"][-1] < 0
    return lines, percent


def test_radiating_fin_case_prints_a_closing_heat_balance(tmp_path, capsys):
    """After 5 s the imbalance is 1.18 % (most of it from the first steps of the suddenly heated base)."""
    _, percent = run_fin_case(tmp_path, capsys, 5.0)
    assert percent < 1.3


@pytest.mark.slow
def test_radiating_fin_case_balance_is_the_readme_one(tmp_path, capsys):
    """The whole case (60 s): the balance README.md prints, an imbalance of 0.536 % of the largest term."""
    lines, percent = run_fin_case(tmp_path, capsys, 60.0)
    assert percent < 0.6
    readme = (EXAMPLES.parent / "README.md").read_text()
    quoted = readme[readme.index("heat balance from t = 0 to 60"):].splitlines()[1:8]
    for printed, line in zip(lines, quoted, strict=True):
        (name, value), (quoted_name, quoted_value) = balance_line(printed), balance_line(line)
        assert name == quoted_name and value == pytest.approx(quoted_value, rel=2e-3, abs=1e-3), (printed, line)


def test_composite_wall_example_is_exact_with_and_without_contact_resistance(capsys):
    out = runpy.run_path(str(EXAMPLES / "composite_wall.py"))["main"](quick=True)
    for R, row in out.items():
        assert row["flux"] == pytest.approx(row["exact_flux"], rel=1e-10) and row["error"] < 1e-9
        assert row["jump"] == pytest.approx(R * row["exact_flux"], abs=1e-9)
    assert "contact" in capsys.readouterr().out


def test_composite_wall_case_runs_with_bodies_and_interfaces(tmp_path, capsys):
    from sphbc import case as casefile, cli
    case = casefile.Case(casefile.read(EXAMPLES / "composite_wall.toml"))
    ps, pb = case.particles, case.problem
    assert ps.interfaces == (("brick", "insulation"),) and pb.interfaces["brick|insulation"].R == 0.05
    assert set(pb.conductivity) == {0.7, 0.04}
    assert cli.main(["run", str(EXAMPLES / "composite_wall.toml"), "-o", str(tmp_path)]) == 0
    percent = float(next(line for line in capsys.readouterr().out.splitlines() if "imbalance" in line)
                    .split("(")[1].split()[0])
    assert percent < 0.1


def test_chip_on_board_example_balances_its_heat(capsys):
    """Copper on anisotropic FR4: at steady state the faces carry away the chip's heat (within the
    discretisation error of the re-entrant corners at the chip's edges)."""
    out = runpy.run_path(str(EXAMPLES / "chip_on_board.py"))["main"](quick=True)
    assert out["out"] == pytest.approx(out["released"], rel=0.08)
    assert 0 < out["into_board"] < out["released"] and 25 < out["hottest"] < 100
    assert "interfaces" in capsys.readouterr().out


def test_adaptive_steps_example(capsys):
    """The time error of each integrator falls as rtol tightens, and is what a local error control gives,
    C rtol^(p/(p+1)), with C at most twice the C measured (0.11 backward Euler, 0.048-0.081 bdf2, 0.016-0.028
    Crank-Nicolson; as in tests/test_integrators.py)."""
    rows = runpy.run_path(str(EXAMPLES / "adaptive_steps.py"))["main"](quick=True)
    for name, order, C in (("backward_euler", 1, 0.25), ("bdf2", 2, 0.17), ("crank_nicolson", 2, 0.06)):
        assert rows[name, 1e-5] < rows[name, 1e-3] / 5
        assert all(rows[name, rtol] < C * rtol ** (order / (order + 1)) for rtol in (1e-3, 1e-5)), rows
    assert "factorised" in capsys.readouterr().out
