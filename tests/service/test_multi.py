"""Several servers on one Zenoh network: two ``omnitwin serve`` processes with disjoint robot
ids linked through a router (one in hardware mode with a real ``omnitwin bridge``), one
client that sees both fleets, ``omnitwin ls`` listing them and the bridge, and a killed
server's robots gone from the listing within seconds.

The router is a Zenoh session in router mode in the test process (this machine has no zenohd
binary; it runs the same Zenoh library as the eclipse/zenoh image of docker/compose.yaml),
listening on a free loopback port with scouting off, as every session here.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections.abc import Iterator

import pytest
import zenoh

from tests.serving import endpoint, free_port, start_process
from tests.waiting import wait_for
from twin.infra import open_session
from twin.service.client import TwinClient

pytestmark = pytest.mark.timeout(240)

FLEET_A = ["a0", "a1"]
FLEET_B = ["b0", "b1", "b2"]


def router_config(endpoint: str) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("listen/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    return conf


@pytest.fixture
def router() -> Iterator[str]:
    """A Zenoh router on a free loopback port; yields its endpoint."""
    for _ in range(5):
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        try:
            session = zenoh.open(router_config(endpoint))
        except zenoh.ZError as exc:
            if "in use" in str(exc):
                continue
            raise
        with session:
            yield endpoint
        return
    raise AssertionError("no free port for the router")


def serve(ids: list[str], router: str | None, *extra: str) -> tuple[subprocess.Popen, str]:
    """``omnitwin serve`` for ``ids`` listening on a free loopback port (linked to the router,
    if any); returns the process and its endpoint."""
    link = ["--connect", router] if router else []
    proc, port = start_process(lambda port: ["serve", "--no-viewer", "--listen", endpoint(port), *link,
                                             "--robot-ids", ",".join(ids), *extra])
    return proc, endpoint(port)


def ls(*connect: str) -> dict:
    out = subprocess.run([sys.executable, "-m", "twin", "ls", "--json", "--timeout", "2",
                          *(a for c in connect for a in ("--connect", c))],
                         capture_output=True, text=True, timeout=30)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def ls_until(condition, *connect: str, timeout: float = 60.0, what: str = "a listing") -> dict:
    """Run ``omnitwin ls`` until its listing meets ``condition``; that listing."""
    def attempt():
        listing = ls(*connect)
        return listing if condition(listing) else None

    return wait_for(attempt, timeout, interval=0.0, what=what)  # each attempt takes seconds


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


def test_two_servers_one_client_and_ls(router: str) -> None:
    a, where_a = serve(FLEET_A, router, "--mode", "hardware")
    b, _ = serve(FLEET_B, router)
    # a0's hardware bridge, linked as in docker/compose.yaml: to the router and to its server
    bridge = subprocess.Popen([sys.executable, "-m", "twin", "bridge", "--robot", "a0", "--connect", router,
                               "--connect", where_a], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        seen: dict[str, int] = {}
        with open_session(connect=router, mode="client") as client:
            sub = client.declare_subscriber(
                "omnitwin/*/state", lambda s: seen.__setitem__(str(s.key_expr).split("/")[1], seen.get(
                    str(s.key_expr).split("/")[1], 0) + 1))
            wait_for(lambda: set(seen) == {*FLEET_A, *FLEET_B}, 60, what="states of both fleets")
            # commands reach either server through the router
            for rid in ("a1", "b2"):
                replies = [json.loads(r.ok.payload.to_bytes()) for r in client.get(f"omnitwin/{rid}/info", timeout=30)
                           if r.ok is not None]
                assert [r["robot"] for r in replies] == [rid]
            fleets = {tuple(json.loads(r.ok.payload.to_bytes())["fleet"])
                      for r in client.get("omnitwin/*/info", timeout=30) if r.ok is not None}
            assert fleets == {tuple(FLEET_A), tuple(FLEET_B)}
            sub.undeclare()
        # the client library reaches a robot of either server through the router alone
        for rid in ("a1", "b2"):
            with TwinClient(connect=router, robot=rid, timeout=30) as twin:
                assert twin.info()["robot"] == rid
        # the bridge's liveliness token is listed beside its robot, and its health check passes
        listing = ls_until(lambda v: len(v["robots"]) == 5 and v["bridges"], router,
                           what="ls listing five robots and a bridge")
        health = subprocess.run([sys.executable, "-m", "twin", "health", "--connect", router, "--bridge", "a0"],
                                capture_output=True, text=True, timeout=30)
        assert health.returncode == 0 and "bridge of a0 is live" in health.stdout
        assert [r["robot"] for r in listing["robots"]] == sorted([*FLEET_A, *FLEET_B])
        servers = {r["robot"]: r["server"] for r in listing["robots"]}
        assert servers["a0"] == servers["a1"] != servers["b0"] == servers["b1"] == servers["b2"]
        assert listing["bridges"] == ["a0"]
        assert {r["robot"]: r["bridge"] for r in listing["robots"]}["a0"] is True

        # a server dies: its robots leave the listing within seconds
        b.send_signal(signal.SIGKILL)
        b.wait(10)
        killed = time.monotonic()
        after = ls_until(lambda v: [r["robot"] for r in v["robots"]] == FLEET_A, router,
                         what="ls without the killed server's robots")
        gone_after = time.monotonic() - killed
        print(f"robots of the killed server gone from omnitwin ls after {gone_after:.2f} s")
        assert gone_after < 10
        assert [r["clock"] for r in after["robots"]] == ["running", "running"]
    finally:
        stop(bridge)
        stop(a)
        stop(b)


def test_ls_without_a_router_links_to_each_server() -> None:
    """No router: ``omnitwin ls`` given both servers' endpoints links to each (a peer session)
    and lists both fleets once."""
    a, where_a = serve(FLEET_A, None)
    b, where_b = serve(FLEET_B, None)
    try:
        listing = ls_until(lambda v: len(v["robots"]) == 5, where_a, where_b, what="ls listing both fleets")
        assert [r["robot"] for r in listing["robots"]] == sorted([*FLEET_A, *FLEET_B])
        only_a = ls(where_a)
        assert [r["robot"] for r in only_a["robots"]] == FLEET_A, "one server's endpoint: that server's robots"
    finally:
        stop(a)
        stop(b)
