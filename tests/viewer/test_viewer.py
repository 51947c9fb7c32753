"""The viewer's scene maths, trails, plots and GUI on a real viser server (no browser here)."""

from __future__ import annotations

import math
import queue
import threading
import time

import numpy as np
import pytest
import viser
import viser.transforms as vtf

from tests.serving import free_port, running_server
from tests.waiting import wait_for
from twin import sim
from twin.model import trajectory
from twin.model.params import RobotParams
from twin.viewer.gui import payload_inertia
from twin.viewer.plots import LivePlots, PlotHistory, relative_caster_angles
from twin.viewer.scene import FleetGeometry, FleetScene, Trail, fleet_poses, quat_mul, quat_y, quat_z


@pytest.fixture
def viser_server():
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    yield server
    server.stop()


def test_quaternions_match_viser_transforms(rng):
    a, b = rng.uniform(-4, 4, 2)
    np.testing.assert_allclose(quat_z(a), vtf.SO3.from_z_radians(a).wxyz, atol=1e-12)
    np.testing.assert_allclose(quat_y(b), vtf.SO3.from_y_radians(b).wxyz, atol=1e-12)
    want = (vtf.SO3.from_z_radians(a) @ vtf.SO3.from_y_radians(b)).wxyz
    np.testing.assert_allclose(quat_mul(quat_z(a), quat_y(b)), want, atol=1e-12)


def test_fleet_poses_put_every_frame_where_model_md_does(rng):
    p = [RobotParams(), RobotParams(L1=0.5, L2=0.3, s1=0.1, d2=0.2, r2=0.07)]
    geom = FleetGeometry.from_params(p)
    q = rng.uniform(-3, 3, (2, 5))
    theta = rng.uniform(-10, 10, (2, 4))
    xd = rng.uniform(-1, 1, (2, 3))
    poses = fleet_poses(q, theta, xd, geom)
    for n, pn in enumerate(p):
        x, y, phi, phi1, phi2 = q[n]
        X = np.array([math.cos(phi), math.sin(phi)])
        np.testing.assert_allclose(poses.platform_pos[n], [x, y, 0.0], atol=1e-12)
        axes = [np.array([x, y]) + pn.L1 * X, np.array([x, y]) - pn.L2 * X]  # +L1 X and -L2 X
        for i, (phi_i, s, d, r) in enumerate(((phi1, pn.s1, pn.d1, pn.r1), (phi2, pn.s2, pn.d2, pn.r2))):
            np.testing.assert_allclose(poses.caster_pos[n, i], [*axes[i], 0.0], atol=1e-12)
            caster_rot = vtf.SO3(poses.caster_wxyz[n, i])
            # The caster's absolute posture is phi_i; relative to the platform phi_i - phi.
            rel = (vtf.SO3(poses.platform_wxyz[n]).inverse() @ caster_rot).log()
            assert rel[2] == pytest.approx(relative_caster_angles(q[n])[i], abs=1e-9)
            Xi = np.array([math.cos(phi_i), math.sin(phi_i)])
            Yi = np.array([-math.sin(phi_i), math.cos(phi_i)])
            axle = axes[i] - s * Xi
            np.testing.assert_allclose(poses.wheel_pos[n, i, 0], [*(axle - d * Yi), r], atol=1e-12)  # right
            np.testing.assert_allclose(poses.wheel_pos[n, i, 1], [*(axle + d * Yi), r], atol=1e-12)  # left
            for j in (0, 1):
                want = vtf.SO3.from_z_radians(phi_i) @ vtf.SO3.from_y_radians(theta[n, 2 * i + j])
                got = vtf.SO3(poses.wheel_wxyz[n, i, j])
                np.testing.assert_allclose((want.inverse() @ got).log(), 0.0, atol=1e-9)
        np.testing.assert_allclose(poses.ghost_pos[n], [xd[n, 0], xd[n, 1], 0.0])
        assert vtf.SO3(poses.ghost_wxyz[n]).log()[2] == pytest.approx(
            (xd[n, 2] + math.pi) % (2 * math.pi) - math.pi, abs=1e-9)


