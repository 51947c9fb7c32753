"""Recording a running twin: every tick's states, every command with its reply, the bridge's traffic.

:class:`Recorder` is an observer of a twin's loop that writes on a thread of its own: the
loop only queues what it hands over, so it never waits on the disk. :func:`record_server`
wires one to a :class:`twin.service.TwinServer`.
"""

from __future__ import annotations

import json
import logging
import queue
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import zenoh

from twin import protocol
from twin.infra import Declarations
from twin.io.foxglove import FoxgloveEncoder, params_of
from twin.io.recording import Encoded, RecordingWriter
from twin.service import TwinServer, encode_snapshot

__all__ = ["PROFILES", "Recorder", "record_server"]

log = logging.getLogger(__name__)

_STOP = object()


class Recorder:
    """Record a running twin: an observer of the server's loop writing on its own thread.

    ``observe(snapshot)`` (the server's observer call) and ``command(...)`` only put their
    argument on an unbounded queue and return; the writer thread encodes and writes, in the
    order they were queued, so nothing is lost or reordered and the loop never waits on the
    disk. The writer thread also flushes the file when the writer's ``flush_after`` bound
    (0.5 s) is due, a new message or not (a quiet stream is flushed too), so a recorder killed
    with ``kill -9`` loses at most that much (plus what was still queued: normally nothing).
    ``encode(snapshot)`` turns a snapshot into ``(key, message, sequence)`` triples; ``extra(snapshot,
    log_time)``, if given, into more of them, written after (the Foxglove channels, or a ROS 2 bag's
    messages instead when ``encode`` is None), on the writer's thread too.
    ``gaps`` counts state sequence numbers that jumped (a snapshot the server never gave).
    """

    def __init__(
        self,
        writer: RecordingWriter,
        encode: Callable[[Any], Iterable[tuple[str, Mapping[str, Any] | bytes, int]]] | None,
        clock: Callable[[], int] | None = None,
        extra: Callable[[Any, int], Iterable[tuple[str, Encoded, int]]] | None = None,
    ) -> None:
        self.writer = writer
        self._encode = encode
        self._extra = extra
        self._clock = clock or time.time_ns
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._last_seq: int | None = None
        self.gaps = 0
        self.error: BaseException | None = None
        self.on_close: Callable[[Recorder], None] | None = None
        self._declared: Declarations | None = None
        self._thread = threading.Thread(target=self._run, name="omnitwin-recorder", daemon=True)
        self._thread.start()

    def observe(self, snapshot: Any) -> None:
        """The server's observer: queue the snapshot with the time it was seen."""
        self._queue.put(("state", self._clock(), snapshot))

    def command(self, robot: str, verb: str, request: Any, reply: Mapping[str, Any], t: float | None = None) -> None:
        """Queue a command with its reply."""
        self._queue.put(("command", self._clock(), (robot, verb, request, dict(reply), t)))

    def message(self, key: str, message: Mapping[str, Any] | bytes | Encoded, sequence: int = 0) -> None:
        """Queue any other message (hardware traffic, a bag's cmd_vel) on its key."""
        self._queue.put(("raw", self._clock(), (key, message, sequence)))

    def listen(self, session: zenoh.Session, robot_ids: Iterable[str]) -> None:
        """Record the hardware traffic of these robots seen on ``session`` (a Zenoh session):
        ``omnitwin/<id>/hw/*`` and ``omnitwin/<id>/plant/*``, as published."""
        def on_sample(sample: zenoh.Sample) -> None:
            raw = sample.payload.to_bytes()
            try:
                seq = int(json.loads(raw).get("seq", 0))
            except (ValueError, AttributeError, TypeError):
                seq = 0
            self.message(str(sample.key_expr), raw, seq)

        self._declared = Declarations(session)
        for rid in robot_ids:
            for part in ("hw", "plant"):
                self._declared.subscriber(f"{protocol.PREFIX}/{rid}/{part}/*", on_sample)

    def _run(self) -> None:
        commands = 0
        due: float | None = None  # seconds until the writer's next flush, None: nothing waits
        while True:
            try:
                item = self._queue.get(timeout=due)
            except queue.Empty:  # nothing came for a while (a quiet stream): flush what waits
                item = None
            if item is _STOP:
                return
            if self.error is not None:
                due = None
                continue  # keep draining so the producers never block; the error is reported
            try:
                if item is not None:
                    commands = self._write(item, commands)
                due = self.writer.flush_if_due()
            except Exception as exc:  # a full disk: stop writing, keep the loop alive, report it
                self.error = exc
                due = None
                log.error("recording to %s failed, nothing more is written: %s", self.writer.path, exc)

    def _write(self, item: Any, commands: int) -> int:
        """Write one queued item; returns the count of commands written so far."""
        what, stamp, value = item
        if what == "state":
            seq = getattr(value, "seq", None)
            if seq is not None:
                if self._last_seq is not None and seq != self._last_seq + 1:
                    self.gaps += 1
                self._last_seq = seq
            if self._encode is not None:
                for key, message, sequence in self._encode(value):
                    self.writer.write(key, message, stamp, sequence)
            if self._extra is not None:
                for key, message, sequence in self._extra(value, stamp):
                    self.writer.write(key, message, stamp, sequence)
        elif what == "command":
            robot, verb, request, reply, t = value
            self.writer.write_command(robot, verb, request, reply, stamp, commands, t)
            commands += 1
        else:
            key, message, sequence = value
            self.writer.write(key, message, stamp, sequence)
        return commands

    def close(self, timeout: float | None = None) -> None:
        """Write what is queued (after calling ``on_close``, if set), then close the file."""
        if self._declared is not None:
            self._declared.close()
            self._declared = None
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


