"""Recordings of the twin: MCAP files of its Zenoh traffic, written and read back.

A recording holds one MCAP channel per Zenoh key, each message the JSON the key carries,
each channel with a JSON schema (``jsonschema`` schema encoding, ``json`` message encoding),
so a file opens in Foxglove as it is:

- ``omnitwin/<id>/state``: the state messages, every sampling instant, in order; the MCAP
  message's ``sequence`` is the state's ``seq``;
- ``omnitwin/<id>/cmd/<verb>``: a command with its reply, ``{"request": {...}, "reply": {...}}``;
- ``omnitwin/<id>/hw/...`` and ``omnitwin/<id>/plant/...``: the hardware bridge's traffic.

A message's ``log_time`` is when it happened [ns]: wall time (since the Unix epoch) for a
served twin, simulated time (since t = 0) for a headless run. A metadata record named
``omnitwin`` says which (``clock``), and carries the robot ids, the period and the source.

:class:`RecordingWriter` writes a file; :func:`open_recording` reads one, with a clear
:class:`RecordingError` for a missing, foreign or truncated file (``recover=True`` reads the
complete part of a truncated one). :class:`Recorder` is the server's observer: it queues
every snapshot and writes on its own thread, so the loop never waits on the disk.
"""

from __future__ import annotations

import json
import logging
import math
import os
import queue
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
    "COMMAND_SCHEMA",
    "MAGIC",
    "Record",
    "Recorder",
    "RecordingError",
    "RecordingReader",
    "RecordingWriter",
    "key_kind",
    "open_recording",
    "record_server",
    "robot_of",
    "run_from_recording",
    "write_run",
]

log = logging.getLogger("twin.recording")

MAGIC = b"\x89MCAP0\r\n"  # first and last 8 bytes of every MCAP file
METADATA_NAME = "omnitwin"

COMMAND_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "omnitwin command",
    "description": "A command sent to omnitwin/<id>/cmd/<verb> and the reply it got.",
    "type": "object",
    "properties": {
        "verb": {"type": "string"},
        "request": {"description": "the request's JSON payload (null for none)"},
        "reply": {
            "type": "object",
            "properties": {"ok": {"type": "boolean"}, "error": {"type": "string"}},
            "required": ["ok"],
        },
        "t": {"type": "number", "description": "simulated time when the reply was made [s]"},
    },
    "required": ["verb", "request", "reply"],
}

ANY_OBJECT_SCHEMA: dict[str, Any] = {"type": "object"}


class RecordingError(Exception):
    """A recording that cannot be read: missing, not MCAP, truncated, malformed (a file that
    cannot be written raises the usual :class:`OSError`)."""


def robot_of(key: str) -> str | None:
    """The robot id of a key ``omnitwin/<id>/...``, or None for a key outside the twin's space."""
    parts = key.split("/")
    return parts[1] if len(parts) >= 3 and parts[0] == "omnitwin" else None


def key_kind(key: str) -> str:
    """What a key carries: ``state``, ``info``, ``command``, or the rest of the key after the
    robot id (``hw/dac``, ``hw/counts``, ``plant/torque``...)."""
    parts = key.split("/")
    if len(parts) < 3 or parts[0] != "omnitwin":
        return key
    rest = parts[2:]
    if rest in (["state"], ["info"]):
        return rest[0]
    if rest[0] == "cmd":
        return "command"
    return "/".join(rest)


def _schema_for(key: str) -> tuple[str, dict[str, Any]]:
    """The schema name and JSON schema of a key's channel: the protocol's for states, info and
    hardware traffic, the command record (request and reply) for commands, any object else."""
    from twin import protocol

    kind = key_kind(key)
    if kind == "state":
        return "omnitwin.State", protocol.STATE_SCHEMA
    if kind == "info":
        return "omnitwin.Info", protocol.SCHEMAS["info"]
    if kind == "command":
        verb = key.split("/", 3)[3]
        request = protocol.SCHEMAS.get(f"cmd/{verb}", {"description": "a verb the twin does not know"})
        schema = {**COMMAND_SCHEMA, "title": f"omnitwin command {verb}",
                  "properties": {**COMMAND_SCHEMA["properties"], "request": request,
                                 "reply": protocol.REPLY_SCHEMA}}
        return f"omnitwin.cmd.{verb}", schema
    return f"omnitwin.{kind.replace('/', '.')}", protocol.HW_SCHEMAS.get(kind, ANY_OBJECT_SCHEMA)


