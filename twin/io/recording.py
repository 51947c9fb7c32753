"""Recordings of the twin: MCAP files of its Zenoh traffic, written and read back.

A recording holds one MCAP channel per Zenoh key, each message the JSON the key carries,
each channel with a JSON schema (``jsonschema`` schema encoding, ``json`` message encoding):

- ``omnitwin/<id>/state``: the state messages, every sampling instant, in order; the MCAP
  message's ``sequence`` is the state's ``seq``;
- ``omnitwin/<id>/cmd/<verb>``: a command with its reply, ``{"request": {...}, "reply": {...}}``;
- ``omnitwin/<id>/hw/...`` and ``omnitwin/<id>/plant/...``: the hardware bridge's traffic;

and beside them channels of other schemas written as :class:`Encoded` messages: Foxglove's
(:mod:`twin.io.foxglove`), or, in a file of profile ``ros2``, only a ROS 2 bag's
(:mod:`twin.io.rosbag`).

A message's ``log_time`` is when it happened [ns since the Unix epoch]: the wall time for a
served twin (``clock: wall``), ``epoch_ns`` plus the simulated time for a headless run
(``clock: sim``; recordings made before epochs have none: from 0). A metadata record named
``omnitwin`` says which, and carries the robot ids, the period, the profile and the source.

:class:`RecordingWriter` writes a file; :func:`open_recording` reads one, with a clear
:class:`RecordingError` for a missing, foreign or truncated file (``recover=True`` reads the
complete part of a truncated one). :mod:`twin.io.recorder` records a running twin,
:mod:`twin.io.runs` a headless run.

Crash safety: the writer hands every message to the operating system within ``flush_after``
(0.5 s) of wall time: it closes the open chunk (each chunk is compressed on its own) and
flushes the file, so a writer killed with ``kill -9`` loses at most that much, and the file
is a sequence of complete MCAP records up to the cut. The standard ``mcap`` reader in stream
mode (``mcap.stream_reader.StreamReader``) yields every one of them, then raises at the cut
(no footer); ``open_recording(path, recover=True)`` reads the same part quietly.
"""

from __future__ import annotations

import json
import logging
import os
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from mcap.reader import make_reader
from mcap.records import Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from twin import __version__, protocol

__all__ = [
    "MAGIC",
    "Encoded",
    "Record",
    "RecordingError",
    "RecordingReader",
    "RecordingWriter",
    "key_kind",
    "open_recording",
    "robot_of",
]

log = logging.getLogger(__name__)

MAGIC = b"\x89MCAP0\r\n"  # first and last 8 bytes of every MCAP file
METADATA_NAME = "omnitwin"
FLUSH_AFTER = 0.5  # wall seconds a written message may wait before it is handed to the OS

ANY_OBJECT_SCHEMA: dict[str, Any] = {"type": "object"}


@dataclass(frozen=True)
class Encoded:
    """A message already encoded, with the schema of its channel: ``data`` the message bytes in
    ``message_encoding`` (``protobuf``, ``cdr``, ``json``...), ``schema_name``, ``schema_encoding``
    (``protobuf``, ``ros2msg``, ``jsonschema``...) and ``schema`` (its bytes) as MCAP records them.
    A channel is registered with the schema of its first message."""

    data: bytes
    schema_name: str
    schema_encoding: str
    schema: bytes
    message_encoding: str


class RecordingError(Exception):
    """A recording that cannot be read: missing, not MCAP, truncated, malformed (a file that
    cannot be written raises the usual :class:`OSError`)."""


def robot_of(key: str) -> str | None:
    """The robot id of a key ``omnitwin/<id>/...``, or None for a key outside the twin's space."""
    try:
        return protocol.parse_key(key).robot
    except protocol.ProtocolError:
        return None


def key_kind(key: str) -> str:
    """What a key carries: ``state``, ``info``, ``command``, ``hw/dac``, ``hw/counts``,
    ``plant/torque``... (:func:`twin.protocol.parse_key`'s kinds, ``cmd`` called ``command``),
    or the key itself for one outside the twin's space."""
    try:
        kind = protocol.parse_key(key).kind
    except protocol.ProtocolError:
        return key
    return "command" if kind == "cmd" else kind


def _schema_for(key: str) -> tuple[str, dict[str, Any]]:
    """The schema name and JSON schema of a key's channel: the protocol's for states, info and
    hardware traffic, the command record (request and reply) for commands, any object else."""
    kind = key_kind(key)
    if kind == "state":
        return "omnitwin.State", protocol.STATE_SCHEMA
    if kind == "info":
        return "omnitwin.Info", protocol.SCHEMAS["info"]
    if kind == "estimate":
        return "omnitwin.Estimate", protocol.SCHEMAS["estimate"]
    if kind == "command":
        verb = protocol.parse_key(key).verb or ""
        return f"omnitwin.cmd.{verb}", protocol.command_record_schema(verb)
    return f"omnitwin.{kind.replace('/', '.')}", protocol.HW_SCHEMAS.get(kind, ANY_OBJECT_SCHEMA)