PROFILES = ("foxglove", "ros2")
"""Recording profiles: ``foxglove`` (the twin's JSON channels and the Foxglove channels of
:mod:`twin.io.foxglove`; MCAP profile empty) and ``ros2`` (a rosbag2 file: :mod:`twin.io.rosbag`)."""


def record_server(server: TwinServer | Any, path: str | Path, metadata: Mapping[str, str] | None = None,
                  profile: str = "foxglove") -> Recorder:
    """Record a :class:`twin.service.TwinServer` (or another twin: a :class:`twin.io.replay.Player`,
    whose commands are not recorded) to ``path``, log times wall time [ns since the Unix epoch]
    (each message also carries the simulated time).

    Profile ``foxglove``: every tick's states as the server publishes them
    (:func:`twin.service.encode_snapshot`; ``dropped`` is 0, the recorder drops nothing) and the
    Foxglove channels (:class:`twin.io.foxglove.FoxgloveEncoder`), every command with its reply,
    each robot's info when recording starts and when it stops; once the server has started,
    ``recorder.listen(server.session, server.robot_ids)`` adds the bridge's traffic. Profile
    ``ros2``: the ROS 2 messages of :mod:`twin.io.rosbag` only. Call before ``server.start()``
    to have the first tick; ``close()`` the recorder after ``server.stop()``."""
    if profile not in PROFILES:
        raise ValueError(f"profile must be one of {', '.join(PROFILES)}, got {profile!r}")
    ids = list(server.robot_ids)
    keys = [protocol.state_key(rid) for rid in ids]
    infos_now = [server.info(rid) for rid in ids]
    first = infos_now[0]
    meta = {"source": "serve", "scenario": str(first.get("scenario", "")), "period": repr(server.period),
            "robots": ",".join(ids), "plant": str(first.get("plant", {}).get("model", "")),
            "controller": str(first.get("controller", {}).get("model", "")), "profile": profile, **(metadata or {})}
    if profile == "ros2":
        from twin.io import rosbag

        bag = rosbag.BagEncoder(ids, [params_of(info) for info in infos_now])
        recorder = Recorder(RecordingWriter(path, clock="wall", metadata=meta, profile="ros2"), None,
                            extra=bag.recorded)

        def on_velocity(robot: str, verb: str, payload: Any, reply: dict[str, Any]) -> None:
            if verb != "velocity" or not reply.get("ok"):
                return
            request = _request(payload)
            if isinstance(request, dict):
                topic, message = bag.cmd_vel(robot, request)
                recorder.message(topic, message)

        server.add_observer(recorder.observe)
        if hasattr(server, "add_command_observer"):
            server.add_command_observer(on_velocity)
        return recorder
    fox = FoxgloveEncoder.for_infos(infos_now)
    recorder = Recorder(RecordingWriter(path, clock="wall", metadata=meta),
                        lambda snap: zip(keys, encode_snapshot(snap), [snap.seq] * len(keys)), extra=fox.recorded)

    def infos(rec: Recorder) -> None:
        for rid in ids:
            rec.message(protocol.info_key(rid), protocol.encode_reply(server.info(rid)))

    def on_command(robot: str, verb: str, payload: Any, reply: dict[str, Any]) -> None:
        t = reply.get("t")
        recorder.command(robot, verb, _request(payload), reply, t if isinstance(t, (int, float)) else None)

    infos(recorder)
    server.add_observer(recorder.observe)
    if hasattr(server, "add_command_observer"):
        server.add_command_observer(on_command)
    recorder.on_close = infos
    return recorder
