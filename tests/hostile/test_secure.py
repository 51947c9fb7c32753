"""The secure profile against a real twin: each attack of the open profile, replayed, fails.

One twin server (robot0 and robot1) runs with ``--secure``: TLS only, mutual
authentication, Zenoh's access control by certificate common name. The attackers are real
Zenoh sessions with real certificates of the same CA (an observer, an operator, the bridge of
the other robot), or with none, or with one of another CA. The board's traffic is tried against
servers of their own in hardware mode.

Proving that a message reached no one needs an event to wait for: a *spy* with the server's
role (which may receive everything) links to the twin, and after the attack the attacker
sends something it may send, which the spy receives (a query on an info key the spy serves).
Messages on one Zenoh link arrive in order, so once the spy has that query, anything the twin
had let through from the attacker before it would already have reached the spy.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from tests.serving import running_server, wait_for
from twin import protocol
from twin.hardware.bridge import Bridge, BridgeConfig, BridgeError
from twin.infra import Declarations, UnreachableError, load_identity, open_session, query, security, tokens
from twin.service import TwinClient, TwinClientError
from twin.service.config import ServerConfig
from twin.service.hardware_mode import HardwareConfig

pytestmark = pytest.mark.timeout(120)

FORGED = b'{"forged": true}'
PROBE = "omnitwin/spyprobe/info"
"""An info key no twin serves: the spy answers it, so a query on it marks the attacker's link."""


@pytest.fixture(scope="module")
def certs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("certs")
    security.init(folder, robots=["robot0", "robot1"])
    return folder


@pytest.fixture(scope="module")
def twin(certs):
    with running_server(ServerConfig(scenario="table3", robot_ids=("robot0", "robot1"), secure=certs)) as server:
        yield server


@pytest.fixture(scope="module")
def endpoint(twin):
    return twin.config.listen[0]


def session(certs, endpoint, role, mode="client"):
    return open_session(connect=[endpoint], mode=mode, identity=load_identity(certs, role), wait=10)


class Spy:
    """A server-role session that records every message on ``omnitwin/**`` it may see, and
    answers :data:`PROBE` so an attacker can mark its own link."""

    def __init__(self, certs, endpoint) -> None:
        self.session = session(certs, endpoint, "server", mode="peer")
        self.got: list[tuple[str, bytes]] = []
        self.probes = 0
        self._lock = threading.Lock()
        d = self._declared = Declarations(self.session)
        d.subscriber("omnitwin/**", self._record)
        d.queryable(PROBE, self._probe)
        self.tokens = lambda: tokens(self.session, "omnitwin/**", timeout=2.0)

    def _record(self, sample) -> None:
        with self._lock:
            self.got.append((str(sample.key_expr), sample.payload.to_bytes()))

    def _probe(self, q) -> None:
        with self._lock:
            self.probes += 1
        q.reply(PROBE, b'{"probe": true}')

    def forged(self) -> list[str]:
        with self._lock:
            return [key for key, payload in self.got if payload == FORGED]

    def mark(self, attacker, key: str | None = None) -> None:
        """Wait until something ``attacker`` may send (after its attack, on the same link) reached
        the spy: a query on :data:`PROBE`, or a put on ``key`` (for a role that may not query it)."""
        if key is not None:
            marker = f'{{"marker": {id(attacker)}}}'.encode()
            attacker.put(key, marker)
            wait_for(lambda: any(p == marker for _, p in list(self.got)), what=f"the attacker's marker on {key}")
            return
        before = self.probes
        assert [a.ok for a in query(attacker, PROBE, timeout=5)] == [True], "the probe went unanswered"
        wait_for(lambda: self.probes > before, what="the attacker's probe at the spy")

    def close(self) -> None:
        self._declared.close()
        self.session.close()


@pytest.fixture
def spy(certs, endpoint, twin):
    s = Spy(certs, endpoint)
    wait_for(lambda: any(key == protocol.state_key("robot0") for key, _ in list(s.got)), what="a state at the spy")
    try:
        yield s
    finally:
        s.close()


