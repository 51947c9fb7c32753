"""The viewer's teleop (twin.viewer.teleop) on a real viser server beside a real twin server:
the pad, the keys and click-to-go send their commands through the one command path (seen by
the server's command observers, as a recorder or any client sees commands), and a browser
that may not drive changes nothing. Events are played as viser hands them to callbacks."""

from __future__ import annotations

import math
import threading
from types import SimpleNamespace

import numpy as np
import pytest

from tests.serving import free_port
from tests.waiting import wait_for
from twin.viewer.teleop import DIRECTIONS, HOLD_HZ, KEY_DEADMAN, KEYS, PAD_DEADMAN, ground_point

pytestmark = pytest.mark.timeout(60)

USER = SimpleNamespace(client_id=7, client=None)


@pytest.fixture
def twin():
    """A TwinServer (table3, paused, as fast as possible when stepped), its Viewer, and every
    command the server answered: (robot, verb, payload, reply)."""
    from twin.service.config import ServerConfig
    from twin.service.server import TwinServer
    from twin.viewer import Viewer, ViewerConfig

    server = TwinServer(ServerConfig(scenario="table3", zenoh=False, paused=True)).start()
    seen: list[tuple] = []
    lock = threading.Lock()

    def observe(*command):
        with lock:
            seen.append(command)

    server.add_command_observer(observe)
    try:
        viewer = Viewer(server, ViewerConfig(port=free_port(), info_interval=0.2)).start()
        try:
            drivers = {7}
            viewer.panel.may_drive = lambda client_id: client_id in drivers
            yield server, viewer, seen
        finally:
            viewer.stop()
    finally:
        server.stop()


def test_ground_point_is_where_the_ray_meets_the_floor():
    assert ground_point((1.0, 2.0, 3.0), (0.0, 0.6, -0.8)) == pytest.approx((1.0, 4.25), abs=1e-15)
    assert ground_point((0.0, 0.0, 1.0), (1.0, 0.0, 0.0)) is None  # along the ground
    assert ground_point((0.0, 0.0, 1.0), (0.0, 0.0, 1.0)) is None  # up
    assert ground_point((0.0, 0.0, -1.0), (0.0, 0.0, -1.0)) is None  # below the floor, looking down
    assert ground_point((0.0, 0.0, math.nan), (0.0, 0.0, -1.0)) is None


def test_a_pad_button_held_sends_velocity_commands_and_the_robot_moves(twin):
    server, viewer, seen = twin
    teleop = viewer.panel.teleop
    teleop.speed.value = 0.3
    button = teleop.buttons["forward"]
    hold = button._button_impl.hold_cbs_from_freq[HOLD_HZ]  # what viser calls while the button is held
    assert len(hold) == 1
    for _ in range(3):
        hold[0](USER).result(10)
    velocity = [c for c in seen if c[1] == "velocity"]
    assert len(velocity) == 3 and all(c[0] == "robot0" and c[3]["ok"] for c in velocity)
    assert velocity[-1][2] == {"vx": 0.3, "vy": 0.0, "wz": 0.0, "deadman": PAD_DEADMAN}  # the slider's speed
    assert server.submit("robot0", "step", {"n": 100}).result(30)["ok"]
    state = server.latest()
    assert state.motion == ("velocity",)
    phi = state.sample.q[0, 2]
    forward = math.cos(phi) * state.sample.xv[0, 0] + math.sin(phi) * state.sample.xv[0, 1]
    assert state.deadman == (True,) and forward < 0.3  # released 2 s ago: the deadman stops it
    assert math.dist(state.sample.q[0, :2], (0.0, 0.0)) > 0.05
    wait_for(lambda: "velocity mode (no command: stopping)" in viewer.status.text.content,
             what=lambda: f"the status line to say so (shows {viewer.status.text.content!r})")
    for name, (vx, vy, wz) in DIRECTIONS.items():
        assert teleop.velocity(name) == {"vx": vx * 0.3, "vy": vy * 0.3, "wz": wz * teleop.turn_rate.value}
    teleop.stop._impl.update_cb[0](SimpleNamespace(client_id=7, client=None, target=teleop.stop))
    wait_for(lambda: seen[-1][1] == "velocity" and seen[-1][2] == {"vx": 0.0, "vy": 0.0, "wz": 0.0},
             what="the stop's zero velocity")


def test_keys_send_one_command_per_press_with_the_key_deadman(twin):
    _, viewer, seen = twin
    teleop = viewer.panel.teleop
    assert [c._impl.props.hotkey for c in teleop.keys] == [*KEYS, "X"]
    press = {c._impl.props.hotkey: c for c in teleop.keys}
    for key in ("Q", "X"):
        command = press[key]
        for cb in command._impl.trigger_cb:
            cb(SimpleNamespace(client_id=7, client=None, target=command))
    wait_for(lambda: len([c for c in seen if c[1] == "velocity"]) == 2, what="two key commands")
    turn, stop = [c for c in seen if c[1] == "velocity"]
    assert turn[2] == {"vx": 0.0, "vy": 0.0, "wz": teleop.turn_rate.value, "deadman": KEY_DEADMAN}
    assert stop[2] == {"vx": 0.0, "vy": 0.0, "wz": 0.0, "deadman": KEY_DEADMAN}


def test_click_to_go_sends_a_move_to_the_ground_point_from_the_robots_pose(twin):
    server, viewer, seen = twin
    teleop = viewer.panel.teleop
    wait_for(lambda: viewer._latest is not None, what="a first tick")
    click = SimpleNamespace(client_id=7, client=None, ray_origin=(0.5, -2.0, 3.0), ray_direction=(0.0, 0.6, -0.8))
    viewer._clicked(click)
    assert not [c for c in seen if c[1] == "trajectory"]  # "Click to go" is off by default
    teleop.click_to_go.value = True
    viewer._clicked(click)
    wait_for(lambda: [c for c in seen if c[1] == "trajectory"], what="the click's move")
    _, _, payload, reply = next(c for c in seen if c[1] == "trajectory")
    q = viewer._latest.sample.q[0]
    assert payload == {"name": "move", "frame": "world", "x0": q[0], "y0": q[1], "phi0": q[2],
                       "x1": 0.5, "y1": pytest.approx(0.25, abs=1e-15), "phi1": q[2]}
    assert reply["ok"] and reply["trajectory"]["name"] == "move"
    assert server.info("robot0")["motion"] == "trajectory"
    duration = server.info("robot0")["trajectory"]
    assert duration["x1"] == 0.5
    assert server.submit("robot0", "step", {"n": 1000}).result(60)["ok"]  # 20 s: the move takes about 6 s
    assert np.allclose(server.latest().sample.q[0, :2], (0.5, 0.25), atol=2e-3)


def test_a_browser_that_may_not_drive_sends_nothing(twin):
    server, viewer, seen = twin
    teleop = viewer.panel.teleop
    teleop.click_to_go.value = True
    other = SimpleNamespace(client_id=8, client=None, ray_origin=(0.0, 0.0, 3.0), ray_direction=(0.0, 0.6, -0.8))
    hold = teleop.buttons["back"]._button_impl.hold_cbs_from_freq[HOLD_HZ][0]
    assert hold(other) is None
    viewer._clicked(other)
    for command in teleop.keys:
        for cb in command._impl.trigger_cb:
            cb(SimpleNamespace(client_id=8, client=None, target=command))
    assert server.submit("robot0", "step", {"n": 1}).result(30)["ok"]
    assert [c[1] for c in seen] == ["step"]  # only the test's own step reached the server
