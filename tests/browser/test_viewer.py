"""The browser twin in a real headless Chromium, against a real twin server on Zenoh.

The page loads the scene (platform, both casters, their wheels), the GUI's buttons and
sliders go through the server's command path (seen by a Zenoh client), a change made over
Zenoh shows in the page, a late client gets the whole scene, and a screenshot of the running
twin is saved to artifacts/ and is not blank.
"""

from __future__ import annotations

import io
import re
import time

import numpy as np
import pytest

from tests.browser.conftest import ARTIFACTS, SCENE_PARTS, open_viewer, wait_until
from twin.service.client import TwinClient

pytestmark = [pytest.mark.browser, pytest.mark.timeout(90)]

MESHES_JS = """(names) => names.map((n) => {
  const node = window.__viserMutable.nodeRefFromName[n];
  let meshes = 0, instances = 0;
  node.traverse((c) => {
    if (c.isMesh) { meshes += 1; if (c.isInstancedMesh) instances = Math.max(instances, c.count); }
  });
  return [n, meshes, instances];
})"""


FRAMES_JS = "() => new Promise((done) => requestAnimationFrame(() => requestAnimationFrame(done)))"


@pytest.fixture(scope="module")
def page(chromium, live_twin):
    page = open_viewer(chromium, live_twin.url)
    yield page
    page.close()


@pytest.fixture(scope="module")
def client(live_twin):
    with TwinClient(connect=live_twin.endpoint, robot="robot0", timeout=10.0) as c:
        yield c


def slider(page, label: str):
    """The thumb of the GUI slider labelled ``label`` and its number input."""
    uuid = page.locator("label", has_text=re.compile(f"^{re.escape(label)}$")).first.get_attribute("for")
    root = page.locator(f"[id='{uuid}']")
    return root.locator("[role=slider]"), root.locator("xpath=..").locator("input.mantine-NumberInput-input")


def test_the_page_holds_the_platform_both_casters_and_their_wheels(page, live_twin):
    wanted = {"/fleet/platform": 1, "/fleet/caster1": 1, "/fleet/caster2": 1, "/fleet/wheels1": 2, "/fleet/wheels2": 2}

    def counts() -> dict[str, tuple[int, int]]:
        return {name: (meshes, instances) for name, meshes, instances in page.evaluate(MESHES_JS, list(wanted))}

    wait_until(lambda: all(counts()[n][1] == k for n, k in wanted.items()), timeout=20.0,
               what=f"instances {wanted} in the page (last: {counts()})")
    mounted = page.evaluate(MESHES_JS, list(SCENE_PARTS))
    by_name = {name: (meshes, instances) for name, meshes, instances in mounted}
    for name in SCENE_PARTS:
        assert by_name[name][0] > 0, f"{name} has no mesh in the page"
    assert by_name["/fleet/platform"][1] == 1 and by_name["/fleet/caster1"][1] == 1
    assert by_name["/fleet/wheels1"][1] == 2 and by_name["/fleet/wheels2"][1] == 2  # right and left
    scene = live_twin.viewer.server.scene
    for name in (*SCENE_PARTS, "/fleet/ghost", "/trails/actual"):
        assert scene.get_handle_by_name(name) is not None, name
    # The scene moves with the server: the drawn platform is where the robot is.
    snap = live_twin.server.latest()
    wait_until(lambda: live_twin.viewer.updates > 5, what="viewer updates")
    drawn = live_twin.viewer.scene.platform.batched_positions[0, :2]
    assert np.linalg.norm(drawn - live_twin.server.latest().sample.q[0, :2]) < 0.05
    assert snap is not None


def test_pause_in_the_page_stops_t_in_the_zenoh_state(page, client):
    stream = client.subscribe()
    try:
        first = stream.get(timeout=5.0)
        assert first.running
        page.get_by_role("tab", name="Run").click()
        page.get_by_role("button", name="Pause").click()
        deadline = time.monotonic() + 15.0
        state = stream.get(timeout=5.0)
        while state.running:
            assert time.monotonic() < deadline, "the state never reported running = false"
            state = stream.get(timeout=5.0)
        paused_t = state.t
        time.sleep(0.5)
        later = [s.t for s in stream.drain()] + [stream.get(timeout=5.0).t]
        assert later and all(t == paused_t for t in later), f"t moved while paused: {paused_t} -> {later}"
        page.get_by_role("button", name="Play").click()
        wait_until(lambda: stream.get(timeout=5.0).t > paused_t, timeout=15.0, what="t to move again after Play")
    finally:
        stream.close()