def test_wheels_roll_without_slipping_in_the_drawn_frames():
    """Over one short period, r dtheta equals the wheel centre's travel along Xi: the drawn
    spin (positive about +Yi) agrees with the simulated wheel angles and the frames."""
    simulation = sim.build("circle")
    params = RobotParams()
    geom = FleetGeometry.from_params([params])
    for _ in range(300):
        simulation.step()
    a = simulation.observe()
    simulation.step()
    b = simulation.observe()
    pa = fleet_poses(a.q, a.theta, a.xd, geom)
    pb = fleet_poses(b.q, b.theta, b.xd, geom)
    for i, phi_i in enumerate(a.q[3:5]):
        Xi = np.array([math.cos(phi_i), math.sin(phi_i)])
        for j in (0, 1):
            travel = (pb.wheel_pos[0, i, j, :2] - pa.wheel_pos[0, i, j, :2]) @ Xi
            spun = params.r1 * (b.theta[2 * i + j] - a.theta[2 * i + j])
            assert abs(travel) > 1e-4
            assert spun == pytest.approx(travel, rel=2e-2)


def test_fleet_scene_holds_every_part_and_follows_the_simulation(viser_server):
    simulation = sim.build("table3", n_robots=3)
    scene = FleetScene(viser_server, [RobotParams()] * 3, ["a", "b", "c"])
    for name in ("/grid", "/fleet/platform", "/fleet/caster1", "/fleet/caster2", "/fleet/wheels1",
                 "/fleet/wheels2", "/fleet/ghost", "/fleet/frames/platform", "/fleet/frames/casters",
                 "/trails/actual", "/trails/desired", "/trails/axis1", "/trails/axis2"):
        assert viser_server.scene.get_handle_by_name(name) is not None, name
    for _ in range(50):
        simulation.step()
    s = simulation.observe()
    scene.update(s.t, s.q, s.theta, s.xd)
    poses = fleet_poses(s.q, s.theta, s.xd, scene.geometry)
    np.testing.assert_allclose(scene.platform.batched_positions, poses.platform_pos, atol=1e-6)
    np.testing.assert_allclose(scene.casters[1].batched_wxyzs, poses.caster_wxyz[:, 1], atol=1e-6)
    assert scene.wheels[0].batched_positions.shape == (6, 3)
    scene.select(2)
    assert scene.label.text == "c"
    with pytest.raises(ValueError, match="out of range"):
        scene.select(3)
    # Frames are hidden until asked for, then placed.
    assert not scene.frames.visible
    scene.show_frames(True)
    scene.update(s.t + 0.2, s.q, s.theta, s.xd)
    np.testing.assert_allclose(scene.caster_frames.batched_positions[:, :2],
                               poses.caster_pos[:, :, :2].reshape(6, 2), atol=1e-6)


def test_casters_of_another_size_are_scaled_per_instance(viser_server):
    scene = FleetScene(viser_server, [RobotParams(), RobotParams(s1=0.15, r2=0.1)], ["a", "b"])
    np.testing.assert_allclose(scene.casters[0].batched_scales, [[1, 1, 1], [2, 1, 1]])
    np.testing.assert_allclose(scene.wheels[1].batched_scales, [[1, 1, 1]] * 2 + [[2, 1, 2]] * 2)
    scene.set_robot_params(0, RobotParams(d1=0.26))
    np.testing.assert_allclose(scene.casters[0].batched_scales, [[1, 2, 1], [2, 1, 1]])


