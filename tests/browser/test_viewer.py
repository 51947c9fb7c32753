"""The browser twin in a real headless Chromium, against a real twin server on Zenoh.

The page loads the scene (platform, both casters, their wheels), the GUI's buttons and
inputs go through the server's command path (seen by a Zenoh client), a change made over
Zenoh shows in the page, a late client gets the whole scene, and a screenshot of the running
twin is saved to artifacts/ and is not blank.
"""

from __future__ import annotations

import io
import re

import numpy as np
import pytest

from tests.browser.conftest import ARTIFACTS, FRAMES_JS, SCENE_PARTS, WAIT, open_viewer
from tests.waiting import wait_for, wait_until_seen
from twin.service.client import TwinClient

pytestmark = pytest.mark.browser  # the whole test is bounded by conftest.TEST_TIMEOUT; its waits end on their event

MESHES_JS = """(names) => names.map((n) => {
  const node = window.__viserMutable.nodeRefFromName[n];
  let meshes = 0, instances = 0;
  node.traverse((c) => {
    if (c.isMesh) { meshes += 1; if (c.isInstancedMesh) instances = Math.max(instances, c.count); }
  });
  return [n, meshes, instances];
})"""


@pytest.fixture(scope="module")
def page(chromium, live_twin):
    page = open_viewer(chromium, live_twin.url)
    yield page
    page.close()


@pytest.fixture(scope="module")
def client(live_twin):
    with TwinClient(connect=live_twin.endpoint, robot="robot0", timeout=WAIT) as c:
        yield c


def number_input(page, label: str):
    """The GUI number input labelled ``label``."""
    uuid = page.locator("label", has_text=re.compile(f"^{re.escape(label)}$")).first.get_attribute("for")
    return page.locator(f"input[id='{uuid}']")


def next_state(stream, condition, what: str):
    """The first state from ``stream`` that meets ``condition``."""
    return wait_until_seen(lambda: stream.get(timeout=WAIT), condition, timeout=WAIT, what=what)


def test_the_page_holds_the_platform_both_casters_and_their_wheels(page, live_twin):
    wanted = {"/fleet/platform": 1, "/fleet/caster1": 1, "/fleet/caster2": 1, "/fleet/wheels1": 2, "/fleet/wheels2": 2}

    def counts() -> dict[str, tuple[int, int]]:
        return {name: (meshes, instances) for name, meshes, instances in page.evaluate(MESHES_JS, list(wanted))}

    wait_for(lambda: all(counts()[n][1] == k for n, k in wanted.items()), timeout=WAIT,
             what=lambda: f"instances {wanted} in the page (last: {counts()})")
    mounted = page.evaluate(MESHES_JS, list(SCENE_PARTS))
    by_name = {name: (meshes, instances) for name, meshes, instances in mounted}
    for name in SCENE_PARTS:
        assert by_name[name][0] > 0, f"{name} has no mesh in the page"
    assert by_name["/fleet/platform"][1] == 1 and by_name["/fleet/caster1"][1] == 1
    assert by_name["/fleet/wheels1"][1] == 2 and by_name["/fleet/wheels2"][1] == 2  # right and left
    scene = live_twin.viewer.server.scene
    for name in (*SCENE_PARTS, "/fleet/ghost", "/trails/actual"):
        assert scene.get_handle_by_name(name) is not None, name
    # The scene moves with the server: the drawn platform comes to where the robot is (the
    # viewer draws at up to 25 Hz, later on a loaded machine; the robot moves at 5 cm/s).
    viewer, server = live_twin.viewer, live_twin.server
    wait_for(lambda: viewer.updates > 5, timeout=WAIT, what="viewer updates")

    def gap() -> float:
        return float(np.linalg.norm(viewer.scene.platform.batched_positions[0, :2] - server.latest().sample.q[0, :2]))

    wait_for(lambda: gap() < 0.05, timeout=WAIT,
             what=lambda: f"the drawn platform within 5 cm of the robot (off by {gap():.3f} m)")


