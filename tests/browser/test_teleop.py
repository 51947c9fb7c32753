"""Teleop in a real headless Chromium against a real twin server on Zenoh: holding the pad's
Forward button drives the robot at the pad's speed in velocity mode (seen in the Zenoh state)
and the deadman stops it once released; a click on the ground with "Click to go" ticked sends
a move to the point under the cursor (checked against the ray through the browser's camera)."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from tests.browser.conftest import WAIT, free_port, open_viewer, start_twin
from tests.waiting import wait_for
from twin.service.client import TwinClient

pytestmark = pytest.mark.browser

CANVAS_JS = """() => {
  const rects = [...document.querySelectorAll("canvas")].map((c) => c.getBoundingClientRect())
    .filter((r) => r.width > 0 && r.height > 0);
  rects.sort((a, b) => b.width * b.height - a.width * a.height);
  const r = rects[0];
  return [r.x, r.y, r.width, r.height];
}"""
"""The largest canvas of the page (the 3D view; the plots' canvases are smaller): x, y, w, h."""


@pytest.fixture(scope="module")
def teleop_twin():
    """A twin of its own (table3, running at rate 1), its viewer, every command it answered."""
    from twin.viewer import Viewer, ViewerConfig

    server, endpoint = start_twin(scenario="table3")
    commands: list[tuple] = []
    lock = threading.Lock()

    def observe(*command):
        with lock:
            commands.append((*command, time.monotonic()))

    server.add_command_observer(observe)
    try:
        viewer = Viewer(server, ViewerConfig(port=free_port())).start()
        try:
            yield server, viewer, endpoint, commands
        finally:
            viewer.stop()
    finally:
        server.stop()


@pytest.fixture(scope="module")
def page(chromium, teleop_twin):
    page = open_viewer(chromium, teleop_twin[1].url)
    yield page
    page.close()


def forward_speed(state) -> float:
    phi = state.q[2]
    return math.cos(phi) * state.xv[0] + math.sin(phi) * state.xv[1]


def test_holding_forward_drives_the_robot_at_the_pad_speed_and_releasing_it_stops_it(page, teleop_twin):
    _, _, endpoint, commands = teleop_twin
    with TwinClient(connect=endpoint, robot="robot0", timeout=WAIT) as client:
        stream = client.subscribe(maxlen=100_000)
        page.get_by_role("tab", name="Drive").click()
        button = page.get_by_role("button", name="Forward")
        button.wait_for(state="visible")
        box = button.bounding_box()
        page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
        page.mouse.down()
        try:
            # 0.2 m/s (the speed slider's default) is reached in 0.65 s and the controller settles
            # within 2 s of the press; held, the deadman (0.5 s) never runs out: wait for 1.5 s of
            # steady state after those 2 s, every state in velocity mode at 0.2 m/s within 2 %
            driven: list = []

            def held_at_speed() -> bool:
                driven.extend(s for s in stream.drain() if s.motion == "velocity")
                steady = [s for s in driven if s.t >= driven[0].t + 2.0] if driven else []
                for s in steady:
                    assert not s.deadman and abs(forward_speed(s) - 0.2) < 0.004, \
                        f"held, at t = {s.t}: forward {forward_speed(s):.4f} m/s, deadman {s.deadman}"
                return bool(steady) and steady[-1].t - steady[0].t >= 1.5

            wait_for(held_at_speed, timeout=WAIT, what="1.5 s of driving forward at 0.2 m/s, within 2 %")
            steady = [s for s in driven if s.t >= driven[0].t + 2.0]
            worst = max(abs(forward_speed(s) - 0.2) for s in steady)
            print(f"held: {len(steady)} steady states, forward speed at most {worst / 0.2:.2%} off 0.2 m/s")
        finally:
            page.mouse.up()
        sent = [c for c in commands if c[1] == "velocity"]
        gaps = np.diff([c[4] for c in sent])
        print(f"{len(sent)} velocity commands sent while the button was held for more than 3.5 s; wall gaps "
              f"median {np.median(gaps) * 1e3:.0f} ms, largest {gaps.max() * 1e3:.0f} ms")
        # the page asks for 10 a second while held; headless Chromium drawing on SwiftShader on
        # loaded cores delays its timers, so fewer arrive: what matters is that the robot stayed
        # at speed throughout (above), so none came later than the pad's deadman after the last
        assert len(sent) >= 4
        assert all(c[0] == "robot0" and c[2] == {"vx": 0.2, "vy": 0.0, "wz": 0.0, "deadman": 1.0} and c[3]["ok"]
                   for c in sent)

        def stopped() -> bool:
            states = stream.drain()
            return any(s.deadman and abs(forward_speed(s)) < 2e-3 and not any(s.xvd) for s in states)

        wait_for(stopped, timeout=WAIT, what="the deadman bringing the robot to rest after the release")
        stream.close()


def test_a_click_on_the_ground_sends_a_move_to_the_point_under_the_cursor(page, teleop_twin):
    server, viewer, _, commands = teleop_twin
    page.get_by_role("tab", name="Drive").click()
    page.get_by_text("Click to go").click()
    wait_for(lambda: viewer.panel.teleop.click_to_go.value, timeout=WAIT, what="Click to go ticked")
    clients = wait_for(lambda: [c for cid, c in viewer.server.get_clients().items() if cid in viewer._framed],
                       timeout=WAIT, what="the browser's camera framed")
    camera = clients[0].camera
    x, y, w, h = page.evaluate(CANVAS_JS)
    before = len(commands)
    page.mouse.click(x + w / 2, y + h / 2)  # the canvas's centre: the ray through the camera's look-at point
    move = wait_for(lambda: next((c for c in commands[before:] if c[1] == "trajectory"), None), timeout=WAIT,
                    what="the click's trajectory command")
    _, _, payload, reply, _ = move
    position, look_at = np.asarray(camera.position), np.asarray(camera.look_at)
    s = -position[2] / (look_at[2] - position[2])
    expected = position[:2] + s * (look_at[:2] - position[:2])
    print(f"clicked ground point ({payload['x1']:.4f}, {payload['y1']:.4f}), camera ray through the centre "
          f"({expected[0]:.4f}, {expected[1]:.4f})")
    assert payload["name"] == "move" and payload["frame"] == "world" and reply["ok"]
    distance = float(np.linalg.norm(look_at - position))
    assert math.dist((payload["x1"], payload["y1"]), expected) < 0.01 * distance  # a pixel or two off centre
    assert payload["phi1"] == payload["phi0"]
    info = server.info("robot0")
    assert info["motion"] == "trajectory" and info["trajectory"]["name"] == "move"
    assert info["trajectory"]["x1"] == payload["x1"] and info["trajectory"]["y1"] == payload["y1"]