def test_trail_is_bounded_breaks_on_jumps_and_clears(viser_server):
    trail = Trail(viser_server.scene, "/t", (0, 0, 255), z=0.0, chunk=10, chunks=3)
    for k in range(100):
        trail.append(np.array([[0.01 * k, 0.0], [0.0, 0.01 * k]]))
    # 99 segments per robot were drawn; 3 frozen chunks of 10 appends survive, plus the live one.
    assert 2 * 3 * 10 <= trail.segments <= 2 * (3 * 10 + 9)
    nodes = [k for k in range(12) if viser_server.scene.get_handle_by_name(f"/t/{k}") is not None]
    assert nodes == [6, 7, 8, 9]  # the oldest chunks were removed from the scene
    trail.clear()
    assert trail.segments == 0
    trail.append(np.array([[0.0, 0.0], [1.0, 0.0]]))
    trail.append(np.array([[0.01, 0.0], [1.01, 0.0]]))
    assert trail.segments == 2
    trail.append(np.array([[5.0, 5.0], [1.02, 0.0]]))  # robot 0 jumps (a reset), robot 1 moves on
    assert trail.segments == 3
    trail.append(np.array([[5.01, 5.0], [np.nan, 0.0]]))  # robot 0 draws on from there; a NaN is skipped
    assert trail.segments == 4
    trail.clear()
    assert trail.segments == 0
    assert all(viser_server.scene.get_handle_by_name(f"/t/{k}") is None for k in range(12))


def test_scene_trails_sample_by_time_and_restart(viser_server):
    scene = FleetScene(viser_server, [RobotParams()], ["r"], trail_length=2.0, trail_spacing=0.1)
    q = np.zeros((1, 5))
    for k in range(200):
        q[0, 0] = 0.001 * k
        scene.update(0.02 * k, q, np.zeros((1, 4)), q[:, :3])
    # 4 s at one point per 0.1 s: 40 appends, of which at most 2 s (+ one chunk) are kept.
    assert 0 < scene.trails["actual"].segments <= 50
    scene.update(0.0, q, np.zeros((1, 4)), q[:, :3])  # time went back: a restart
    assert scene.trails["actual"].segments == 0


def test_plot_history_is_a_sliding_window():
    history = PlotHistory(window=1.0, period=0.1)
    assert history.capacity == 11
    for k in range(30):
        history.push(0.1 * k, np.full(3, k), np.full(4, -k), np.array([0, 0, 0.0, 0.1, -0.1]))
    data = history.arrays()
    assert len(data) == 11
    np.testing.assert_allclose(data[:, 0], 0.1 * np.arange(19, 30))
    np.testing.assert_allclose(data[:, 1], np.arange(19, 30))
    np.testing.assert_allclose(data[:, 8:10], [[0.1, -0.1]] * 11)
    history.push(2.9, np.zeros(3), np.zeros(4), np.zeros(5))  # a repeated instant is ignored
    assert len(history) == 11
    history.push(0.0, np.zeros(3), np.zeros(4), np.zeros(5))  # time went back: start again
    assert len(history) == 1
    with pytest.raises(ValueError):
        PlotHistory(window=0.0)


def test_relative_caster_angles_wrap():
    q = np.array([0, 0, 3.0, -3.0, 3.0 + 2 * math.pi])
    np.testing.assert_allclose(relative_caster_angles(q), [2 * math.pi - 6.0, 0.0], atol=1e-12)


def test_payload_inertia_of_a_slab_over_the_footprint():
    assert payload_inertia(12.0) == pytest.approx(12.0 * (1.1**2 + 0.6**2) / 12)


