"""Replays: a recording's states published back on their keys (real Zenoh on loopback), the
player's clock (speed, pause, step, reset), the viewer fed by a replay, clear CLI errors."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.serving import endpoint, free_port, start_process
from tests.waiting import wait_for
from twin.cli import main
from twin.infra import open_session
from twin.io.recording import open_recording
from twin.io.replay import Player, ReplayError
from twin.protocol import State


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """2 s of table2 (101 instants) recorded by the simulator."""
    path = tmp_path_factory.mktemp("replay") / "table2.mcap"
    assert main(["simulate", "table2", "--duration", "2", "--record", str(path)]) == 0
    return path


def start_replay(path: Path, *extra: str) -> tuple[subprocess.Popen, str]:
    """``omnitwin replay`` as a subprocess on a free loopback port (retried if it is taken)."""
    proc, port = start_process(lambda port: ["replay", str(path), "--no-viewer", "--listen", endpoint(port), *extra],
                               ready="omnitwin replay:")
    return proc, endpoint(port)


def query(session, key: str, payload: bytes | None = None) -> dict:
    replies = [r.ok.payload.to_bytes() for r in session.get(key, payload=payload, timeout=30) if r.ok is not None]
    assert len(replies) == 1, f"{key}: {replies}"
    return json.loads(replies[0])


@pytest.mark.timeout(120)
def test_replay_publishes_the_recorded_states_on_their_keys(recorded: Path) -> None:
    proc, where = start_replay(recorded, "--paused", "--speed", "0")
    got: list[tuple[str, dict]] = []
    try:
        with open_session(connect=where, mode="client") as z:
            (replay_zid,) = z.info.peers_zid()  # a client opens once it is linked to the replay
            sub = z.declare_subscriber("omnitwin/*/state",
                                       lambda s: got.append((str(s.key_expr), json.loads(s.payload.to_bytes()))))
            # The query follows the subscriber's declaration on the same link (declarations go
            # at Zenoh's control priority, ahead of queries): its reply says the replay has the
            # subscription, so no state it publishes from now on passes it by.
            info = query(z, "omnitwin/robot0/info")
            assert info["clock"] == "paused" and info["replay"]["file"] == str(recorded)
            assert info["scenario"] == "table2"
            assert query(z, "omnitwin/robot0/cmd/resume")["ok"]
            assert proc.wait(60) == 0
            # The link's close is read after every byte the replay sent on it: once this session
            # has seen the link go, every state the replay published has arrived, or never will.
            wait_for(lambda: replay_zid not in list(z.info.peers_zid()), what="the link to the replay to close")
            sub.undeclare()
    finally:
        if proc.poll() is None:
            proc.kill()
    recorded_states = [r.data for r in open_recording(recorded).states()]
    assert {key for key, _ in got} == {"omnitwin/robot0/state"}
    assert [s["seq"] for _, s in got] == list(range(101)), "every state once, in order"
    import jsonschema

    from twin.protocol import STATE_SCHEMA

    jsonschema.validate(got[0][1], STATE_SCHEMA)  # the replay flag is part of the state's schema
    for (_, replayed), original in zip(got, recorded_states):
        assert replayed.pop("replay") is True
        assert replayed == original
    State.from_json(json.dumps(got[0][1]))  # the protocol's own shape


def test_player_speed_paces_ticks_by_their_recorded_time(recorded: Path) -> None:
    rec = open_recording(recorded)
    times = []
    for speed in (4.0, 8.0):
        player = Player(rec, speed=speed)
        t0 = time.monotonic()
        player.start()
        assert player.wait(20)
        times.append(time.monotonic() - t0)
        assert player.played == 101 and player.error is None
    # 2 s recorded: 0.5 s at speed 4, 0.25 s at 8 (plus start-up); never faster than the recording
    assert times[0] >= 0.5 - 0.02 and times[1] >= 0.25 - 0.02
    assert times[0] < 3.0 and times[1] < times[0]


def test_player_pause_step_reset_and_refusals(recorded: Path) -> None:
    rec = open_recording(recorded)
    snapshots = []
    player = Player(rec, speed=0, paused=True)
    player.add_observer(snapshots.append)
    with player:
        # The player's thread clears its wake event only in its paused wait (at speed 0 it has
        # no other wait): once it has cleared one set here, it has held the first tick back.
        player._wake.set()
        wait_for(lambda: not player._wake.is_set(), what="the player's thread holding the first tick")
        assert player.played == 0 and not snapshots, "paused at the first tick"
        reply = player.submit("robot0", "step", {"n": 5}).result(5)
        assert reply["ok"] and reply["completed"]
        assert player.played == 5 and [s.seq for s in snapshots] == [0, 1, 2, 3, 4]
        assert snapshots[-1].sample.q.shape == (1, 5) and snapshots[-1].t == pytest.approx(0.08)
        assert player.submit("robot0", "rate", {"factor": -1}).result(5)["ok"] is False
        refused = player.submit("robot0", "gains", {"kp": [1, 1, 1], "kv": [2, 2, 2]}).result(5)
        assert refused["ok"] is False and "replay" in refused["error"]
        assert player.submit("nobody", "pause").result(5)["ok"] is False
        reset = player.submit("robot0", "reset").result(5)
        assert reset["ok"] and (reset["k"], reset["t"]) == (0, 0.0), f"the reply says where it went back to: {reset}"
        assert player.submit("robot0", "step", {"n": 2}).result(5)["ok"]
        assert [s.seq for s in snapshots][-2:] == [0, 1], "reset went back to the first tick"
        assert player.submit("robot0", "resume").result(5)["ok"]
        assert player.wait(10)
    assert snapshots[-1].seq == 100


def test_player_refuses_robots_it_does_not_have(recorded: Path, tmp_path: Path) -> None:
    with pytest.raises(ReplayError, match="no robot ghost"):
        Player(open_recording(recorded), robots=["ghost"])
    empty = tmp_path / "empty.mcap"
    from twin.io.recording import RecordingWriter

    RecordingWriter(empty).close()
    with pytest.raises(ReplayError, match="no state messages"):
        Player(open_recording(empty))


@pytest.mark.timeout(60)
def test_replay_into_the_viewer(recorded: Path) -> None:
    from twin.viewer import Viewer, ViewerConfig

    player = Player(open_recording(recorded), speed=4.0)
    viewer = Viewer(player, ViewerConfig(host="127.0.0.1", port=free_port())).start()
    try:
        player.start()
        assert player.wait(20)
        wait_for(lambda: viewer.updates > 0, what="a viewer update")
        assert viewer.scene is not None and viewer.scene.poses is not None
        assert viewer.scene.poses.platform_pos.shape == (1, 3)
    finally:
        player.stop()
        viewer.stop()


def test_cli_replay_errors_are_clear(tmp_path: Path, recorded: Path, capsys: pytest.CaptureFixture) -> None:
    bad = tmp_path / "notes.mcap"
    bad.write_text("not a recording")
    assert main(["replay", str(bad), "--no-viewer", "--no-zenoh"]) == 2
    assert "not an MCAP file" in capsys.readouterr().err
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(recorded.read_bytes()[:-100])
    assert main(["replay", str(cut), "--no-viewer", "--no-zenoh"]) == 2
    assert "--recover" in capsys.readouterr().err
    assert main(["replay", str(cut), "--no-viewer", "--no-zenoh", "--recover", "--speed", "0"]) == 0
    assert main(["replay", str(recorded), "--no-viewer", "--no-zenoh", "--speed", "-1"]) == 2


@pytest.mark.timeout(60)
def test_replay_stops_cleanly_on_sigterm(recorded: Path) -> None:
    proc, where = start_replay(recorded, "--loop")
    try:
        with open_session(connect=where, mode="client") as z:  # playing, not only started
            wait_for(lambda: query(z, "omnitwin/robot0/info")["replay"]["played"] > 10, what="ten ticks played")
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(30) == 0
        wait_for(lambda: any("played" in line for line in proc.lines), what="the replay's last line read")
    finally:
        if proc.poll() is None:
            proc.kill()


@pytest.mark.timeout(60)
def test_replay_says_when_nothing_answers_where_it_connects(recorded: Path) -> None:
    nobody = endpoint(free_port())
    proc, _ = start_replay(recorded, "--loop", "--connect", nobody)
    try:
        assert any(f"nothing answers at {nobody} yet" in line for line in proc.lines), proc.lines
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(30) == 0


def test_step_from_another_thread_waits_for_its_ticks(recorded: Path) -> None:
    player = Player(open_recording(recorded), speed=0, paused=True)
    with player:
        results = []
        thread = threading.Thread(target=lambda: results.append(player.submit("robot0", "step", {"n": 50}).result(30)))
        thread.start()
        thread.join(60)
        assert results and results[0]["ok"] and player.played == 50


def start_in_a_terminal(recorded: Path, attempts: int = 5) -> tuple[subprocess.Popen, int, str]:
    """``omnitwin replay --paused --loop`` with a pseudo-terminal for its stdin and output, on
    a free loopback port (retried if it is taken); returned once it reads keys: the process,
    the pty's master side and the endpoint."""
    import os
    import pty
    import select

    for _ in range(attempts):
        master, slave = pty.openpty()
        where = endpoint(free_port())
        proc = subprocess.Popen([sys.executable, "-m", "twin", "replay", str(recorded), "--paused", "--loop",
                                 "--no-viewer", "--listen", where], stdin=slave, stdout=slave, stderr=slave)
        os.close(slave)
        out = b""
        deadline = time.monotonic() + 60
        while b"space: pause" not in out and time.monotonic() < deadline:  # it is up and reading keys
            if select.select([master], [], [], 0.5)[0]:
                try:
                    out += os.read(master, 1024)
                except OSError:  # the process exited and closed the terminal
                    break
            elif proc.poll() is not None:
                break
        if b"space: pause" in out:
            return proc, master, where
        if proc.poll() is None:
            proc.kill()
        proc.wait(10)
        os.close(master)
        if b"already in use" not in out:
            raise AssertionError(f"omnitwin replay did not start: {out!r}")
    raise AssertionError("no free port for omnitwin replay")


