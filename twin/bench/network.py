"""The Zenoh section of ``omnitwin bench``: the served twin's timing on this machine.

Every figure comes from a real ``omnitwin serve`` process on loopback and a Zenoh subscriber
in this process (two processes, as a user runs them):

- startup: from spawning ``omnitwin serve`` to its "listening" line and to the first state
  received by a client;
- publish-to-receive latency: the wall time a state message is received minus its ``wall``
  stamp (taken by the server's loop right after the step), one robot at T = 20 ms; it includes
  the hand-over to the publisher thread, JSON encoding, Zenoh and decoding;
- step jitter: ``late``, how late each tick started after its deadline, as the server reports it;
- the secure profile against the open one (:mod:`twin.infra.security`): two servers of one
  robot run at once, one on TCP with no certificates, one with ``--secure`` (TLS with mutual
  authentication and the access rules), and are measured in alternating windows of the same
  run: publish-to-receive latency of state, and the round trip of a command from an
  ``operator`` client (``rate`` with the factor the server already has: the server applies
  commands as they arrive, between ticks, and replies once applied, so this is the wire both
  ways, the decoding and bounds checks, and the wake-up of the server's loop);
- ROS 2 (``--ros``, docs/ros2.md) against without, for 1 and 100 robots, in alternating runs:
  the server process's CPU time per tick (its loop and its publisher threads together) and
  how late ticks start;
- the largest fleet served in real time at T = 20 ms: fleets of growing size, each served for a
  few seconds to a subscriber of ``omnitwin/*/state`` (a Zenoh ring buffer: every state
  crosses the loopback link, but Python does not touch them, so the client's own speed does
  not limit the figure; a Python callback handles some 20 000 messages a second on this kind
  of machine) and to Python subscribers of the first and the last robot; a fleet counts as
  served in real time when simulated time kept pace with the wall clock (within 1 %), at most
  1 % of ticks overran, the server dropped no tick, and the first and last robot's states
  each arrived for at least 99 % of the ticks;
- the same with ``--state fleet``: one message per tick for the whole fleet
  (``omnitwin/@fleet/<name>/state``), every one of them decoded in Python by the subscriber.

``run(report)`` calls ``report(name, value, unit)`` once per figure.
"""

from __future__ import annotations

import math
import os
import queue
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from twin import protocol
from twin.infra import open_session

__all__ = ["FLEETS", "run"]

Report = Callable[[str, float, str], None]