def test_pause_in_the_page_stops_t_in_the_zenoh_state(page, client):
    stream = client.subscribe()
    try:
        assert stream.get(timeout=WAIT).running
        page.get_by_role("tab", name="Run").click()
        page.get_by_role("button", name="Pause").click()
        paused = next_state(stream, lambda s: not s.running, "a state with running = false")
        # Paused, the server's loop keeps ticking and publishes a state every period: the next
        # ten states are ten passes of the loop, and none of them may move t.
        later = [stream.get(timeout=WAIT) for _ in range(10)]
        assert [s.seq for s in later] == list(range(paused.seq + 1, paused.seq + 11))
        assert all(s.t == paused.t and not s.running for s in later), \
            f"t moved while paused: {paused.t} -> {[s.t for s in later]}"
        page.get_by_role("button", name="Play").click()
        next_state(stream, lambda s: s.t > paused.t, "t to move again after Play")
    finally:
        stream.close()


def test_pressing_a_gain_up_in_the_page_changes_the_info_over_zenoh(page, client, live_twin):
    """Three presses of the arrow key on Kv y, each one step (0.01) up: each is seen in the
    info over Zenoh, and what the page sent is what was pressed (the panel never writes an
    unchanged gain back into the input while its command is on the way)."""
    before = client.info()["gains"]
    page.get_by_role("tab", name="Gains").click()
    kv_y = number_input(page, "Kv y")
    kv_y.wait_for(state="visible")  # the tab's panel is drawn
    wait_for(lambda: float(kv_y.input_value()) == pytest.approx(before["kv"][1]), timeout=WAIT,
             what=lambda: f"the page's Kv y at the server's {before['kv'][1]} (shows {kv_y.input_value()})")
    sent: list[float] = []  # what the page sends for Kv y, seen on the server's command path
    listening = [True]
    live_twin.server.add_command_observer(
        lambda robot, verb, payload, reply: sent.append(payload["kv"][1]) if listening and verb == "gains" else None)
    try:
        kv_y.focus()
        for press in (1, 2, 3):
            want = before["kv"][1] + 0.01 * press
            kv_y.press("ArrowUp")
            wait_for(lambda want=want: client.info()["gains"]["kv"][1] == pytest.approx(want), timeout=WAIT,
                     what=lambda want=want: f"Kv y = {want:g} in the info (info {client.info()['gains']['kv'][1]:g}, "
                                            f"page {kv_y.input_value()}, sent {sent})")
    finally:
        listening.clear()
        client.gains(kv=before["kv"])
    assert sent == pytest.approx([before["kv"][1] + 0.01 * k for k in (1, 2, 3)])
    after = client.info()["gains"]
    assert after["kp"] == before["kp"] and after["kv"][0] == before["kv"][0]


def test_a_zenoh_client_change_shows_in_the_page(page, client):
    reply = client.gains(kp=[2.5, 1.69, 1.69])
    assert reply["ok"]
    page.get_by_role("tab", name="Gains").click()
    number = number_input(page, "Kp x")
    wait_for(lambda: number.input_value() == "2.5", timeout=WAIT,
             what=lambda: f"the page's Kp x to show 2.5 (shows {number.input_value()})")
    # ... with the ideal loop's natural frequency sqrt(Kp) beside it.
    page.get_by_text(re.compile(r"ω_n = 1\.58 rad/s")).first.wait_for(timeout=WAIT * 1000)
    client.gains(kp=1.69)


def test_camera_follow_keeps_the_robot_in_view(page, live_twin):
    page.get_by_role("tab", name="Run").click()
    page.get_by_text("Camera follow").click()
    viewer, server = live_twin.viewer, live_twin.server

    def robot() -> np.ndarray:
        return np.append(server.latest().sample.q[0, :2], 0.3)

    def looking_at(point: np.ndarray) -> bool:
        return any(np.linalg.norm(c.camera.look_at - point) < 0.1 for c in viewer.server.get_clients().values())

    wait_for(lambda: looking_at(robot()), timeout=WAIT, what="a client camera looking at the robot")
    start = robot()
    # The robot moves on (table3: 5 cm/s) and the camera goes with it: a camera looking at the
    # robot once it is 15 cm or more from where the camera first found it has followed it.
    wait_for(lambda: np.linalg.norm((now := robot()) - start) > 0.15 and looking_at(now), timeout=WAIT,
             what=lambda: f"the camera looking at the robot 15 cm on (moved {np.linalg.norm(robot() - start):.3f} m)")
    page.get_by_text("Camera follow").click()