def _cmd(z, robot: str, verb: str, payload: dict | None = None) -> list[dict]:
    """The replies to a command sent on ``omnitwin/<robot>/cmd/<verb>`` (``robot`` may be ``*``)."""
    body = json.dumps(payload or {}).encode()
    return [json.loads(a.payload) for a in query(z, f"{protocol.PREFIX}/{robot}/cmd/{verb}", body, timeout=3) if a.ok]


# -- who may connect ------------------------------------------------------------------------


def test_no_certificate_or_another_cas_cannot_connect(certs, endpoint, tmp_path):
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("transport/link/tls", json.dumps({"root_ca_certificate": str(certs / "ca.pem")}))
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        zenoh.open(conf)  # TLS, the right CA, but no client certificate: the handshake is refused
    other = tmp_path / "other"
    security.init(other, robots=["robot0"])
    with pytest.raises(UnreachableError, match=r"that takes .*operator\.pem"):
        open_session(connect=[endpoint], mode="client", identity=load_identity(other, "operator"), wait=2)
    with pytest.raises(TwinClientError, match=r"operator\.pem"):
        TwinClient(connect=endpoint, secure=other, role="operator", timeout=2)


def test_a_plain_tcp_client_finds_nothing(endpoint):
    plain = endpoint.replace("tls/", "tcp/")
    with pytest.raises(TwinClientError, match="nothing answers"):
        TwinClient(connect=plain, timeout=2)


# -- observers and operators ----------------------------------------------------------------


def test_an_observer_sees_states_and_info_and_cannot_drive(certs, endpoint, twin):
    with TwinClient(connect=endpoint, secure=certs, role="observer", timeout=3) as observer:
        stream = observer.subscribe()
        first = stream.get(timeout=10)
        assert first.robot == "robot0" and first.running
        assert observer.info()["robot"] == "robot0"
        with pytest.raises(TwinClientError):
            observer.pause()  # the query is dropped at the twin: no reply at all
        assert _cmd(observer.session, "*", "pause") == []  # the wildcard that paused every server
        later = wait_for(lambda: [s for s in stream.drain() if s.k > first.k + 10], what="ten more ticks")[-1]
        assert later.running and twin.running


def test_an_operator_pauses_and_resumes(certs, endpoint, twin):
    with TwinClient(connect=endpoint, secure=certs, role="operator", timeout=5) as operator:
        stream = operator.subscribe()
        assert operator.pause()["ok"]
        wait_for(lambda: [s for s in stream.drain() if not s.running], what="a paused state")
        assert operator.resume()["ok"]
        wait_for(lambda: [s for s in stream.drain() if s.running], what="a running state")


def test_what_an_observer_publishes_reaches_no_one(certs, endpoint, spy):
    with session(certs, endpoint, "observer") as observer:
        for key in (protocol.state_key("robot0"), protocol.dac_key("robot0"), protocol.counts_key("robot0"),
                    protocol.torque_key("robot0"), protocol.fleet_state_key("twin")):
            observer.put(key, FORGED)
        ghost = observer.liveliness().declare_token(protocol.alive_key("ghost"))
        spy.mark(observer)
        assert spy.forged() == []
        assert protocol.alive_key("ghost") not in spy.tokens()
        assert protocol.alive_key("robot0") in spy.tokens()
        ghost.undeclare()


def test_no_one_but_the_server_answers_info_or_commands(certs, endpoint, twin):
    with session(certs, endpoint, "observer") as observer, TwinClient(connect=endpoint, secure=certs,
                                                                       timeout=5) as operator:
        d = Declarations(observer)
        d.queryable(protocol.info_key("robot0"), lambda q: q.reply(q.key_expr, b'{"schema": 1, "robot": "fake"}'))
        d.queryable(protocol.cmd_key("robot0", "pause"), lambda q: q.reply(q.key_expr, b'{"ok": false}'))
        assert [a.ok for a in query(observer, protocol.info_key("robot1"), timeout=5)] == [True]  # its link is up
        for _ in range(5):
            answers = [json.loads(a.payload) for a in query(operator.session, protocol.info_key("robot0"), timeout=3)]
            assert [a["robot"] for a in answers] == ["robot0"]
        replies = _cmd(operator.session, "robot0", "pause")
        assert [r["ok"] for r in replies] == [True], replies  # one reply, the twin's: it paused
        assert operator.info()["clock"] == "paused"
        assert operator.resume()["ok"]
        d.close()