FLEETS = (1, 10, 100, 200, 300, 400, 600, 800, 1200, 1600, 2400, 3200)
"""Fleet sizes tried, in order, until one is not served in real time."""


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _Served:
    """An ``omnitwin serve`` subprocess on a free loopback port (TLS with ``secure``)."""

    def __init__(self, args: Sequence[str], secure: str | None = None) -> None:
        self.endpoint = f"{'tcp' if secure is None else 'tls'}/127.0.0.1:{_free_port()}"
        if secure is not None:
            args = [*args, "--secure", secure]
        cmd = [sys.executable, "-m", "twin", "serve", "--no-viewer", "--log-level", "warning",
               "--listen", self.endpoint, *args]
        self.spawned = time.monotonic()
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     env={**os.environ, "PYTHONUNBUFFERED": "1"})
        self._lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=lambda: [self._lines.put(line) for line in self.proc.stdout], daemon=True).start()

    def wait_ready(self, timeout: float = 20.0) -> float:
        """Seconds from the spawn to the "listening" line."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                if "listening on" in self._lines.get(timeout=0.05):
                    return time.monotonic() - self.spawned
            except queue.Empty:
                if self.proc.poll() is not None:
                    break
        err = self.proc.stderr.read() if self.proc.poll() is not None else ""
        raise RuntimeError(f"omnitwin serve did not start: {err.strip()}")

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()

    def __enter__(self) -> _Served:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


class _Watcher:
    """Python subscribers decoding the states of a few robots, and a Zenoh-side sink for all."""

    def __init__(self, session: Any, robots: Sequence[str] = ("robot0",), fleet: bool = False) -> None:
        import zenoh

        self.states: dict[str, list[tuple[float, protocol.State]]] = {r: [] for r in robots}
        self.first = threading.Event()
        self.recording = False
        if fleet:  # every fleet message decoded, the robots' states taken from it
            self._subs = [session.declare_subscriber(protocol.FLEET_STATE_ALL, self._decode_fleet)]
            return
        self._subs = [session.declare_subscriber(protocol.STATE_ALL, zenoh.handlers.RingChannel(1))]
        self._subs += [session.declare_subscriber(protocol.state_key(r), self._decode) for r in robots]

    def _decode_fleet(self, sample: Any) -> None:
        received = time.time()
        self.first.set()
        if self.recording:
            fleet = protocol.FleetState.from_json(sample.payload.to_bytes())
            for robot, states in self.states.items():
                states.append((received, fleet.state(robot)))

    def _decode(self, sample: Any) -> None:
        received = time.time()
        self.first.set()
        if self.recording:
            state = protocol.State.from_json(sample.payload.to_bytes())
            self.states[state.robot].append((received, state))

    def window(self, seconds: float) -> None:
        self.recording = True
        time.sleep(seconds)
        self.recording = False


def _pct(values: Sequence[float], q: float) -> float:
    return float(np.percentile(values, q)) if len(values) else math.nan


def _latency_and_jitter(report: Report, seconds: float) -> None:
    with _Served(["--rate", "1", "--scenario", "table3"]) as served:
        ready = served.wait_ready()
        with open_session(connect=served.endpoint) as z:
            watcher = _Watcher(z)
            if not watcher.first.wait(20):
                raise RuntimeError("no state received from omnitwin serve")
            first_state = time.monotonic() - served.spawned
            report("zenoh: omnitwin serve startup, spawn to listening", ready, "s")
            report("zenoh: omnitwin serve startup, spawn to first state at a client", first_state, "s")
            time.sleep(0.5)
            watcher.window(seconds)
    latency = [received - s.wall for received, s in watcher.states["robot0"]]
    late = [s.late for _, s in watcher.states["robot0"]]
    report(f"zenoh: publish-to-receive latency p50, 1 robot, T = 20 ms ({len(latency)} states)",
           _pct(latency, 50) * 1e3, "ms")
    report("zenoh: publish-to-receive latency p99, 1 robot, T = 20 ms", _pct(latency, 99) * 1e3, "ms")
    report(f"zenoh: step jitter (tick start after deadline) p50, 1 robot ({len(late)} ticks)", _pct(late, 50) * 1e3,
           "ms")
    report("zenoh: step jitter p99, 1 robot", _pct(late, 99) * 1e3, "ms")


def _secure_against_open(report: Report, seconds: float, rounds: int = 3) -> None:
    """Latency of state and of a command round trip, open and secure side by side."""
    from twin.infra import load_identity, security
    from twin.service import TwinClient

    figures: dict[str, dict[str, list[float]]] = {p: {"state": [], "command": []} for p in ("open", "secure")}
    with tempfile.TemporaryDirectory() as certs:
        security.init(certs, robots=("robot0",))
        args = ["--rate", "1", "--scenario", "table3"]
        with _Served(args) as plain, _Served(args, secure=certs) as secured:
            plain.wait_ready(), secured.wait_ready()
            identity = load_identity(certs, "operator")
            with (open_session(connect=plain.endpoint) as z_open,
                  open_session(connect=secured.endpoint, identity=identity) as z_secure,
                  TwinClient(plain.endpoint) as c_open,
                  TwinClient(secured.endpoint, secure=certs, role="operator") as c_secure):
                sides = {"open": (_Watcher(z_open), c_open), "secure": (_Watcher(z_secure), c_secure)}
                for watcher, _ in sides.values():
                    if not watcher.first.wait(20):
                        raise RuntimeError("no state received from omnitwin serve")
                time.sleep(0.5)
                for _ in range(rounds):  # alternate: both profiles see the same machine load
                    for profile, (watcher, client) in sides.items():
                        watcher.states["robot0"].clear()
                        watcher.recording = True
                        end = time.monotonic() + seconds / rounds
                        while time.monotonic() < end:
                            sent = time.perf_counter()
                            client.rate(1.0)
                            figures[profile]["command"].append(time.perf_counter() - sent)
                        watcher.recording = False
                        figures[profile]["state"] += [received - s.wall for received, s in watcher.states["robot0"]]
    for what, label in (("state", "publish-to-receive latency of state"), ("command", "command round trip")):
        for q in (50, 99):
            for profile, samples in figures.items():
                report(f"zenoh: {label} p{q}, {profile} profile ({len(samples[what])} samples, side by side)",
                       _pct(samples[what], q) * 1e3, "ms")


def _cpu_seconds(pid: int) -> float:
    """User plus system CPU time of process ``pid`` so far [s] (Linux /proc)."""
    fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _ros_cost(report: Report, seconds: float, fleets: Sequence[int] = (1, 100)) -> None:
    """The server with ``--ros`` against without, side by side: CPU per tick and lateness."""
    for n in fleets:
        figures: dict[bool, dict[str, list[float]]] = {ros: {"cpu": [], "late": [], "overruns": []}
                                                       for ros in (False, True)}
        for ros in (False, True, False, True):  # alternate: both see the same machine load
            args = ["--rate", "1", "--scenario", "table3", "--robots", str(n), *(["--ros"] if ros else [])]
            with _Served(args) as served:
                served.wait_ready(60)
                with open_session(connect=served.endpoint) as z:
                    watcher = _Watcher(z)
                    odometry: list[float] = []
                    key = "0/robot0/odom/**"
                    def count(sample: Any, odometry: list[float] = odometry, watcher: _Watcher = watcher) -> None:
                        if watcher.recording:
                            odometry.append(time.time())

                    odom_sub = z.declare_subscriber(key, count)
                    if not watcher.first.wait(30):
                        raise RuntimeError(f"no state received from a fleet of {n}")
                    time.sleep(1.0)
                    cpu0 = _cpu_seconds(served.proc.pid)
                    watcher.window(seconds)
                    cpu1 = _cpu_seconds(served.proc.pid)
                    odom_sub.undeclare()
            states = [s for _, s in watcher.states["robot0"]]
            if len(states) < 2:
                raise RuntimeError(f"{len(states)} states received from a fleet of {n}")
            ticks = states[-1].seq - states[0].seq + 1
            figures[ros]["cpu"].append((cpu1 - cpu0) / ticks)
            figures[ros]["late"] += [s.late for s in states]
            figures[ros]["overruns"].append(float(states[-1].overruns - states[0].overruns))
            if ros:
                figures[ros].setdefault("odometry", []).append(len(odometry) / len(states))
        for ros, f in figures.items():
            label = f"{'with' if ros else 'without'} --ros"
            report(f"ros: {n} robot(s) at T = 20 ms {label}: server CPU per tick (median of 2 windows), overruns "
                   f"{sum(f['overruns']):g}", float(np.median(f["cpu"])) * 1e3, "ms")
            report(f"ros: {n} robot(s) at T = 20 ms {label}: tick start late p99", _pct(f["late"], 99) * 1e3, "ms")
            if ros:
                report(f"ros: {n} robot(s) at T = 20 ms: robot0's odometry received per state received (a ROS "
                       "publisher that falls behind drops ticks)", 100 * float(np.median(f["odometry"])), "%")


def _fleet_trial(n: int, seconds: float, state: str = "robot") -> dict[str, Any]:
    """Serve n robots at rate 1 for ``seconds``, publishing ``state`` topics; what happened."""
    edges = ("robot0", f"robot{n - 1}")
    with _Served(["--rate", "1", "--scenario", "table3", "--robots", str(n), "--state", state]) as served:
        served.wait_ready(60)
        with open_session(connect=served.endpoint) as z:
            watcher = _Watcher(z, sorted(set(edges)), fleet=state == "fleet")
            if not watcher.first.wait(30):
                raise RuntimeError(f"no state received from a fleet of {n}")
            time.sleep(1.0)
            t0 = time.time()
            watcher.window(seconds)
    states = [s for received, s in watcher.states["robot0"] if s.wall >= t0]
    if len(states) < 2:
        return {"ok": 0.0, "why": f"{len(states)} states of robot0 received", "ticks": float(len(states))}
    first, last = states[0], states[-1]
    ticks = last.seq - first.seq + 1
    pace = (last.t - first.t) / (last.wall - first.wall)
    overruns = last.overruns - first.overruns
    arrived = min(len({s.seq for _, s in watcher.states[r] if first.seq <= s.seq <= last.seq}) for r in set(edges))
    received = arrived / ticks
    expected = (last.wall - first.wall) / 0.02 + 1
    failed = [why for bad, why in (
        (abs(pace - 1.0) > 0.01, f"pace {pace:.4f} (needs 1 +- 0.01)"),
        (ticks < 0.99 * expected, f"{ticks} ticks of {expected:.0f} due"),
        (overruns > 0.01 * ticks, f"{overruns} overruns (at most 1 % of ticks)"),
        (last.dropped != 0, f"{last.dropped} ticks dropped by the publisher"),
        (received < 0.99, f"{100 * received:.1f} % of the states received (needs 99 %)"),
    ) if bad]
    return {"ok": float(not failed), "why": "; ".join(failed), "ticks": float(ticks), "pace": pace,
            "overruns": float(overruns), "dropped": float(last.dropped), "received": received,
            "late_p99": _pct([s.late for s in states], 99)}


def _largest_fleet(report: Report, seconds: float, fleets: Sequence[int], state: str = "robot") -> None:
    best: tuple[int, dict[str, Any]] | None = None
    topics = "robot topics" if state == "robot" else "--state fleet"
    for n in fleets:
        for attempt in (1, 2):  # a failure is tried once more: other processes share the cores
            trial = _fleet_trial(n, seconds, state)
            verdict = "in real time" if trial["ok"] else f"NOT in real time ({trial['why']})"
            report(f"zenoh: fleet of {n} at T = 20 ms, {topics}, {verdict} (try {attempt}): overruns "
                   f"{trial.get('overruns', math.nan):g} of {trial['ticks']:g} ticks, pace "
                   f"{trial.get('pace', math.nan):.4f}, received {100 * trial.get('received', math.nan):.1f} %, "
                   f"late p99", trial.get("late_p99", math.nan) * 1e3, "ms")
            if trial["ok"]:
                break
        if not trial["ok"]:
            break
        best = (n, trial)
    report(f"zenoh: largest fleet served in real time at T = 20 ms, {topics} (of the sizes tried)",
           float(best[0]) if best else 0.0, "robots")


def run(report: Report, seconds: float = 3.0, fleets: Sequence[int] = FLEETS) -> None:
    """Measure and report: startup, latency, jitter, then the largest real-time fleet.

    The machine's load (other processes share its cores) is reported first: these figures
    are wall-clock timings and move with it.
    """
    report("zenoh: load average over the last minute before these runs", os.getloadavg()[0], "")
    _latency_and_jitter(report, seconds)
    _secure_against_open(report, seconds)
    _ros_cost(report, seconds)
    _largest_fleet(report, seconds, fleets)
    _largest_fleet(report, seconds, fleets, state="fleet")