def _view_colours(png: bytes) -> tuple[float, int]:
    """The 3D view between the plot panel (left) and the control panel (right), below the
    client's software-rendering notice: its pixel standard deviation and coloured pixels."""
    from PIL import Image

    image = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=float)
    view = image[200:760, 420:880]
    saturation = view.max(axis=2) - view.min(axis=2)
    return float(view.std()), int((saturation > 60).sum())


def test_a_late_client_gets_the_whole_scene_and_a_screenshot_is_not_blank(chromium, live_twin):
    late = open_viewer(chromium, live_twin.url, size=(1280, 800))  # the twin has run for a while
    shots: list[bytes] = []
    try:
        names = late.evaluate("() => Object.keys(window.__viserMutable.nodeRefFromName)")
        assert any(n.startswith("/trails/actual/") for n in names), "the late client has no trail"
        assert "/fleet/ghost" in names
        late.get_by_text(re.compile(r"t = +\d+\.\d\d s")).first.wait_for(timeout=WAIT * 1000)
        late.get_by_text("Tracking error (Eq 33)").first.wait_for(timeout=WAIT * 1000)

        def drawn() -> bool:  # the charts and the scene drawn: SwiftShader takes a few frames
            late.evaluate(FRAMES_JS)
            shots.append(late.screenshot())
            std, coloured = _view_colours(shots[-1])
            return std > 10.0 and coloured > 200

        wait_for(drawn, timeout=WAIT, interval=0.0,
                 what=lambda: "the robot and its trail drawn in the 3D view (pixel std {:.2f}, {} coloured "
                              "pixels)".format(*_view_colours(shots[-1])))
    finally:
        late.close()
        if shots:
            ARTIFACTS.mkdir(exist_ok=True)
            (ARTIFACTS / "viewer.png").write_bytes(shots[-1])
    assert (ARTIFACTS / "viewer.png").stat().st_size > 10_000


def test_three_clients_follow_the_twin_and_the_loop_keeps_stepping(chromium, page, live_twin):
    """Three pages on one viewer (this module's and two more) all get the scene and a moving
    status line, and the loop keeps stepping. The loop's lateness over 100 ticks with one
    client and over 100 with three is printed (numbers only; scripts/viewer_jitter.py measures
    it properly)."""
    server, viewer = live_twin.server, live_twin.viewer
    late: list[float] = []

    def record(snap) -> None:
        if snap.running:
            late.append(snap.late)

    server.add_observer(record)
    others = []
    try:
        wait_for(lambda: len(late) >= 100, timeout=WAIT, what="100 running ticks with one client")
        one = np.array(late) * 1e3
        others = [open_viewer(chromium, live_twin.url, close_notice=False) for _ in range(2)]
        wait_for(lambda: len(viewer.server.get_clients()) == 3, timeout=WAIT, what="three viewer clients")
        late.clear()
        t0 = server.latest().t
        wait_for(lambda: len(late) >= 100, timeout=WAIT, what="100 running ticks with three clients")
        three = np.array(late) * 1e3
        pattern = re.compile(r"t = +(\d+\.\d\d) s")
        for p in (page, *others):
            wait_for(lambda p=p: float(pattern.search(p.get_by_text(pattern).first.inner_text()).group(1)) > t0,
                     timeout=WAIT, what="every page's status to show the twin's time moving on")
        assert server.latest().t > t0 + 1.0 and server.running
    finally:
        server.remove_observer(record)
        for p in others:
            p.close()
    for name, ms in (("one client", one), ("three clients", three)):
        print(f"\nloop lateness [ms] with {name}: p50 {np.percentile(ms, 50):.3f} p99 {np.percentile(ms, 99):.3f} "
              f"max {ms.max():.3f} ({len(ms)} ticks)")
