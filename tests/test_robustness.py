"""Blow-up and misuse detection, and determinism."""
import numpy as np
import pytest

import sphbc
from sphbc import cli
from sphbc.simulation import temperature_bounds


class HeatGeneratingWall(sphbc.BoundaryCondition):
    """A misuse: -k dT/dn = h (T - T_inf) with h = -3 < 0: the wall feeds heat back and T grows like e^{9t}."""

    name = "heat_generating_wall"
    time_dependent = time_dependent_data = False

    def coefficients(self, x, t, conductivity, index):
        return -3.0, conductivity, 0.0


def test_growth_beyond_the_maximum_principle_is_stopped():
    ps = sphbc.geometry.line(0.0, 1.0, 0.05)
    pb = sphbc.HeatProblem(ps, initial=1.0, boundary={"xmin": sphbc.Neumann(0.0), "xmax": HeatGeneratingWall()})
    assert temperature_bounds(pb) == pytest.approx((-0.05, 1.05))
    with pytest.raises(sphbc.StabilityError, match=r"at particle \d+ .* at step \d+, t = .* leaves \[-0.05, 1.05\]"
                                                   r".*dt too large.*hdx.*normal"):
        sphbc.solve(pb, 1.0, integrator="backward_euler", dt=0.01)


def test_non_finite_values_are_stopped_with_the_step_and_cause():
    ps = sphbc.geometry.line(0.0, 1.0, 0.05)
    pb = sphbc.HeatProblem(ps, initial=1.0, boundary={"xmin": sphbc.Neumann(0.0), "xmax": HeatGeneratingWall()})
    run = sphbc.simulation.Simulation(pb, 100.0, integrator="backward_euler", dt=0.01)   # x1.1 a step
    run.bounds = None                       # only the finiteness check is left
    with pytest.raises(sphbc.StabilityError, match="non-finite temperature at step \\d+.*too large"):
        run.advance()
    assert np.isfinite(run.integrator.y).all()   # the bad step was not committed


def test_bounds_apply_only_where_the_maximum_principle_holds():
    ps = sphbc.geometry.line(0.0, 1.0, 0.1)
    robin = {"xmin": sphbc.Dirichlet(3.0), "xmax": sphbc.Robin(h=1.0, T_inf=-2.0)}
    assert temperature_bounds(sphbc.HeatProblem(ps, initial=1.0, boundary=robin)) == pytest.approx((-2.25, 3.25))
    flux = {"xmin": sphbc.Neumann(q=1.0), "xmax": sphbc.Robin(h=1.0, T_inf=0.0)}
    assert temperature_bounds(sphbc.HeatProblem(ps, initial=1.0, boundary=flux)) is None
    assert temperature_bounds(sphbc.HeatProblem(ps, initial=1.0, boundary=robin, source=1.0)) is None
    varying = {"xmin": sphbc.Dirichlet(lambda x, t: t + 0 * x[:, 0]), "xmax": sphbc.Robin(h=1.0, T_inf=0.0)}
    assert temperature_bounds(sphbc.HeatProblem(ps, initial=1.0, boundary=varying)) is None


def test_cli_keeps_the_last_good_state(tmp_path, capsys):
    sphbc.register("boundary_condition", replace=True)(HeatGeneratingWall)
    case = tmp_path / "bad.toml"
    case.write_text('name = "bad"\ninitial = 1.0\n[geometry]\ntype = "line"\nx0 = 0.0\nx1 = 1.0\ndx = 0.05\n'
                    '[material]\nconductivity = 1.0\ndensity = 1.0\nheat_capacity = 1.0\n'
                    '[boundary.xmin]\ntype = "neumann"\nq = 0.0\n[boundary.xmax]\ntype = "heat_generating_wall"\n'
                    '[numerics]\nintegrator = "backward_euler"\ndt = 0.01\n[time]\nt_end = 1.0\n')
    assert cli.main(["run", str(case), "-o", str(tmp_path), "-q"]) == 2
    err = capsys.readouterr().err
    assert "leaves [" in err and "last good state" in err and "bad.checkpoint.npz" in err
    state = np.load(tmp_path / "bad.checkpoint.npz")
    assert np.isfinite(state["integrator_y"]).all() and state["integrator_y"].max() <= 1.05
    assert not (tmp_path / "bad.npz").exists()


def test_same_case_twice_and_with_one_or_two_threads_is_bit_identical(tmp_path):
    case = tmp_path / "plate.toml"
    # 2 threads split every row loop; 400 particles and 20 steps show a difference as well as 2600 and 200 do
    text = (cli.default_case_text().replace("dx = 0.025", "dx = 0.05").replace("t_end = 0.1", "t_end = 0.01")
            .replace('closure = "lsq2"', 'closure = "esmaili"'))
    case.write_text(text.replace("[geometry]", "[geometry]\nperturb = 0.2\nseed = 3", 1))
    fields = []
    for k, threads in enumerate(("1", "2", "2")):
        out = tmp_path / f"run{k}"
        assert cli.main(["run", str(case), "-o", str(out), "-q", "--threads", threads]) == 0
        fields.append(np.load(out / "plate_robin.npz")["T"])
    assert all(np.array_equal(fields[0], f) for f in fields[1:])


def test_explicit_time_step_is_deterministic():
    ps = sphbc.geometry.box([0, 0], [1, 1], 1 / 24).perturbed(0.2, seed=1)
    pb = sphbc.HeatProblem(ps, initial=1.0, boundary={t: sphbc.Robin(h=2.0, T_inf=0.0) for t in ps.tag_names})
    dts = {sphbc.simulation.Simulation(pb, 0.01, integrator="rk2").integrator.dt for _ in range(3)}
    assert len(dts) == 1
