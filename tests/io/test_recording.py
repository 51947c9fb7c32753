"""MCAP recordings: written by ``simulate --record`` and the server's recorder, read back
with the mcap library's own reader and with :func:`twin.recording.open_recording`."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from mcap.reader import make_reader

from tests.serving import endpoint, start_process
from tests.waiting import wait_for
from twin import sim
from twin.cli import main
from twin.io import recording
from twin.io.recorder import Recorder
from twin.io.recording import RecordingError, RecordingWriter, open_recording


@pytest.fixture(scope="module")
def table2_recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("rec") / "table2.mcap"
    assert main(["simulate", "table2", "--duration", "5", "--record", str(path)]) == 0
    return path


def test_simulate_record_holds_every_step_in_order(table2_recording: Path) -> None:
    with open(table2_recording, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        summary = reader.get_summary()
        epoch = int(next(reader.iter_metadata()).metadata["epoch_ns"])
        messages = [(ch.topic, msg.sequence, msg.log_time, json.loads(msg.data))
                    for _, ch, msg in reader.iter_messages(topics=["omnitwin/robot0/state"], log_time_order=False)]
    assert summary is not None
    counts = {summary.channels[k].topic: n for k, n in summary.statistics.channel_message_counts.items()}
    # 5 s at 20 ms, both ends; the Foxglove channels beside: /tf and the tracking numbers every step,
    # /scene's meshes at the start, /trails once per second
    assert counts == {"omnitwin/robot0/state": 251, "/tf": 251, "/robot0/tracking": 251, "/scene": 1, "/trails": 5}
    seqs = [data["seq"] for *_, data in messages]
    assert seqs == list(range(251)), "every step, none lost or reordered"
    assert [s for _, s, _, _ in messages] == seqs  # the MCAP sequence is the state's seq
    # log times: the simulated time from the run's wall start (recorded as epoch_ns, a date of today)
    assert [t for _, _, t, _ in messages] == [epoch + round(k * 0.02 * 1e9) for k in range(251)]
    assert abs(epoch / 1e9 - time.time()) < 3600

    run = sim.run(sim.build("table2"), 5.0)
    q = np.array([data["q"] for *_, data in messages])
    e = np.array([data["e"] for *_, data in messages])
    np.testing.assert_array_equal(q, run.q)
    np.testing.assert_array_equal(e, run.e)


def test_channels_are_json_with_json_schemas_as_foxglove_reads_them(table2_recording: Path) -> None:
    """The twin's own channels and the plot channels; /tf and /scene are Foxglove's protobuf
    (tests/io/test_foxglove.py)."""
    with open(table2_recording, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    assert {c.topic for c in summary.channels.values() if c.message_encoding == "protobuf"} == {"/tf", "/scene",
                                                                                                "/trails"}
    for channel in summary.channels.values():
        if channel.topic in ("/tf", "/scene", "/trails"):
            continue
        assert channel.message_encoding == "json"
        schema = summary.schemas[channel.schema_id]
        assert schema.encoding == "jsonschema"
        assert json.loads(schema.data)["type"] == "object"


def test_open_recording_reports_metadata_and_keys(table2_recording: Path) -> None:
    rec = open_recording(table2_recording)
    assert rec.keys == ["omnitwin/robot0/state", "/tf", "/scene", "/robot0/tracking", "/trails"]
    assert rec.encodings["/tf"] == "protobuf" and rec.encodings["omnitwin/robot0/state"] == "json"
    assert rec.robots == ["robot0"]
    assert rec.message_count == 251 * 3 + 1 + 5 and not rec.truncated
    assert rec.metadata["clock"] == "sim"
    assert rec.metadata["scenario"] == "table2"
    assert float(rec.metadata["period"]) == 0.02
    states = list(rec.states("robot0"))
    assert [s.data["seq"] for s in states] == list(range(251))
    assert list(rec.states("nobody")) == []


def test_truncated_file_gives_a_clear_error_and_recovers_its_complete_part(
        table2_recording: Path, tmp_path: Path) -> None:
    data = table2_recording.read_bytes()
    for cut in (len(data) - 10, len(data) // 2, 40):
        bad = tmp_path / f"cut{cut}.mcap"
        bad.write_bytes(data[:cut])
        with pytest.raises(RecordingError, match=r"is truncated.*recover=True"):
            open_recording(bad)

    # a writer killed mid-run: small chunks flushed, no summary, no footer
    path = tmp_path / "killed.mcap"
    writer = RecordingWriter(path, clock="sim", chunk_size=2048)
    for k in range(500):
        writer.write("omnitwin/r/state", {"seq": k, "t": k * 0.02}, k, k)
    writer._file.flush()  # what reached the disk before the kill
    partial = path.read_bytes()
    writer.close()
    (tmp_path / "partial.mcap").write_bytes(partial)
    with pytest.raises(RecordingError, match="truncated"):
        open_recording(tmp_path / "partial.mcap")
    rec = open_recording(tmp_path / "partial.mcap", recover=True)
    assert rec.truncated
    seqs = [r.data["seq"] for r in rec.states()]
    assert 0 < len(seqs) < 500 and len(seqs) == rec.message_count
    assert seqs == list(range(len(seqs))), "the complete part, in order"


@pytest.mark.parametrize("content, message", [
    (b"", "not an MCAP file: it is empty"),
    (b"t,x,y\n0,0,0\n" * 20, "not an MCAP file"),
    (b"\x89PNG\r\n\x1a\n" + bytes(100), "not an MCAP file"),
])
def test_non_mcap_file_gives_a_clear_error(tmp_path: Path, content: bytes, message: str) -> None:
    path = tmp_path / "run.mcap"
    path.write_bytes(content)
    with pytest.raises(RecordingError, match=message):
        open_recording(path)


def test_missing_file_and_folder_give_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="no such recording"):
        open_recording(tmp_path / "nothing.mcap")
    with pytest.raises(RecordingError, match="is a folder"):
        open_recording(tmp_path)


def test_cli_record_to_unwritable_place_is_a_clean_error(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["simulate", "line", "--duration", "0.1", "--record", str(blocker / "run.mcap")]) == 2
    assert f"--record: cannot write {blocker / 'run.mcap'}: not a folder: {blocker}" in capsys.readouterr().err


def test_writer_keeps_published_bytes_and_refuses_nan(tmp_path: Path) -> None:
    path = tmp_path / "bytes.mcap"
    payload = b'{"seq": 7, "t": 0.14, "note": "as published"}'
    with RecordingWriter(path) as writer:
        writer.write("omnitwin/a/state", payload, 1, 7)
        writer.write_command("a", "gains", {"kp": [1, 1, 1]}, {"ok": False, "error": "kv missing"}, 2, t=0.14)
        writer.write("omnitwin/a/hw/dac", {"seq": 0, "v": [0.0, 0.0, 0.0, 0.0]}, 3)
        with pytest.raises(ValueError):
            writer.write("omnitwin/a/state", {"seq": 8, "t": float("nan")}, 4, 8)
    with open(path, "rb") as fh:
        raw = [msg.data for _, _, msg in make_reader(fh).iter_messages(log_time_order=False)]
    assert raw[0] == payload
    rec = open_recording(path)
    assert rec.keys == ["omnitwin/a/state", "omnitwin/a/cmd/gains", "omnitwin/a/hw/dac"]
    kinds = [r.kind for r in rec.records()]
    assert kinds == ["state", "command", "hw/dac"]
    command = next(rec.records(kinds=["command"])).data
    assert command == {"verb": "gains", "request": {"kp": [1, 1, 1]}, "reply": {"ok": False, "error": "kv missing"},
                       "t": 0.14}
    assert rec.schemas["omnitwin/a/cmd/gains"]["required"] == ["verb", "request", "reply"]


def test_key_helpers() -> None:
    assert recording.key_kind("omnitwin/r1/state") == "state"
    assert recording.key_kind("omnitwin/r1/cmd/pause") == "command"
    assert recording.key_kind("omnitwin/r1/hw/counts") == "hw/counts"
    assert recording.robot_of("omnitwin/r1/plant/torque") == "r1"
    assert recording.robot_of("elsewhere") is None


@pytest.mark.timeout(30)
def test_recorder_never_blocks_its_producer_and_loses_nothing(tmp_path: Path) -> None:
    """The observer call only queues: while the writer thread is stuck (a disk that hangs),
    a producer feeding it from another thread still gets through every call, and once the
    writer moves again every snapshot is written, in order."""
    path = tmp_path / "fleet.mcap"
    robots = ["a", "b", "c"]
    disk = threading.Event()

    def encode(snap: SimpleNamespace):
        disk.wait()  # the writer thread is held here until the "disk" answers
        for i, rid in enumerate(robots):
            yield f"omnitwin/{rid}/state", {"seq": snap.seq, "t": snap.t, "q": [float(i)] * 5}, snap.seq

    recorder = Recorder(RecordingWriter(path, metadata={"robots": ",".join(robots)}), encode)
    n = 3000

    def produce() -> None:
        for k in range(n):
            recorder.observe(SimpleNamespace(seq=k, t=k * 0.02))
            if k == n // 2:
                recorder.command("b", "pause", None, {"ok": True}, t=k * 0.02)

    producer = threading.Thread(target=produce)
    producer.start()
    producer.join(10)
    assert not producer.is_alive(), "the producer was held up by a stuck writer"
    assert recorder.pending >= n, "nothing written while the disk hangs: all of it queued"
    disk.set()
    recorder.close()
    assert recorder.error is None and recorder.gaps == 0
    rec = open_recording(path)
    assert rec.message_count == 3 * n + 1
    for rid in robots:
        assert [r.data["seq"] for r in rec.states(rid)] == list(range(n))
    (command,) = rec.records(kinds=["command"])
    assert command.key == "omnitwin/b/cmd/pause" and command.data["reply"] == {"ok": True}
    kinds = [r.kind for r in rec.records()]
    assert kinds.index("command") == 3 * (n // 2 + 1), "the command lands between the ticks it came between"


def test_recorder_counts_a_gap_in_sequence_numbers(tmp_path: Path) -> None:
    recorder = Recorder(RecordingWriter(tmp_path / "gap.mcap"),
                        lambda s: [("omnitwin/a/state", {"seq": s.seq}, s.seq)])
    for k in (0, 1, 2, 4, 5):
        recorder.observe(SimpleNamespace(seq=k, t=0.0))
    recorder.close()
    assert recorder.gaps == 1
    assert [r.sequence for r in open_recording(tmp_path / "gap.mcap").records()] == [0, 1, 2, 4, 5]


def test_simulated_states_have_the_protocol_shape(table2_recording: Path) -> None:
    from twin.protocol import State

    rec = open_recording(table2_recording)
    first = next(rec.states())
    state = State.from_json(json.dumps(first.data))
    assert state.robot == "robot0" and state.seq == 0 and state.period == 0.02 and state.rate == 0.0
    from twin.protocol import STATE_SCHEMA

    assert rec.schemas["omnitwin/robot0/state"] == STATE_SCHEMA




@pytest.mark.timeout(90)
def test_serve_record_holds_every_tick_and_every_command(tmp_path: Path) -> None:
    """A real server subprocess at full speed for a fleet of 3, commanded over Zenoh while it
    records; read back with the mcap reader: every tick of every robot, in order, no gaps,
    each command with its reply, the info at start and stop."""
    import signal

    from twin.infra import open_session

    path = tmp_path / "served.mcap"
    proc, port = start_process(lambda port: [
        "serve", "--no-viewer", "--listen", endpoint(port), "--robot-ids", "r0,r1,r2", "--scenario", "table2",
        "--rate", "0", "--paused", "--record", str(path)])
    where = endpoint(port)
    try:
        with open_session(connect=where, mode="client") as z:
            def ask(key: str, payload: bytes | None = None) -> dict:
                (reply,) = [json.loads(r.ok.payload.to_bytes()) for r in z.get(key, payload=payload, timeout=10)
                            if r.ok is not None]
                return reply

            assert ask("omnitwin/r1/cmd/gains", b'{"kp": [2, 2, 2], "kv": [3, 3, 3]}')["ok"]
            assert ask("omnitwin/r2/cmd/gains", b'{"kp": [-1, 2, 2], "kv": [3, 3, 3]}')["ok"] is False
            assert ask("omnitwin/r0/cmd/step", b'{"n": 40}')["ok"]
            assert ask("omnitwin/r0/cmd/resume")["ok"]
            wait_for(lambda: ask("omnitwin/r0/info")["k"] >= 1000, timeout=60, what="k = 1000")  # as fast as possible
            assert ask("omnitwin/r0/cmd/pause")["ok"]
            # a controller's D/A voltages on the hardware keys are recorded beside the states
            for seq in range(3):
                z.put("omnitwin/r1/hw/dac", json.dumps({"seq": seq, "v": [0.5, -0.5, 0.25, 0.0]}))
            # The query follows the puts on the same link, at the same priority: once it is
            # answered, the server has taken the three puts (and handed them to its recorder).
            assert ask("omnitwin/r1/info")["robot"] == "r1"
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(20)
    wait_for(lambda: any("recorded" in line for line in proc.lines), what="serve's last line read")
    assert proc.returncode == 0, "".join(proc.lines)

    with open(path, "rb") as fh:
        messages = [(ch.topic, msg.sequence, json.loads(msg.data))
                    for _, ch, msg in make_reader(fh).iter_messages(log_time_order=False)
                    if ch.topic.startswith("omnitwin/")]
    by_robot: dict[str, list[int]] = {}
    for topic, sequence, data in messages:
        if topic.endswith("/state"):
            assert data["seq"] == sequence
            by_robot.setdefault(data["robot"], []).append(data["seq"])
    assert sorted(by_robot) == ["r0", "r1", "r2"]
    n = len(by_robot["r0"])
    assert n > 100
    for seqs in by_robot.values():
        assert seqs == list(range(n)), "every tick of every robot, none lost or reordered"
    commands = [(topic, data) for topic, _, data in messages if "/cmd/" in topic]
    assert [t for t, _ in commands] == ["omnitwin/r1/cmd/gains", "omnitwin/r2/cmd/gains", "omnitwin/r0/cmd/step",
                                        "omnitwin/r0/cmd/resume", "omnitwin/r0/cmd/pause"]
    assert commands[0][1]["request"] == {"kp": [2, 2, 2], "kv": [3, 3, 3]}
    assert commands[0][1]["reply"]["ok"] and commands[0][1]["reply"]["gains"]["kp"] == [2.0, 2.0, 2.0]
    assert commands[1][1]["reply"]["ok"] is False and "kp" in commands[1][1]["reply"]["error"]
    assert commands[2][1]["reply"]["completed"] is True
    infos = [data for topic, _, data in messages if topic == "omnitwin/r1/info"]
    assert len(infos) == 2 and infos[-1]["gains"]["kp"] == [2.0, 2.0, 2.0], "info at start and at stop"
    dac = [(sequence, data) for topic, sequence, data in messages if topic == "omnitwin/r1/hw/dac"]
    assert [s for s, _ in dac] == [0, 1, 2] and dac[0][1]["v"] == [0.5, -0.5, 0.25, 0.0]
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    schemas = {ch.topic: json.loads(summary.schemas[ch.schema_id].data) for ch in summary.channels.values()
               if ch.message_encoding == "json"}
    from twin.protocol import HW_SCHEMAS, STATE_SCHEMA

    assert schemas["omnitwin/r1/hw/dac"] == HW_SCHEMAS["hw/dac"] and schemas["omnitwin/r0/state"] == STATE_SCHEMA
    ks = [data["k"] for topic, _, data in messages if topic == "omnitwin/r0/state"]
    assert ks == sorted(ks) and 40 in ks, "the clock's instants in order, the step of 40 periods among them"


def test_a_failing_disk_is_reported_and_never_raises_in_the_producer(tmp_path: Path) -> None:
    def encode(snap: SimpleNamespace):
        if snap.seq == 3:
            raise OSError(28, "No space left on device")
        yield "omnitwin/a/state", {"seq": snap.seq}, snap.seq

    recorder = Recorder(RecordingWriter(tmp_path / "full.mcap"), encode)
    for k in range(10):
        recorder.observe(SimpleNamespace(seq=k, t=0.0))  # never raises, whatever the writer does
    recorder.close()
    assert isinstance(recorder.error, OSError) and "No space" in str(recorder.error)
    assert [r.sequence for r in open_recording(tmp_path / "full.mcap").records()] == [0, 1, 2]
