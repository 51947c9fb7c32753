import math

import numpy as np
import pytest

from twin.model import trajectory as tr

PI60 = math.pi / 60


def test_table2_velocities_are_the_tables():
    t = np.array([0.0, 3.0, 9.99, 10.0, 20.0, 30.0])
    d = tr.Table2().sample(t)
    expected = np.where(t < 10, 0.008 * t, 0.08)
    assert np.allclose(d.velocity[:, 0], expected) and np.allclose(d.velocity[:, 1], expected)
    assert np.allclose(d.velocity[:, 2], -PI60)
    assert np.allclose(d.position[0], [0, 0, math.pi / 2])
    assert np.allclose(d.position[:, 0], np.where(t < 10, 0.004 * t**2, 0.4 + 0.08 * (t - 10)))
    assert np.allclose(d.acceleration[:, 0], np.where(t < 10, 0.008, 0.0))  # a breakpoint belongs to the next piece


def test_table3_velocities_are_the_tables():
    t = np.linspace(0, 60, 601)
    d = tr.Table3().sample(t)
    w = math.pi * t / 30
    pieces = [t < 15, (t >= 15) & (t < 30), (t >= 30) & (t < 45), t >= 45]
    xdot = np.select(pieces, [PI60 * np.cos(w), -PI60 * np.sin(w), PI60 * np.sin(w), PI60 * np.cos(w)])
    ydot = np.select(pieces, [PI60 * np.sin(w), -PI60 * np.cos(w), PI60 * np.cos(w), PI60 * np.sin(w)])
    phidot = np.select(pieces, [0.0, PI60, 0.0, -PI60])
    assert np.allclose(d.velocity, np.column_stack([xdot, ydot, phidot]), atol=1e-15)


def test_table3_path_is_continuous_and_closes():
    traj = tr.Table3()
    for tk in (15.0, 30.0, 45.0):
        before, after = traj.sample(np.array([tk - 1e-9, tk]))[0]
        assert np.allclose(before, after, atol=1e-9)
    jumps = traj.sample(np.array([15 - 1e-9, 15.0])).velocity
    assert np.abs(jumps[1] - jumps[0]).max() > 0.05  # the velocity jumps at the breakpoints
    assert np.allclose(traj.sample(60.0).position, [0.0, 0.0, 0.0], atol=1e-12)
    assert np.allclose(traj.sample(30.0).position, [0.0, 1.0, math.pi / 4], atol=1e-12)


@pytest.mark.parametrize("name", ["table2", "table3", "circle", "figure8", "line", "spin", "waypoints", "move"])
def test_derivatives_are_analytic_and_consistent(name):
    """Central differences of position and velocity match the analytic derivatives away from
    the paper's breakpoints; the library's trajectories have continuous acceleration everywhere."""
    traj = tr.make(name)
    t = np.linspace(0.013, 59.987, 4001)
    h = 1e-5
    d, dp, dm = traj.sample(t), traj.sample(t + h), traj.sample(t - h)
    smooth = np.ones_like(t, dtype=bool)
    if name in ("table2", "table3"):
        breaks = [10.0] if name == "table2" else [15.0, 30.0, 45.0]
        smooth = np.min(np.abs(t[:, None] - np.array(breaks)), axis=1) > 2 * h
    assert np.allclose(((dp.position - dm.position) / (2 * h))[smooth], d.velocity[smooth], atol=1e-7)
    assert np.allclose(((dp.velocity - dm.velocity) / (2 * h))[smooth], d.acceleration[smooth], atol=1e-6)
    if name not in ("table2", "table3"):
        assert np.abs(np.diff(d.acceleration, axis=0)).max() < 0.01  # no jumps in acceleration
        assert np.allclose(traj.sample(0.0).velocity, 0.0)  # starts at rest


def test_waypoints_end_at_the_last_pose_at_rest():
    pts = [(0, 0, 0), (1.0, 0.5, 0.3), (2.0, 0.0, -0.2)]
    traj = tr.make("waypoints", points=pts, speed=0.2, blend=1.5)
    end = traj.nominal_duration
    d = traj.sample(np.array([end, end + 5.0]))
    assert np.allclose(d.position, pts[-1], atol=1e-12)
    assert np.allclose(d.velocity, 0.0, atol=1e-12)


