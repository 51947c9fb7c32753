"""The hardware-emulation bridge: its messages, its logic, and the server's hardware mode with a real
bridge process on real Zenoh (loopback)."""

from __future__ import annotations

import collections
import contextlib
import json
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import jsonschema
import msgspec
import numpy as np
import pytest

from tests.serving import free_port, running_server
from tests.waiting import wait_for
from twin import protocol, sim
from twin.cli import main
from twin.hardware import board as hw
from twin.hardware import prototype
from twin.hardware.bridge import Bridge, BridgeConfig, BridgeCore
from twin.hardware.controller_link import BoardClient, BoardController
from twin.hardware.plant_link import Supervisor
from twin.infra import open_session
from twin.model.params import RobotParams
from twin.protocol import CountsMessage, DacMessage, ProtocolError, TorqueMessage
from twin.service.client import TwinClient
from twin.service.config import ServerConfig
from twin.service.hardware_mode import HardwareConfig
from twin.service.snapshot import Snapshot

ROOT = Path(__file__).resolve().parents[2]
T = 0.02


# -- messages ------------------------------------------------------------------------------------


def _counts(**change) -> CountsMessage:
    base = CountsMessage(3, 0.06, "b00t", 0, (1, -2, 3, 4), (5, 6), (10, 20, 30, 40), (7, 8), "ok",
                         (0.5, -0.25, 0.0, 1.0), (False, False, True, False))
    return msgspec.structs.replace(base, **change)


@pytest.mark.parametrize("msg", [
    DacMessage(7, (1.0, -2.5, 0.0, 7.9), "tests"),
    _counts(),
    TorqueMessage(7, "b00t", (0.01, -0.02, 0.0, 0.3), "watchdog", (0.0, 0.0, 0.0, 0.0)),
])
def test_hw_messages_round_trip_and_match_their_schemas(msg):
    raw = msg.to_json()
    assert type(msg).from_json(raw) == msg
    name = {DacMessage: "hw/dac", CountsMessage: "hw/counts", TorqueMessage: "plant/torque"}[type(msg)]
    jsonschema.Draft202012Validator.check_schema(protocol.HW_SCHEMAS[name])
    jsonschema.validate(json.loads(raw), protocol.HW_SCHEMAS[name])


@pytest.mark.parametrize(("raw", "message"), [
    (b"{", "not valid JSON"),
    (b"[1, 2]", "must be an object, not a list"),
    (b'{"schema": 1, "seq": 1}', "v: required"),
    (b'{"schema": 2, "seq": 1, "v": [1, 2, 3, 4]}', "schema: must be one of 1"),
    (b'{"schema": 1, "seq": -1, "v": [1, 2, 3, 4]}', "seq: must be an integer between 0 and"),
    (b'{"schema": 1, "seq": true, "v": [1, 2, 3, 4]}', "seq: must be an integer, not true or false"),
    (b'{"schema": 1, "seq": 1.5, "v": [1, 2, 3, 4]}', "seq: must be an integer, not a number"),
    (b'{"schema": 1, "seq": 1, "v": [1, 2, 3]}', "v: must be a list of 4 values"),
    (b'{"schema": 1, "seq": 1, "v": [1, 2, 3, "4"]}', r"v\[3\]: must be a number, not a text"),
    (b'{"schema": 1, "seq": 1, "v": [1, 2, 3, NaN]}', "not valid JSON"),
    (b'{"schema": 1, "seq": 1, "v": [1, 2, 3, 1e999]}', r"v\[3\]: must be a finite number"),
    (b'{"schema": 1, "seq": 1, "v": [1, 2, 3, 1e6]}', r"v\[3\]: must be a number between -100 and 100"),
    (b'{"schema": 1, "seq": 1, "v": [1, 2, 3, 4], "volts": 1}', "unknown field 'volts'"),
    (b'{"schema": 1, "seq": 1, "v": [1, 2, 3, 4], "source": ""}', "source: must be a text of at least 1"),
    (b'{"schema": 1, "seq": 1, "v": [' + b"1," * 3000 + b"1]}", "payload too large"),
])
def test_malformed_dac_messages_are_refused_with_the_field_named(raw, message):
    with pytest.raises(ProtocolError, match=message):
        DacMessage.from_json(raw)


