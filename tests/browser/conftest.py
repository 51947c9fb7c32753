"""Browser test fixtures: Debian's Chromium driven by Playwright, a real twin server on a free
Zenoh port and its viewer on a free loopback port.

Every test under tests/browser is marked ``browser`` (``pytest -m "not browser"`` skips them).
Chromium runs headless on SwiftShader (WebGL in software, a few frames per second): tests
wait for the scene and for values (:func:`tests.waiting.wait_for`), never for a time, and
every wait allows ``WAIT`` seconds. Screenshots go to ``artifacts/`` (gitignored).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.serving import free_port

REPO = Path(__file__).resolve().parents[2]
ARTIFACTS = REPO / "artifacts"
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--enable-unsafe-swiftshader",
]
WAIT = 60.0
"""Seconds any browser wait allows: SwiftShader draws a few frames a second, fewer on a loaded
2-core machine. A wait ends as soon as its condition holds, so this only bounds a failure."""
TEST_TIMEOUT = 600.0
"""Seconds a browser test may take in all (pytest-timeout): its waits, each bounded by WAIT, add
up on a loaded machine (two pages opened, a form unlocked, controls drawn: a run beside a
CPU-heavy process once took more than the suite's 120 s on one such test)."""
FRAMES_JS = "() => new Promise((done) => requestAnimationFrame(() => requestAnimationFrame(done)))"
"""Resolves once the page has drawn two more frames."""
SCENE_PARTS = ("/fleet/platform", "/fleet/caster1", "/fleet/caster2", "/fleet/wheels1", "/fleet/wheels2")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    here = Path(__file__).parent
    for item in items:
        if here in Path(str(item.fspath)).parents:
            item.add_marker(pytest.mark.browser)
            item.add_marker(pytest.mark.timeout(TEST_TIMEOUT))  # after a test's own, which stays closest


@pytest.fixture(scope="session")
def chromium(tmp_path_factory: pytest.TempPathFactory) -> Iterator[object]:
    """A Playwright browser context of Debian's Chromium with a fresh user-data-dir."""
    if not os.path.exists(CHROMIUM):
        pytest.fail(f"{CHROMIUM} is missing: scripts/setup.sh installs Debian's chromium")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        context = p.chromium.launch_persistent_context(
            str(tmp_path_factory.mktemp("chromium-profile")), executable_path=CHROMIUM, headless=True,
            args=CHROMIUM_ARGS, viewport={"width": 1280, "height": 800})
        context.set_default_timeout(WAIT * 1000)  # every page's locator actions and waits
        try:
            yield context
        finally:
            context.close()


@dataclass
class LiveTwin:
    """A running twin server (real Zenoh on ``endpoint``) and its viewer at ``url``."""

    server: object
    viewer: object
    endpoint: str
    url: str


def start_twin(**config: object) -> tuple[object, str]:
    """A started :class:`twin.server.TwinServer` on a free loopback Zenoh port (retried if taken)."""
    from twin.service.config import ServerConfig
    from twin.service.server import ServerError, TwinServer

    for _ in range(5):
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        try:
            return TwinServer(ServerConfig(listen=[endpoint], **config)).start(), endpoint
        except ServerError as exc:
            if "in use" not in str(exc):
                raise
    raise RuntimeError("no free Zenoh port on 127.0.0.1 after 5 tries")


@pytest.fixture(scope="module")
def live_twin() -> Iterator[LiveTwin]:
    from twin.viewer import Viewer, ViewerConfig

    server, endpoint = start_twin(scenario="table3")
    try:
        viewer = Viewer(server, ViewerConfig(port=free_port())).start()  # type: ignore[arg-type]
        try:
            yield LiveTwin(server, viewer, endpoint, viewer.url)
        finally:
            viewer.stop()
    finally:
        server.stop()  # type: ignore[attr-defined]


SOFTWARE_WEBGL_JS = """() => {
  const canvas = document.createElement("canvas");
  const gl = canvas.getContext("webgl2") || canvas.getContext("webgl");
  const info = gl && gl.getExtension("WEBGL_debug_renderer_info");
  const renderer = info ? String(gl.getParameter(info.UNMASKED_RENDERER_WEBGL)).toLowerCase() : "";
  return ["swiftshader", "llvmpipe", "softpipe", "software"].some((name) => renderer.includes(name));
}"""
"""True when the page's WebGL runs in software: the test viser's client makes to show its notice."""


def open_viewer(context: object, url: str, timeout: float = WAIT, size: tuple[int, int] = (960, 640),
                close_notice: bool = True) -> object:
    """A new page of ``size`` pixels on the viewer, returned once the robot's parts are mounted
    in three.js. Small pages render faster on SwiftShader; screenshots ask for a bigger one.
    ``close_notice`` closes the client's software-WebGL notice (needed before clicking)."""
    page = context.new_page()  # type: ignore[attr-defined]
    page.set_default_timeout(timeout * 1000)  # every locator action and wait of this page
    page.set_viewport_size({"width": size[0], "height": size[1]})
    page.goto(url)
    page.wait_for_function(
        "(names) => window.__viserMutable && names.every(n => window.__viserMutable.nodeRefFromName[n])",
        arg=list(SCENE_PARTS), timeout=timeout * 1000,
    )
    # The client's notice about software WebGL (shown a few frames in) covers part of the
    # panels and takes the clicks meant for them: close it. The client shows it when its WebGL
    # renderer is a software one, as SwiftShader is here: the same test says whether to wait.
    if not close_notice or not page.evaluate(SOFTWARE_WEBGL_JS):
        return page
    notice = page.locator("#webgl-software-rendering")
    notice.wait_for(timeout=timeout * 1000)
    # A DOM click on the button, not a pointer click: a pointer click scrolls and hit-tests
    # first, which a busy SwiftShader page can take longer than a minute to answer.
    notice.locator(".mantine-Notification-closeButton").dispatch_event("click")
    notice.wait_for(state="detached", timeout=timeout * 1000)
    return page