def test_move_goes_from_its_start_to_its_target_at_rest_within_its_limits():
    traj = tr.make("move", x0=1.0, y0=-1.0, phi0=0.2, x1=3.0, y1=0.5, phi1=-0.4, speed=0.3, yaw_rate=0.2,
                   acceleration=0.02)
    T = traj.duration
    distance = math.hypot(2.0, 1.5)
    # the slowest of the three limits sets T: here the acceleration, sqrt(5.774 D / 0.02) = 26.9 s
    # (the speed asks for 1.875 D / 0.3 = 15.6 s, the turn for 1.875 0.6 / 0.2 = 5.6 s)
    assert math.isclose(T, math.sqrt(10 / math.sqrt(3) * distance / 0.02), rel_tol=1e-12)
    start, end = traj.sample(np.array([0.0, T, T + 10.0])).position[[0, 1]], traj.sample(T + 10.0)
    assert np.allclose(start[0], [1.0, -1.0, 0.2], atol=1e-15) and np.allclose(start[1], [3.0, 0.5, -0.4], atol=1e-12)
    assert np.allclose(end.position, [3.0, 0.5, -0.4], atol=1e-12) and not end.velocity.any()
    speed, turn, acceleration, _ = traj.peaks()
    assert speed <= 0.3 + 1e-12 and turn <= 0.2 + 1e-12 and acceleration <= 0.02 + 1e-9
    assert math.isclose(acceleration, 0.02, rel_tol=1e-3)  # the binding limit is reached
    mid = traj.sample(T / 2)  # on the straight line, halfway
    assert np.allclose(mid.position, [2.0, -0.25, -0.1], atol=1e-12)


def test_line_goes_where_it_says():
    traj = tr.make("line", length=2.0, direction=math.pi / 2, x0=1.0)
    assert np.allclose(traj.sample(1e3).position, [1.0, 2.0, 0.0], atol=1e-12)


def test_circle_keeps_its_radius_at_full_speed():
    traj = tr.make("circle", radius=0.8, period=20.0, ramp=0.0, heading="tangent")
    d = traj.sample(np.linspace(0, 40, 101))
    assert np.allclose(np.hypot(d.position[:, 0], d.position[:, 1] - 0.8), 0.8)
    assert np.allclose(np.hypot(d.velocity[:, 0], d.velocity[:, 1]), 2 * math.pi * 0.8 / 20)
    assert np.allclose(d.velocity[:, 2], 2 * math.pi / 20)


def test_anchored_moves_the_start_pose_and_time():
    base = tr.make("line", length=1.0)
    traj = tr.Anchored(base, t0=5.0, origin=(2.0, 3.0, math.pi / 2))
    assert np.allclose(traj.sample(0.0).position, [2.0, 3.0, math.pi / 2])
    assert np.allclose(traj.sample(5.0).position, [2.0, 3.0, math.pi / 2])
    assert np.allclose(traj.sample(1e3).position, [2.0, 4.0, math.pi / 2], atol=1e-12)  # rotated by +90 degrees


@pytest.mark.parametrize("name,params,match", [
    ("zigzag", {}, "unknown trajectory 'zigzag'"),
    ("circle", {"diameter": 1.0}, "unknown parameter 'diameter'"),
    ("circle", {"radius": float("nan")}, "finite"),
    ("circle", {"radius": -1.0}, "greater than 0"),
    ("circle", {"heading": "sideways"}, "fixed"),
    ("spin", {"rate": "fast"}, "number"),
    ("waypoints", {"points": [[0, 0, 0]]}, "at least two"),
    ("waypoints", {"points": [[0, 0, 0], [1, float("inf"), 0]]}, "finite"),
    ("figure8", {"ramp": -1.0}, "at least 0"),
])
def test_bad_trajectories_are_rejected(name, params, match):
    with pytest.raises(tr.TrajectoryError, match=match):
        tr.make(name, **params)


def test_a_barely_turning_spin_is_a_spin_and_its_peaks_are_finite():
    """A subnormal rate is slow, not absurd: its lap would overflow, so the peaks are sought over a day."""
    traj = tr.make("spin", rate=5e-324).check_motion()
    assert all(math.isfinite(v) for v in traj.peaks())


def test_parameters_describe_every_trajectory():
    for name in tr.TRAJECTORIES:
        meta = tr.parameters(name)
        rebuilt = tr.make(name, **{k: v["default"] for k, v in meta.items()})
        assert rebuilt == tr.make(name)
        assert tr.make(**rebuilt.to_dict()) == rebuilt
