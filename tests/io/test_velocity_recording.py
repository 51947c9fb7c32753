"""Velocity mode in recordings: a recorded server run keeps each tick's ``motion`` and
``deadman`` and replays them; a recording made before those fields existed still replays,
as trajectory mode."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from twin import protocol
from twin.io.recorder import record_server
from twin.io.recording import RecordingWriter, open_recording
from twin.io.replay import Player
from twin.service import encode_snapshot
from twin.service.config import ServerConfig
from twin.service.server import TwinServer

pytestmark = pytest.mark.timeout(120)


def test_a_recorded_run_keeps_the_motion_and_the_deadman_and_replays_them(tmp_path: Path) -> None:
    path = tmp_path / "velocity.mcap"
    server = TwinServer(ServerConfig(zenoh=False, rate=0.0, paused=True))
    recorder = record_server(server, path)
    with server:
        assert server.submit("robot0", "step", {"n": 5}).result(30)["ok"]
        assert server.submit("robot0", "velocity", {"vx": 0.1, "deadman": 0.2}).result(30)["ok"]
        assert server.submit("robot0", "step", {"n": 20}).result(30)["ok"]  # 0.4 s: the deadman runs out at 0.2 s
        assert server.submit("robot0", "trajectory", {"name": "spin"}).result(30)["ok"]
        assert server.submit("robot0", "step", {"n": 2}).result(30)["ok"]
    recorder.close()
    rec = open_recording(path)
    by_k = {r.data["k"]: r.data for r in rec.states("robot0")}
    assert by_k[4]["motion"] == "trajectory" and by_k[4]["deadman"] is False
    assert by_k[6]["motion"] == "velocity" and by_k[6]["deadman"] is False
    assert by_k[15]["deadman"] is True and by_k[14]["deadman"] is False  # stop at k = 5 + 0.2 s / 20 ms
    assert by_k[27]["motion"] == "trajectory" and by_k[27]["deadman"] is False
    assert protocol.cmd_key("robot0", "velocity") in rec.keys  # the command and its reply are recorded
    snapshots = {}
    player = Player(rec, speed=0.0)
    for tick in player.ticks():
        snap = player.snapshot(tick)
        snapshots[snap.k] = snap
    assert snapshots[6].motion == ("velocity",) and snapshots[15].deadman == (True,)
    assert snapshots[27].motion == ("trajectory",) and snapshots[27].deadman == (False,)


def test_a_recording_without_the_fields_replays_as_trajectory_mode(tmp_path: Path) -> None:
    path = tmp_path / "older.mcap"
    server = TwinServer(ServerConfig(zenoh=False, rate=0.0, paused=True))
    with server:
        assert server.submit("robot0", "step", {"n": 3}).result(30)["ok"]
        state = json.loads(encode_snapshot(server.latest())[0])
    for name in ("motion", "deadman"):
        del state[name]  # what a recording made before velocity mode holds
    writer = RecordingWriter(path, metadata={"period": "0.02", "robots": "robot0"})
    for k in range(3):
        writer.write(protocol.state_key("robot0"), {**state, "k": k, "seq": k, "t": 0.02 * k}, log_time=k + 1,
                     sequence=k)
    writer.close()
    rec = open_recording(path)
    assert all("motion" not in r.data for r in rec.states())
    protocol.State.from_json(json.dumps(state))  # still a valid state: the fields are optional
    player = Player(rec, speed=0.0)
    snaps = [player.snapshot(tick) for tick in player.ticks()]
    assert len(snaps) == 3
    assert all(s.motion == ("trajectory",) and s.deadman == (False,) for s in snaps)
