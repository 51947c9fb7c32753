"""``omnitwin router`` (the stand-in for zenohd) and ``OMNITWIN_LISTEN`` (the endpoint a
container's health check follows), as subprocesses on loopback."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import pytest

from tests.serving import endpoint, start_process
from twin.cli import CommandError
from twin.cli._common import env_listen, local_endpoint, loopback_endpoint

pytestmark = pytest.mark.timeout(120)


def omnitwin(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "twin", *args], capture_output=True, text=True, timeout=60,
                          env={**os.environ, **(env or {})})


def test_a_wildcard_endpoint_is_reached_on_loopback():
    assert local_endpoint("tcp/0.0.0.0:7447") == "tcp/127.0.0.1:7447"
    assert local_endpoint("tls/[::]:9000") == "tls/[::1]:9000"
    assert local_endpoint("tcp/10.0.0.1:7447") == "tcp/10.0.0.1:7447"
    assert local_endpoint("tcp/0.0.0.0.example:7447") == "tcp/0.0.0.0.example:7447"


def test_which_endpoints_are_this_machine_only():
    """What serve and router warn about when there is no secure profile: anything but loopback."""
    assert all(map(loopback_endpoint, ["tcp/127.0.0.1:7447", "tcp/[::1]:7447", "tls/localhost:7447",
                                       "tcp/127.0.0.2:7447"]))
    assert not any(map(loopback_endpoint, ["tcp/0.0.0.0:7447", "tcp/[::]:7447", "tls/router:7447",
                                           "tcp/10.0.0.1:7447"]))


def test_the_environment_names_endpoints_or_is_refused_by_name(monkeypatch):
    monkeypatch.delenv("OMNITWIN_LISTEN", raising=False)
    assert env_listen() is None
    monkeypatch.setenv("OMNITWIN_LISTEN", " tcp/0.0.0.0:7447, tls/127.0.0.1:7448 ")
    assert env_listen() == ["tcp/0.0.0.0:7447", "tls/127.0.0.1:7448"]
    monkeypatch.setenv("OMNITWIN_LISTEN", "0.0.0.0:7447")
    with pytest.raises(CommandError, match=r"^OMNITWIN_LISTEN: "):
        env_listen()
    done = omnitwin("health", env={"OMNITWIN_LISTEN": "0.0.0.0:7447"})
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "OMNITWIN_LISTEN" in done.stderr, done.stderr


def test_serve_listens_where_the_environment_says_and_health_follows():
    """No --listen: serve takes OMNITWIN_LISTEN, and health (no --connect) connects there; with
    the variable pointing elsewhere, the same health check fails."""
    proc, port = start_process(lambda port: ["serve", "--no-viewer"],
                               env=lambda port: {"OMNITWIN_LISTEN": f"tcp/0.0.0.0:{port}"})
    try:
        assert any(f"listening on tcp/0.0.0.0:{port};" in line for line in proc.lines), proc.lines
        done = omnitwin("health", "--timeout", "10", env={"OMNITWIN_LISTEN": f"tcp/0.0.0.0:{port}"})
        assert done.returncode == 0 and done.stdout.startswith("healthy: "), done.stdout + done.stderr
        elsewhere = omnitwin("health", "--timeout", "2", env={"OMNITWIN_LISTEN": f"tcp/0.0.0.0:{port + 1}"})
        assert elsewhere.returncode == 1 and elsewhere.stdout.startswith("unhealthy: ")
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(15) == 0


def test_serve_says_when_its_listen_option_leaves_the_environment_behind():
    proc, port = start_process(lambda port: ["serve", "--no-viewer", "--listen", endpoint(port)],
                               env=lambda port: {"OMNITWIN_LISTEN": "tcp/0.0.0.0:7447"})
    try:
        warning = [line for line in proc.lines if "OMNITWIN_LISTEN is tcp/0.0.0.0:7447" in line]
        assert warning and f"but the twin listens on {endpoint(port)}:" in warning[0], proc.lines
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(15) == 0


def test_the_router_links_a_server_and_a_client_and_stops_on_sigterm():
    router, port = start_process(lambda port: ["router", "--listen", endpoint(port), "--rest-http-port", "none"],
                                 ready="routing on")
    server = None
    try:
        server, _ = start_process(lambda own: ["serve", "--no-viewer", "--robot-ids", "via-router",
                                               "--listen", endpoint(own), "--connect", endpoint(port)])
        listing = omnitwin("ls", "--json", "--connect", endpoint(port), "--timeout", "10")
        assert listing.returncode == 0, listing.stderr
        assert [row["robot"] for row in json.loads(listing.stdout)["robots"]] == ["via-router"]
    finally:
        if server is not None:
            server.send_signal(signal.SIGTERM)
            assert server.wait(15) == 0
        router.send_signal(signal.SIGTERM)
        assert router.wait(15) == 0


def test_the_router_refuses_a_rest_port_it_cannot_open():
    done = omnitwin("router", "--rest-http-port", "8000")
    assert done.returncode == 2 and "--rest-http-port: invalid choice: '8000' (choose from" in done.stderr, done.stderr
