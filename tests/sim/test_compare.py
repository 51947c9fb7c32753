"""``omnitwin compare``, the Comparison it prints, and the time-scaled trajectory behind --speed."""

import csv
import math

import numpy as np
import pytest

from twin import sim
from twin.cli import main
from twin.model import trajectory
from twin.model.exact import ExactModel
from twin.model.paper import PaperModel
from twin.model.params import RobotParams
from twin.sim.compare import COLUMNS, compare, scaled_scenario

# -- TimeScaled ---------------------------------------------------------------------------


@pytest.mark.parametrize("base", [trajectory.Table3(), trajectory.Circle(), trajectory.Table2()])
def test_time_scaled_runs_the_same_path_faster(base):
    t = np.linspace(0.0, 14.0, 57)
    fast = trajectory.TimeScaled(base, 4.0)
    a, b = fast.sample(t), base.sample(4.0 * t)
    assert np.array_equal(a.position, b.position)
    assert np.allclose(a.velocity, 4.0 * b.velocity, rtol=0, atol=1e-15)
    assert np.allclose(a.acceleration, 16.0 * b.acceleration, rtol=0, atol=1e-15)
    assert fast.nominal_duration == pytest.approx(base.nominal_duration / 4.0)
    same = trajectory.TimeScaled(base, 1.0).sample(t)
    assert np.array_equal(same.velocity, base.sample(t).velocity)


def test_time_scaled_velocity_is_the_derivative_of_its_position():
    fast = trajectory.TimeScaled(trajectory.Circle(), 3.0)
    t, h = np.linspace(1.0, 9.0, 33), 1e-6
    numeric = (fast.sample(t + h).position - fast.sample(t - h).position) / (2 * h)
    assert np.allclose(numeric, fast.sample(t).velocity, atol=1e-7)


@pytest.mark.parametrize("speed", [0.0, -2.0, math.nan, math.inf, "fast"])
def test_time_scaled_rejects_bad_speeds(speed):
    with pytest.raises(trajectory.TrajectoryError, match="speed"):
        trajectory.TimeScaled(trajectory.Table3(), speed)


def test_time_scaled_rejects_a_base_that_is_not_a_trajectory():
    with pytest.raises(trajectory.TrajectoryError, match="base"):
        trajectory.TimeScaled("table3", 2.0)


def test_scaled_scenario_keeps_the_conditions_and_divides_the_duration():
    base = sim.scenario("table3")
    fast = scaled_scenario("table3", 4.0)
    assert fast.duration == pytest.approx(15.0) and fast.name == "table3 x4"
    assert (fast.q0, fast.kp, fast.kv, fast.plant_params) == (base.q0, base.kp, base.kv, base.plant_params)
    assert scaled_scenario("table3", 1.0) is base


# -- Comparison ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def fast_table3():
    return compare(scaled_scenario("table3", 4.0), 6.0)


def test_comparison_starts_together_and_drifts_apart(fast_table3):
    c = fast_table3
    assert np.array_equal(c.paper.t, c.exact.t) and len(c.exact.t) == 301
    assert np.array_equal(c.pose_difference[0], np.zeros(5))
    assert np.abs(c.pose_difference).max() > 1e-3
    s = c.summary()
    assert max(s["max_model_error"]) > 0.01
    assert all(0 < r <= m for r, m in zip(s["rms_model_error"], s["max_model_error"]))


def test_model_error_is_the_two_models_along_the_exact_run(fast_table3):
    c, p = fast_table3, RobotParams()
    for k in (0, 57, 199, 300):
        q, xv, u = c.exact.q[k], c.exact.xv[k], c.exact.u[k]
        assert np.allclose(c.a_paper[k], PaperModel(p).forward(q, xv, u), rtol=0, atol=1e-14)
        assert np.allclose(c.a_exact[k], ExactModel(p).forward(q, xv, u), rtol=0, atol=1e-14)


def test_the_exact_plant_is_the_paper_plant_when_the_caster_mass_sits_on_the_axle():
    """sg -> 0 (the caster's c.g. on its axle): the terms the paper drops vanish, and so does
    the gap between the two plants."""
    axle = RobotParams(sg1=1e-9, sg2=1e-9)
    c = compare(sim.scenario("table3"), 4.0, plant_params=axle, controller_params=axle)
    assert np.abs(c.pose_difference).max() < 1e-9
    assert np.abs(c.acceleration_error).max() < 1e-9


def test_format_prints_every_row(fast_table3):
    text = fast_table3.format()
    for label in ("max |e|, paper plant", "max |e|, exact plant", "max |exact - paper| pose",
                  "max |exact - paper| caster", "max |exact - paper| u", "max |a_paper - a_exact|",
                  "rms (a_paper - a_exact)"):
        assert label in text


# -- the command --------------------------------------------------------------------------


def test_compare_command_writes_csv_and_figure(tmp_path, capsys):
    out, png = tmp_path / "cmp.csv", tmp_path / "sub" / "cmp.png"
    assert main(["compare", "table3", "--speed", "4", "--duration", "2", "--out", str(out), "--plot", str(png)]) == 0
    text = capsys.readouterr().out
    assert "table3 x4: 2.00 s" in text and "model error" in text
    with open(out) as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == COLUMNS and len(rows) == 102
    data = np.array(rows[1:], dtype=float)
    assert np.allclose(data[:, 0], np.arange(101) * 0.02)
    assert np.isfinite(data).all()
    assert png.stat().st_size > 10_000


def test_compare_command_on_a_trajectory_with_the_exact_controller(capsys):
    assert main(["compare", "circle", "--duration", "1", "--controller", "exact", "--kp", "4", "--kv", "4"]) == 0
    assert "controller exact" in capsys.readouterr().out


@pytest.mark.parametrize("argv,message", [
    (["--speed", "0"], "--speed: must be more than 0"),
    (["--speed", "nan"], "--speed: must be finite"),
    (["--duration", "-1"], "--duration: must be at least 0"),
    (["--kp", "1", "2"], "--kp takes one value or three"),
    (["--kv", "-1"], "--kv: must be more than 0, got -1"),
    (["--params", "/nonexistent/robot.toml"], "--params: no such file"),
    (["--substeps", "0"], "--substeps: must be at least 1"),
])
def test_compare_command_rejects_bad_input_and_writes_nothing(tmp_path, capsys, argv, message):
    out = tmp_path / "cmp.csv"
    assert main(["compare", "table3", "--duration", "0.1", "--out", str(out), *argv]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_compare_command_rejects_an_unknown_scenario(capsys):
    assert main(["compare", "mars"]) == 2
    assert "unknown scenario 'mars'" in capsys.readouterr().err


def test_simulate_runs_the_exact_plant_under_the_paper_controller(capsys):
    assert main(["simulate", "table3", "--plant", "exact", "--controller", "paper", "--duration", "1"]) == 0
    assert "plant exact, controller paper" in capsys.readouterr().out