def test_malformed_counts_and_torques_are_refused():
    good = json.loads(_counts().to_json())
    for field, value in [("wheel", [1, 2, 3, 4.0]), ("steer", [1]), ("wheel_total", [1, 2, 3, True]),
                         ("status", "fine"), ("saturated", [0, 0, 0, 0]), ("resets", -1), ("boot", "")]:
        with pytest.raises(ProtocolError, match=f"hw/counts: {field}"):
            CountsMessage.from_json(json.dumps({**good, field: value}))
    torque = json.loads(TorqueMessage(1, "b", (0.0,) * 4, "ok", (0.0,) * 4).to_json())
    with pytest.raises(ProtocolError, match="plant/torque: u"):
        TorqueMessage.from_json(json.dumps({**torque, "u": [0, 0, "x", 0]}))


def test_docs_hold_the_hw_schemas_and_describe_hardware_mode():
    docs = (ROOT / "docs" / "protocol.md").read_text()
    assert protocol.hw_schemas_markdown() in docs
    for key in ("hw/counts", "hw/dac", "plant/torque", "bridge/alive", "--lockstep", "--external-controller"):
        assert key in docs


# -- the bridge's logic -------------------------------------------------------------------------


def _state(k: int, q, theta, w, resets: int = 0, running: bool = True) -> protocol.State:
    raw = protocol.encode_states(
        ["robot0"], {"q": q, "xv": np.zeros(3), "theta": theta, "w": w, "u": np.zeros(4), "xd": np.zeros(3),
                     "xvd": np.zeros(3), "xad": np.zeros(3), "e": np.zeros(3)},
        per_robot={"resets": [resets]}, seq=k, k=k, t=k * T, wall=0.0, period=T, running=running,
        clock="running", mode="hardware", rate=0.0, overruns=0, late=0.0, dropped=0)[0]
    return protocol.State.from_json(raw)


def test_core_counts_each_new_instant_and_turns_voltages_into_torques():
    board = hw.BoardParams()
    robot = RobotParams()
    core = BridgeCore(board, robot, T, watchdog=3)
    run = sim.run(sim.build("table3"), 2.0)
    restorative = prototype.DrivingRestorative(board.GO(robot, T), board.dac_range)
    total = np.zeros(4, dtype=np.int64)
    for k in range(len(run.t) - 1):
        counts = core.on_state(_state(k, run.q[k], run.theta[k], run.w[k]))
        assert counts.seq == k and counts.boot == core.boot
        assert counts.wheel_total == tuple(hw.counter(run.theta[k], board.Qw).tolist())
        total += counts.wheel
        assert core.on_state(_state(k, run.q[k], run.theta[k], run.w[k])) is None  # a paused clock: same instant
        torque = core.on_dac(DacMessage(k, tuple(restorative.update(run.u[k]).tolist())))
        assert torque.seq == k and torque.status == "ok"
        assert np.allclose(torque.u, run.u[k], atol=board.lsb / board.GO(robot, T).min())
    assert np.array_equal(total, np.array(counts.wheel_total) - hw.counter(run.theta[0], board.Qw))
    assert core.on_dac(DacMessage(3, (0.0,) * 4)) is None and core.stale == 1  # not the pending instant


