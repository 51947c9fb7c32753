"""Step jitter of the twin's loop without and with three browser clients on the viewer.

Runs a real TwinServer (table3, T = 20 ms, real time, Zenoh on a free loopback port), records
every tick for SECONDS headless, then with the viewer and no client, then with three headless
Chromium pages on it (Debian's chromium, SwiftShader WebGL), then the same with those Chromium
processes at nice 19 (on a small machine the browsers' software rendering competes with the
loop for the CPU; browsers on other machines would not), SECONDS each. Prints, per phase, the
lateness of tick starts after their deadlines and the deviation of tick-to-tick intervals
from T (p50, p99, max, in ms), and the overruns. Numbers only; nothing is asserted.

    .venv/bin/python scripts/viewer_jitter.py [SECONDS [SCENE_RATE_HZ]]
"""

from __future__ import annotations

import os
import platform
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from twin.server import ServerConfig, TwinServer
from twin.viewer import Viewer, ViewerConfig

CHROMIUM_ARGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--enable-unsafe-swiftshader",
]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Recorder:
    """An observer keeping (wall time, lateness, overruns) of every running tick."""

    def __init__(self) -> None:
        self.rows: list[tuple[float, float, int]] = []
        self.on = False
        self.lock = threading.Lock()

    def __call__(self, snap) -> None:
        if self.on and snap.running:
            self.rows.append((time.monotonic(), snap.late, snap.overruns))

    def take(self, seconds: float) -> np.ndarray:
        self.rows = []
        self.on = True
        time.sleep(seconds)
        self.on = False
        return np.array(self.rows)


def renice(profile: str, niceness: int) -> int:
    """Lower the priority of the Chromium processes started with user-data-dir ``profile``."""
    count = 0
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
        except OSError:
            continue
        if b"chromium" in cmdline and profile.encode() in cmdline:
            count += 1
            for tid in os.listdir(f"/proc/{pid}/task"):  # Linux niceness is per thread
                try:
                    os.setpriority(os.PRIO_PROCESS, int(tid), niceness)
                except OSError:
                    pass
    return count


def report(name: str, rows: np.ndarray, period: float) -> None:
    late = rows[:, 1] * 1e3
    dev = np.abs(np.diff(rows[:, 0]) - period) * 1e3
    p50, p99 = np.percentile(late, 50), np.percentile(late, 99)
    d50, d99 = np.percentile(dev, 50), np.percentile(dev, 99)
    print(f"{name:28s} ticks {len(rows):5d} | late p50 {p50:6.3f} p99 {p99:7.3f} max {late.max():7.3f} ms "
          f"| |interval - T| p50 {d50:6.3f} p99 {d99:7.3f} max {dev.max():7.3f} ms "
          f"| overruns {int(rows[-1, 2] - rows[0, 2])}")


def main(seconds: float, scene_rate: float) -> None:
    from playwright.sync_api import sync_playwright

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, {seconds:g} s per phase, viewer scene rate {scene_rate:g} Hz")
    server = TwinServer(ServerConfig(scenario="table3", listen=[f"tcp/127.0.0.1:{free_port()}"])).start()
    recorder = Recorder()
    server.add_observer(recorder)
    try:
        time.sleep(1.0)
        report("no viewer", recorder.take(seconds), server.period)
        viewer = Viewer(server, ViewerConfig(port=free_port(), scene_rate=scene_rate)).start()
        try:
            time.sleep(1.0)
            report("viewer, no client", recorder.take(seconds), server.period)
            with tempfile.TemporaryDirectory() as profile, sync_playwright() as p:
                context = p.chromium.launch_persistent_context(
                    profile, executable_path="/usr/bin/chromium", headless=True, args=CHROMIUM_ARGS,
                    viewport={"width": 1280, "height": 800})
                pages = []
                for _ in range(3):
                    page = context.new_page()
                    page.goto(viewer.url)
                    page.wait_for_function("() => window.__viserMutable && "
                                           "window.__viserMutable.nodeRefFromName['/fleet/platform']", timeout=60000)
                    pages.append(page)
                clients = len(viewer.server.get_clients())
                updates = viewer.updates
                rows = recorder.take(seconds)
                report(f"viewer, {clients} browser clients", rows, server.period)
                print(f"viewer scene updates during that phase: {viewer.updates - updates} "
                      f"({(viewer.updates - updates) / seconds:.1f} per s)")
                reniced = renice(profile, 19)
                rows = recorder.take(seconds)
                report("same, Chromium at nice 19", rows, server.period)
                print(f"(reniced {reniced} Chromium processes: the browsers yield the CPU to the twin, as "
                      "browsers on other machines would)")
                context.close()
        finally:
            viewer.stop()
    finally:
        server.stop()


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 20.0, float(sys.argv[2]) if len(sys.argv) > 2 else 25.0)
