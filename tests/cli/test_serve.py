"""``omnitwin serve`` as a subprocess: startup, Zenoh clients, signals, errors."""

from __future__ import annotations

import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.serving import endpoint, free_port
from tests.waiting import wait_for, wait_until_seen
from twin.service.client import TwinClient

pytestmark = pytest.mark.timeout(60)


class Served:
    """An ``omnitwin serve`` process with its output read line by line."""

    def __init__(self, *args: str, port: int | None = None) -> None:
        self.port = port
        cmd = [sys.executable, "-m", "twin", "serve", "--no-viewer", *args]
        if port is not None:
            cmd += ["--listen", endpoint(port)]
        self.started = time.monotonic()
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        self.lines: queue.Queue[str] = queue.Queue()
        self.stderr: list[str] = []
        threading.Thread(target=self._read, args=(self.proc.stdout, self.lines.put), daemon=True).start()
        threading.Thread(target=self._read, args=(self.proc.stderr, self.stderr.append), daemon=True).start()

    @staticmethod
    def _read(stream, sink) -> None:
        for line in stream:
            sink(line.rstrip("\n"))

    def wait_for_line(self, text: str, timeout: float = 10.0) -> float:
        """Seconds from the spawn until a stdout line containing ``text``."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.05)
            except queue.Empty:
                if self.proc.poll() is not None and self.lines.empty():
                    break
                continue
            if text in line:
                return time.monotonic() - self.started
        raise AssertionError(f"no {text!r} line; exit {self.proc.poll()}, stderr: {self.stderr}")

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 10.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            return self.proc.wait(timeout)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()


def serve(*args: str, attempts: int = 5) -> Served:
    """A running server on a free port (retried when the port was taken meanwhile)."""
    for _ in range(attempts):
        served = Served(*args, port=free_port())
        try:
            served.wait_for_line("listening on")
            return served
        except AssertionError:
            served.stop()
            if not any("address already in use" in line for line in served.stderr):
                raise
    raise AssertionError("no free port found")


def test_serve_starts_answers_clients_and_stops_on_sigterm():
    served = serve("--rate", "0", "--paused", "--scenario", "table2")
    try:
        ready = time.monotonic() - served.started
        with TwinClient(connect=endpoint(served.port)) as client:
            state = client.subscribe().get(timeout=30)
            first_state = time.monotonic() - served.started
            assert state.k == 0 and not state.running
            assert client.step(10)["k"] == 10
            assert client.info()["scenario"] == "table2"
        # The start-up time is measured by `omnitwin bench` (0.5-0.8 s on a quiet machine); on shared
        # cores a test only checks that serve starts at all (serve() waits for its line) and says how long.
        print(f"omnitwin serve: listening after {ready:.2f} s, first state at a client after {first_state:.2f} s")
    finally:
        code = served.stop(signal.SIGTERM)
    assert code == 0
    assert any("stopped in" in line for line in served.stderr)


def test_sigint_stops_a_running_fleet_cleanly():
    served = serve("--robots", "3", "--rate", "1")
    with TwinClient(connect=endpoint(served.port), robot="robot2") as client:
        assert client.robots() == ["robot0", "robot1", "robot2"]
        stream = client.subscribe()
        first = stream.get(timeout=30)
        later = wait_until_seen(lambda: stream.get(timeout=30), lambda s: s.k > first.k + 10,
                                what="ten more periods")
        assert later.running
    t0 = time.monotonic()
    assert served.stop(signal.SIGINT) == 0
    assert time.monotonic() - t0 < 5.0


def test_a_port_already_in_use_gets_a_clear_error_and_the_first_server_keeps_serving():
    first = serve("--rate", "0", "--paused")
    try:
        second = Served("--rate", "0", port=first.port)
        assert second.proc.wait(15) == 2
        assert any("address already in use" in line for line in second.stderr), second.stderr
        with TwinClient(connect=endpoint(first.port)) as client:
            assert client.info()["robot"] == "robot0"
    finally:
        assert first.stop() == 0


def test_duration_stops_the_server_by_itself():
    served = Served("--rate", "0", "--duration", "2", "--scenario", "table2", port=free_port())
    assert served.proc.wait(20) == 0, served.stderr
    assert any("at t = 2.00 s" in line for line in served.stderr)


def test_a_zenoh_config_file_sets_the_endpoints(tmp_path: Path):
    port = free_port()
    conf = tmp_path / "zenoh.json5"
    conf.write_text(
        f'{{ mode: "peer", listen: {{ endpoints: ["{endpoint(port)}"] }},\n'
        '  scouting: { multicast: { enabled: false }, gossip: { enabled: false } } }'
    )
    served = Served("--zenoh-config", str(conf), "--rate", "0", "--paused")
    try:
        served.wait_for_line("listening on")
        with TwinClient(connect=endpoint(port)) as client:
            assert client.pause()["ok"]
    finally:
        assert served.stop() == 0


def test_deadman_reaches_the_server_config():
    from twin.cli import build_parser
    from twin.cli.serve import _config

    args = build_parser().parse_args(["serve", "--no-viewer", "--deadman", "1.5"])
    assert _config(args).deadman == 1.5
    assert _config(build_parser().parse_args(["serve", "--no-viewer"])).deadman == 0.5


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--robots", "0"], "--robots: must be at least 1"),
        (["--scenario", "loop"], "unknown scenario 'loop'"),
        (["--rate", "-2"], "--rate: must be at least 0"),
        (["--kp", "1", "-1", "1"], "--kp: must be more than 0, got -1"),
        (["--zenoh-config", "/nonexistent/zenoh.json5"], "--zenoh-config: no such file"),
        (["--listen", "tcp/127.0.0.1:notaport"], "invalid Zenoh endpoint"),
        (["--deadman", "0"], "--deadman: must be at least 0.02, got 0"),
        (["--deadman", "61"], "--deadman: must be at most 60, got 61"),
    ],
)
def test_bad_arguments_get_a_one_line_error(args, message):
    proc = subprocess.run([sys.executable, "-m", "twin", "serve", "--no-viewer", *args], capture_output=True,
                          text=True, timeout=30)
    assert proc.returncode == 2
    assert message in proc.stderr and "Traceback" not in proc.stderr


def test_serve_says_which_bridge_to_start_and_that_its_peer_does_not_answer():
    """The hints a new user needs: hardware mode names the bridge command to start, and a
    ``--connect`` that nothing answers is warned about while serve goes on (Zenoh keeps trying)."""
    nobody = endpoint(free_port())  # a loopback port that nothing listens on
    served = serve("--mode", "hardware", "--robots", "2", "--rate", "0", "--paused", "--connect", nobody)
    try:
        served.wait_for_line("hardware mode: a robot's wheels are braked until its bridge is up; start "
                             "`omnitwin bridge --robot ID (one per robot: robot0, robot1)` --connect tcp/127.0.0.1:")
        wait_for(lambda: any(f"nothing answers at {nobody} yet" in line for line in served.stderr),
                 timeout=10, what="the warning about the --connect that nothing answers")
        with TwinClient(connect=endpoint(served.port), robot="robot1") as client:
            assert client.info()["mode"] == "hardware"
    finally:
        assert served.stop() == 0


def test_health_and_ls_keep_their_timeout_against_a_frozen_server():
    """A server that stopped answering (SIGSTOP: its port still takes connections, nothing comes
    back) costs ``--timeout`` and the program's start, not the 10.7 s it once took for 2 s."""
    served = serve("--rate", "0", "--paused")
    served.proc.send_signal(signal.SIGSTOP)
    try:
        for command, code in (("health", 1), ("ls", 2)):
            started = time.monotonic()
            done = subprocess.run([sys.executable, "-m", "twin", command, "--timeout", "2", "--connect",
                                   endpoint(served.port)], capture_output=True, text=True, timeout=60)
            took = time.monotonic() - started
            assert done.returncode == code, (done.stdout, done.stderr)
            assert f"nothing answers at {endpoint(served.port)}" in done.stdout + done.stderr
            assert took < 8.0, f"{command} --timeout 2 took {took:.1f} s"
    finally:
        served.proc.send_signal(signal.SIGCONT)
        assert served.stop() == 0