def test_scene_and_plots_follow_a_simulation_stepping_in_a_thread(viser_server):
    """The layout without the server: a Simulation steps in its own thread and the viewer's
    parts are fed the same Sample, in batches like the viewer's throttled updates. The
    stepping thread hands its samples over a bounded queue, so it waits for the viewer side
    (at most ``BATCH`` samples ahead) instead of either side sleeping: every run has at
    least 400 / BATCH batches, on an idle machine or a loaded one."""
    simulation = sim.build("figure8")
    scene = FleetScene(viser_server, [RobotParams()], ["robot0"])
    plots = LivePlots(viser_server.gui, window=2.0, period=simulation.period)
    BATCH = 20
    samples: queue.Queue = queue.Queue(maxsize=BATCH)

    def loop() -> None:
        while simulation.k < 400:
            samples.put(simulation.observe(), timeout=30)
            simulation.step()
        samples.put(None, timeout=30)  # the end

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    pushed, finished = 0, False
    while not finished:
        batch = [samples.get(timeout=30)]
        while len(batch) < BATCH and batch[-1] is not None:
            try:
                batch.append(samples.get_nowait())
            except queue.Empty:
                break
        if batch[-1] is None:
            finished = True
            batch.pop()
        for s in batch:
            plots.push(s.t, s.e, s.u, s.q)
        if batch:
            s = batch[-1]
            with viser_server.atomic():
                scene.update(s.t, s.q[None], s.theta[None], s.xd[None])
                plots.refresh()
            pushed += 1
    thread.join(30)
    assert not thread.is_alive()
    s = simulation.observe()
    scene.update(s.t, s.q[None], s.theta[None], s.xd[None])
    plots.refresh()
    assert pushed >= 400 // BATCH
    np.testing.assert_allclose(scene.platform.batched_positions[0, :2], s.q[:2], atol=1e-6)
    t, e_x = plots.errors.data[0], plots.errors.data[1]
    assert len(t) == plots.history.capacity and t[-1] == pytest.approx(s.t - simulation.period)
    assert np.all(np.diff(t) > 0)
    assert np.all(np.isfinite(e_x))
    assert scene.trails["actual"].segments > 0


# -- the viewer on a real twin server (in-process, no Zenoh: the browser tests use Zenoh) ----


@pytest.fixture
def served():
    """A running TwinServer (three robots on a grid) and its Viewer on a free port."""
    from twin.service.config import ServerConfig
    from twin.service.server import TwinServer
    from twin.viewer import Viewer, ViewerConfig

    server = TwinServer(ServerConfig(scenario="table3", robots=3, spacing=2.0, zenoh=False)).start()
    try:
        viewer = Viewer(server, ViewerConfig(port=free_port(), info_interval=0.2)).start()
        try:
            yield server, viewer
        finally:
            viewer.stop()
    finally:
        server.stop()


def test_viewer_config_is_checked():
    from twin.viewer import ViewerConfig

    for bad in ({"scene_rate": 0}, {"plot_rate": float("nan")}, {"port": -1}, {"trail_length": -5}):
        with pytest.raises(ValueError):
            ViewerConfig(**bad)


@pytest.mark.timeout(90)
def test_viewer_draws_the_fleet_where_the_server_has_it(served):
    server, viewer = served
    assert viewer.url.startswith("http://127.0.0.1:")
    wait_for(lambda: viewer.updates > 3, what="viewer updates")
    assert viewer.scene.platform.batched_positions.shape == (3, 3)

    def close() -> bool:
        drawn = viewer.scene.platform.batched_positions[:, :2]
        return bool(np.abs(drawn - server.latest().sample.q[:, :2]).max() < 0.02)

    wait_for(close, what="the drawn platforms within 2 cm of the server's")
    # The robots sit on a 2 m grid: robot2 starts at (0, 2).
    assert viewer.scene.platform.batched_positions[2, 1] == pytest.approx(2.0, abs=0.1)
    wait_for(lambda: len(viewer.plots.history) > 10, what="11 instants in the plots")
    viewer.stop()
    assert viewer.observe not in server._observers


