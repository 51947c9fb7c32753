"""Step jitter of the twin's loop without and with three browser clients on the viewer.

Runs a real TwinServer (table3, T = 20 ms, real time, Zenoh on a free loopback port), records
every tick for SECONDS headless; with the viewer and no client; with three plain websocket
clients reading everything the viewer sends (its own cost, no rendering); with three headless
Chromium pages (Debian's chromium, SwiftShader WebGL: on a small machine their software
rendering competes with the loop for the CPU); and with those Chromium processes at nice 19
(as if the browsers ran elsewhere), SECONDS each. Prints, per phase, the
lateness of tick starts after their deadlines and the deviation of tick-to-tick intervals
from T (p50, p99, max, in ms), and the overruns. Numbers only; nothing is asserted.

    .venv/bin/python scripts/viewer_jitter.py [SECONDS [SCENE_RATE_HZ]]
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from _browser import CHROMIUM_ARGS, free_port

from twin.cli import tune_for_real_time
from twin.service import ServerConfig, TwinServer
from twin.viewer import Viewer, ViewerConfig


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


class SocketClients:
    """``n`` plain websocket clients of the viewer, reading every message it sends (no rendering)."""

    def __init__(self, url: str, n: int) -> None:
        self.url = url.replace("http://", "ws://")
        self.n = n
        self.received = 0
        self.bytes = 0
        self._threads: list[threading.Thread] = []
        self._sockets: list = []

    def __enter__(self) -> SocketClients:
        import viser
        from websockets.sync.client import connect

        for _ in range(self.n):
            ws = connect(self.url, subprotocols=[f"viser-v{viser.__version__}"], max_size=None)
            self._sockets.append(ws)
            thread = threading.Thread(target=self._read, args=(ws,), daemon=True)
            thread.start()
            self._threads.append(thread)
        return self

    def _read(self, ws) -> None:
        try:
            for message in ws:
                self.received += 1
                self.bytes += len(message)
        except Exception:  # closed
            pass

    def __exit__(self, *exc: object) -> None:
        for ws in self._sockets:
            ws.close()
        for thread in self._threads:
            thread.join(timeout=5)
        self.bytes //= max(self.n, 1)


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
            try:  # Playwright starts Chromium in its own session, hence its own scheduler autogroup
                Path(f"/proc/{pid}/autogroup").write_text(str(niceness))
            except OSError:
                pass
            for tid in os.listdir(f"/proc/{pid}/task"):  # and Linux niceness is per thread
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
        tune_for_real_time()  # as omnitwin serve does once everything is set up
        try:
            time.sleep(1.0)
            report("viewer, no client", recorder.take(seconds), server.period)
            with SocketClients(viewer.url, 3) as sockets:
                rows = recorder.take(seconds)
            report("viewer, 3 websocket clients", rows, server.period)
            print(f"(plain websocket clients, no rendering: the viewer's own cost; {sockets.received} messages "
                  f"received, {sockets.bytes / seconds / 1e3:.0f} kB/s each)")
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
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("seconds", nargs="?", type=float, default=20.0, help="seconds per phase (default: 20)")
    parser.add_argument("scene_rate", nargs="?", type=float, default=25.0, metavar="scene_rate_hz",
                        help="the viewer's scene updates per second (default: 25)")
    args = parser.parse_args()
    main(args.seconds, args.scene_rate)