def test_core_holds_then_the_watchdog_brakes_then_a_command_rearms_it():
    core = BridgeCore(hw.BoardParams(), RobotParams(), T, watchdog=3)
    w = np.array([2.0, -1.0, 0.5, 1.5])
    core.on_state(_state(0, np.zeros(5), np.zeros(4), w))
    assert core.on_dac(DacMessage(0, (1.0, 1.0, 1.0, 1.0))).status == "ok"
    statuses = []
    for k in range(1, 7):
        core.on_state(_state(k, np.zeros(5), np.zeros(4), w))
        torque = core.on_timeout()
        statuses.append(torque.status)
        if torque.status == "hold":
            assert torque.u == (0.0, 0.0, 0.0, 0.0)  # the D/A holds its voltage: no torque, never a stale one
        else:
            assert np.all(np.sign(torque.u) == -np.sign(w)) and torque.voltage == (0.0,) * 4
    assert statuses == ["hold", "hold", "watchdog", "watchdog", "watchdog", "watchdog"]
    assert core.fired == 1
    core.on_state(_state(7, np.zeros(5), np.zeros(4), w))
    torque = core.on_dac(DacMessage(7, (3.0, 3.0, 3.0, 3.0)))
    assert torque.status == "ok" and torque.u == (0.0, 0.0, 0.0, 0.0)  # re-armed: that voltage is the reference


def test_core_powers_up_again_when_the_twin_resets_the_robot():
    core = BridgeCore(hw.BoardParams(), RobotParams(), T)
    core.on_state(_state(0, np.zeros(5), np.zeros(4), np.zeros(4)))
    core.on_state(_state(1, np.zeros(5), np.full(4, 3.0), np.zeros(4)))
    after = core.on_state(_state(2, np.array([1.0, 0, 0, 2.0, 0]), np.zeros(4), np.zeros(4), resets=1))
    assert after.resets == 1 and after.wheel == (0, 0, 0, 0) and after.steer == (0, 0)


def test_supervisor_late_then_lost_brakes_and_recovers():
    board = hw.BoardParams()
    sup = Supervisor(board, lost_after=3)
    w = np.array([5.0, -5.0, 0.1, 0.0])
    ok = TorqueMessage(0, "b", (0.1, 0.2, 0.3, 0.4), "ok", (0.0,) * 4)
    assert sup.status == "none"
    assert np.array_equal(sup.update(ok, True, w), [0.1, 0.2, 0.3, 0.4]) and sup.status == "ok"
    assert np.array_equal(sup.update(None, True, w), np.zeros(4)) and sup.status == "late"
    sup.update(None, True, w)
    brake = sup.update(None, True, w)
    assert sup.status == "lost" and sup.fault and sup.faults == 1 and sup.missed == 3
    assert np.allclose(brake, [-board.brake_limit, board.brake_limit, -board.brake_gain * 0.1, 0.0])
    assert sup.update(ok, False, w)[0] < 0 and sup.status == "lost"  # no token: the torque is not trusted
    assert sup.update(ok, True, w)[0] == 0.1 and sup.status == "ok" and not sup.fault
    assert not sup.saturated
    at_rail = TorqueMessage(1, "b", (0.0,) * 4, "ok", (board.dac_range, 0.0, 0.0, 0.0), (True, False, False, False))
    sup.update(at_rail, True, w)
    assert sup.saturated and sup.status == "ok"
    sup.update(None, True, w)
    assert not sup.saturated  # no message, nothing known of the D/A


# -- the bridge process and the server's hardware mode, on real Zenoh -----------------------------


@contextlib.contextmanager
def bridge_process(endpoint: str, *args: str) -> Iterator[subprocess.Popen]:
    """``omnitwin bridge`` (for robot0 unless ``--robot`` is given) as a subprocess, stopped with SIGTERM."""
    robot = [] if "--robot" in args else ["--robot", "robot0"]
    # Its output goes to files, not pipes: a pipe nobody reads fills up, and a bridge blocked on
    # writing its log would not stop when told.
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        proc = subprocess.Popen([sys.executable, "-m", "twin", "bridge", *robot, "--connect", endpoint, *args],
                                stdout=out, stderr=err, text=True)
        proc.read_stderr = lambda: (err.seek(0), err.read())[1]  # type: ignore[attr-defined]
        try:
            yield proc
        finally:
            if proc.poll() is None:
                proc.terminate()
                proc.wait(10)


def _hardware_server(**changes) -> contextlib.AbstractContextManager:
    config = ServerConfig(scenario="table3", mode="hardware", lockstep=True, rate=0.0, paused=True)
    return running_server(config, **changes)


