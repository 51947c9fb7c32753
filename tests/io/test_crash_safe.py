"""Crash safety of recordings: a recorder killed with ``kill -9`` loses at most the writer's
flush bound (``flush_after``, 0.5 s of wall time), and what it leaves reads to its last
complete record with the standard ``mcap`` reader in stream mode, without omnitwin's own
recovery code, as well as with ``open_recording(..., recover=True)``."""

from __future__ import annotations

import io
import struct
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
from mcap.exceptions import EndOfFile
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader

from tests.serving import endpoint, start_process, wait_for
from twin.io.recorder import Recorder
from twin.io.recording import MAGIC, RecordingError, RecordingWriter, open_recording

# what the standard reader raises where a file is cut: EndOfFile when a record's body (a chunk's
# compressed data, say) stops short, struct.error when a fixed-size field does
CUT_ERRORS = (EndOfFile, struct.error)


def stream_read(source: Path | bytes, live: bool = False) -> tuple[list[tuple[str, Message]], BaseException | None]:
    """Every message the standard ``mcap`` StreamReader yields, with its topic, and what it
    raised at the end (None if the file ended with its footer). ``live``: the file is being
    written as it is read, so a chunk may be caught half-written and then completed under the
    reader, which then fails to decompress it: any error ends the read."""
    fh = open(source, "rb") if isinstance(source, Path) else io.BytesIO(source)
    channels: dict[int, str] = {}
    messages: list[tuple[str, Message]] = []
    with fh:
        try:
            for record in StreamReader(fh).records:
                if isinstance(record, Channel):
                    channels[record.id] = record.topic
                elif isinstance(record, Message):
                    messages.append((channels[record.channel_id], record))
        except CUT_ERRORS as exc:
            return messages, exc
        except Exception as exc:
            if not live:
                raise
            return messages, exc
    return messages, None


def seqs_on_disk(path: Path) -> list[int]:
    return [m.sequence for _, m in stream_read(path)[0]]


