"""``--record-profile`` and ``omnitwin convert`` from the command line: a replay recorded in both
profiles, read back with the mcap library and rosbags; a bad input is a one-line error."""

from __future__ import annotations

from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader

from twin.cli import main
from twin.io.recording import open_recording

pytestmark = pytest.mark.timeout(120)


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("profiles") / "table2.mcap"
    assert main(["simulate", "table2", "--duration", "1", "--record", str(path)]) == 0
    return path


def test_replay_record_keeps_the_states_and_adds_the_foxglove_channels(recording: Path, tmp_path: Path) -> None:
    out = tmp_path / "again.mcap"
    assert main(["replay", str(recording), "--no-zenoh", "--no-viewer", "--speed", "0", "--record", str(out)]) == 0
    rec = open_recording(out)
    assert rec.metadata["clock"] == "wall" and rec.metadata["source"] == "replay"
    original = [r.data["q"] for r in open_recording(recording).states("robot0")]
    replayed = list(rec.states("robot0"))
    assert [r.data["q"] for r in replayed] == original and all(r.data["replay"] for r in replayed)
    assert {"/tf", "/scene", "/robot0/tracking"} <= set(rec.keys)


def test_replay_record_as_a_ros2_bag(recording: Path, tmp_path: Path) -> None:
    out = tmp_path / "again-ros2.mcap"
    assert main(["replay", str(recording), "--no-zenoh", "--no-viewer", "--speed", "0", "--record", str(out),
                 "--record-profile", "ros2"]) == 0
    with AnyReader([out]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts["/robot0/odom"] == counts["/clock"] == 51


def test_convert_refuses_what_is_not_a_recording(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not mcap at all")
    assert main(["convert", str(bad), str(tmp_path / "out.mcap")]) != 0
    err = capsys.readouterr().err.strip()
    assert err.startswith("omnitwin convert: error:") and "not an MCAP file" in err and "\n" not in err