@pytest.mark.timeout(120)
def test_panel_shows_changes_made_through_the_command_path(served):
    """What a Zenoh client changes (same submit path) shows in the panel within an info poll."""
    server, viewer = served
    panel = viewer.panel
    assert server.submit("robot0", "gains", {"kp": [4.0, 1.69, 1.69], "kv": [4.0, 2.6, 2.6]}).result(30)["ok"]
    # The panel's fields are updated one by one from an info poll: wait for each one seen.
    wait_for(lambda: panel.kp[0].value == 4.0 and panel.kv[0].value == 4.0
             and panel.loop_text[0].content.startswith("ω_n = 2 rad/s, ζ = 1;"), what="the new gains in the panel")
    assert server.submit("robot0", "params", {"plant": {"m": 30.0, "k1": 3.0}}).result(30)["ok"]
    wait_for(lambda: panel.params["plant"]["m"].value == 30.0 and panel.k[0].value == 3.0
             and panel.params["controller"]["m"].value == 22.0, what="the new plant parameters in the panel")
    assert server.submit("robot0", "model", {"plant": "exact"}).result(30)["ok"]
    wait_for(lambda: panel.models["plant"].value == "exact" and panel.models["controller"].value == "paper"
             and not panel.models["plant"].disabled, what="the exact plant model in the panel")
    reply = server.submit("robot0", "trajectory", {"name": "circle", "radius": 0.3}).result(30)
    assert reply["ok"]
    wait_for(lambda: panel.trajectory.value == "circle" and "radius" in panel.trajectory_inputs
             and panel.trajectory_inputs["radius"].value == 0.3, what="the circle of radius 0.3 in the panel")
    assert set(panel.trajectory_inputs) == set(trajectory.parameters("circle"))
    assert server.submit("robot0", "rate", {"factor": 2.0}).result(30)["ok"]
    wait_for(lambda: panel.rate.value == 2.0 and "ideal" in panel.mode_text.content, what="rate 2 in the panel")
    assert panel.mode.disabled


@pytest.mark.timeout(120)
def test_panel_buttons_send_commands_for_the_selected_robot(served):
    server, viewer = served
    panel = viewer.panel
    panel.robot.value = "robot2"  # as if picked in the GUI
    assert panel.robot_id == "robot2"
    wait_for(lambda: viewer.scene.label.text == "robot2" and viewer.scene.selected == 2, what="robot2 selected")
    wait_for(lambda: panel._info.get("robot") == "robot2", what="robot2's info in the panel")
    before = server.info("robot2")["plant"]["params"]
    panel.payload.value = 10.0
    panel.add_payload.value = True  # a click
    wait_for(lambda: server.info("robot2")["plant"]["params"]["m"] == before["m"] + 10.0, what="the payload added")
    after = server.info("robot2")
    assert after["plant"]["params"]["I"] == pytest.approx(before["I"] + payload_inertia(10.0))
    assert after["controller"]["params"]["m"] == before["m"]  # a mismatched controller
    assert server.info("robot0")["plant"]["params"]["m"] == before["m"]  # the others are untouched
    panel.copy_plant.value = True
    wait_for(lambda: server.info("robot2")["controller"]["params"] == server.info("robot2")["plant"]["params"],
             what="the controller's parameters copied from the plant")
    # Trajectory: pick it, set a parameter, track it.
    panel.trajectory.value = "spin"
    panel._fill_trajectory_inputs("spin", None)
    panel.trajectory_inputs["rate"].value = -0.2
    panel.apply_trajectory.value = True
    wait_for(lambda: server.info("robot2")["trajectory"]["name"] == "spin", what="the spin trajectory")
    assert server.info("robot2")["trajectory"]["rate"] == -0.2
    # Clock buttons act on the shared clock.
    panel.pause.value = True
    wait_for(lambda: not server.latest().running, what="the clock paused")
    t = server.latest().t
    panel.step_n.value = 5
    panel.step.value = True
    wait_for(lambda: server.latest().t == pytest.approx(t + 5 * server.period), what="five periods stepped")
    panel.play.value = True
    wait_for(lambda: server.latest().running, what="the clock running again")


@pytest.mark.timeout(60)
def test_a_refused_command_is_reported_and_changes_nothing(served):
    server, viewer = served
    panel = viewer.panel
    before = server.info("robot0")["gains"]
    future = panel._send(None, "gains", {"kp": [-1.0, 1.0, 1.0]})
    assert future is not None and not future.result(30)["ok"]
    wait_for(lambda: panel.last_error is not None, what="the refusal in the panel")
    assert "kp[0]: must be a number in (0, 10000]" in panel.last_error
    assert server.info("robot0")["gains"] == before
    panel.trajectory.value = "waypoints"
    panel._fill_trajectory_inputs("waypoints", None)
    panel.trajectory_inputs["points"].value = "[[0, 0, 0]"  # not JSON
    panel.apply_trajectory.value = True
    assert "points" in panel.last_error
    assert server.info("robot0")["trajectory"]["name"] == "table3"


