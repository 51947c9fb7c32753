"""The serverless twin in a real headless Chromium: ``omnitwin export`` writes a run,
``omnitwin web`` serves web/, the index lists the run, and viser's static client plays it
with the robot in view."""

from __future__ import annotations

import re
import shutil
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from tests.browser.conftest import ARTIFACTS, FRAMES_JS, SCENE_PARTS, WAIT
from tests.waiting import wait_for
from twin.cli import main

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def web_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of web/ with one exported run (10 s of table3)."""
    root = tmp_path_factory.mktemp("web")
    shutil.copy(REPO / "web" / "index.html", root / "index.html")
    assert main(["export", "table3", "--duration", "10", "--out", str(root / "runs" / "table3.viser")]) == 0
    return root


@pytest.fixture(scope="module")
def served(web_dir: Path) -> Iterator[str]:
    """``omnitwin web`` on a free loopback port, as a user runs it; yields its URL."""
    proc = subprocess.Popen([sys.executable, "-m", "twin", "web", "--dir", str(web_dir), "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        match = re.search(r"http://127\.0\.0\.1:(\d+)/", line)
        assert match, f"omnitwin web printed {line!r}"
        yield match.group(0)
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0, "omnitwin web stops cleanly on SIGTERM"


def _robot_pixels(png: bytes) -> tuple[int, tuple[int, int, int, int]]:
    """Dark pixels in the canvas (the platform's frame beams, the tyres, the motors: nothing
    else in the scene is that dark), away from the client's software-rendering notice and its
    playback bar; their count and bounding box (x0, y0, x1, y1)."""
    import io

    from PIL import Image

    a = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    dark = (a[..., 0] < 100) & (a[..., 1] < 110) & (a[..., 2] < 120)
    dark[:180, :340] = False
    dark[-60:, :] = False
    ys, xs = np.nonzero(dark)
    if not len(xs):
        return 0, (0, 0, 0, 0)
    return int(dark.sum()), (int(xs.min()), int(ys.min()), int(xs.max()), int(ys.max()))


@pytest.mark.timeout(300)
def test_index_lists_the_run_and_the_static_client_shows_the_robot(served: str, chromium, web_dir: Path) -> None:
    page = chromium.new_page()
    loaded: list[str] = []
    page.on("console", lambda m: loaded.append(m.text) if "File loaded" in m.text else None)
    page.goto(served)
    link = page.locator('tr[data-run="table3"] a.open')
    link.wait_for(timeout=WAIT * 1000)
    assert "Section 6.2" in page.locator('tr[data-run="table3"]').inner_text()
    assert (web_dir / "client" / "index.html").exists(), "omnitwin web built the client"

    link.click()
    page.wait_for_url(re.compile(r"client/index\.html\?playbackPath="))
    page.wait_for_function(
        "(names) => window.__viserMutable && names.every(n => window.__viserMutable.nodeRefFromName[n])",
        arg=list(SCENE_PARTS), timeout=WAIT * 1000)
    assert loaded, "the static client said it loaded the .viser file"
    shots: list[bytes] = []

    def robot_in_view() -> bool:  # SwiftShader takes a few frames to draw the scene
        page.evaluate(FRAMES_JS)
        shots.append(page.screenshot())
        return _robot_pixels(shots[-1])[0] > 500

    try:
        wait_for(robot_in_view, timeout=WAIT, interval=0.0,
                 what=lambda: f"500 robot pixels in view (last {_robot_pixels(shots[-1])[0]}; see artifacts/)")
    finally:
        if shots:
            ARTIFACTS.mkdir(exist_ok=True)
            (ARTIFACTS / "web_export_table3.png").write_bytes(shots[-1])
    box = _robot_pixels(shots[-1])[1]
    width, height = box[2] - box[0], box[3] - box[1]
    assert 0 < width < 700 and 0 < height < 500, f"the dark pixels are not one robot: box {box}"
    page.close()


@pytest.mark.timeout(180)
def test_index_explains_an_empty_folder(chromium, tmp_path: Path) -> None:
    root = tmp_path / "web"
    root.mkdir()
    shutil.copy(REPO / "web" / "index.html", root / "index.html")
    proc = subprocess.Popen([sys.executable, "-m", "twin", "web", "--dir", str(root), "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert proc.stdout is not None
        url = re.search(r"http://\S+/", proc.stdout.readline()).group(0)
        page = chromium.new_page()
        page.goto(url)
        status = page.locator("#status")
        status.wait_for()
        page.wait_for_function("document.getElementById('status').textContent.includes('No runs')")
        assert "omnitwin export" in status.inner_text()
        page.close()
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
