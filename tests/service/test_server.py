"""The twin server in-process, over real Zenoh sessions on loopback, and without Zenoh.

Most tests run the clock as fast as possible (rate 0) or paused; the one that checks the
period times 125 messages at rate 1.
"""

from __future__ import annotations

import json
import re
import threading
import time

import jsonschema
import numpy as np
import pytest
import zenoh

from tests.serving import running_server
from tests.waiting import wait_for, wait_until_seen
from twin import protocol, sim
from twin.cli import main as cli_main
from twin.infra import open_session
from twin.model.control import Gains, ResolvedAccelerationController
from twin.model.models import make_model
from twin.service.client import TwinClient, TwinClientError
from twin.service.config import ServerConfig
from twin.service.server import TwinServer
from twin.service.snapshot import Snapshot

pytestmark = pytest.mark.timeout(120)

T = 0.02


def _client(server: TwinServer, robot: str = "robot0", **kw) -> TwinClient:
    kw.setdefault("timeout", 30.0)  # a bound on a reply that does not come; a reply that does ends the wait
    return TwinClient(connect=server.config.listen[0], robot=robot, **kw)


def _static(info: dict) -> dict:
    """The part of an info reply that only commands change."""
    return {k: v for k, v in info.items() if k not in ("k", "t", "overruns")}


# -- state out -------------------------------------------------------------------------------


def test_state_arrives_at_the_period_on_a_plain_zenoh_subscriber():
    received: list[tuple[str, str, bytes, float]] = []
    with running_server(scenario="table3", rate=1.0) as server:
        with open_session(connect=server.config.listen) as z:
            z.declare_subscriber("omnitwin/**/state", lambda s: received.append(
                (str(s.key_expr), str(s.encoding), s.payload.to_bytes(), time.monotonic())))
            wait_for(lambda: received, what="a first state")
            # Timing measured: the wall time the subscriber takes to receive 125 messages (past
            # the first few, which may come bunched as the link starts).
            n, skip = round(2.5 / T), 5
            wait_for(lambda: len(received) > skip + n, timeout=60, what=f"{skip + n + 1} states")
    elapsed = received[skip + n][3] - received[skip][3]
    assert abs(elapsed - 2.5) <= 0.1 * 2.5  # 125 messages in 2.5 s, give or take the network's bunching
    assert all(r[0] == "omnitwin/robot0/state" and r[1] == "application/json" for r in received)
    states = [protocol.State.from_json(r[2]) for r in received]
    ks = [s.k for s in states]
    assert ks == list(range(ks[0], ks[0] + len(ks)))  # every instant, none skipped or repeated
    assert [s.seq for s in states] == list(range(states[0].seq, states[0].seq + len(states)))
    assert all(abs(s.t - s.k * T) < 1e-12 for s in states)
    walls = np.array([s.wall for s in states])  # when the server's loop took each tick
    ticks = (walls - walls[0]) / T - np.arange(len(walls))  # each tick's offset from the first's grid [periods]
    # one tick per period of the wall clock, on a fixed grid: a constant offset (the first tick of
    # this window may itself sit off the grid), not a drift
    assert np.median(np.abs(ticks - np.median(ticks))) < 0.1
    assert all(s.running and s.clock == "running" and s.mode == "ideal" and s.dropped == 0 for s in states)
    for raw in (received[0][2], received[-1][2]):
        jsonschema.validate(json.loads(raw), protocol.STATE_SCHEMA)