def test_a_large_fleet_trails_only_the_selected_robot(viser_server):
    from twin.viewer.scene import TRAIL_ALL_UP_TO

    n = TRAIL_ALL_UP_TO + 4
    scene = FleetScene(viser_server, [RobotParams()] * n, [f"r{i}" for i in range(n)])
    q = np.zeros((n, 5))
    for k in range(3):
        q[:, 0] = 0.01 * k
        scene.update(0.2 * k, q, np.zeros((n, 4)), q[:, :3])
    assert scene.trails["actual"].segments == 2  # one robot, two segments
    scene.select(3)  # another robot: its trail starts afresh
    assert scene.trails["actual"].segments == 0


@pytest.mark.timeout(60)
def test_omnitwin_serve_starts_the_viewer_and_prints_its_url():
    """`omnitwin serve` as a user runs it (free ports instead of 7447 and 8080): it prints the
    viewer's URL, the URL serves viser's client, and SIGTERM stops both cleanly."""
    import re
    import signal
    import subprocess
    import sys
    import urllib.request

    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "twin", "serve", "--listen", f"tcp/127.0.0.1:{free_port()}", "--viewer-port", str(port)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert proc.stdout is not None
        url = None
        deadline = time.monotonic() + 30
        while url is None and time.monotonic() < deadline:
            line = proc.stdout.readline()
            assert line, "omnitwin serve exited early"
            match = re.search(r"viewer on (http://127\.0\.0\.1:(\d+))", line)
            if match:
                url, printed_port = match.group(1), int(match.group(2))
        assert url is not None and printed_port == port
        with urllib.request.urlopen(url, timeout=10) as reply:
            assert reply.status == 200 and b"Viser" in reply.read()
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=15) == 0


def test_the_status_note_says_when_a_dac_is_at_its_rail():
    from types import SimpleNamespace

    from twin.viewer import Viewer

    viewer = SimpleNamespace(selected=1)
    snap = SimpleNamespace(bridge=("ok", "ok"), fault=(False, False), saturated=(False, True))
    assert Viewer._bridge_note(viewer, snap) == "bridge ok, D/A at its rail: part of the torque not delivered"
    viewer.selected = 0
    assert Viewer._bridge_note(viewer, snap) == "bridge ok"


def test_the_mode_line_says_when_the_clock_waits_for_the_bridges():
    from twin.viewer.gui import ControlPanel

    info = {"mode": "hardware", "hardware": {"bridge_ready": False, "waiting_for_bridges": True}}
    text = ControlPanel._describe_mode(info)
    assert text.endswith("bridge not connected · the clock waits for every robot's bridge"), text
    info["hardware"]["waiting_for_bridges"] = False
    assert ControlPanel._describe_mode(info).endswith("bridge not connected")


@pytest.mark.timeout(150)
def test_the_panel_shows_hardware_mode_and_the_bridge():
    """A server in hardware mode with a real bridge (twin.bridge on loopback Zenoh): the panel
    says so, and the status line carries the bridge's state."""
    from twin.hardware.bridge import Bridge, BridgeConfig
    from twin.viewer import Viewer, ViewerConfig

    with running_server(scenario="table3", mode="hardware") as server:
        bridge = Bridge(BridgeConfig(connect=tuple(server.config.listen)), log=lambda text: None).start()
        try:
            viewer = Viewer(server, ViewerConfig(port=free_port(), info_interval=0.2)).start()
            try:
                panel = viewer.panel
                wait_for(lambda: "bridge ready" in panel.mode_text.content, timeout=60,
                         what="bridge ready in the panel")
                assert "mode **hardware**" in panel.mode_text.content and panel.mode.value == "hardware"
                wait_for(lambda: "bridge ok" in viewer.status.text.content, timeout=60,
                         what=lambda: f"bridge ok in the status line (last: {viewer.status.text.content!r})")
            finally:
                viewer.stop()
        finally:
            bridge.stop()
