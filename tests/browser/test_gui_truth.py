"""The page shows the twin as it is: its gains and why it refuses one, a trajectory that starts
where the robot is, and a camera that frames the robot and keeps it beside the panels.

Each test reads what Chromium draws: the panel's inputs and text, and the robot's drawn pose
projected through the page's own three.js camera onto its canvas, checked against what is on
top at each point (a panel over the robot would be hit instead of the canvas).
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from tests.browser.conftest import WAIT, free_port, open_viewer, start_twin
from tests.waiting import wait_for
from twin.service.client import TwinClient

ROBOT_ON_CANVAS_JS = """(index) => {
  const m = window.__viserMutable;
  let mesh = null;
  m.nodeRefFromName["/fleet/platform"].traverse((o) => { if (!mesh && o.isInstancedMesh) mesh = o; });
  if (!mesh || !m.camera || !m.canvas) return null;
  const pose = m.camera.matrixWorld.clone();
  mesh.getMatrixAt(index, pose);
  const local = pose.elements.slice(12, 14);  // the instance's (x, y) in the scene's own frame: the twin's
  pose.premultiply(mesh.matrixWorld);
  const box = m.canvas.getBoundingClientRect();
  // The platform's top corners and its point O, in frame O [m], as drawn.
  const points = [[0.55, 0.3], [0.55, -0.3], [-0.55, 0.3], [-0.55, -0.3], [0, 0]].map(([x, y]) => {
    const v = m.camera.position.clone().set(x, y, 0.2).applyMatrix4(pose).project(m.camera);
    const px = box.left + (v.x + 1) / 2 * box.width, py = box.top + (1 - v.y) / 2 * box.height;
    const hit = document.elementFromPoint(px, py);
    return {x: px, y: py, seen: v.z < 1 && hit !== null && m.canvas.parentElement.contains(hit)};
  });
  return {canvas: [box.left, box.top, box.width, box.height], points, position: local};
}"""
"""Where robot ``index`` is drawn: its platform's corners and centre in page pixels, each
``seen`` when it is on the 3D canvas and nothing (a panel) covers it there."""


@pytest.fixture(scope="module")
def paused_twin():
    """A twin, paused at the start of table3 (the robot stays put), and its viewer."""
    from twin.viewer import Viewer, ViewerConfig

    server, endpoint = start_twin(scenario="table3", paused=True)
    try:
        viewer = Viewer(server, ViewerConfig(port=free_port())).start()
        try:
            yield server, viewer, endpoint
        finally:
            viewer.stop()
    finally:
        server.stop()


@pytest.fixture(scope="module")
def client(paused_twin):
    with TwinClient(connect=paused_twin[2], robot="robot0", timeout=WAIT) as c:
        yield c


@pytest.fixture
def page(chromium, paused_twin):
    page = open_viewer(chromium, paused_twin[1].url, size=(1280, 800))
    try:
        yield page
    finally:
        page.close()


def gui_input(page, label: str):
    """The input of the GUI control labelled ``label`` (a number, or a dropdown's text)."""
    uuid = page.locator("label", has_text=re.compile(f"^{re.escape(label)}$")).first.get_attribute("for")
    return page.locator(f"input[id='{uuid}']")


def where_drawn(page) -> dict:
    return page.evaluate(ROBOT_ON_CANVAS_JS, 0)


def followed(page, target) -> dict | None:
    """Where the robot is drawn, once the page shows it at ``target`` (x, y) [m] and the camera
    has caught up with it (its point O within the middle half of the canvas), else None."""
    drawn = where_drawn(page)
    if not drawn or np.hypot(*(np.array(drawn["position"]) - target)) > 1e-3:
        return None
    left, top, width, height = drawn["canvas"]
    centre = drawn["points"][4]
    caught_up = abs(centre["x"] - (left + width / 2)) < width / 4 and abs(centre["y"] - (top + height / 2)) < height / 4
    return drawn if caught_up else None


def framed(drawn: dict | None) -> bool:
    """The whole platform is in view and spans at least a quarter of the canvas's width."""
    if not drawn:
        return False
    xs = [p["x"] for p in drawn["points"]]
    return all(p["seen"] for p in drawn["points"]) and max(xs) - min(xs) >= 0.25 * drawn["canvas"][2]


def test_the_first_view_frames_the_robot_beside_the_panels(page):
    drawn: list[dict] = []
    wait_for(lambda: framed(drawn.append(where_drawn(page)) or drawn[-1]), timeout=WAIT,
             what=lambda: f"the robot framed in the 3D view (drawn at {drawn[-1]})")
    canvas = drawn[-1]["canvas"]
    # The panels sit beside the canvas, not over it: the canvas is narrower than the window.
    assert canvas[0] > 0 and canvas[0] + canvas[2] < 1280, f"the canvas spans {canvas}: a panel covers it"


def test_frame_robot_brings_the_robot_back_into_view(page, paused_twin):
    viewer = paused_twin[1]
    wait_for(lambda: framed(where_drawn(page)), timeout=WAIT, what="the robot framed at first")
    for client in viewer.server.get_clients().values():  # move far away, as a user might have
        client.camera.position = np.asarray(client.camera.position) + np.array([30.0, 30.0, 10.0])
    wait_for(lambda: not framed(where_drawn(page)), timeout=WAIT, what="the robot out of the frame")
    page.get_by_role("tab", name="Run").click()
    page.get_by_role("button", name="Frame robot").click()
    wait_for(lambda: framed(where_drawn(page)), timeout=WAIT,
             what=lambda: f"the robot framed again (drawn at {where_drawn(page)})")


def test_the_page_shows_the_twins_gains_and_why_it_refuses_one(page, client):
    assert client.gains(kp=[40.0, 1.69, 1.69], kv=[13.0, 2.6, 2.6])["ok"]  # beyond the old slider's 25
    try:
        page.get_by_role("tab", name="Gains").click()
        kp_x = gui_input(page, "Kp x")
        wait_for(lambda: kp_x.input_value() == "40", timeout=WAIT,
                 what=lambda: f"the page's Kp x at the twin's 40 (shows {kp_x.input_value()})")
        page.get_by_text(re.compile(r"ω_n = 6\.32 rad/s, ζ = 1\.03; sampled at T = 20 ms")).first.wait_for()
        kp_x.fill("-5")  # typed, as a user would; the twin decides
        page.get_by_text(re.compile(r"gains refused.*kp\[0\]: must be a number in \(0, 10000\], got -5")).first \
            .wait_for()
        wait_for(lambda: kp_x.input_value() == "40", timeout=WAIT,
                 what=lambda: f"the page's Kp x back at the twin's 40 (shows {kp_x.input_value()})")
        assert client.info()["gains"]["kp"] == [40.0, 1.69, 1.69]
    finally:
        client.gains(kp=1.69, kv=2.6)


def test_a_new_trajectory_in_the_page_starts_where_the_robot_is(page, client, paused_twin):
    server = paused_twin[0]
    assert client.trajectory("circle", frame="world", radius=0.5)["ok"]
    try:
        page.get_by_role("tab", name="Trajectory").click()
        start = gui_input(page, "Start")
        wait_for(lambda: start.input_value() == "world", timeout=WAIT,
                 what=lambda: f"the page's Start at the twin's world (shows {start.input_value()})")
        gui_input(page, "Trajectory").click()
        page.get_by_role("option", name="figure8").click()
        wait_for(lambda: start.input_value() == "robot", timeout=WAIT,
                 what=lambda: f"Start back at robot for a new trajectory (shows {start.input_value()})")
        page.get_by_role("button", name="Track it").click()
        wait_for(lambda: client.info()["trajectory"]["name"] == "figure8", timeout=WAIT, what="figure8 tracked")
        assert client.info()["trajectory"]["frame"] == "robot"
        # Paused, the robot stays where it is: the reference starts on it, no jump.
        state = wait_for(lambda: (s := server.latest()) and s.sample.xd[0, 0] != 0.5 and s, timeout=WAIT,
                         what="a state with the new reference")
        np.testing.assert_allclose(state.sample.xd[0], state.sample.q[0, :3], atol=1e-9)
    finally:
        client.trajectory("table3")


@pytest.mark.timeout(400)
def test_camera_follow_keeps_a_robot_on_figure8_beside_the_panels(page, client, paused_twin):
    server = paused_twin[0]
    wait_for(lambda: framed(where_drawn(page)), timeout=WAIT, what="the robot framed at first")
    page.get_by_role("tab", name="Run").click()
    page.get_by_text("Camera follow").click()
    assert client.trajectory("figure8", width=1.5, height=0.75, period=20.0)["ok"]
    try:
        start = server.latest().sample.q[0, :2].copy()
        seen: list[dict] = []
        # The twin steps 1 s at a time and the page is looked at after each step (once the
        # camera has caught up), however fast the browser draws.
        while float(np.linalg.norm(server.latest().sample.q[0, :2] - start)) <= 1.0:
            assert len(seen) < 30, "the robot did not get 1 m from its start in 30 s of the figure eight"
            k = client.step(50)["k"]
            target = server.latest().sample.q[0, :2]
            assert server.latest().k == k
            seen.append(wait_for(lambda target=target: followed(page, target), timeout=WAIT,
                                 what=lambda target=target: f"the camera on the robot at {target} after a step "
                                                            f"(drawn: {where_drawn(page)})"))
            assert all(p["seen"] for p in seen[-1]["points"]), \
                f"the robot left the view while followed: drawn at {seen[-1]}"
        assert len(seen) >= 3, f"only {len(seen)} looks at the page while the robot moved"
    finally:
        page.get_by_text("Camera follow").click()