class RecordingWriter:
    """Write an MCAP recording, one channel per key.

    Parameters
    ----------
    path : the file to write (its folder is created).
    clock : ``"wall"`` (log times since the Unix epoch) or ``"sim"`` (since t = 0).
    metadata : extra string fields for the ``omnitwin`` metadata record.
    schemas : JSON schema per kind of key (see :func:`key_kind`), overriding the protocol's.
    chunk_size : bytes per compressed chunk; a writer killed before :meth:`close` loses at most
        the last chunk (``open_recording(..., recover=True)`` reads the rest).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        clock: str = "wall",
        metadata: Mapping[str, str] | None = None,
        schemas: Mapping[str, Mapping[str, Any]] | None = None,
        chunk_size: int = 256 * 1024,
    ) -> None:
        if clock not in ("wall", "sim"):
            raise ValueError(f"clock must be 'wall' or 'sim', got {clock!r}")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: IO[bytes] = open(self.path, "wb")
        self._schemas = dict(schemas or {})
        self._schema_ids: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._lock = threading.Lock()
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library=f"omnitwin {__version__}")
        meta = {"clock": clock, "version": __version__, **{k: str(v) for k, v in (metadata or {}).items()}}
        self._writer.add_metadata(METADATA_NAME, meta)
        self.count = 0
        self.closed = False

    def _channel(self, key: str) -> int:
        channel = self._channels.get(key)
        if channel is None:
            kind = key_kind(key)
            name, schema = _schema_for(key)
            if kind in self._schemas:
                name, schema = f"omnitwin.{kind.replace('/', '.')}", dict(self._schemas[kind])
            schema_id = self._schema_ids.get(name)
            if schema_id is None:
                schema_id = self._writer.register_schema(name, "jsonschema", json.dumps(schema).encode())
                self._schema_ids[name] = schema_id
            channel = self._writer.register_channel(key, "json", schema_id, {"kind": kind})
            self._channels[key] = channel
        return channel

    def write(self, key: str, message: Mapping[str, Any] | bytes, log_time: int, sequence: int = 0) -> None:
        """Add one message on ``key`` at ``log_time`` [ns]: a JSON-able mapping, or JSON bytes
        as published (recorded byte for byte)."""
        data = message if isinstance(message, bytes) else json.dumps(message, allow_nan=False).encode()
        with self._lock:
            if self.closed:
                raise RecordingError(f"recording {self.path} is closed")
            channel = self._channel(key)
            self._writer.add_message(channel, int(log_time), data, int(log_time), sequence=int(sequence))
            self.count += 1

    def write_command(
        self, robot: str, verb: str, request: Any, reply: Mapping[str, Any], log_time: int,
        sequence: int = 0, t: float | None = None,
    ) -> None:
        """A command on ``omnitwin/<robot>/cmd/<verb>`` and its reply; ``t`` simulated time [s]."""
        record: dict[str, Any] = {"verb": verb, "request": request, "reply": dict(reply)}
        if t is not None:
            record["t"] = t
        self.write(f"omnitwin/{robot}/cmd/{verb}", record, log_time, sequence)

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
    messages that can be read, ``truncated`` whether the file ends early (read with recover).
    """

    path: Path
    metadata: dict[str, str]
    keys: list[str]
    message_count: int
    truncated: bool
    schemas: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def robots(self) -> list[str]:
        """Robot ids with recorded states, in order of appearance."""
        seen: dict[str, None] = {}
        for key in self.keys:
            if key_kind(key) == "state" and robot_of(key) is not None:
                seen[robot_of(key)] = None  # type: ignore[index]
        return list(seen)

    def records(self, keys: Iterable[str] | None = None, kinds: Iterable[str] | None = None) -> Iterator[Record]:
        """Every message in file order (the order it was written), optionally only some keys
        or kinds (``"state"``, ``"command"``, ``"hw/dac"``...)."""
        keys = None if keys is None else set(keys)
        kinds = None if kinds is None else set(kinds)
        info: dict[str, Any] = {}
        for channel, message in _scan(self.path, info):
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
        return self.records(keys=[f"omnitwin/{robot}/state"])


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
                "close it (killed, or the disk filled). Read the complete part with recover=True "
                "(omnitwin replay --recover).")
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
    )


# -- headless runs ---------------------------------------------------------------------------