# -- the board: bridges ---------------------------------------------------------------------


def test_a_bridge_touches_its_own_robot_only(certs, endpoint, spy):
    with session(certs, endpoint, "bridge-robot1") as other, session(certs, endpoint, "bridge-robot0") as own, \
            session(certs, endpoint, "operator") as operator:
        for key in (protocol.torque_key("robot0"), protocol.counts_key("robot0"), protocol.dac_key("robot0"),
                    protocol.state_key("robot0")):
            other.put(key, FORGED)
            operator.put(key, FORGED)
        own.put(protocol.counts_key("robot1"), FORGED)
        own.put(protocol.counts_key("robot0"), FORGED)  # allowed: the positive control
        wait_for(lambda: protocol.counts_key("robot0") in spy.forged(), what="bridge-robot0's own counts at the spy")
        spy.mark(other, protocol.counts_key("robot1"))  # what bridge-robot1 may put
        spy.mark(operator)
        assert spy.forged() == [protocol.counts_key("robot0")]
        bad = other.liveliness().declare_token(protocol.bridge_alive_key("robot0"))
        spy.mark(other, protocol.counts_key("robot1"))  # after the token, on the same link
        assert protocol.bridge_alive_key("robot0") not in spy.tokens()
        bad.undeclare()


def test_the_bridge_of_robot0_drives_robot0_in_hardware_mode(certs, tmp_path):
    with running_server(ServerConfig(scenario="table3", robot_ids=("robot0", "robot1"), mode="hardware",
                                     secure=certs)) as server:
        ep = server.config.listen[0]
        bridge = Bridge(BridgeConfig(robot="robot0", connect=(ep,), secure=load_identity(certs, "bridge-robot0")),
                        log=lambda text: None).start()
        try:
            wait_for(lambda: server.info("robot0")["hardware"]["bridge_ready"], timeout=30, what="robot0's bridge")
            with TwinClient(connect=ep, secure=certs, role="observer") as observer:
                stream = observer.subscribe()
                moving = wait_for(lambda: [s for s in stream.drain() if s.bridge == "ok" and s.t > 1.0],
                                  timeout=30, what="robot0 driven through its bridge")[-1]
                assert max(abs(u) for u in moving.u) > 0
            assert not server.info("robot1")["hardware"]["bridge_ready"]
        finally:
            bridge.stop()
        impostor = Bridge(BridgeConfig(robot="robot1", connect=(ep,), info_timeout=2.0,
                                       secure=load_identity(certs, "bridge-robot0")), log=lambda text: None)
        with pytest.raises(BridgeError, match="no server answers"):
            impostor.start()  # bridge-robot0 may not even read robot1's info


# -- any Zenoh program, and a router between ------------------------------------------------


def _printed_config(capsys, *argv: str):
    """The Zenoh config ``omnitwin secure config`` prints, loaded by Zenoh itself."""
    import zenoh

    from twin.cli import main

    assert main(["secure", "config", *argv]) == 0
    return zenoh.Config.from_json5(capsys.readouterr().out)