class FakeClock:
    """A monotonic clock the test moves by hand [s]."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_writer_hands_every_message_to_the_os_within_the_bound(tmp_path: Path) -> None:
    """With a fake clock: after every write, each message written ``flush_after`` ago or more
    is in the file as another process sees it (read with the standard StreamReader), in
    order; a quiet stream is flushed by ``flush_if_due``; chunks are not closed sooner."""
    path = tmp_path / "bound.mcap"
    clock = FakeClock()
    writer = RecordingWriter(path, flush_after=0.5, monotonic=clock)
    kinds: list[str] = []
    with open(path, "rb") as fh, pytest.raises(CUT_ERRORS):
        for record in StreamReader(fh).records:
            kinds.append(type(record).__name__)
    assert kinds == ["Header", "Metadata"], "the header and the metadata are in the file at once"
    written_at: list[float] = []
    period = 0.02
    n = 200  # 4 s of one robot
    for k in range(n):
        clock.t = 100.0 + k * period
        writer.write("omnitwin/r/state", {"seq": k, "t": k * period}, k * 20_000_000, k)
        written_at.append(clock.t)
        on_disk = seqs_on_disk(path)
        assert on_disk == list(range(len(on_disk))), "a prefix, in order"
        due = [j for j, w in enumerate(written_at) if clock.t - w >= 0.5]
        assert len(on_disk) >= len(due), f"at write {k}, a message older than 0.5 s is not in the file"
    assert writer.flushes <= n * period / 0.5 + 1, "no more flushes than the bound needs"

    # nothing more comes: flush_if_due says when the rest is due, and flushes it then
    pending = n - len(seqs_on_disk(path))
    assert pending > 0
    wait = writer.flush_if_due()
    assert wait is not None and 0 < wait <= 0.5 and len(seqs_on_disk(path)) == n - pending
    clock.t += wait
    assert writer.flush_if_due() is None and seqs_on_disk(path) == list(range(n))
    assert writer.flush_if_due() is None, "nothing waits"

    # the unclosed file as a killed writer leaves it: the standard reader yields every message
    messages, error = stream_read(path)
    assert [m.sequence for _, m in messages] == list(range(n)) and error is not None
    writer.close()
    rec = open_recording(path)
    assert not rec.truncated and rec.message_count == n


def test_a_full_chunk_reaches_the_os_whole(tmp_path: Path) -> None:
    """Without a time bound, a chunk closed by its size is in the file at once, all of it
    (not partly left in the file object's buffer): the file ends at a complete record."""
    path = tmp_path / "chunks.mcap"
    writer = RecordingWriter(path, chunk_size=2048, flush_after=None)
    payload = {"seq": 0, "pad": "x" * 40}
    per_chunk = 2048 // len(str(payload)) + 1
    for k in range(300):
        writer.write("omnitwin/r/state", {**payload, "seq": k}, k, k)
        on_disk = seqs_on_disk(path)
        assert on_disk == list(range(len(on_disk)))
        assert k + 1 - len(on_disk) <= per_chunk, "only the open chunk is not in the file"
    writer.close()


def test_a_cut_anywhere_reads_to_the_last_complete_record(tmp_path: Path) -> None:
    """A file cut at any byte (a kill in the middle of writing a chunk, say) is read by the
    standard StreamReader up to its last complete record: every message of every chunk that
    ends before the cut, in order, and only then an error. ``NonSeekingReader`` with
    ``log_time_order=False`` and ``open_recording(..., recover=True)`` read the same."""
    path = tmp_path / "full.mcap"
    clock = FakeClock()
    writer = RecordingWriter(path, flush_after=0.5, monotonic=clock)
    n = 150
    for k in range(n):
        clock.t = 100.0 + k * 0.02
        writer.write("omnitwin/r/state", {"seq": k, "t": k * 0.02, "q": [0.1 * k] * 5}, k, k)
    writer.flush()
    data = path.read_bytes()  # what a writer killed now leaves
    writer.close()
    with open(path, "rb") as fh:  # where each chunk ends and what it holds, from the closed file's index
        chunks = [(c.chunk_start_offset + c.chunk_length, c.message_end_time)
                  for c in make_reader(fh).get_summary().chunk_indexes]
    assert len(chunks) >= 5 and path.read_bytes()[:len(data)] == data

    def expected(cut: int) -> int:
        return max([end_time + 1 for end, end_time in chunks if end <= cut], default=0)

    for cut in range(len(MAGIC), len(data) + 1):
        messages, error = stream_read(data[:cut])
        assert [m.sequence for _, m in messages] == list(range(expected(cut))), f"cut at byte {cut}"
        assert error is not None, "no footer: the reader raises, after every complete record"

    for cut in range(len(MAGIC) + 1, len(data) + 1, 97):
        nonseeking = NonSeekingReader(io.BytesIO(data[:cut])).iter_messages(log_time_order=False)
        got: list[int] = []
        with pytest.raises(CUT_ERRORS):
            for _, _, message in nonseeking:
                got.append(message.sequence)
        assert got == list(range(expected(cut)))
        cut_file = tmp_path / "cut.mcap"
        cut_file.write_bytes(data[:cut])
        if cut > 200:  # past the header and the metadata
            rec = open_recording(cut_file, recover=True)
            assert rec.truncated and [r.sequence for r in rec.states()] == list(range(expected(cut)))
            with pytest.raises(RecordingError, match="truncated"):
                open_recording(cut_file)


@pytest.mark.timeout(30)
def test_the_recorder_flushes_a_quiet_stream(tmp_path: Path) -> None:
    """A recorder that is handed one state and one command, then nothing: its writer thread
    flushes them when the bound is due all the same (a quiet stream, a lockstep twin waiting
    on its bridge), so they are in the file with the recorder still open."""
    path = tmp_path / "quiet.mcap"
    recorder = Recorder(RecordingWriter(path, flush_after=0.2),
                        lambda s: [("omnitwin/a/state", {"seq": s.seq}, s.seq)])
    recorder.observe(SimpleNamespace(seq=0, t=0.0))
    recorder.command("a", "pause", None, {"ok": True}, t=0.0)
    messages = wait_for(lambda: len(stream_read(path, live=True)[0]) == 2 and stream_read(path)[0], timeout=20,
                        what="the quiet recorder's messages in the file")
    assert [topic for topic, _ in messages] == ["omnitwin/a/state", "omnitwin/a/cmd/pause"]
    assert recorder.writer.flushes >= 1 and recorder.error is None
    recorder.close()
    assert open_recording(path).message_count == 2


@pytest.mark.timeout(120)
def test_kill_9_of_a_recording_server_loses_under_a_second(tmp_path: Path) -> None:
    """A real ``omnitwin serve --record`` killed with SIGKILL after 3 s of ticks, late in the
    interval between two flushes (the worst moment): the standard mcap StreamReader reads
    every state from the first tick to one less than 1 s before the kill, with no gap in
    ``seq``; so do ``NonSeekingReader`` and ``open_recording(..., recover=True)``."""
    path = tmp_path / "killed.mcap"
    proc, _ = start_process(lambda port: [
        "serve", "--no-viewer", "--listen", endpoint(port), "--record", str(path)])
    try:
        def states() -> int:
            return sum(1 for topic, _ in stream_read(path, live=True)[0] if topic == "omnitwin/robot0/state")

        wait_for(lambda: path.exists() and states() >= 150, timeout=60, what="3 s of ticks in the recording")
        # kill late in a flush interval: wait for a flush (the file grows), then most of the bound
        size = path.stat().st_size
        wait_for(lambda: path.stat().st_size > size, timeout=10, what="a flush")
        time.sleep(0.45)  # chooses the moment of the kill; the file is the proof
        killed_at = time.time_ns()
        proc.kill()
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
        proc.stdout.close()

    messages, error = stream_read(path)
    assert error is not None, "a killed recorder writes no footer"
    state_msgs = [m for topic, m in messages if topic == "omnitwin/robot0/state"]
    seqs = [m.sequence for m in state_msgs]
    assert len(seqs) >= 150 and seqs == list(range(len(seqs))), "every tick from the first, no gap in seq"
    lost = (killed_at - state_msgs[-1].log_time) / 1e9
    print(f"\nkill -9 after {len(seqs)} ticks readable: {lost:.3f} s of ticks lost")
    assert 0 <= lost < 1.0, f"{lost:.3f} s of ticks lost"

    with open(path, "rb") as fh:  # the library's other stream-mode reader, log_time_order=False
        got = []
        with pytest.raises(CUT_ERRORS):
            for _, channel, message in NonSeekingReader(fh).iter_messages(log_time_order=False):
                if channel.topic == "omnitwin/robot0/state":
                    got.append(message.sequence)
    assert got == seqs

    with pytest.raises(RecordingError, match="truncated"):
        open_recording(path)
    rec = open_recording(path, recover=True)
    assert rec.truncated and [r.sequence for r in rec.states("robot0")] == seqs
