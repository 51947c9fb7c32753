"""The URDF: the committed file is the one the parameters give, it loads with yourdfpy (meshes
included), its joints are the ROS layer's, and its wheels sit where the model puts them."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yourdfpy

from twin.assets import urdf
from twin.model.params import RobotParams
from twin.ros.messages import JOINTS

ASSETS = Path(__file__).resolve().parents[2] / "assets"


def test_the_committed_urdf_is_the_one_the_parameters_give():
    assert (ASSETS / "omnitwin.urdf").read_text() == urdf(RobotParams()), "run omnitwin assets"


@pytest.fixture(scope="module")
def robot():
    return yourdfpy.URDF.load(str(ASSETS / "omnitwin.urdf"), build_scene_graph=True, load_meshes=True)


def test_it_loads_with_its_meshes_joints_and_inertias(robot):
    p = RobotParams()
    assert set(robot.joint_map) == set(JOINTS)
    assert all(j.type == "continuous" for j in robot.joint_map.values())
    for i in (1, 2):
        assert list(robot.joint_map[f"caster{i}_steering"].axis) == [0, 0, 1]
        for side in ("right", "left"):
            assert list(robot.joint_map[f"caster{i}_wheel_{side}"].axis) == [0, 1, 0]
        caster = robot.link_map[f"caster{i}_link"].inertial
        assert caster.mass == getattr(p, f"m{i}") and caster.inertia[2, 2] == getattr(p, f"I{i}")
        assert caster.origin[0, 3] == pytest.approx(-(getattr(p, f"s{i}") - getattr(p, f"sg{i}")), abs=1e-15)
        wheel = robot.link_map[f"caster{i}_wheel_right_link"].inertial
        assert wheel.inertia[1, 1] == getattr(p, f"Iw{i}")
    base = robot.link_map["base_link"].inertial
    assert base.mass == p.m and base.inertia[2, 2] == p.I
    names = {name for link in robot.link_map.values() for v in link.visuals for name in [v.geometry.mesh.filename]}
    assert names == {"platform.glb", "caster1.glb", "caster2.glb", "wheel1.glb", "wheel2.glb"}
    assert len(robot.scene.geometry) >= 7  # every visual loaded from its GLB


def _world(pose: tuple[float, float, float]) -> np.ndarray:
    x, y, phi = pose
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s, 0, x], [s, c, 0, y], [0, 0, 1, 0], [0, 0, 0, 1.0]])


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_wheels_are_where_the_model_puts_them(robot, seed):
    """At a random pose and caster postures: each wheel centre from the URDF's forward kinematics
    equals p + L_i R(phi) (+-1, 0) + R(phi_i) (-s_i, -+d_i) at height r_i (the model's geometry)."""
    rng = np.random.default_rng(seed)
    p = RobotParams()
    x, y, phi, phi1, phi2 = rng.uniform(-3, 3, 5)
    theta = rng.uniform(-10, 10, 4)
    robot.update_cfg({"caster1_steering": phi1 - phi, "caster2_steering": phi2 - phi,
                      "caster1_wheel_right": theta[0], "caster1_wheel_left": theta[1],
                      "caster2_wheel_right": theta[2], "caster2_wheel_left": theta[3]})
    world = _world((x, y, phi))
    for i, phi_i, sign in ((1, phi1, 1.0), (2, phi2, -1.0)):
        L, s, d, r = (getattr(p, f"{k}{i}") for k in ("L", "s", "d", "r"))
        axis = np.array([x, y]) + sign * L * np.array([math.cos(phi), math.sin(phi)])
        heading, left = np.array([math.cos(phi_i), math.sin(phi_i)]), np.array([-math.sin(phi_i), math.cos(phi_i)])
        for side, lateral in (("right", -d), ("left", d)):
            expected = np.array([*(axis - s * heading + lateral * left), r])
            got = (world @ robot.get_transform(f"caster{i}_wheel_{side}_link", "base_link"))[:3, 3]
            np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)


def test_the_viewer_draws_the_wheels_where_the_urdf_puts_them(robot):
    """The viewer's batched scene (twin.viewer.scene.fleet_poses) and the URDF agree."""
    from twin.viewer.scene import FleetGeometry, fleet_poses

    rng = np.random.default_rng(7)
    q, theta = rng.uniform(-3, 3, (1, 5)), rng.uniform(-10, 10, (1, 4))
    x, y, phi, phi1, phi2 = q[0]
    robot.update_cfg({"caster1_steering": phi1 - phi, "caster2_steering": phi2 - phi,
                      **{j: a for j, a in zip(JOINTS[2:], theta[0], strict=True)}})
    poses = fleet_poses(q, theta, np.zeros((1, 3)), FleetGeometry.from_params([RobotParams()]))
    world = _world((x, y, phi))
    for i in (1, 2):
        for k, side in enumerate(("right", "left")):
            got = (world @ robot.get_transform(f"caster{i}_wheel_{side}_link", "base_link"))[:3, 3]
            np.testing.assert_allclose(poses.wheel_pos[0, i - 1, k], got, rtol=0, atol=1e-9)
