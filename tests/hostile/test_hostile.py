"""Hostile input: nothing on the wire may crash, wedge or silently corrupt the twin.

Each case here was once reproduced against the twin (a tiny rate that wedged the loop, a
refused reply for a command applied later, absurd values that drove the state to NaN, a
forged state that made the bridge ignore the real ones, oversized payloads, a flood of
commands); each now ends with a refusal, a fault with a reason, or a correct result, and the
server stays alive and answering. Real Zenoh sessions on loopback; events awaited, never
slept for.
"""

from __future__ import annotations

import concurrent.futures
import json
import math
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import zenoh

from tests.serving import running_server, start_process, wait_for
from twin import protocol, sim
from twin.hardware.board import BoardParams
from twin.hardware.bridge import BridgeCore
from twin.hardware.controller_link import BoardClient
from twin.hardware.plant_link import PlantLink
from twin.infra import open_session, query
from twin.model.limits import DRIVE_TORQUE_LIMIT, Envelope
from twin.model.params import RobotParams
from twin.service import TwinClient
from twin.service.discovery import check_health

pytestmark = pytest.mark.timeout(60)


def _client(server, robot="robot0", **kw) -> TwinClient:
    return TwinClient(connect=server.config.listen[0], robot=robot, **kw)


def _finite(info: dict) -> bool:
    return all(math.isfinite(v) for v in (*info["initial"]["q0"], *info["initial"]["xv0"]))


# -- the clock: any rate, and a reply that means what it says ---------------------------------


def test_a_tiny_rate_is_refused_and_a_slow_one_still_answers_at_once():
    with running_server(scenario="table3", rate=1.0) as server, _client(server) as client:
        for factor in (1e-300, 1e-6, 0.001):
            reply = client.request("rate", {"factor": factor})
            assert not reply["ok"] and "factor: must be 0 (as fast as possible) or between 0.01 and 1000" in reply[
                "error"]
        assert client.call("rate", {"factor": 0.01})["rate"] == 0.01  # a tick every 2 s of wall time
        started = time.monotonic()
        reply = client.call("gains", {"kp": 2.0})  # served at once, not at the next tick
        assert time.monotonic() - started < 1.0 and reply["gains"]["kp"] == [2.0, 2.0, 2.0]
        assert client.info()["gains"]["kp"] == [2.0, 2.0, 2.0]
        assert client.call("pause")["clock"] == "paused" and client.call("resume")["clock"] == "running"
        assert server.running


def test_a_command_the_loop_did_not_take_by_its_deadline_is_withdrawn_and_never_applied():
    """The loop is held (an observer that blocks it); the command's reply says withdrawn; when
    the loop goes on, the command is not applied."""
    held, release = threading.Event(), threading.Event()

    def hold(snapshot):
        if not release.is_set():
            held.set()
            release.wait(30)

    with running_server(scenario="table3", rate=1.0, command_timeout=0.5) as server, _client(server) as client:
        before = client.info()["gains"]
        server.add_observer(hold)
        assert held.wait(10)
        reply = client.request("gains", {"kp": 3.0})
        assert not reply["ok"] and "not applied" in reply["error"] and "withdrawn" in reply["error"]
        release.set()
        k = client.info()["k"]
        wait_for(lambda: client.info()["k"] > k + 5, what="the loop to go on")
        assert client.info()["gains"] == before  # never applied afterwards


# -- absurd values --------------------------------------------------------------------------------


@pytest.mark.parametrize(("verb", "payload", "field"), [
    ("gains", {"kp": 1e7, "kv": 1e-9}, "kp"),
    ("gains", {"kp": 1000, "kv": 1}, "unstable"),  # within bounds, but the sampled loop cannot take it
    ("trajectory", {"name": "circle", "radius": 1e6, "period": 0.1}, "radius"),
    ("trajectory", {"name": "circle", "radius": 50, "period": 0.1}, "desired speed"),
    ("params", {"plant": {"m": 1e-300}}, "plant.m"),
    ("reset", {"q0": [1e300, 0, 0, 0, 0]}, "q0[0]"),
    ("reset", {"xv0": [1e3, 0, 0]}, "xv0[0]"),
])
def test_absurd_values_are_refused_and_the_twin_stays_finite(verb, payload, field):
    with running_server(scenario="table3", rate=0.0) as server, _client(server) as client:
        before = client.info()
        reply = client.request(verb, payload)
        assert not reply["ok"] and field in reply["error"], reply
        after = wait_for(lambda: (i := client.info())["k"] > before["k"] + 10 and i, what="more ticks")
        assert after["gains"] == before["gains"] and after["plant"] == before["plant"] and _finite(after)
        state = server.latest()
        assert all(np.isfinite(getattr(state.sample, n)).all() for n in protocol.STATE_ARRAYS)