class _CountingStream:
    """The file as the mcap Writer sees it: ``tell`` counts the bytes it was given (the file
    is new, so that is the offset; no ``lseek`` per call) and ``written`` tells the writer
    when the mcap Writer wrote a chunk of its own (the chunk size was reached)."""

    def __init__(self, file: IO[bytes]) -> None:
        self._file = file
        self.written = 0

    def write(self, data: bytes) -> int:
        self._file.write(data)
        self.written += len(data)
        return len(data)

    def tell(self) -> int:
        return self.written

    def flush(self) -> None:
        self._file.flush()


class RecordingWriter:
    """Write an MCAP recording, one channel per key.

    Parameters
    ----------
    path : the file to write (its folder is created).
    clock : ``"wall"`` (log times: wall time) or ``"sim"`` (an epoch plus the simulated time;
        the writer of the file puts ``epoch_ns`` in ``metadata``).
    metadata : extra string fields for the ``omnitwin`` metadata record.
    schemas : JSON schema per kind of key (see :func:`key_kind`), overriding the protocol's.
    chunk_size : bytes per compressed chunk (the most; a flush closes a chunk sooner).
    flush_after : the longest a written message waits in memory [wall s, monotonic]: once the
        oldest message not yet handed to the OS is this old, the open chunk is finished and
        the file flushed (to the page cache, not fsynced: that survives ``kill -9``, not a
        power cut). Checked on every :meth:`write` and by :meth:`flush_if_due`, which a
        writer fed from a thread calls when no message comes (:class:`twin.io.recorder.Recorder`
        does). A writer killed before :meth:`close` loses at most this much; the file reads
        to its last complete record (``open_recording(..., recover=True)``, or the ``mcap``
        library's ``StreamReader``). None: only full chunks are written before :meth:`close`.
    monotonic : the clock of ``flush_after`` [s] (a fake one in tests).
    profile : the MCAP header's profile: ``""`` (omnitwin's own recordings) or ``"ros2"`` (a
        rosbag2 file: ``ros2msg`` schemas, CDR messages; :mod:`twin.io.rosbag`).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        clock: str = "wall",
        metadata: Mapping[str, str] | None = None,
        schemas: Mapping[str, Mapping[str, Any]] | None = None,
        chunk_size: int = 256 * 1024,
        flush_after: float | None = FLUSH_AFTER,
        monotonic: Callable[[], float] = time.monotonic,
        profile: str = "",
    ) -> None:
        if clock not in ("wall", "sim"):
            raise ValueError(f"clock must be 'wall' or 'sim', got {clock!r}")
        if flush_after is not None and not flush_after > 0:
            raise ValueError(f"flush_after must be positive seconds or None, got {flush_after!r}")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: IO[bytes] = open(self.path, "wb")
        self._stream = _CountingStream(self._file)
        self._schemas = dict(schemas or {})
        self._schema_ids: dict[tuple[str, str], int] = {}
        self._channels: dict[str, int] = {}
        self._lock = threading.Lock()
        self.flush_after = flush_after
        self._monotonic = monotonic
        self._pending_since: float | None = None  # when the oldest message not in the OS was written
        self.flushes = 0
        self._writer = Writer(self._stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile=profile, library=f"omnitwin {__version__}")
        meta = {"clock": clock, "version": __version__, **{k: str(v) for k, v in (metadata or {}).items()}}
        self._writer.add_metadata(METADATA_NAME, meta)
        self._writer.flush()  # the header and the metadata reach the OS at once
        self.count = 0
        self.closed = False

    def _channel(self, key: str, encoded: Encoded | None) -> int:
        channel = self._channels.get(key)
        if channel is None:
            kind = key_kind(key)
            if encoded is not None:
                name, encoding, data = encoded.schema_name, encoded.schema_encoding, encoded.schema
                message_encoding = encoded.message_encoding
            else:
                name, schema = _schema_for(key)
                if kind in self._schemas:
                    name, schema = f"omnitwin.{kind.replace('/', '.')}", dict(self._schemas[kind])
                encoding, data, message_encoding = "jsonschema", json.dumps(schema).encode(), "json"
            schema_id = self._schema_ids.get((name, encoding))
            if schema_id is None:
                schema_id = self._writer.register_schema(name, encoding, data)
                self._schema_ids[(name, encoding)] = schema_id
            channel = self._writer.register_channel(key, message_encoding, schema_id, {"kind": kind})
            self._channels[key] = channel
        return channel

    def write(self, key: str, message: Mapping[str, Any] | bytes | Encoded, log_time: int, sequence: int = 0) -> None:
        """Add one message on ``key`` at ``log_time`` [ns]: a JSON-able mapping, JSON bytes as
        published (recorded byte for byte), or an :class:`Encoded` message with its own schema."""
        encoded = message if isinstance(message, Encoded) else None
        if encoded is not None:
            data = encoded.data
        else:
            data = message if isinstance(message, bytes) else json.dumps(message, allow_nan=False).encode()
        with self._lock:
            if self.closed:
                raise RecordingError(f"recording {self.path} is closed")
            before = self._stream.written
            channel = self._channel(key, encoded)
            self._writer.add_message(channel, int(log_time), data, int(log_time), sequence=int(sequence))
            self.count += 1
            now = self._monotonic()
            if self._stream.written != before:
                # the chunk size was reached: the mcap Writer wrote the chunk, with this message
                # or just before it; the tail of it still in the file's buffer goes to the OS too
                self._file.flush()
                self._pending_since = now
            elif self._pending_since is None:
                self._pending_since = now
            elif self.flush_after is not None and now - self._pending_since >= self.flush_after:
                self._flush()

    def _flush(self) -> None:
        self._writer.flush()  # finishes the open chunk and flushes the file to the OS
        self._pending_since = None
        self.flushes += 1

    def flush(self) -> None:
        """Finish the open chunk and hand everything written to the OS now (no fsync)."""
        with self._lock:
            if not self.closed:
                self._flush()

    def flush_if_due(self) -> float | None:
        """Flush if the oldest message not yet handed to the OS is ``flush_after`` old; return
        how long [s] until the next flush is due, or None if no message waits (or no bound)."""
        with self._lock:
            if self.closed or self._pending_since is None or self.flush_after is None:
                return None
            wait = self._pending_since + self.flush_after - self._monotonic()
            if wait > 0:
                return wait
            self._flush()
            return None

    def write_command(
        self, robot: str, verb: str, request: Any, reply: Mapping[str, Any], log_time: int,
        sequence: int = 0, t: float | None = None,
    ) -> None:
        """A command on ``omnitwin/<robot>/cmd/<verb>`` and its reply; ``t`` simulated time [s]."""
        record: dict[str, Any] = {"verb": verb, "request": request, "reply": dict(reply)}
        if t is not None:
            record["t"] = t
        self.write(protocol.cmd_key(robot, verb), record, log_time, sequence)

    def close(self) -> None:
        """Write the summary and close the file (safe to call twice)."""
        with self._lock:
            if self.closed:
                return
            self.closed = True
            try:
                self._writer.finish()
                self._file.flush()
                os.fsync(self._file.fileno())
            finally:
                self._file.close()

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass(frozen=True)
class Record:
    """One recorded message: its key, when [ns], its sequence number and its JSON value."""

    key: str
    log_time: int
    sequence: int
    data: Any

    @property
    def kind(self) -> str:
        return key_kind(self.key)

    @property
    def robot(self) -> str | None:
        return robot_of(self.key)


@dataclass
class RecordingReader:
    """A recording opened by :func:`open_recording`.

    ``metadata`` is the ``omnitwin`` metadata record (``clock``, ``robots``, ``period``...),
    ``keys`` the recorded keys in the order their channels appear, ``message_count`` the
    messages that can be read, ``truncated`` whether the file ends early (read with recover),
    ``encodings`` each key's message encoding (``json`` for the twin's own channels).
    """

    path: Path
    metadata: dict[str, str]
    keys: list[str]
    message_count: int
    truncated: bool
    schemas: dict[str, dict[str, Any]] = field(default_factory=dict)
    encodings: dict[str, str] = field(default_factory=dict)

    @property
    def robots(self) -> list[str]:
        """Robot ids with recorded states, in order of appearance."""
        seen: dict[str, None] = {}
        for key in self.keys:
            if key_kind(key) == "state" and robot_of(key) is not None:
                seen[robot_of(key)] = None  # type: ignore[index]
        return list(seen)

    def records(self, keys: Iterable[str] | None = None, kinds: Iterable[str] | None = None) -> Iterator[Record]:
        """Every JSON message in file order (the order it was written), optionally only some keys
        or kinds (``"state"``, ``"command"``, ``"hw/dac"``...). Channels in other encodings (the
        Foxglove channels' protobuf, a ROS 2 bag's CDR) are skipped: read them with their own
        decoders (see ``encodings``)."""
        keys = None if keys is None else set(keys)
        kinds = None if kinds is None else set(kinds)
        info: dict[str, Any] = {}
        for channel, message in _scan(self.path, info):
            if channel.message_encoding != "json":
                continue
            if keys is not None and channel.topic not in keys:
                continue
            if kinds is not None and key_kind(channel.topic) not in kinds:
                continue
            try:
                data = json.loads(message.data)
            except ValueError as exc:
                raise RecordingError(
                    f"{self.path}: message {message.sequence} on {channel.topic} is not JSON: {exc}") from None
            yield Record(channel.topic, message.log_time, message.sequence, data)
        if "error" in info and not self.truncated:
            raise RecordingError(f"{self.path} is damaged after byte {info['end']}: {info['error']!r}")

    def states(self, robot: str | None = None) -> Iterator[Record]:
        """The state messages, of every robot or of one."""
        if robot is None:
            return self.records(kinds=["state"])
        return self.records(keys=[protocol.state_key(robot)])


def _scan(path: Path, info: dict[str, Any] | None = None) -> Iterator[tuple[Channel, Message]]:
    """Messages of an MCAP file in file order, up to its end or to the first record that is
    cut short (a truncated file), where it stops quietly. ``info`` collects channels, schemas,
    metadata, the offset after the last complete record, whether the footer was reached and
    the error that stopped the scan."""
    info = {} if info is None else info
    info.update(channels={}, schemas={}, metadata={}, end=len(MAGIC), footer=False)
    size = path.stat().st_size
    with open(path, "rb") as fh:
        records = StreamReader(fh, skip_magic=False, record_size_limit=size).records
        while True:
            try:
                record = next(records)
            except StopIteration:
                return
            except Exception as exc:  # cut short: EndOfFile, struct.error, zstd on a partial chunk...
                info["error"] = exc
                return
            info["end"] = fh.tell()
            if isinstance(record, Schema):
                info["schemas"][record.id] = record
            elif isinstance(record, Channel):
                info["channels"][record.id] = record
            elif isinstance(record, Metadata):
                info["metadata"][record.name] = dict(record.metadata)
            elif isinstance(record, Footer):
                info["footer"] = True
            elif isinstance(record, Message):
                channel = info["channels"].get(record.channel_id)
                if channel is None:
                    raise RecordingError(f"{path}: message on unknown channel {record.channel_id}")
                yield channel, record


def _summary(path: Path) -> dict[str, Any] | None:
    """Channels, schemas, metadata and message count from a complete file's summary section,
    or None if it has none (then the file is scanned)."""
    try:
        with open(path, "rb") as fh:
            reader = make_reader(fh)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                return None
            metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    except Exception:  # a damaged summary: scan the file instead
        return None
    return {"channels": summary.channels, "schemas": summary.schemas, "metadata": metadata,
            "count": summary.statistics.message_count}


def open_recording(path: str | Path, *, recover: bool = False) -> RecordingReader:
    """Open an MCAP recording for reading.

    Raises :class:`RecordingError` with a clear message if the file is missing, is not an MCAP
    file, or is truncated (a writer that was killed before closing it); with ``recover=True``
    a truncated file is read up to its last complete chunk instead.
    """
    path = Path(path)
    try:
        size = path.stat().st_size
        with open(path, "rb") as fh:
            head = fh.read(len(MAGIC))
            fh.seek(max(0, size - len(MAGIC)))
            tail = fh.read(len(MAGIC))
    except FileNotFoundError:
        raise RecordingError(f"no such recording: {path}") from None
    except IsADirectoryError:
        raise RecordingError(f"{path} is a folder, not a recording") from None
    except OSError as exc:
        raise RecordingError(f"cannot read {path}: {exc}") from None
    if head != MAGIC:
        what = "it is empty" if size == 0 else f"it starts with {head[:8]!r}, not the MCAP magic"
        raise RecordingError(f"{path} is not an MCAP file: {what}")
    info = _summary(path) if tail == MAGIC and size > 2 * len(MAGIC) else None
    complete = info is not None
    if info is None:
        info = {}
        info["count"] = sum(1 for _ in _scan(path, info=info))
        complete = tail == MAGIC and info["footer"] and "error" not in info
        if not complete and not recover:
            raise RecordingError(
                f"{path} is truncated: its records stop after {info['end']} of {size} bytes "
                f"({info['count']} messages readable) with no MCAP footer; the recorder did not "
                "close it (killed, or the disk filled). Read the complete part with --recover "
                "(omnitwin replay, export or convert), or recover=True.")
    channels = sorted(info["channels"].values(), key=lambda c: c.id)
    schemas = {}
    for ch in channels:
        schema = info["schemas"].get(ch.schema_id)
        if schema is not None and schema.encoding == "jsonschema":
            try:
                schemas[ch.topic] = json.loads(schema.data)
            except ValueError:
                raise RecordingError(f"{path}: the schema of {ch.topic} is not JSON") from None
    return RecordingReader(
        path=path, metadata=info["metadata"].get(METADATA_NAME, {}), keys=[c.topic for c in channels],
        message_count=info["count"], truncated=not complete, schemas=schemas,
        encodings={c.topic: c.message_encoding for c in channels},
    )