@pytest.mark.timeout(120)
def test_keys_in_a_terminal_pause_resume_and_quit(recorded: Path) -> None:
    import os

    proc, master, where = start_in_a_terminal(recorded)
    try:
        with open_session(connect=where, mode="client") as z:
            assert query(z, "omnitwin/robot0/info")["clock"] == "paused"
            os.write(master, b" ")
            wait_for(lambda: query(z, "omnitwin/robot0/info")["clock"] == "running", what="space resumes")
            os.write(master, b"+")
            wait_for(lambda: query(z, "omnitwin/robot0/info")["rate"] == 2.0, what="+ doubles the speed")
            os.write(master, b" ")
            wait_for(lambda: query(z, "omnitwin/robot0/info")["clock"] == "paused", what="space pauses")
            os.write(master, b"q")
            assert proc.wait(30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(master)


def test_a_damaged_message_ends_the_replay_with_one_line_and_no_traceback(recorded: Path, tmp_path: Path) -> None:
    """A recording whose 10th state is not text (a disk's or a copy's damage) replays up to it and
    then says so in one line, exit 2, as ``convert`` and ``identify`` do; no traceback."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    damaged = tmp_path / "damaged.mcap"
    with recorded.open("rb") as src, damaged.open("wb") as dst:
        reader, writer = make_reader(src), Writer(dst)
        writer.start(profile=reader.get_header().profile, library="test")
        for record in reader.iter_metadata():
            writer.add_metadata(record.name, record.metadata)
        schemas, channels, states = {}, {}, 0
        for schema, channel, message in reader.iter_messages():
            if schema is not None and schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = writer.register_channel(channel.topic, channel.message_encoding,
                                                               schemas.get(channel.schema_id, 0), channel.metadata)
            data = message.data
            if channel.topic.endswith("/state"):
                states += 1
                if states == 10:
                    data = data[:20] + b"\xea\xff" + data[22:]
            writer.add_message(channels[channel.id], message.log_time, data, message.publish_time, message.sequence)
        writer.finish()
    proc, _ = start_replay(damaged, "--speed", "0")
    assert proc.wait(30) == 2 and proc.drained.wait(10)
    output = "".join(proc.lines)
    assert "Traceback" not in output, output
    errors = [line for line in output.splitlines() if "error" in line.lower()]
    assert len(errors) == 1 and errors[0].startswith("omnitwin replay: error: the replay failed: "), output
    assert "is not JSON" in errors[0]