class Recorder:
    """Every snapshot of a running server's clock (one per instant k), from its loop thread."""

    def __init__(self, server) -> None:
        self.snaps: list[Snapshot] = []
        server.add_observer(lambda snap: snap.running and self.snaps.append(snap))

    def k(self) -> int:
        return self.snaps[-1].k if self.snaps else -1

    def arrays(self, start: int = 0):
        snaps = self.snaps[start:]
        return (np.array([s.k for s in snaps]), [s.bridge[0] for s in snaps],
                np.array([s.sample.xv[0] for s in snaps]), np.array([s.sample.e[0] for s in snaps]),
                np.array([s.sample.u[0] for s in snaps]))


def _bridge_ready(server) -> bool:
    return server.info("robot0")["hardware"]["bridge_ready"]


@pytest.mark.timeout(180)
def test_table3_in_hardware_mode_tracks_the_path_deterministically():
    duration = 20.0
    runs = []
    for _ in range(2):
        with _hardware_server(duration=duration) as server, bridge_process(server.config.listen[0]) as bridge:
            wait_for(lambda s=server: _bridge_ready(s), 60, what="the bridge")
            rec = Recorder(server)
            with open_session(connect=server.config.listen[0]) as z:  # junk on the bridge's keys changes nothing
                for raw in (b"{", b'{"schema": 1, "seq": 0, "v": [1e999, 0, 0, 0]}', b"[]"):
                    z.put(protocol.dac_key("robot0"), raw)
                    z.put(protocol.torque_key("robot0"), raw)
                started = time.monotonic()
                server.submit("robot0", "resume").result(5)
                assert server.wait(60)
                wall = time.monotonic() - started
            assert bridge.poll() is None
        k, status, _, e, u = rec.arrays()
        assert k.tolist() == list(range(1, round(duration / T) + 1)) and set(status) == {"ok"}
        runs.append((e, u))
        print(f"\ntable3 in hardware mode, lockstep: {k[-1]} periods in {wall:.2f} s wall")
    e, u = runs[0]
    assert np.array_equal(runs[1][0], e) and np.array_equal(runs[1][1], u)  # lockstep: the same run twice
    ideal = sim.run(sim.build("table3"), duration).e[k]
    diff = np.abs(e - ideal)
    print(f"max |e| hardware {np.abs(e).max(axis=0)}, ideal {np.abs(ideal).max(axis=0)} [m, m, rad]; "
          f"max |e_hw - e_ideal| {diff.max(axis=0)}, rms {np.sqrt((diff ** 2).mean(axis=0))}")
    assert np.abs(e).max(axis=0)[:2].max() < 0.025  # on a path of 0.5 m radius
    assert diff.max() < 0.01  # within 1 cm / 10 mrad of full state feedback
    assert diff.max() > 1e-5  # and not the ideal run: the encoders' quantization is there


@pytest.mark.timeout(120)
def test_the_clock_can_wait_for_the_bridges():
    """wait_for_bridges: paused (ticks published, k held at 0) until the bridge is ready, then
    running with the bridge from the first period, none braked for want of it; a clock command
    before then takes the clock over."""
    config = ServerConfig(scenario="table3", mode="hardware", lockstep=True, rate=0.0, duration=4.0,
                          hardware=HardwareConfig(wait_for_bridges=True))
    with running_server(config) as server:
        rec = Recorder(server)
        wait_for(lambda: server.latest() is not None and server.latest().seq > 10, what="ten paused ticks")
        info = server.info("robot0")
        assert server.latest().k == 0 and info["clock"] == "paused" and info["hardware"]["waiting_for_bridges"]
        with bridge_process(server.config.listen[0]):
            assert server.wait(60)
        k, status, _, e, _ = rec.arrays()
        assert k.tolist() == list(range(1, 201)) and set(status) == {"ok"}, collections.Counter(status)
        assert not server.info("robot0")["hardware"]["waiting_for_bridges"]
        ideal = sim.run(sim.build("table3"), 4.0).e[k]
        assert np.abs(e - ideal).max() < 0.01  # as if the board had been there from the start
    with running_server(config) as server:
        assert server.submit("robot0", "resume").result(5)["clock"] == "running"
        wait_for(lambda: server.latest().k > 5, what="the clock running without a bridge")
        assert not server.info("robot0")["hardware"]["waiting_for_bridges"]
        assert server.latest().bridge[0] == "lost"  # no bridge: braked, and said


