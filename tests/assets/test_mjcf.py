"""The robot as MJCF: MuJoCo loads it, its mass matrix is the exact model's, and it rolls as the exact model does."""

from __future__ import annotations

from pathlib import Path

import mujoco  # the bench extra; CI installs it, so a missing MuJoCo fails here rather than skipping
import numpy as np
import pytest

from twin import sim
from twin.assets import mjcf as mjcf_module
from twin.bench import mujoco_robot
from twin.bench.mujoco_robot import MujocoRobot
from twin.cli import main
from twin.model.exact import ExactModel
from twin.model.paper import PaperModel
from twin.model.params import RobotParams

REPO = Path(__file__).resolve().parents[2]
OTHER = RobotParams(m=40.0, I=6.0, L1=0.3, L2=0.5, m1=4.0, I1=0.06, s2=0.05, sg2=0.02, d1=0.2, Iw2=0.01, r2=0.07)


def test_committed_mjcf_is_the_generated_one():
    path = REPO / "assets" / mjcf_module.FILE_NAME
    assert path.exists(), f"{path} is missing: run `omnitwin assets --mjcf`"
    stale = "assets/omnitwin.xml is stale: run `omnitwin assets --mjcf`"
    assert path.read_text() == mjcf_module.mjcf(RobotParams()), stale


def test_assets_mjcf_writes_a_model_mujoco_loads(tmp_path):
    assert main(["assets", "--out", str(tmp_path), "--mjcf"]) == 0
    model = mujoco.MjModel.from_xml_path(str(tmp_path / "omnitwin.xml"))
    assert (model.nq, model.nv, model.nu) == (13, 12, 4)
    assert [model.actuator(i).name for i in range(4)] == ["u_r1", "u_l1", "u_r2", "u_l2"]
    assert model.opt.timestep == mjcf_module.TIMESTEP
    np.testing.assert_allclose(model.actuator_gear[:, 0], [2.6] * 4)
    assert main(["assets", "--out", str(tmp_path / "meshes")]) == 0  # without --mjcf: meshes only
    assert not (tmp_path / "meshes" / "omnitwin.xml").exists()


@pytest.mark.parametrize("params", [RobotParams(), OTHER], ids=["table1", "other"])
def test_the_assembly_has_table_1_mass_centre_and_inertia(params):
    model = mujoco.MjModel.from_xml_string(mjcf_module.mjcf(params))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    for i in (1, 2):
        body = model.body(f"caster{i}").id
        assert model.body_subtreemass[body] == pytest.approx(getattr(params, f"m{i}"), rel=1e-14)
        assert mjcf_module.caster_body(params, i)[2] > 0.5 * getattr(params, f"I{i}")
    assert model.body_subtreemass[model.body("platform").id] == pytest.approx(
        params.m + params.m1 + params.m2, rel=1e-14)


@pytest.mark.parametrize("params", [RobotParams(), OTHER], ids=["table1", "other"])
def test_reduced_mass_matrix_is_the_exact_models(params):
    robot = MujocoRobot(params)
    exact = ExactModel(params)
    rng = np.random.default_rng(7)
    poses = [np.zeros(5), np.array([0.3, -0.2, 1.0, 1.0, 1.0]), *rng.uniform(-4, 4, size=(8, 5))]
    worst = 0.0
    for q in poses:
        reduced = robot.reduced_mass_matrix(q)
        expected = exact.mass_matrix(q)
        worst = max(worst, float(np.abs(reduced - expected).max() / np.abs(expected).max()))
        # Not the paper's mass matrix by accident of a pose: it depends on the caster angles.
    assert worst < 1e-12
    assert np.abs(robot.reduced_mass_matrix(poses[2]) - robot.reduced_mass_matrix(poses[3])).max() > 0.1
    # The wrong split (all of m1 at the steering axis) is caught by the same comparison.
    wrong = MujocoRobot(params.replace(sg1=params.s1))
    assert np.abs(wrong.reduced_mass_matrix(poses[2]) - exact.mass_matrix(poses[2])).max() > 1e-3


def test_the_wheels_roll_without_slip_when_put_in_motion():
    """qvel from velocity_map moves every tyre's lowest point at zero velocity (Eqs 3, 4)."""
    robot = MujocoRobot()
    q, xv = np.array([0.1, 0.2, 0.7, -0.4, 2.0]), np.array([0.3, -0.2, 0.5])
    robot.put(q, xv)
    velocity = np.zeros(6)
    for name in ("wheel_r1", "wheel_l1", "wheel_r2", "wheel_l2"):
        body = robot.model.body(name).id
        mujoco.mj_objectVelocity(robot.model, robot.data, mujoco.mjtObj.mjOBJ_BODY, body, velocity, 0)
        contact = velocity[3:] + np.cross(velocity[:3], [0.0, 0.0, -0.05])
        assert np.abs(contact).max() < 1e-12, name
    np.testing.assert_allclose(robot.pose(), q, atol=1e-15)


@pytest.mark.timeout(120)
def test_open_loop_replay_of_a_recorded_run_stays_within_a_millimetre():
    """Table 3 on the exact plant (16 RK4 substeps), its torques replayed in MuJoCo at the
    recommended step: the platform stays within 1 mm of the recorded path for 60 s."""
    recorded = sim.run(sim.build("table3", plant="exact", substeps=16), 60.0)
    robot = MujocoRobot()
    robot.put(recorded.q[0], recorded.xv[0])
    poses = robot.replay(recorded.u[:-1], recorded.period)
    error = np.hypot(*(poses[:, :2] - recorded.q[:, :2]).T)
    assert error.max() < 1e-3
    assert np.abs(poses[:, 3:] - recorded.q[:, 3:]).max() < 0.02  # the casters follow too
    assert np.hypot(*(recorded.q[-1, :2] - recorded.q[0, :2])) > 0.5 or np.abs(recorded.q[:, :2]).max() > 0.5
    # The comparison can fail: the paper's plant's torques (a different machine) miss by far more.
    paper = sim.run(sim.build("table3", plant="paper", substeps=16), 60.0)
    robot.put(paper.q[0], paper.xv[0])
    assert np.hypot(*(robot.replay(paper.u[:-1], paper.period)[:, :2] - paper.q[:, :2]).T).max() > 1e-3


def test_a_missing_mujoco_is_one_line_naming_the_extra(monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "mujoco", None)
    with pytest.raises(mujoco_robot.MujocoMissingError, match=r"pip install 'omnitwin\[bench\]'"):
        mujoco_robot.require()
    assert PaperModel  # the twin itself needs no MuJoCo
