"""The adaptive controller on figure8 with a payload the controller does not know (drawn at
random, seeded), against the nominal controller (Table 1's values) and the matched one (the
true values), and a payload picked up mid-run."""

from __future__ import annotations

import numpy as np
import pytest

from twin import sim
from twin.cli import main
from twin.learn.adaptive import AdaptiveSimulation
from twin.learn.rls import RecursiveEstimator, project
from twin.model.control import Gains, ResolvedAccelerationController
from twin.model.exact import ExactModel
from twin.model.machine import MachineModel
from twin.model.params import RobotParams

from .emulate import random_payload

P = RobotParams()
SEED = 20261217
pytestmark = pytest.mark.timeout(300)


def _simulation(kind: str, plant: MachineModel, controller_model=None):
    sc = sim.scenario("figure8")
    controller = ResolvedAccelerationController(controller_model or ExactModel(P), Gains(sc.kp, sc.kv))
    cls = AdaptiveSimulation if kind == "adaptive" else sim.Simulation
    extra = {"params": P} if kind == "adaptive" else {}
    return cls(plant, controller, sc.trajectory, np.array(sc.q0), period=sc.period, backend="python", **extra)


def _errors(run: sim.Run) -> tuple[float, float]:
    """Max position error |(e_x, e_y)| over the whole run and over its second half [m]."""
    e = np.hypot(run.e[:, 0], run.e[:, 1])
    return float(e.max()), float(e[run.t >= run.t[-1] / 2].max())


@pytest.fixture(scope="module")
def runs():
    machine = random_payload(SEED)
    plant = MachineModel(P, machine)
    out = {}
    for kind, model in (("nominal", None), ("matched", MachineModel(P, machine)), ("adaptive", None)):
        simulation = _simulation(kind, plant, model)
        out[kind] = (sim.run(simulation, 40.0), simulation)
    return plant, out


def test_adaptive_tracks_a_tenth_of_the_nominal_error(runs) -> None:
    _, out = runs
    nominal, matched, adaptive = (_errors(out[k][0]) for k in ("nominal", "matched", "adaptive"))
    assert matched[1] < nominal[1] / 10  # the payload matters: knowing it tracks far better
    assert adaptive[1] <= nominal[1] / 10
    assert adaptive[0] <= nominal[0] / 2


def test_the_estimate_converges_to_the_machine(runs) -> None:
    plant, out = runs
    estimator = out["adaptive"][1].estimators[0]
    truth = plant.theta
    for name in ("m", "mx", "my"):
        i = estimator.names.index(name)
        j = estimator.free[i]
        assert abs(estimator.theta[j] - truth[j]) <= 0.02 * abs(truth[0]), name
        assert abs(estimator.theta[j] - truth[j]) <= 3 * estimator.std[j], name


def test_a_payload_picked_up_mid_run_is_reidentified() -> None:
    machine = random_payload(SEED + 1)
    simulation = _simulation("adaptive", MachineModel(P))
    flags = []

    def pick_up(s: sim.Simulation) -> None:
        s.set_plant(MachineModel(P, machine))

    sim.run(simulation, 20.0)
    assert not any(r is not None and r.diverged for r in simulation.residuals)
    estimator = simulation.estimators[0]
    assert estimator.theta[0] == pytest.approx(P.m, rel=0.001)  # the bare machine: Table 1's mass
    pick_up(simulation)
    for _ in range(500):
        simulation.step()
        flags.append(simulation.residuals[0].diverged)
    assert flags[0]  # the residual showed the change at once
    assert not any(flags[100:])  # and the model explains the machine again
    truth = MachineModel(P, machine).theta
    assert estimator.theta[0] == pytest.approx(truth[0], rel=0.02)


def test_projection_keeps_the_parameters_physical() -> None:
    theta = MachineModel(P).theta.copy()
    theta[[0, 3, 5, 10]] = (-1.0, -2.0, -3.0, -0.5)
    theta[1] = 2.0
    out = project(theta)
    assert out[0] == 0.1 and out[5] == 1e-6 and out[10] == 0.0
    assert out[3] == pytest.approx(2.0**2 / 0.1)  # I >= (mx^2 + my^2) / m


def test_an_unexcited_parameter_keeps_its_prior_spread() -> None:
    estimator = RecursiveEstimator(P, 0.02)
    i = estimator.free[estimator.names.index("I")]
    assert estimator.std[i] == pytest.approx(P.I)
    for _ in range(50):  # pure translation along X: no rotation, the platform's inertia is not seen
        estimator.update([0.0, 0.0, 0.1, 0.0, 0.0], [0.0, 0.0, 0.1, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0])
    assert estimator.std[i] > 0.5 * P.I


def test_simulate_adaptive_cli(tmp_path, capsys) -> None:
    toml = tmp_path / "payload.toml"
    random_payload(SEED).to_toml(toml)
    later = tmp_path / "more.toml"
    random_payload(SEED + 2).to_toml(later)
    assert main(["simulate", "figure8", "--duration", "12", "--plant", "exact", "--controller", "adaptive",
                 "--machine", str(toml), "--machine-change", f"6:{later}"]) == 0
    printed = capsys.readouterr().out
    assert "controller adaptive" in printed
    row = next(line for line in printed.splitlines() if line.startswith("m "))
    estimate, truth = float(row.split()[3]), float(row.split()[-1])
    assert truth == pytest.approx(MachineModel(P, random_payload(SEED + 2)).theta[0], rel=1e-5)
    assert estimate == pytest.approx(truth, rel=0.02)


def test_adapt_report_with_a_payload_picked_up(tmp_path, capsys) -> None:
    toml = tmp_path / "payload.toml"
    machine = random_payload(SEED + 3)
    machine.to_toml(toml)
    assert main(["adapt", "figure8", "--duration", "16", "--machine-change", f"8:{toml}"]) == 0
    lines = capsys.readouterr().out.splitlines()
    table = lines[2:5]  # after the title and the header: nominal, matched, adaptive
    rows = {line.split()[0]: [float(v) for v in line.split()[1:]] for line in table}
    assert list(rows) == ["nominal", "matched", "adaptive"]
    assert rows["adaptive"][2] <= rows["nominal"][2] / 10  # max over the second half [mm]
    m = next(line for line in lines if line.strip().startswith("m "))
    settled = float(m.split("from")[1].split("s")[0])
    assert 8.0 <= settled <= 9.0  # re-identified within a second of the pick-up
    assert float(m.split("truth")[1]) == pytest.approx(MachineModel(P, machine).theta[0], rel=1e-5)


@pytest.mark.timeout(60)
def test_a_served_adaptive_controller_refuses_the_parameters_it_would_not_use():
    """Under the adaptive controller a ``params`` command may restart the estimator from new
    inertial values; a geometry or gain factor it would not use is refused, nothing changed."""
    from tests.serving import running_server

    with running_server(scenario="table3", controller="adaptive", rate=0.0, paused=True) as server:
        before = server.info("robot0")["controller"]["params"]
        reply = server.submit("robot0", "params", {"controller": {"k1": 1.0, "m": 30.0}}).result(10)
        assert not reply["ok"] and reply["error"].startswith("params: controller.k1: the adaptive controller keeps")
        assert server.info("robot0")["controller"]["params"] == before
        same_k1 = before["k1"]  # the value it has: not a change (the viewer's "match" sends every field)
        reply = server.submit("robot0", "params", {"controller": {"m": 30.0, "k1": same_k1}}).result(10)
        assert reply["ok"] and reply["controller"]["m"] == 30.0
        assert server.info("robot0")["controller"]["params"]["m"] == 30.0