@pytest.mark.timeout(180)
def test_a_dac_at_its_rail_is_flagged_in_the_state():
    """figure8 through the board: Eq 40's running sum of torques grows beyond what the wheels'
    speeds need (the robot's mass loads the wheels) and reaches the D/A's rail within seconds;
    from then on part of the controller's torque is not delivered, and the state says so, on
    the robot's state message too, while table3 in the first seconds does not."""
    with _hardware_server(scenario="figure8", duration=12.0) as server, \
            bridge_process(server.config.listen[0]):
        wait_for(lambda: _bridge_ready(server), 60, what="the bridge")
        rec = Recorder(server)
        with TwinClient(connect=server.config.listen[0]) as client:
            said: list[int] = []
            client.subscribe(lambda state: state.saturated and said.append(state.k))
            server.submit("robot0", "resume").result(5)
            assert server.wait(120)
            flagged = [s.k for s in rec.snaps if s.saturated[0]]
            assert flagged, "figure8 never brought a D/A channel to its rail"
            wait_for(lambda: said, what="a state message saying saturated")
            assert set(said) <= set(flagged)
        assert not any(s.saturated[0] for s in rec.snaps if s.k < 50)  # the first second: far from the rails
        print(f"\nfigure8 in hardware mode: a D/A channel at its rail from k = {flagged[0]}, "
              f"in {len(flagged)} of {len(rec.snaps)} periods")


@pytest.mark.timeout(150)
def test_a_fleet_in_hardware_mode_keeps_real_time():
    """Two robots, a bridge each, the wall clock at T = 20 ms: the server's controller answers each
    robot's counts at its next tick and the bridges' torques arrive within the period."""
    config = ServerConfig(scenario="table3", mode="hardware", rate=1.0, paused=True, robots=2, spacing=2.0)
    with running_server(config) as server, bridge_process(server.config.listen[0]), \
            bridge_process(server.config.listen[0], "--robot", "robot1"):
        wait_for(lambda: all(server.info(r)["hardware"]["bridge_ready"] for r in server.robot_ids), 60,
                 what="both bridges")
        rec = Recorder(server)
        server.submit("robot0", "resume").result(5)
        wait_for(lambda: rec.k() >= 150, 60, what="3 s")
        server.submit("robot0", "pause").result(5)
    wall = rec.snaps[-1].wall - rec.snaps[0].wall
    assert abs(wall / ((rec.snaps[-1].k - rec.snaps[0].k) * T) - 1) < 0.05  # real time
    for i in range(2):
        status = [s.bridge[i] for s in rec.snaps]
        assert set(status) <= {"ok", "hold", "late"} and status.count("ok") >= 0.9 * len(status)
        assert not any(s.fault[i] for s in rec.snaps)
        assert np.abs(rec.snaps[-1].sample.e[i]).max() < 0.01
    print(f"\nfleet of 2 in real time: {len(rec.snaps)} periods in {wall:.2f} s, bridge statuses "
          f"{[{v: [s.bridge[i] for s in rec.snaps].count(v) for v in ('ok', 'hold', 'late')} for i in range(2)]}")


