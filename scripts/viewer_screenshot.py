"""Write the README's screenshot of the viewer (docs/viewer.png).

Serves table3 at four times real time until t = 50 s, pauses, shows the frames and takes a
1400 x 860 screenshot in headless Chromium (Debian's chromium, SwiftShader WebGL).

    .venv/bin/python scripts/viewer_screenshot.py [OUT.png]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from _browser import CHROMIUM_ARGS, free_port

from twin.service import ServerConfig, TwinServer
from twin.viewer import Viewer, ViewerConfig

REPO = Path(__file__).resolve().parents[1]
def main(out: Path) -> None:
    from playwright.sync_api import sync_playwright

    server = TwinServer(ServerConfig(scenario="table3", rate=4.0, listen=[f"tcp/127.0.0.1:{free_port()}"])).start()
    viewer = Viewer(server, ViewerConfig(port=free_port())).start()
    try:
        viewer.server.initial_camera.position = (0.1, -1.95, 2.8)
        viewer.server.initial_camera.look_at = (0.8, 0.25, 0.0)
        while server.latest() is None or server.latest().t < 50.0:
            time.sleep(0.05)
        server.submit("robot0", "pause", {}).result(5)
        viewer.panel.frames.value = True
        viewer.scene.show_frames(True)
        time.sleep(0.5)
        with tempfile.TemporaryDirectory() as profile, sync_playwright() as p:
            context = p.chromium.launch_persistent_context(
                profile, executable_path="/usr/bin/chromium", headless=True, args=CHROMIUM_ARGS,
                viewport={"width": 1400, "height": 860})
            page = context.new_page()
            page.goto(viewer.url)
            page.wait_for_function("() => window.__viserMutable && "
                                   "window.__viserMutable.nodeRefFromName['/fleet/platform']", timeout=60000)
            notice = page.locator("#webgl-software-rendering")
            notice.wait_for(timeout=20000)
            notice.locator(".mantine-Notification-closeButton").click()
            notice.wait_for(state="detached")
            time.sleep(3.0)  # SwiftShader: a few frames for shadows and charts
            page.screenshot(path=str(out))
            context.close()
    finally:
        viewer.stop()
        server.stop()
    print(f"wrote {out} ({out.stat().st_size / 1024:.0f} KiB)")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", type=Path, default=REPO / "docs" / "viewer.png",
                        help="the PNG to write (default: docs/viewer.png)")
    main(parser.parse_args().out)
