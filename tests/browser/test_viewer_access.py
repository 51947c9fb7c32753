"""Who may drive from a browser, in the real browser: a read-only viewer, a token that unlocks
one browser's controls (the others stay read-only), and a page from another origin refused."""

from __future__ import annotations

import functools
import http.server
import re
import shutil
import threading
from pathlib import Path

import pytest
import viser
from playwright.sync_api import TimeoutError as PlaywrightTimeoutError

from tests.browser.conftest import WAIT, free_port, open_viewer, start_twin
from tests.waiting import wait_for

TOKEN = "let-me-drive-42"


@pytest.fixture
def twin_with(request):
    """A twin and a viewer made with the ViewerConfig fields the test asks for (indirect)."""
    from twin.viewer import Viewer, ViewerConfig

    server, _ = start_twin(scenario="table3")
    try:
        viewer = Viewer(server, ViewerConfig(port=free_port(), **request.param)).start()
        try:
            yield server, viewer
        finally:
            viewer.stop()
    finally:
        server.stop()


def text_input(page, label: str):
    """The GUI text input labelled ``label`` (the nearest input beside its label)."""
    return page.locator("label", has_text=re.compile(f"^{re.escape(label)}$")).first.locator(
        "xpath=ancestor::div[.//input][1]//input").first


def _has_controls(page) -> bool:
    return page.get_by_role("tab", name="Gains").count() > 0


@pytest.mark.parametrize("twin_with", [{"read_only": True}], indirect=True)
def test_a_read_only_viewer_shows_the_twin_and_no_controls(chromium, twin_with):
    server, viewer = twin_with
    page = open_viewer(chromium, viewer.url)
    try:
        page.get_by_text("Read-only viewer").first.wait_for()
        page.get_by_text(re.compile(r"t = +\d+\.\d\d s")).first.wait_for()  # the status line lives
        page.get_by_text("Tracking error (Eq 33)").first.wait_for()  # and the plots
        assert not _has_controls(page) and page.get_by_role("button", name="Pause").count() == 0
        assert page.get_by_role("tab", name="Drive").count() == 0  # no teleop pad
        assert page.get_by_role("button", name="Forward").count() == 0
        assert not viewer.server.scene._scene_pointer_cb  # no click-to-go: the page is not even asked for clicks
        assert viewer.panels == {} and server.info("robot0")["clock"] == "running"
    finally:
        page.close()


@pytest.mark.parametrize("twin_with", [{"token": TOKEN}], indirect=True)
def test_the_token_unlocks_one_browser_and_the_others_stay_read_only(chromium, twin_with):
    server, viewer = twin_with
    first = open_viewer(chromium, viewer.url)
    second = open_viewer(chromium, viewer.url)
    try:
        for page in (first, second):
            page.get_by_text("Enter the viewer's token").first.wait_for()
            assert not _has_controls(page)
        token = text_input(first, "Token")
        token.fill("not-the-token")
        first.get_by_role("button", name="Unlock controls").click()
        first.get_by_text("wrong token").first.wait_for()
        assert not _has_controls(first) and len(viewer.panels) == 0
        token.fill(TOKEN)

        def unlocked() -> bool:  # after a wrong token the form makes the browser wait a second
            if viewer.panels:  # the viewer gave this browser its controls
                return True
            try:  # the form may go between looking and clicking: then the next look sees the panel
                first.get_by_role("button", name="Unlock controls").click(timeout=2000)
            except PlaywrightTimeoutError:
                pass
            return bool(viewer.panels)

        wait_for(unlocked, timeout=WAIT, interval=0.5, what="the controls given to the first browser")
        wait_for(lambda: _has_controls(first), timeout=WAIT, what="the controls drawn in the first browser")
        assert len(viewer.panels) == 1
        assert first.get_by_role("tab", name="Drive").count() == 1  # the teleop pad comes with the controls
        first.get_by_role("tab", name="Run").click()
        first.get_by_role("button", name="Pause").click()
        wait_for(lambda: server.info("robot0")["clock"] == "paused", timeout=WAIT, what="paused from the first browser")
        first.get_by_role("button", name="Play").click()
        wait_for(lambda: server.info("robot0")["clock"] == "running", timeout=WAIT, what="running again")
        # The second browser was never unlocked: still the form, no controls of its own.
        assert not _has_controls(second) and second.get_by_text("Enter the viewer's token").count() > 0
        assert second.get_by_role("tab", name="Drive").count() == 0  # a locked browser has no pad
    finally:
        first.close()
        second.close()


@pytest.mark.parametrize("twin_with", [{}], indirect=True)
def test_a_page_from_another_origin_is_refused(chromium, twin_with, tmp_path):
    """viser's own client, served from another origin and pointed at the viewer's websocket
    (what a hostile web page can do): refused and disconnected, never given the controls;
    the viewer's own page still drives."""
    server, viewer = twin_with
    shutil.copy(Path(viser.__file__).parent / "client" / "build" / "index.html", tmp_path / "index.html")
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(tmp_path))
    other = http.server.ThreadingHTTPServer(("127.0.0.1", free_port()), handler)
    thread = threading.Thread(target=other.serve_forever, daemon=True)
    thread.start()
    page = chromium.new_page()
    try:
        port = viewer.server.get_port()
        page.goto(f"http://127.0.0.1:{other.server_address[1]}/?websocket=ws://127.0.0.1:{port}")
        wait_for(lambda: viewer.gate.refusals > 0, timeout=WAIT, what="the foreign page refused")
        assert server.info("robot0")["clock"] == "running"
        own = open_viewer(chromium, viewer.url)
        try:
            own.get_by_role("tab", name="Run").click()
            own.get_by_role("button", name="Pause").click()
            wait_for(lambda: server.info("robot0")["clock"] == "paused", timeout=WAIT, what="paused by the own page")
            own.get_by_role("button", name="Play").click()
        finally:
            own.close()
    finally:
        page.close()
        other.shutdown()
        other.server_close()