def test_a_router_between_carries_the_same_rules(certs, capsys):
    """The deployment of docs/deploy.md: a Zenoh router (here Zenoh's own router mode, with the
    config ``omnitwin secure config --role router`` prints), the twin linked to it as the
    server, and programs that join through the router with the configs printed for their roles."""
    import zenoh

    from tests.serving import free_port

    router_ep = f"tls/127.0.0.1:{free_port()}"
    router = zenoh.open(_printed_config(capsys, str(certs), "--role", "router", "--listen", router_ep))
    try:
        with running_server(ServerConfig(scenario="table3", secure=certs, connect=[router_ep])) as server:
            observer = zenoh.open(_printed_config(capsys, str(certs), "--role", "observer", "--connect", router_ep))
            operator = zenoh.open(_printed_config(capsys, str(certs), "--role", "operator", "--connect", router_ep))
            try:
                states = []
                sub = observer.declare_subscriber(protocol.state_key("robot0"), lambda s: states.append(s))
                wait_for(lambda: len(states) >= 5, what="states through the router")
                wait_for(lambda: protocol.alive_key("robot0") in tokens(operator, protocol.ALIVE_ALL, timeout=1.0),
                         what="the twin's token through the router")
                assert _cmd(observer, "robot0", "pause") == []
                assert [r["ok"] for r in _cmd(operator, "robot0", "pause")] == [True]
                assert server.info("robot0")["clock"] == "paused"
                assert [r["ok"] for r in _cmd(operator, "robot0", "resume")] == [True]
                sub.undeclare()
            finally:
                observer.close()
                operator.close()
    finally:
        router.close()


# -- the examples and the CLI, over the secure profile --------------------------------------

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _example(script: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(EXAMPLES / script), *args], capture_output=True, text=True, timeout=60)


def test_the_zenoh_examples_join_with_a_role(certs, endpoint):
    plain = _example("subscribe_errors.py", "--connect", endpoint, "--secure", str(certs), "--count", "10")
    assert plain.returncode == 0, plain.stderr
    assert len(plain.stdout.splitlines()) == 10 and "robot" in plain.stdout
    fleet = _example("fleet_monitor.py", "--connect", endpoint, "--secure", str(certs), "--count", "1")
    assert fleet.returncode == 1 and "is it serving with --state fleet" in fleet.stdout  # it joined and listened
    listed = subprocess.run([sys.executable, "-m", "twin", "ls", "--connect", endpoint, "--secure", str(certs)],
                            capture_output=True, text=True, timeout=60)
    assert listed.returncode == 0 and "robot0" in listed.stdout and "robot1" in listed.stdout, listed.stderr
    healthy = subprocess.run([sys.executable, "-m", "twin", "health", "--connect", endpoint, "--secure", str(certs)],
                             capture_output=True, text=True, timeout=60)
    assert healthy.returncode == 0, healthy.stdout + healthy.stderr


@pytest.mark.timeout(150)
def test_an_external_controller_drives_through_its_bridge_with_their_roles(certs):
    config = ServerConfig(scenario="table3", mode="hardware", lockstep=True, rate=0.0, paused=True, secure=certs,
                          hardware=HardwareConfig(external_controller=True))
    with running_server(config) as server:
        ep = server.config.listen[0]
        bridge = subprocess.Popen([sys.executable, "-m", "twin", "bridge", "--robot", "robot0", "--connect", ep,
                                   "--secure", str(certs)], stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
        try:
            wait_for(lambda: server.info("robot0")["hardware"]["bridge_ready"], timeout=60, what="the bridge")
            run = _example("external_controller.py", "--connect", ep, "--secure", str(certs), "--duration", "4",
                           "--resume")
            assert run.returncode == 0, run.stderr
            assert "drove 200 periods" in run.stdout
            assert server.latest().k >= 200
        finally:
            bridge.terminate()
            bridge.wait(15)


def test_an_observer_is_told_its_role_may_not_send_commands(certs):
    """The error an observer's refused command gets names the role, not a missing server."""
    with running_server(ServerConfig(scenario="table3", secure=certs)) as server:
        with TwinClient(server.config.listen[0], secure=certs, role="observer", timeout=3) as observer:
            with pytest.raises(TwinClientError, match="may not let role 'observer' send this"):
                observer.pause()
            assert observer.info()["robot"] == "robot0"