def write_run(run: Any, path: str | Path, robot_ids: list[str] | None = None,
              metadata: Mapping[str, str] | None = None) -> int:
    """Write a :class:`twin.sim.Run` as a recording: every sampling instant as the state
    messages of ``omnitwin/<id>/state`` (ids ``robot0``... by default) in the server's shape
    (:func:`twin.protocol.encode_states`; ``rate`` 0: as fast as possible, ``wall`` when
    written), ``log_time`` the simulated time. Returns the number of messages written."""
    fleet = run.q.ndim == 3
    n = run.q.shape[1] if fleet else 1
    ids = robot_ids or [f"robot{i}" for i in range(n)]
    if len(ids) != n:
        raise ValueError(f"need {n} robot ids, got {len(ids)}")
    meta = {"source": "simulate", "scenario": run.scenario, "period": repr(run.period), "robots": ",".join(ids),
            **(metadata or {})}
    arrays = {name: getattr(run, name) for name in protocol.STATE_ARRAYS}
    keys = [protocol.state_key(rid) for rid in ids]
    with RecordingWriter(path, clock="sim", metadata=meta) as writer:
        for i in range(len(run.t)):
            t = float(run.t[i])
            stamp = round(t * 1e9)
            payloads = protocol.encode_states(
                ids, {name: a[i] for name, a in arrays.items()}, seq=i, k=i, t=t, wall=time.time(),
                period=run.period, running=True, clock="running", mode="ideal", rate=0.0, overruns=0, late=0.0,
                dropped=0)
            for key, payload in zip(keys, payloads):
                writer.write(key, payload, stamp, i)
        return writer.count


def run_from_recording(rec: RecordingReader, robots: list[str] | None = None) -> Any:
    """The recorded states as a :class:`twin.sim.Run` (a fleet if several robots), for
    plotting or :func:`twin.export.export_run`. Instants where any robot's state is missing
    are dropped; fields a state lacks are NaN."""
    import numpy as np

    from twin.sim import Run

    ids = robots or rec.robots
    if not ids:
        raise RecordingError(f"{rec.path} holds no state messages")
    sizes = {"q": 5, "xv": 3, "theta": 4, "w": 4, "u": 4, "xd": 3, "xvd": 3, "xad": 3, "e": 3}
    by_seq: dict[int, dict[str, Any]] = {}
    wanted = {f"omnitwin/{rid}/state": rid for rid in ids}
    for record in rec.records(keys=wanted):
        by_seq.setdefault(record.data.get("seq", record.sequence), {})[wanted[record.key]] = record.data
    seqs = [k for k in sorted(by_seq) if len(by_seq[k]) == len(ids)]
    if not seqs:
        raise RecordingError(f"{rec.path}: no instant holds the states of all of {', '.join(ids)}")

    def column(name: str) -> np.ndarray:
        rows = [[by_seq[k][rid].get(name, [math.nan] * sizes[name]) for rid in ids] for k in seqs]
        a = np.array(rows, dtype=float)
        return a[:, 0] if len(ids) == 1 else a

    t = np.array([by_seq[k][ids[0]]["t"] for k in seqs], dtype=float)
    period = float(rec.metadata.get("period", np.median(np.diff(t)) if len(t) > 1 else 0.02))
    return Run(rec.metadata.get("scenario", rec.path.stem), period, t, *(column(n) for n in sizes))


# -- the server's recorder -------------------------------------------------------------------

_STOP = object()