def test_moving_a_gain_in_the_page_changes_the_info_over_zenoh(page, client):
    before = client.info()["gains"]
    page.get_by_role("tab", name="Gains").click()
    thumb, _ = slider(page, "Kv y")
    thumb.focus()
    thumb.press("ArrowRight")  # one step, 0.01
    wait_until(lambda: client.info()["gains"]["kv"][1] != before["kv"][1], timeout=15.0, what="Kv y to change")
    after = client.info()["gains"]
    assert after["kv"][1] == pytest.approx(before["kv"][1] + 0.01)
    assert after["kp"] == before["kp"] and after["kv"][0] == before["kv"][0]


def test_a_zenoh_client_change_shows_in_the_page(page, client):
    reply = client.gains(kp=[2.5, 1.69, 1.69])
    assert reply["ok"]
    page.get_by_role("tab", name="Gains").click()
    _, number = slider(page, "Kp x")
    wait_until(lambda: number.input_value() == "2.5", timeout=15.0, what="the page's Kp x to show 2.5")
    # ... with the ideal loop's natural frequency sqrt(Kp) beside it.
    page.get_by_text(re.compile(r"ω_n = 1\.58 rad/s")).first.wait_for(timeout=15000)
    client.gains(kp=1.69)


def test_camera_follow_keeps_the_robot_in_view(page, live_twin):
    page.get_by_role("tab", name="Run").click()
    page.get_by_text("Camera follow").click()
    viewer, server = live_twin.viewer, live_twin.server

    def looking_at_robot() -> bool:
        target = np.append(server.latest().sample.q[0, :2], 0.3)
        return any(np.linalg.norm(c.camera.look_at - target) < 0.1 for c in viewer.server.get_clients().values())

    wait_until(looking_at_robot, timeout=15.0, what="a client camera looking at the robot")
    time.sleep(1.0)  # the robot moves on; the camera goes with it
    wait_until(looking_at_robot, timeout=5.0, what="the camera to keep following")
    page.get_by_text("Camera follow").click()


def test_a_late_client_gets_the_whole_scene_and_a_screenshot_is_not_blank(chromium, live_twin):
    from PIL import Image

    late = open_viewer(chromium, live_twin.url, size=(1280, 800))  # the twin has run for a while
    try:
        names = late.evaluate("() => Object.keys(window.__viserMutable.nodeRefFromName)")
        assert any(n.startswith("/trails/actual/") for n in names), "the late client has no trail"
        assert "/fleet/ghost" in names
        late.get_by_text(re.compile(r"t = +\d+\.\d\d s")).first.wait_for(timeout=15000)
        late.get_by_text("Tracking error (Eq 33)").first.wait_for(timeout=15000)
        late.evaluate(FRAMES_JS)  # let the charts and the scene draw
        ARTIFACTS.mkdir(exist_ok=True)
        path = ARTIFACTS / "viewer.png"
        png = late.screenshot(path=str(path))
    finally:
        late.close()
    image = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=float)
    # The 3D view between the plot panel (left) and the control panel (right), below the
    # client's software-rendering notice.
    view = image[200:760, 420:880]
    assert view.std() > 10.0, f"the 3D view is blank (pixel std {view.std():.2f})"
    saturation = view.max(axis=2) - view.min(axis=2)
    coloured = int((saturation > 60).sum())
    assert coloured > 200, f"no robot or trail colours in view ({coloured} coloured pixels)"
    assert path.stat().st_size > 10_000


def test_three_clients_follow_the_twin_and_the_loop_keeps_stepping(chromium, page, live_twin):
    """Three pages on one viewer (this module's and two more) all get the scene and a moving
    status line, and the loop keeps stepping. The loop's lateness with one client and with
    three is printed (numbers only; scripts/viewer_jitter.py measures it properly)."""
    server, viewer = live_twin.server, live_twin.viewer
    late: list[float] = []

    def record(snap) -> None:
        if snap.running:
            late.append(snap.late)

    server.add_observer(record)
    others = []
    try:
        time.sleep(2.0)
        one = np.array(late) * 1e3
        others = [open_viewer(chromium, live_twin.url, close_notice=False) for _ in range(2)]
        wait_until(lambda: len(viewer.server.get_clients()) == 3, what="three viewer clients")
        late.clear()
        t0 = server.latest().t
        time.sleep(2.0)
        three = np.array(late) * 1e3
        pattern = re.compile(r"t = +(\d+\.\d\d) s")
        for p in (page, *others):
            wait_until(lambda p=p: float(pattern.search(p.get_by_text(pattern).first.inner_text()).group(1)) > t0,
                       timeout=15.0, what="every page's status to show the twin's time moving on")
        assert server.latest().t > t0 + 1.0 and server.running
    finally:
        server.remove_observer(record)
        for p in others:
            p.close()
    for name, ms in (("one client", one), ("three clients", three)):
        print(f"\nloop lateness [ms] with {name}: p50 {np.percentile(ms, 50):.3f} p99 {np.percentile(ms, 99):.3f} "
              f"max {ms.max():.3f} ({len(ms)} ticks)")
