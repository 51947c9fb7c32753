"""The Zenoh examples run against a real server and do what they say."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests.serving import running_server
from twin.service.client import TwinClient

pytestmark = pytest.mark.timeout(60)

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _run(script: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(EXAMPLES / script), *args], capture_output=True, text=True, timeout=45)


def test_subscribe_errors_prints_live_errors_of_every_robot():
    with running_server(scenario="table3", robots=2, rate=5.0) as server:
        proc = _run("subscribe_errors.py", "--connect", server.config.listen[0], "--count", "20")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert len(lines) == 20
    pattern = re.compile(r"\s*(robot[01]) t = +([\d.]+) s\s+e_x = ([-+]\d\.\d+e[-+]\d+) m")
    robots = {pattern.match(line).group(1) for line in lines}
    assert robots == {"robot0", "robot1"}


def test_tune_gains_tries_candidates_and_keeps_the_best():
    with running_server(scenario="table3", rate=0.0) as server:
        proc = _run("tune_gains.py", "--connect", server.config.listen[0], "--seconds", "3")
        assert proc.returncode == 0, proc.stderr + proc.stdout
        rms = [float(m) for m in re.findall(r"RMS position error ([\d.e+-]+) m", proc.stdout)]
        assert len(rms) == 4 and rms == sorted(rms, reverse=True)  # stiffer gains track this circle better
        with TwinClient(connect=server.config.listen[0]) as client:
            info = client.info()
            assert info["gains"] == {"kp": [36.0] * 3, "kv": [12.0] * 3}
            assert info["clock"] == "running"


def test_tune_gains_reports_a_missing_twin_clearly():
    proc = _run("tune_gains.py", "--connect", "tcp/127.0.0.1:9", "--timeout", "1")
    assert proc.returncode == 1 and "no twin serves robot 'robot0'" in proc.stdout


def test_fleet_monitor_reads_the_fleet_topic():
    with running_server(scenario="table3", robots=50, spacing=3.0, rate=5.0, state_topics="fleet") as server:
        proc = _run("fleet_monitor.py", "--connect", server.config.listen[0], "--count", "30", "--every", "10")
    assert proc.returncode == 0, proc.stderr + proc.stdout
    lines = proc.stdout.splitlines()
    assert len(lines) == 3 and all("50 robots" in line for line in lines)
    worst = [float(m) for m in re.findall(r"worst ([\d.e+-]+) m", proc.stdout)]
    assert all(w >= 0 for w in worst) and max(worst) > 0  # a robot tracking a path has an error


def test_fleet_monitor_says_when_no_fleet_is_published():
    with running_server(scenario="table3", rate=5.0) as server:  # robot topics only
        proc = _run("fleet_monitor.py", "--connect", server.config.listen[0], "--count", "1")
    assert proc.returncode == 1 and "is it serving with --state fleet" in proc.stdout