@pytest.mark.timeout(180)
def test_killing_the_bridge_brakes_the_robot_to_rest_and_a_new_bridge_resumes_control():
    with _hardware_server() as server:
        endpoint = server.config.listen[0]
        rec = Recorder(server)
        with bridge_process(endpoint) as bridge:
            wait_for(lambda: _bridge_ready(server), 60, what="the bridge")
            server.submit("robot0", "resume").result(5)
            wait_for(lambda: rec.k() >= 400, 60, what="k = 400")
            bridge.kill()
            bridge.wait(10)
        i_kill = len(rec.snaps) - 1
        k_kill = rec.snaps[i_kill].k
        wait_for(lambda: rec.k() >= k_kill + 75, 60, what="1.5 s after the kill")
        i_restart = len(rec.snaps)
        with bridge_process(endpoint):
            wait_for(lambda: rec.snaps[-1].bridge[0] == "ok", 60, what="control to resume")
            k_back = rec.k()
            wait_for(lambda: rec.k() >= k_back + 500, 60, what="10 s after the restart")
            server.submit("robot0", "pause").result(5)
    k, status, xv, e, u = rec.arrays()
    speed = np.hypot(xv[:, 0], xv[:, 1])
    lost = [i for i in range(i_kill, i_restart) if status[i] == "lost"]
    assert lost and k[lost[0]] - k_kill <= 3  # flagged within a few periods
    assert lost == list(range(lost[0], i_restart))  # and from then on until a new bridge is started
    i_back = next(i for i in range(i_restart, len(status)) if status[i] != "lost")
    assert status[i_back] == "ok" and not rec.snaps[i_back].fault[0]
    assert all(rec.snaps[i].fault[0] for i in range(lost[0], i_back))
    board = hw.BoardParams()
    assert np.abs(u[lost]).max() <= board.brake_limit + 1e-12  # a bounded braking torque
    assert speed[i_kill:i_back].max() <= speed[i_kill] * 1.001  # never faster than when the bridge died
    rest = int(np.searchsorted(k, k_kill + round(1.0 / T)))
    assert speed[rest] < 1e-3 and speed[i_back - 1] < 1e-4  # at rest within a second, still when the bridge is back
    print(f"\nbridge killed at k = {k_kill} ({speed[i_kill]:.3f} m/s); flagged at k = {k[lost[0]]}; "
          f"speed {speed[rest]:.1e} m/s 1 s later; control back at k = {k[i_back]} with |e| = {np.abs(e[i_back])}; "
          f"10 s later |e| = {np.abs(e[-1])}")
    assert np.abs(e[i_back, :2]).max() > 0.05  # the path went on without the robot
    assert np.abs(e[-1]).max() < 0.01  # and control brought it back
    assert speed[-100:].max() > 0.03  # moving along the path again


@pytest.mark.timeout(150)
def test_the_watchdog_zeroes_the_voltages_when_the_controller_falls_silent():
    hardware = HardwareConfig(external_controller=True)
    with _hardware_server(hardware=hardware) as server:
        endpoint = server.config.listen[0]
        rec = Recorder(server)
        with bridge_process(endpoint, "--watchdog", "5", "--lockstep-timeout", "0.05") as bridge, \
                open_session(connect=endpoint) as z:
            wait_for(lambda: _bridge_ready(server), 60, what="the bridge")
            reference = sim.build("table3")
            board = BoardClient(z, "robot0", source="tests")
            program = BoardController(prototype.PrototypeController(reference.controller, hw.BoardParams(), T,
                                                             reference.state[:5]))
            path = reference.trajectories[0]

            def drive(n: int, resume: bool = False) -> list[int]:
                """Answer n periods' counts; the instants answered."""
                answered = []
                for i in range(n):
                    counts = board.next(5.0)
                    if resume and i == 0:
                        server.submit("robot0", "resume").result(5)
                    d = path.sample(counts.t)
                    board.write(counts.seq, program.step(counts, d.position, d.velocity, d.acceleration))
                    answered.append(counts.seq)
                return answered

            first = drive(300, resume=True)
            wait_for(lambda: rec.k() >= first[-1] + 75, 60, what="1.5 s of silence")
            again = drive(50)
            board.close()
            server.submit("robot0", "pause").result(5)
            bridge.terminate()
            assert bridge.wait(10) == 0
            log = bridge.read_stderr()
    at = {s.k: s for s in rec.snaps}  # the snapshot at instant k reports the period that ended there
    status = {k: s.bridge[0] for k, s in at.items()}
    speed = {k: float(np.hypot(*s.sample.xv[0, :2])) for k, s in at.items()}
    driven = [status[k + 1] for k in first]
    # A controller slower than the bridge's 50 ms now and then (two shared cores) costs a period: a hold.
    assert first == list(range(300)) and set(driven) <= {"ok", "hold"} and driven.count("hold") <= 6
    quiet = [status[k] for k in range(first[-1] + 2, again[0] + 1)]
    fired = quiet.index("watchdog")
    assert fired == 4 and set(quiet[:fired]) == {"hold"} and set(quiet[fired:]) == {"watchdog"}
    for k in range(first[-1] + 2, first[-1] + 2 + fired):
        assert np.all(at[k].sample.u[0] == 0.0)  # holding the voltage: no torque, never a stale one
    assert not any(s.fault[0] for s in at.values())  # the bridge is there: not a fault
    silent = [speed[k] for k in range(first[-1] + 1, again[0] + 1)]
    assert max(silent) <= silent[0] * 1.001 and silent[-1] < 1e-3  # braked to rest
    assert "watchdog" in log
    assert [status[k + 1] for k in again].count("ok") >= 45  # the controller is back
    print(f"\nwatchdog fired after {fired + 1} silent periods; speed {silent[0]:.3f} -> {silent[-1]:.1e} m/s "
          f"in {len(silent) * T:.1f} s")


