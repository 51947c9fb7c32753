"""Batch identification from 30 s of table3 and figure8 on a machine carrying a payload drawn
at random (:data:`tests.learn.emulate.PAYLOAD_RANGE`, seeded): from the recorded state, and
from only the board's counts and D/A voltages in hardware mode, through recordings and the CLI."""

from __future__ import annotations

import numpy as np
import pytest

from twin import protocol
from twin.cli import main
from twin.io.learning import series_from_counts, series_from_states
from twin.io.recording import RecordingWriter, open_recording
from twin.io.runs import write_run
from twin.learn.batch import identify
from twin.learn.data import from_states
from twin.model.machine import MachineModel
from twin.model.params import RobotParams
from twin.sim import TICK_ARRAYS, Run

from .emulate import hardware_run, ideal_run, random_payload

P = RobotParams()
SEED = 20261218
"""The seed of the payload (drawn once for every test of this module)."""
COVER = 3.0
"""An estimate is within this many standard errors of the truth."""
BOUNDS = {"state": {"m": 0.02, "I": 0.05}, "counts": {"m": 0.05, "I": 0.10}}
"""The issue's accuracy: relative error of m and I."""
pytestmark = pytest.mark.timeout(300)


@pytest.fixture(scope="module")
def machine():
    return random_payload(SEED)


@pytest.fixture(scope="module")
def recordings(machine, tmp_path_factory) -> dict:
    """For each scenario, a state recording (ideal mode) and a hardware-mode recording (the
    bridge's counts messages and the twin's states), each 30 s."""
    folder = tmp_path_factory.mktemp("identify")
    out = {}
    for name in ("table3", "figure8"):
        state_path = folder / f"{name}-state.mcap"
        write_run(ideal_run(name, machine, 30.0), state_path)
        counts, _ = hardware_run(name, machine, 30.0)
        counts_path = folder / f"{name}-counts.mcap"
        with RecordingWriter(counts_path, clock="sim", metadata={"period": "0.02", "robots": "robot0"}) as writer:
            for msg in counts:
                writer.write(protocol.counts_key("robot0"), msg.to_json(), round(msg.t * 1e9), msg.seq)
        out[name] = {"state": state_path, "counts": counts_path}
    return out


def _estimate(recordings, machine, name: str, source: str):
    rec = open_recording(recordings[name][source])
    data = series_from_states(rec, "robot0") if source == "state" else series_from_counts(rec, "robot0", P)
    return identify(data, P), dict(zip(("m", "mx", "my", "I"), MachineModel(P, machine).theta[:4]))


CASES = [("table3", "state"), ("figure8", "state"), ("table3", "counts"), ("figure8", "counts")]


@pytest.mark.parametrize(("name", "source"), CASES)
def test_m_and_I_from_a_recording(recordings, machine, name: str, source: str) -> None:
    result, truth = _estimate(recordings, machine, name, source)
    for parameter, bound in BOUNDS[source].items():
        assert abs(result.value(parameter) - truth[parameter]) <= bound * truth[parameter], \
            (parameter, result.value(parameter), truth[parameter])
    assert result.condition <= 100
    assert {"mu1", "mu2"} <= set(result.refused)


@pytest.mark.parametrize(("name", "source"), CASES)
def test_the_standard_errors_cover_the_truth(recordings, machine, name: str, source: str) -> None:
    result, truth = _estimate(recordings, machine, name, source)
    for parameter in ("m", "I"):
        error = result.value(parameter) - truth[parameter]
        assert abs(error) <= COVER * result.error(parameter), (parameter, error, result.error(parameter))