def test_the_cli_refuses_absurd_gains_in_one_line():
    proc = subprocess.run([sys.executable, "-m", "twin", "simulate", "table3", "--kp", "1e12"], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1 and "kp" in proc.stderr and "10000" in proc.stderr


# -- divergence is a fault ---------------------------------------------------------------------------


def test_a_robot_that_leaves_its_envelope_is_stopped_with_a_reason_and_a_reset_recovers_it():
    envelope = Envelope(speed=0.02)  # table3 runs at 0.05 m/s: it leaves this envelope within seconds
    with running_server(scenario="table3", rate=0.0, envelope=envelope) as server, _client(server) as client:
        info = wait_for(lambda: (i := client.info())["fault"] and i, what="a fault")
        assert "platform speed" in info["fault"] and "envelope" in info["fault"]
        snap = server.latest()
        assert snap.fault[0] and "platform speed" in snap.fault_reason[0]
        assert np.all(snap.sample.u[0] == 0.0)  # the drives are stopped
        frozen = snap.sample.q[0].copy()
        k = snap.k
        wait_for(lambda: server.latest().k > k + 20, what="more ticks")
        assert np.array_equal(server.latest().sample.q[0], frozen)  # held where it was
        with open_session(connect=server.config.listen, mode="client", wait=5) as session:
            healthy, why = check_health(session, timeout=5)
        assert not healthy and "robot0 is stopped" in why
        state = client.subscribe().get(timeout=10)
        assert state.fault and "platform speed" in state.fault_reason
        client.call("pause")  # so that it does not leave the envelope again at once
        client.call("reset")
        assert client.info()["fault"] == ""
        seq = server.latest().seq
        recovered = wait_for(lambda: (s := server.latest()).seq > seq and s, what="a tick after the reset")
        assert not recovered.fault[0] and recovered.fault_reason[0] == ""


def test_a_run_that_leaves_its_envelope_stops_there_with_the_reason():
    run = sim.run(sim.build("table3"), 10.0, envelope=Envelope(speed=0.02))
    assert run.fault.startswith("stopped at t = ") and "platform speed" in run.fault
    assert len(run.t) < 501 and np.isfinite(run.q).all()


def test_simulate_exits_non_zero_with_the_reason_when_the_run_diverges(monkeypatch, capsys):
    """The bounds on every input keep a valid command line inside the default envelope, so the
    run is given a tighter one (table3 soon moves faster than 0.02 m/s) to see the CLI's way out."""
    import functools

    from twin.cli import main

    monkeypatch.setattr(sim, "run", functools.partial(sim.run, envelope=Envelope(speed=0.02)))
    assert main(["simulate", "table3", "--duration", "10"]) == 1
    err = capsys.readouterr().err
    assert "omnitwin simulate: error: table3 stopped at t = " in err and "platform speed" in err


# -- forged and impossible messages wedge no consumer -----------------------------------------------


def _state(k: int, **change) -> protocol.State:
    fields = dict(schema=1, seq=k, k=k, t=k * 0.02, wall=1.7e9, period=0.02, running=True, clock="running",
                  mode="hardware", rate=1.0, overruns=0, late=0.0, dropped=0, robot="robot0", q=(0.0,) * 5,
                  xv=(0.0,) * 3, theta=(0.0,) * 4, w=(0.0,) * 4, u=(0.0,) * 4, xd=(0.0,) * 3, xvd=(0.0,) * 3,
                  xad=(0.0,) * 3, e=(0.0,) * 3)
    return protocol.State(**{**fields, **change})


def test_one_state_from_the_future_does_not_make_the_bridge_ignore_the_real_ones():
    core = BridgeCore(BoardParams(), RobotParams(), 0.02)
    assert all(core.on_state(_state(k)) is not None for k in range(1, 6))
    assert core.on_state(_state(10**15)) is None  # forged: ignored, counted
    assert core.ignored == 1
    assert [core.on_state(_state(k)).seq for k in range(6, 10)] == [6, 7, 8, 9]  # the real ones go on


def test_a_restarted_server_is_followed_after_a_few_states():
    core = BridgeCore(BoardParams(), RobotParams(), 0.02)
    for k in range(5000, 5010):
        core.on_state(_state(k))
    answered = [core.on_state(_state(k)) for k in range(0, 5)]  # the server started again from 0
    assert answered[:2] == [None, None] and all(a is not None for a in answered[2:])


def test_forged_torques_and_counts_never_hide_the_real_ones():
    with running_server(scenario="table3", zenoh=True, rate=0.0, paused=True) as server:
        link = PlantLink(server.session, "robot0")
        board = BoardClient(server.session, "robot0")
        with open_session(connect=server.config.listen, mode="client", wait=5) as other:
            torque = other.declare_publisher(protocol.torque_key("robot0"))
            counts = other.declare_publisher(protocol.counts_key("robot0"))
            real_t = protocol.TorqueMessage(7, "b00t", (0.1, 0.1, 0.1, 0.1), "ok", (1.0,) * 4)
            real_c = protocol.CountsMessage(7, 0.14, "b00t", 0, (1, 1, 1, 1), (0, 0), (1, 1, 1, 1), (0, 0), "ok",
                                            (1.0,) * 4, (False,) * 4)
            torque.put(real_t.to_json())
            counts.put(real_c.to_json())
            for forged in (10**15, 8, 9, 10**12):
                torque.put(protocol.TorqueMessage(forged, "x", (0.0,) * 4, "ok", (0.0,) * 4).to_json())
                counts.put(protocol.CountsMessage(forged, 0.0, "x", 0, (9,) * 4, (9, 9), (9,) * 4, (9, 9), "ok",
                                                  (0.0,) * 4, (False,) * 4).to_json())
            torque.put(b'{"schema": 1, "seq": 7, "boot": "x", "u": [1e5, 0, 0, 0], "status": "ok", '
                       b'"voltage": [0, 0, 0, 0]}')  # 1e5 N m: refused by its bounds
            link._alive = True  # no bridge token in this test: the link waits as if one were there
            got = link.wait(7, time.monotonic() + 10)
            assert got == real_t
            wait_for(lambda: link.ignored >= 2 and link.invalid >= 1, what="the forged ones counted")
            assert board.read(7, time.monotonic() + 10) == real_c
            torque.undeclare()
            counts.undeclare()
        link.close()
        board.close()


def test_a_client_ignores_a_state_from_the_future():
    with running_server(scenario="table3", rate=0.0) as server, _client(server) as client:
        stream = client.subscribe()
        first = stream.get(timeout=10)
        with open_session(connect=server.config.listen, mode="client", wait=5) as other:
            pub = other.declare_publisher(protocol.state_key("robot0"))
            pub.put(_state(10**15, mode="ideal", seq=10**15).to_json())
            wait_for(lambda: stream.bad_messages >= 1, what="the forged state counted")
            pub.undeclare()
        later = stream.get(timeout=10)
        assert later.seq < 10**12 and later.seq > first.seq


def test_torques_are_clamped_at_the_plant_whoever_sends_them():
    s = sim.build("table3")
    big, limited = s.state, None
    s.advance((1e5, -1e5, 50.0, 0.0))
    big = s.state
    s2 = sim.build("table3")
    s2.advance((DRIVE_TORQUE_LIMIT, -DRIVE_TORQUE_LIMIT, DRIVE_TORQUE_LIMIT, 0.0))
    limited = s2.state
    assert np.array_equal(big, limited)


# -- sizes and floods --------------------------------------------------------------------------------


def _rss(pid: int) -> int:
    with open(f"/proc/{pid}/status") as fh:
        return next(int(line.split()[1]) * 1024 for line in fh if line.startswith("VmRSS:"))


def test_oversized_payloads_are_refused_before_they_cost_memory():
    proc, port = start_process(lambda p: ["serve", "--no-viewer", "--rate", "0", "--listen", f"tcp/127.0.0.1:{p}"])
    try:
        with TwinClient(connect=f"tcp/127.0.0.1:{port}") as client:
            client.info()
            before = _rss(proc.pid)
            reply = client.request("gains", b'{"kp": "' + b"x" * 200_000 + b'"}')
            assert not reply["ok"] and "payload too large: 200010 bytes, the limit is 65536" in reply["error"]
            with concurrent.futures.ThreadPoolExecutor(4) as pool:  # 4 x 32 MB, 8 times the session's limit
                outcomes = list(pool.map(lambda _: query(client.session, protocol.cmd_key("robot0", "gains"),
                                                         b" " * (32 << 20), timeout=10), range(4)))
            for answers in outcomes:  # dropped by Zenoh before it is assembled (no answer), or refused by length
                assert all(a.error == "Timeout" or (a.ok and b"payload too large" in a.payload) for a in answers)
            assert client.call("gains", {"kp": 2.0})["ok"]  # and the server answers the next one
            grown = _rss(proc.pid) - before
            assert grown < 48 << 20, f"the server grew by {grown / 2**20:.0f} MB"
            huge = client.request("gains", b'{"kp": ' + b"9" * 60000 + b"}")
            assert not huge["ok"] and "kp: must be a finite number" in huge["error"]
    finally:
        proc.terminate()
        proc.wait(15)


def test_a_flood_of_commands_keeps_the_loop_on_its_period():
    """5000 gains queries sent without waiting, to ``omnitwin serve`` in a process of its own (as
    a hostile peer would): each one answered is applied or busy, and meanwhile the loop keeps
    stepping on its period: no tick lost from the state stream, none started more than five
    periods late (each state says how late its tick started, measured by the server)."""
    proc, port = start_process(lambda p: ["serve", "--no-viewer", "--listen", f"tcp/127.0.0.1:{p}"])
    try:
        with TwinClient(connect=f"tcp/127.0.0.1:{port}", timeout=10) as client:
            start = client.info()["k"]  # past its start-up (the first ticks compile and warm caches)
            wait_for(lambda: client.info()["k"] > start + 50, what="50 ticks served")
            states = client.subscribe()
            first = states.get(timeout=10)
            key = protocol.cmd_key("robot0", "gains")
            handlers = [client.session.get(key, payload=b'{"kp": 2}', timeout=20) for _ in range(5000)]
            replies = [protocol.decode_reply(r.ok.payload.to_bytes()) for h in handlers for r in h if r.ok is not None]
            last = client.info()["k"]
            seen = [first]
            while seen[-1].k < last:
                seen.append(states.get(timeout=10))
        assert replies and all(r["ok"] or r.get("busy") for r in replies)
        assert len(seen) > 25, "the loop stopped ticking"
        assert [s.seq for s in seen] == list(range(first.seq, first.seq + len(seen))), "states lost"
        late = max(s.late for s in seen)
        assert late < 5 * first.period, f"a tick started {late * 1e3:.0f} ms late under the flood"
    finally:
        proc.terminate()
        proc.wait(15)


def test_past_a_full_queue_a_command_is_refused_at_once_as_busy():
    held, release = threading.Event(), threading.Event()

    def hold(snapshot):
        if not release.is_set():
            held.set()
            release.wait(30)

    with running_server(scenario="table3", rate=1.0, command_queue=8) as server:
        server.add_observer(hold)
        assert held.wait(10)
        futures = [server.submit("robot0", "gains", {"kp": 2.0}) for _ in range(12)]
        busy = [f.result(1) for f in futures[8:]]  # answered at once, the loop still held
        assert all(not r["ok"] and r["busy"] and "busy" in r["error"] for r in busy)
        release.set()
        assert all(f.result(10)["ok"] for f in futures[:8])


def test_commands_while_paused_add_at_most_one_tick_a_period():
    with running_server(scenario="table3", rate=1.0, paused=True) as server, _client(server) as client:
        seqs = []
        server.add_observer(lambda snap: seqs.append(snap.seq))
        wait_for(lambda: len(seqs) > 2, what="paused ticks")
        started, first = time.monotonic(), seqs[-1]
        for _ in range(200):
            assert client.call("reset")["ok"]
        elapsed, ticks = time.monotonic() - started, seqs[-1] - first
        assert ticks <= elapsed / server.period * 2 + 3, f"{ticks} ticks in {elapsed:.2f} s"


def test_a_malformed_message_on_every_key_leaves_the_server_serving():
    with running_server(scenario="table3", rate=0.0, mode="hardware", lockstep=False) as server:
        with open_session(connect=server.config.listen, mode="client", wait=5) as other:
            for key in (protocol.state_key("robot0"), protocol.torque_key("robot0"), protocol.counts_key("robot0"),
                        protocol.dac_key("robot0"), protocol.fleet_state_key("twin")):
                for junk in (b"", b"{", b"[1, 2]", b'{"seq": 1e400}', json.dumps({"seq": 2**70}).encode(),
                             b"\x00" * 1000):
                    other.put(key, junk)
            answers = query(other, protocol.info_key("robot0"), timeout=10)
        assert answers and answers[0].ok and server.running
        assert isinstance(server.session, zenoh.Session)