def test_a_fleet_of_100_publishes_every_robot_every_tick():
    ids = [f"robot{i}" for i in range(100)]
    seen: dict[str, list[protocol.State]] = {rid: [] for rid in ids}
    lock = threading.Lock()

    def on_sample(sample):
        state = protocol.State.from_json(sample.payload.to_bytes())
        with lock:
            seen[state.robot].append(state)

    with running_server(scenario="table3", robots=100, spacing=2.0, paused=True, rate=1.0) as server:
        assert server.robot_ids == ids
        with open_session(connect=server.config.listen) as z:
            z.declare_subscriber(protocol.STATE_ALL, on_sample)
            wait_for(lambda: all(seen[r] for r in ids), what="every robot's first state")
            with _client(server, "robot42") as client:
                k0 = client.info()["k"]
                reply = client.step(50)
            assert reply["robots"] == ids and reply["k"] == k0 + 50
            wait_for(lambda: all(any(s.k == k0 + 50 for s in seen[r]) for r in ids), what="step 50 on every robot")
    for i, rid in enumerate(ids):
        ks = sorted({s.k for s in seen[rid] if k0 <= s.k <= k0 + 50})
        assert ks == list(range(k0, k0 + 51)), rid  # every robot, every instant of the step
        assert all(s.dropped == 0 for s in seen[rid])
        last = next(s for s in seen[rid] if s.k == k0 + 50)
        cols = int(np.ceil(np.sqrt(100)))
        assert last.xd[0] == pytest.approx(2.0 * (i % cols) + seen["robot0"][-1].xd[0], abs=1e-9)
        assert last.xd[1] == pytest.approx(2.0 * (i // cols) + seen["robot0"][-1].xd[1], abs=1e-9)


def test_table2_served_over_zenoh_gives_the_errors_of_omnitwin_simulate(tmp_path):
    csv = tmp_path / "table2.csv"
    assert cli_main(["simulate", "table2", "--out", str(csv)]) == 0
    offline = sim.Run.read_csv(csv)
    reference = sim.run(sim.build("table2"), 30.0)
    steps = len(offline.t) - 1
    states: dict[int, protocol.State] = {}
    with running_server(scenario="table2", paused=True, rate=0.0) as server, _client(server) as client:
        stream = client.subscribe()
        first = stream.get(timeout=30)
        assert first.k == 0 and not first.running
        states[0] = first
        reply = client.step(steps)
        assert reply["k"] == steps and reply["completed"]
        while len(states) < steps + 1:
            s = stream.get(timeout=30)
            states[s.k] = s
        assert stream.dropped == 0
    assert sorted(states) == list(range(steps + 1))
    e = np.array([states[k].e for k in range(steps + 1)])
    q = np.array([states[k].q for k in range(steps + 1)])
    u = np.array([states[k].u for k in range(steps + 1)])
    np.testing.assert_allclose(e, offline.e, rtol=0, atol=1e-12)
    np.testing.assert_allclose(q, offline.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(u, offline.u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.array([states[k].w for k in range(steps + 1)]), reference.w, rtol=0, atol=1e-12)


# -- the clock -----------------------------------------------------------------------------------


def test_pause_stops_t_and_step_advances_it_by_exactly_n_periods():
    with running_server(scenario="table3", rate=0.0) as server, _client(server) as client:
        stream = client.subscribe()
        stream.get(timeout=30)
        paused = client.pause()
        assert paused["clock"] == "paused" and paused["robots"] == ["robot0"]
        t0, k0 = paused["t"], paused["k"]
        wait_for(lambda: [s for s in stream.drain() if s.clock == "paused"], what="a paused state")
        held = [stream.get(timeout=30) for _ in range(5)]  # paused ticks keep publishing
        assert all(s.t == t0 and s.k == k0 and not s.running and s.clock == "paused" for s in held)
        stepped = client.step(7)
        assert stepped["k"] == k0 + 7 and stepped["t"] == pytest.approx(t0 + 7 * T, abs=1e-12)
        assert stepped["clock"] == "paused" and stepped["completed"]
        done = wait_until_seen(lambda: stream.get(timeout=30), lambda s: s.k == k0 + 7, what="the state after the step")
        # Paused, the loop keeps ticking and publishing (one tick per period): five more ticks
        # are five passes of the loop that must not have stepped.
        after = [stream.get(timeout=30) for _ in range(5)]
        assert [s.seq for s in after] == list(range(done.seq + 1, done.seq + 6))
        assert all(s.k == k0 + 7 and not s.running for s in after), [s.k for s in after]
        assert client.resume()["clock"] == "running"
        wait_for(lambda: any(s.k > k0 + 20 for s in stream.drain()), what="the clock running again")


def test_a_gain_change_is_in_effect_from_the_next_step():
    with running_server(scenario="table3", rate=0.0) as server, _client(server) as client:
        stream = client.subscribe()
        client.pause()
        before = wait_for(lambda: [s for s in stream.drain() if s.clock == "paused"], what="a paused state")[-1]
        kp, kv = (9.0, 7.0, 5.0), (6.0, 5.0, 4.0)
        reply = client.gains(kp=kp, kv=kv)
        assert reply["k"] == before.k and reply["gains"] == {"kp": list(kp), "kv": list(kv)}
        assert client.info()["gains"] == {"kp": list(kp), "kv": list(kv)}
        now = wait_for(lambda: [s for s in stream.drain() if s.u != before.u], what="the new torque")[-1]
        assert now.k == before.k and now.q == before.q  # same instant, new gains
        sc = sim.scenario("table3")
        controller = ResolvedAccelerationController(make_model("paper", sc.controller_params), Gains(kp, kv))
        expected_u = controller.command(np.array(before.q), np.array(before.xv), np.array(before.xd),
                                        np.array(before.xvd), np.array(before.xad))
        np.testing.assert_allclose(now.u, expected_u, rtol=0, atol=1e-12)
        client.step(1)
        nxt = wait_for(lambda: [s for s in stream.drain() if s.k == before.k + 1], what="the next instant")[-1]
        plant = sim.Simulation(make_model("paper", sc.plant_params), controller, sc.trajectory,
                               np.array(before.q), np.array(before.xv), period=T)
        plant.advance(list(now.u))  # one period with the new torque held
        np.testing.assert_allclose(plant.state[:8], np.r_[nxt.q, nxt.xv], rtol=0, atol=1e-12)


class _VirtualTime:
    """A stand-in for the ``time`` module and the loop's wake event: sleeping advances a virtual
    monotonic clock at once, so an hour of ticks runs in a second, exactly."""

    def __init__(self) -> None:
        self.now = 1000.0

    def monotonic(self) -> float:
        return self.now

    def time(self) -> float:
        return self.now

    def wait(self, timeout: float) -> bool:  # the wake event: nobody wakes the loop
        self.now += timeout
        return False

    def set(self) -> None:
        pass

    def clear(self) -> None:
        pass


def _scheduled(monkeypatch, work: list[float], **config) -> tuple[TwinServer, np.ndarray]:
    """Run the server's scheduler on virtual time; tick i takes ``work[i]`` seconds. Tick starts."""
    clock = _VirtualTime()
    monkeypatch.setattr("twin.service.server.time", clock)
    server = _local(**config)
    server._wake = clock
    starts: list[float] = []

    def tick(late: float) -> None:
        starts.append(clock.now)
        clock.now += work[len(starts) - 1]
        if len(starts) == len(work):
            server._stopping = True

    server._tick = tick
    server._schedule()
    return server, np.array(starts) - starts[0]


def test_deadlines_are_absolute_so_an_hour_of_ticks_does_not_drift(monkeypatch):
    rng = np.random.default_rng(4)
    hour = round(3600 / T)
    server, starts = _scheduled(monkeypatch, list(rng.uniform(0.0, 0.9 * T, hour)), rate=1.0)
    assert len(starts) == hour and server._overruns == 0
    assert np.max(np.abs(starts - np.arange(hour) * T)) < 1e-6  # tick k starts at k T after an hour


def test_a_late_tick_is_an_overrun_caught_up_on_the_same_grid(monkeypatch):
    work = [0.001] * 50 + [0.07] + [0.001] * 50  # one tick takes 3.5 periods
    server, starts = _scheduled(monkeypatch, work, rate=1.0)
    assert server._overruns == 3 and server._skipped == 0  # the long tick and the two caught up behind it
    np.testing.assert_allclose(starts[60:], np.arange(60, 101) * T, atol=1e-9)  # back on the grid


def test_a_loop_too_far_behind_gives_up_the_missed_slots(monkeypatch):
    work = [0.001] * 10 + [0.5] + [0.001] * 10  # half a second behind: more than max_lag
    server, starts = _scheduled(monkeypatch, work, rate=1.0, max_lag=0.25)
    assert server._skipped == 24 and server._overruns == 1
    np.testing.assert_allclose(np.diff(starts[12:]), T, atol=1e-9)  # a new grid from there


def test_rate_changes_the_pace_of_the_shared_clock():
    with running_server(scenario="table3", rate=1.0) as server, _client(server) as client:
        reply = client.rate(5.0)
        assert reply["rate"] == 5.0 and reply["robots"] == ["robot0"]
        stream = client.subscribe()  # after the rate's reply: every state is at rate 5
        first = stream.get(timeout=30)
        # Timing measured: simulated time over the server's wall time across 0.6 s of ticks.
        last = wait_until_seen(lambda: stream.get(timeout=30), lambda s: s.wall - first.wall >= 0.6,
                               what="a state 0.6 s of wall time after the first")
        pace = (last.t - first.t) / (last.wall - first.wall)
        assert 4.0 < pace < 5.5 and last.rate == 5.0


# -- robot commands over Zenoh ----------------------------------------------------------------------


def test_trajectory_starts_from_the_robots_pose_or_in_the_world_frame():
    with running_server(scenario="table3", rate=0.0, paused=True) as server, _client(server) as client:
        client.step(100)
        pose = client.info()
        held = client.subscribe()
        state = wait_for(lambda: [s for s in held.drain() if s.k == pose["k"]], what="k = 100")[-1]
        reply = client.trajectory("line", length=2.0, direction=0.0)
        assert reply["trajectory"]["frame"] == "robot" and reply["trajectory"]["t0"] == pytest.approx(2.0)
        assert reply["trajectory"]["origin"] == pytest.approx(list(state.q[:3]))
        stream = client.subscribe()
        anchored = wait_for(lambda: [s for s in stream.drain() if s.xd == pytest.approx(state.q[:3], abs=1e-12)],
                            what="the desired pose at the robot's pose")[-1]  # starts where the robot is
        assert anchored.k == pose["k"] and anchored.e == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
        world = client.trajectory("circle", frame="world", x0=1.0, y0=2.0)
        assert world["trajectory"]["origin"] == pytest.approx([1.0, 2.0, 0.0])
        after = wait_for(lambda: [s for s in stream.drain() if s.xd == pytest.approx((1.0, 2.0, 0.0), abs=1e-12)],
                         what="the circle's start in the world frame")[-1]
        assert after.k == pose["k"]
        assert client.info()["trajectory"]["name"] == "circle"


def test_reset_moves_one_robot_and_params_rebuild_only_that_robot():
    with running_server(scenario="table3", robots=3, rate=0.0, paused=True) as server:
        with _client(server, "robot1") as one, _client(server, "robot2") as two:
            stream = one.subscribe(robot="*")
            reply = one.reset(q0=[1.0, 2.0, 0.5, 0.5, 0.5])
            assert reply["robot"] == "robot1" and reply["q"] == [1.0, 2.0, 0.5, 0.5, 0.5]
            moved = wait_for(lambda: [s for s in stream.drain() if s.robot == "robot1" and s.q[0] == 1.0],
                             what="robot1 moved")
            assert moved[-1].q == (1.0, 2.0, 0.5, 0.5, 0.5) and moved[-1].theta == (0.0,) * 4
            others = wait_for(lambda: [s for s in stream.drain() if s.robot in ("robot0", "robot2")], what="others")
            assert all(s.q[0] == 0.0 for s in others)
            back = one.reset()
            assert back["q"] == [0.0] * 5
            reply = two.params(plant={"m": 44.0}, controller={"m": 30.0})
            assert reply["plant"]["m"] == 44.0 and reply["controller"]["m"] == 30.0
            assert two.info()["plant"]["params"]["m"] == 44.0
            assert one.info()["plant"]["params"]["m"] == 22.0
            stream.drain()
            k = one.step(50)["k"]
            last: dict[str, protocol.State] = {}
            wait_for(lambda: last.update({s.robot: s for s in stream.drain() if s.k == k}) or len(last) == 3,
                     what="every robot at the end of the step")
            assert last["robot0"].q == last["robot1"].q  # same robot, same start
            assert last["robot2"].q != last["robot0"].q  # heavier plant, different motion


# -- bad input over Zenoh -------------------------------------------------------------------------------

HUGE = b'{"kp": [' + b"1, " * 30000 + b'1]}'

BAD_OVER_ZENOH = [
    ("gains", b"{not json", "not valid JSON"),
    ("gains", b'{"kp": [1, 2]}', "kp: must be one value or a list of three"),
    ("gains", b'{"kp": "fast"}', "kp: must be a number or a list, not a text"),
    ("gains", b'{"kp": [1, NaN, 1]}', "not valid JSON"),
    ("gains", b'{"kv": [1, 1, Infinity]}', "not valid JSON"),
    ("gains", b'{"kp": [1, 1, 1e400]}', "kp[2]: must be a finite number"),
    ("gains", b'{"kp": [0, 1, 1]}', "kp[0]: must be a number in (0, 10000]"),
    ("gains", b'{"kv": -2}', "kv: must be a number in (0, 1000], got -2"),
    ("gains", b'{"kp": 1e7, "kv": 1e-9}', "kp: must be a number in (0, 10000]"),
    ("gains", b'{"kp": 1, "ki": 1}', "unknown field 'ki'"),
    ("gains", HUGE, "payload too large"),
    ("gains", b"\xff\xfe\x00", "not valid JSON"),
    ("gains", b'{"kp": ' + b"9" * 60000 + b"}", "kp: must be a finite number"),
    ("fly", b"{}", "unknown verb 'fly'"),
    ("gains/extra", b'{"kp": 1}', "unknown verb 'gains/extra'"),
    ("trajectory", b'{"name": "loop"}', "name: must be one of table2, table3, circle"),
    ("trajectory", b'{"name": "circle", "colour": "red"}', "unknown field 'colour'"),
    ("trajectory", b'{"name": "circle", "radius": -1}', "radius: must be a number in (0, 100]"),
    ("trajectory", b'{"name": "circle", "radius": 50, "period": 0.1}', "more than the limit of 5 m/s"),
    ("params", b'{"plant": {"m": -22}}', "plant.m: must be a number between 0.1 and 10000, got -22"),
    ("params", b'{"plant": {"m": 1e-300}}', "plant.m: must be a number between 0.1 and 10000"),
    ("params", b'{"plant": {"mass": 22}}', "plant: unknown field 'mass'"),
    ("params", b'{"wheels": {}}', "unknown field 'wheels'"),
    ("reset", b'{"q0": [0, 0, 0]}', "q0: must be a list of 5 values"),
    ("reset", b'{"q0": [0, 0, 0, 0, null]}', "q0[4]: must be a finite number"),
    ("reset", b'{"q0": [1e300, 0, 0, 0, 0]}', "q0[0]: must be a number between -1000 and 1000"),
    ("step", b'{"n": -3}', "between 1 and"),
    ("step", b'{"n": 1.5}', "n: must be an integer, not a number"),
    ("rate", b'{"factor": -1}', "between 0 and"),
    ("rate", b'{"factor": 1e-300}', "factor: must be 0 (as fast as possible) or between 0.01 and 1000"),
    ("rate", b'{"factor": 1e-6}', "factor: must be 0 (as fast as possible) or between 0.01 and 1000"),
    ("rate", b'{"factor": "max"}', "factor: must be a number, not a text"),
    ("pause", b"[]", "must be an object, not a list"),
]


@pytest.fixture(scope="module")
def live():
    """One server at rate 1 and a client, shared by the bad-input tests."""
    with running_server(scenario="table3", rate=1.0) as server, _client(server) as client:
        yield server, client


@pytest.mark.parametrize(("verb", "raw", "message"), BAD_OVER_ZENOH, ids=[f"{v}-{i}" for i, (v, _, _) in
                                                                            enumerate(BAD_OVER_ZENOH)])
def test_bad_input_over_zenoh_is_refused_and_changes_nothing(live, verb, raw, message):
    server, client = live
    before = client.info()
    reply = client.request(verb, raw)
    assert reply["ok"] is False and message in reply["error"]
    with pytest.raises(TwinClientError, match=re.escape(message)):
        client.call(verb, raw)
    after = wait_for(lambda: (i := client.info())["k"] > before["k"] and i, what="the clock to move on")
    assert _static(after) == _static(before)  # nothing changed, and the server keeps stepping
    assert server.running


def test_a_wildcard_query_reaches_every_robot_and_is_answered(live):
    server, _ = live
    with open_session(connect=server.config.listen) as z:
        replies = [json.loads(r.ok.payload.to_bytes()) for r in z.get("omnitwin/*/info", timeout=30) if r.ok]
        assert [r["robot"] for r in replies] == ["robot0"]
        replies = [r for r in z.get("omnitwin/robot0/cmd/*", timeout=30)]
        assert len(replies) == 1
        reply = json.loads(replies[0].ok.payload.to_bytes())
        assert reply["ok"] is False and "unknown verb '*'" in reply["error"]


def test_an_unserved_robot_gets_a_clear_client_error(live):
    server, _ = live
    with pytest.raises(TwinClientError, match="no twin serves robot 'ghost'"):
        TwinClient(connect=server.config.listen[0], robot="ghost", timeout=0.5)
    with TwinClient(connect=server.config.listen[0], robot="ghost", wait=False) as ghost:
        with pytest.raises(TwinClientError, match="no twin answers on omnitwin/ghost/cmd/pause"):
            ghost.pause()


def test_liveliness_tokens_mark_every_served_robot():
    with running_server(robots=3, rate=0.0, paused=True) as server, _client(server) as client:
        assert client.robots() == ["robot0", "robot1", "robot2"]
        with open_session(connect=server.config.listen) as z:
            seen: list[str] = []
            gone: list[str] = []
            z.liveliness().declare_subscriber(
                protocol.ALIVE_ALL, lambda s: (gone if s.kind == zenoh.SampleKind.DELETE else seen).append(
                    str(s.key_expr)), history=True)
            # The tokens already there, reported to the new subscriber: it is in place.
            wait_for(lambda: len(seen) == 3, what="the three tokens seen by the subscriber")
            assert sorted(seen) == [protocol.alive_key(f"robot{i}") for i in range(3)]
            server.stop()
            wait_for(lambda: len(gone) == 3, what="the tokens to go")
        assert sorted(gone) == [protocol.alive_key(f"robot{i}") for i in range(3)]


# -- the library without Zenoh ------------------------------------------------------------------------


def _local(**kw) -> TwinServer:
    return TwinServer(ServerConfig(zenoh=False, **kw))


def test_submit_is_the_one_command_path_and_info_reports_the_configuration():
    with _local(scenario="table2", rate=0.0, paused=True) as server:
        info = server.info("robot0")
        jsonschema.validate(info, protocol.INFO_SCHEMA)
        assert info["scenario"] == "table2" and info["period"] == T and info["clock"] == "paused"
        assert info["plant"]["params"]["k1"] == 1.0 and info["gains"] == {"kp": [1.0] * 3, "kv": [2.0] * 3}
        assert info["trajectory"]["name"] == "table2" and info["trajectory"]["frame"] == "world"
        assert server.submit("robot0", "gains", {"kp": [2, 2, 2]}).result(30)["ok"]
        assert server.info("robot0")["gains"]["kp"] == [2.0] * 3
        bad = server.submit("robot9", "pause", {}).result(30)
        assert not bad["ok"] and "unknown robot 'robot9'" in bad["error"]
        bad = server.submit("robot0", "gains", {"kp": float("nan")}).result(30)
        assert not bad["ok"] and "finite" in bad["error"]
        with pytest.raises(KeyError, match="robot9"):
            server.info("robot9")


def test_observers_see_every_tick_and_a_raising_one_is_removed():
    seen: list[Snapshot] = []
    calls = {"bad": 0}

    def bad(snapshot: Snapshot) -> None:
        calls["bad"] += 1
        raise RuntimeError("observer bug")

    with _local(scenario="table3", rate=0.0, paused=True) as server:
        server.add_observer(bad)
        server.add_observer(seen.append)
        server.submit("robot0", "step", {"n": 30}).result(30)
        wait_for(lambda: any(s.k == 30 for s in seen), what="k = 30")
        assert server.running and calls["bad"] == 1
    snap = next(s for s in seen if s.k == 30)
    assert snap.robot_ids == ("robot0",) and snap.sample.q.shape == (1, 5) and snap.sample.xd.shape == (1, 3)
    assert snap.t == pytest.approx(30 * T) and not snap.sample.q.flags.writeable
    ks = [s.k for s in seen]
    assert ks == sorted(ks) and set(range(ks[0], 31)) <= set(ks)
    seqs = [s.seq for s in seen]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))


def test_step_in_progress_refuses_another_and_pause_interrupts_it():
    with _local(scenario="table3", rate=1.0, paused=True) as server:
        long = server.submit("robot0", "step", {"n": 1000})
        wait_for(lambda: server.info("robot0")["clock"] == "stepping", what="the long step under way")
        again = server.submit("robot0", "step", {"n": 1}).result(30)
        assert not again["ok"] and "in progress" in again["error"]
        assert server.submit("robot0", "pause").result(30)["ok"]
        reply = long.result(30)
        assert reply["ok"] and reply["completed"] is False and reply["k"] < 1000


def test_stop_answers_pending_commands_and_duration_ends_the_loop():
    server = _local(scenario="table3", rate=0.0, duration=0.5)
    server.start()
    assert server.wait(10)
    assert server.latest().k == 25 and server.latest().t == pytest.approx(0.5)
    late = server.submit("robot0", "pause").result(30)
    assert not late["ok"] and "stopped" in late["error"]
    server.stop()
    with _local(rate=1.0, paused=True) as server:
        pending = server.submit("robot0", "step", {"n": 10_000})
    reply = pending.result(30)
    assert reply["ok"] is False and "stopped" in reply["error"]


def test_bad_configurations_are_refused_before_anything_starts():
    for kw, message in [({"scenario": "loop"}, "unknown scenario"), ({"robots": 0}, "positive integer"),
                        ({"robot_ids": ["a", "a"]}, "distinct"), ({"robot_ids": ["a/b"]}, "invalid robot id"),
                        ({"rate": -1}, "rate"), ({"kp": [1, -1, 1]}, "positive"), ({"period": 0}, "period"),
                        ({"duration": float("nan")}, "duration"), ({"robots": 10**8}, "robots must be at most 20000"),
                        ({"substeps": 10**8}, "substeps must be at most 100")]:
        with pytest.raises(ValueError, match=message):
            _local(**kw)


def test_robot_ids_can_be_chosen():
    with _local(robot_ids=["alpha", "beta"], rate=0.0, paused=True) as server:
        assert server.robot_ids == ["alpha", "beta"]
        assert server.submit("beta", "gains", {"kv": 3}).result(30)["gains"]["kv"] == [3.0] * 3
        assert server.info("alpha")["gains"]["kv"] == [2.6] * 3