def test_the_identified_toml_drives_the_controller(recordings, machine, tmp_path, capsys) -> None:
    out = tmp_path / "est.toml"
    assert main(["identify", str(recordings["figure8"]["state"]), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "nominal" in printed and "std error" in printed and "mu1" in printed
    estimate = RobotParams.from_toml(out)
    truth = MachineModel(P, machine).theta
    assert estimate.m == pytest.approx(truth[0], rel=0.02)
    assert estimate.I == pytest.approx(truth[3], rel=0.05)
    assert main(["simulate", "figure8", "--duration", "2", "--controller", "exact", "--controller-params",
                 str(out)]) == 0


def test_paper_model_and_counts_through_the_cli(recordings, capsys) -> None:
    assert main(["identify", str(recordings["table3"]["counts"]), "--from", "counts", "--model", "paper"]) == 0
    printed = capsys.readouterr().out
    assert "low-passed" in printed
    ms1 = next(line for line in printed.splitlines() if line.startswith("ms1"))
    assert "not in the paper's model" in ms1


def test_a_run_that_cannot_determine_a_parameter_refuses_it() -> None:
    """A straight line never turns the casters against the steering axes' friction: bs is refused."""
    run = ideal_run("line", random_payload(SEED + 1), 20.0)
    result = identify(from_states(run.q, run.xv, run.u, run.period), P)
    assert "bs" not in result.estimated
    assert "condition number" in result.refused["bs"]
    assert np.isnan(result.error("bs"))
    assert result.condition <= 100


def test_a_recording_without_counts_is_a_one_line_error(recordings, capsys) -> None:
    assert main(["identify", str(recordings["table3"]["state"]), "--from", "counts"]) != 0
    assert "hardware mode" in capsys.readouterr().err


def test_friction_at_the_wheels_and_steering_axes_is_identified() -> None:
    machine = random_payload(SEED + 2).replace(wheel_viscous=0.002, wheel_coulomb=0.004, steer_viscous=0.02,
                                               steer_coulomb=0.01)
    run = ideal_run("table3", machine, 30.0)
    result = identify(from_states(run.q, run.xv, run.u, run.period), P)
    truth = dict(zip(("bw", "cw", "bs", "cs"), MachineModel(P, machine).theta[10:]))
    for name, value in truth.items():
        assert result.value(name) == pytest.approx(value, rel=0.02), name
    assert result.value("m") == pytest.approx(MachineModel(P, machine).theta[0], rel=0.002)


def test_a_power_up_in_a_counts_recording_is_not_differentiated_across(recordings, tmp_path) -> None:
    """A new resets value (the twin moved the robot, the board powered up) marks the period
    before it unknown and no rate window spans it; the rest of the run is used."""
    rec = open_recording(recordings["figure8"]["counts"])
    messages = [r.data for r in rec.records(keys=[protocol.counts_key("robot0")])]
    path = tmp_path / "powered.mcap"
    with RecordingWriter(path, clock="sim", metadata={"period": "0.02"}) as writer:
        for data in messages:
            data = {**data, "resets": 1 if data["seq"] >= 700 else 0}
            writer.write(protocol.counts_key("robot0"), data, round(data["t"] * 1e9), data["seq"])
    data = series_from_counts(open_recording(path), "robot0", P)
    _, used = data.equations(P)
    assert not used[699]  # the period that ended at the power-up: its torque is not known
    assert not used[692:706].any()  # no wheel rate from a window across it (H = 6 readings either side)
    assert used[691]
    assert used[100:680].all() and used[720:1400].all()


def test_a_recording_of_several_robots_needs_one_named(tmp_path, capsys) -> None:
    run = ideal_run("table3", random_payload(SEED), 2.0)
    path = tmp_path / "two.mcap"
    arrays = {name: np.stack([getattr(run, name)] * 2, axis=1) for name in TICK_ARRAYS}
    both = Run("table3", run.period, run.t, **arrays)
    write_run(both, path)
    assert main(["identify", str(path)]) == 2
    assert "name one with --robot" in capsys.readouterr().err
    assert main(["identify", str(path), "--robot", "robot7"]) == 2
    assert "no robot 'robot7'" in capsys.readouterr().err
    assert main(["identify", str(path), "--robot", "robot1"]) == 0