@pytest.mark.timeout(150)
def test_the_external_controller_example_drives_the_twin_through_the_bridge_alone():
    with _hardware_server(hardware=HardwareConfig(external_controller=True)) as server, \
            bridge_process(server.config.listen[0]):
        wait_for(lambda: _bridge_ready(server), 60, what="the bridge")
        run = subprocess.run([sys.executable, str(ROOT / "examples" / "external_controller.py"), "--connect",
                              server.config.listen[0], "--duration", "10", "--resume"],
                             capture_output=True, text=True, timeout=50)
        assert run.returncode == 0, run.stderr
        assert "drove 500 periods" in run.stdout
        snap = server.latest()
    assert snap.k >= 500 and snap.bridge == ("ok",) and snap.missed == (0,)
    assert np.abs(snap.sample.e[0]).max() < 2e-3  # the twin's true error, not the example's estimate


def test_a_failing_bridge_stops_instead_of_holding_a_dead_token():
    with running_server(ServerConfig(scenario="table3", rate=0.0, paused=True)) as server:
        logs: list[str] = []
        bridge = Bridge(BridgeConfig(connect=(server.config.listen[0],)), log=logs.append).start()
        try:
            def broken(state):
                raise RuntimeError("a bug")

            bridge.core.on_state = broken
            wait_for(lambda: not bridge.running, 60, what="the bridge to stop")
            assert isinstance(bridge.error, RuntimeError) and "internal error" in logs[-1]
        finally:
            bridge.stop()


# -- command-line errors ------------------------------------------------------------------------------


@pytest.mark.parametrize(("args", "message"), [
    (("bridge", "--watchdog", "0"), "--watchdog: must be at least 1"),
    (("bridge", "--dac-timeout", "-1"), "--dac-timeout: must be more than 0"),
    (("bridge", "--board", "/nonexistent/board.toml"), "--board: no such file"),
    (("bridge", "--robot", "a/b", "--info-timeout", "0.2"), "invalid robot id"),
    (("serve", "--lockstep", "--no-viewer"), "need mode 'hardware'"),
    (("serve", "--mode", "hardware", "--board", "/nonexistent/board.toml", "--no-viewer"), "--board: no such file"),
])
def test_bad_command_lines_fail_clearly(args, message, capsys):
    assert main(list(args)) == 2
    assert message in capsys.readouterr().err


def test_a_bridge_without_a_server_says_so(capsys):
    assert main(["bridge", "--connect", f"tcp/127.0.0.1:{free_port()}", "--info-timeout", "0.5"]) == 2
    assert "no server answers on tcp/127.0.0.1:" in capsys.readouterr().err


def test_invalid_board_file_names_the_field(tmp_path, capsys):
    path = tmp_path / "board.toml"
    path.write_text("[board]\nQw = -3\n")
    assert main(["bridge", "--board", str(path)]) == 2
    assert "Qw: must be positive" in capsys.readouterr().err