class Recorder:
    """Record a running twin: an observer of the server's loop writing on its own thread.

    ``observe(snapshot)`` (the server's observer call) and ``command(...)`` only put their
    argument on an unbounded queue and return; the writer thread encodes and writes, in the
    order they were queued, so nothing is lost or reordered and the loop never waits on the
    disk. ``encode(snapshot)`` turns a snapshot into ``(key, message, sequence)`` triples.
    ``gaps`` counts state sequence numbers that jumped (a snapshot the server never gave).
    """

    def __init__(
        self,
        writer: RecordingWriter,
        encode: Callable[[Any], Iterable[tuple[str, Mapping[str, Any] | bytes, int]]],
        clock: Callable[[], int] | None = None,
    ) -> None:
        self.writer = writer
        self._encode = encode
        self._clock = clock or time.time_ns
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._last_seq: int | None = None
        self.gaps = 0
        self.error: BaseException | None = None
        self.on_close: Callable[[Recorder], None] | None = None
        self._subscribers: list[Any] = []
        self._thread = threading.Thread(target=self._run, name="omnitwin-recorder", daemon=True)
        self._thread.start()

    def observe(self, snapshot: Any) -> None:
        """The server's observer: queue the snapshot with the time it was seen."""
        self._queue.put(("state", self._clock(), snapshot))

    def command(self, robot: str, verb: str, request: Any, reply: Mapping[str, Any], t: float | None = None) -> None:
        """Queue a command with its reply."""
        self._queue.put(("command", self._clock(), (robot, verb, request, dict(reply), t)))

    def message(self, key: str, message: Mapping[str, Any] | bytes, sequence: int = 0) -> None:
        """Queue any other message (hardware traffic) on its key."""
        self._queue.put(("raw", self._clock(), (key, message, sequence)))

    def listen(self, session: Any, robot_ids: Iterable[str]) -> None:
        """Record the hardware traffic of these robots seen on ``session`` (a Zenoh session):
        ``omnitwin/<id>/hw/*`` and ``omnitwin/<id>/plant/*``, as published."""
        def on_sample(sample: Any) -> None:
            raw = sample.payload.to_bytes()
            try:
                seq = int(json.loads(raw).get("seq", 0))
            except (ValueError, AttributeError, TypeError):
                seq = 0
            self.message(str(sample.key_expr), raw, seq)

        for rid in robot_ids:
            for part in ("hw", "plant"):
                self._subscribers.append(session.declare_subscriber(f"omnitwin/{rid}/{part}/*", on_sample))

    def _run(self) -> None:
        commands = 0
        while True:
            item = self._queue.get()
            if item is _STOP:
                return
            if self.error is not None:
                continue  # keep draining so the producers never block; the error is reported
            what, stamp, value = item
            try:
                if what == "state":
                    seq = getattr(value, "seq", None)
                    if seq is not None:
                        if self._last_seq is not None and seq != self._last_seq + 1:
                            self.gaps += 1
                        self._last_seq = seq
                    for key, message, sequence in self._encode(value):
                        self.writer.write(key, message, stamp, sequence)
                elif what == "command":
                    robot, verb, request, reply, t = value
                    self.writer.write_command(robot, verb, request, reply, stamp, commands, t)
                    commands += 1
                else:
                    key, message, sequence = value
                    self.writer.write(key, message, stamp, sequence)
            except Exception as exc:  # a full disk: stop writing, keep the loop alive, report it
                self.error = exc
                log.error("recording to %s failed, nothing more is written: %s", self.writer.path, exc)

    def close(self, timeout: float | None = None) -> None:
        """Write what is queued (after calling ``on_close``, if set), then close the file."""
        for subscriber in self._subscribers:
            try:
                subscriber.undeclare()
            except Exception:  # its session is already closed
                pass
        self._subscribers.clear()
        if self.on_close is not None:
            self.on_close(self)
        self._queue.put(_STOP)
        self._thread.join(timeout)
        self.writer.close()

    @property
    def pending(self) -> int:
        """Items queued and not yet written (approximate)."""
        return self._queue.qsize()


def _request(payload: Any) -> Any:
    """A command's payload as recorded: JSON as it came, or the text of what was not JSON."""
    if isinstance(payload, (bytes, bytearray, memoryview)):
        raw = bytes(payload)
        if not raw.strip():
            return None
        try:
            return json.loads(raw)
        except ValueError:
            return {"unparsed": raw[:4096].decode("utf-8", "replace")}
    return payload


def record_server(server: Any, path: str | Path, metadata: Mapping[str, str] | None = None) -> Recorder:
    """Record a :class:`twin.server.TwinServer` to ``path``: every tick's states as the server
    publishes them (:func:`twin.server.encode_snapshot`; ``dropped`` is 0, the recorder drops
    nothing), every command with its reply, each robot's info when recording starts and when
    it stops; once the server has started, ``recorder.listen(server.session, server.robot_ids)``
    adds the bridge's traffic. Call before ``server.start()`` to have the first tick;
    ``close()`` the recorder after ``server.stop()``."""
    from twin.server import encode_snapshot

    ids = list(server.robot_ids)
    keys = [protocol.state_key(rid) for rid in ids]
    config = server.config
    meta = {"source": "serve", "scenario": config.scenario, "period": repr(server.period), "robots": ",".join(ids),
            "plant": config.plant, "controller": config.controller, **(metadata or {})}
    recorder = Recorder(RecordingWriter(path, clock="wall", metadata=meta),
                        lambda snap: zip(keys, encode_snapshot(snap), [snap.seq] * len(keys)))

    def infos(rec: Recorder) -> None:
        for rid in ids:
            rec.message(protocol.info_key(rid), protocol.encode_reply(server.info(rid)))

    def on_command(robot: str, verb: str, payload: Any, reply: dict[str, Any]) -> None:
        t = reply.get("t")
        recorder.command(robot, verb, _request(payload), reply, t if isinstance(t, (int, float)) else None)

    infos(recorder)
    server.add_observer(recorder.observe)
    server.add_command_observer(on_command)
    recorder.on_close = infos
    return recorder
