"""Recordings made before, rewritten for the tools: with the Foxglove channels, or as a ROS 2 bag.

:func:`convert` reads a recording's ticks (:meth:`twin.io.replay.Player.ticks`, so whatever
replays converts) and writes a new file:

- profile ``foxglove``: every JSON message of the input as it was (states, commands, infos,
  hardware traffic; an input's own Foxglove channels are made afresh), and the Foxglove channels
  of :mod:`twin.io.foxglove` for every tick;
- profile ``ros2``: a rosbag2 MCAP of :mod:`twin.io.rosbag`'s messages, ``/<id>/cmd_vel`` from
  the recorded ``velocity`` commands the twin accepted.

Times: a recording's log times are kept, except for a headless run recorded before
recordings carried an epoch (``clock: sim`` without ``epoch_ns``: log times from 0, dated
1970), which is moved to an epoch: ``epoch_ns`` if given, else the input file's modification
time (when it was written); the output's metadata then says ``epoch_ns``.
"""

from __future__ import annotations

import math
from pathlib import Path

from twin.io.foxglove import FoxgloveEncoder, encode, params_of
from twin.io.recording import Record, RecordingReader, RecordingWriter
from twin.io.replay import Player, Tick
from twin.io.rosbag import BagEncoder

__all__ = ["PROFILES", "convert"]

PROFILES = ("foxglove", "ros2")


def _epoch(rec: RecordingReader, epoch_ns: int | None) -> int:
    """What to add to the input's log times (see the module docstring)."""
    if rec.metadata.get("clock") != "sim" or "epoch_ns" in rec.metadata:
        return 0
    return int(epoch_ns) if epoch_ns is not None else rec.path.stat().st_mtime_ns


def convert(rec: RecordingReader, out: str | Path, profile: str, *, epoch_ns: int | None = None) -> int:
    """Write ``rec`` to ``out`` in ``profile`` (``foxglove`` or ``ros2``); returns the messages written."""
    if profile not in PROFILES:
        raise ValueError(f"profile must be one of {', '.join(PROFILES)}, got {profile!r}")
    if Path(out).resolve() == rec.path.resolve():
        raise ValueError(f"{out} is the recording being converted: write to another file")
    player = Player(rec, speed=0.0)
    ids = player.robot_ids
    shift = _epoch(rec, epoch_ns)
    meta = {**rec.metadata, "profile": profile, "converted_from": rec.path.name}
    if shift:
        meta["epoch_ns"] = str(shift)
    infos = [player.info(rid) for rid in ids]
    clock = rec.metadata.get("clock") if rec.metadata.get("clock") in ("wall", "sim") else "wall"
    with RecordingWriter(out, clock=clock, metadata=meta, profile="ros2" if profile == "ros2" else "") as writer:
        if profile == "ros2":
            _write_bag(rec, player, writer, BagEncoder(ids, [params_of(info) for info in infos]), shift)
            return writer.count
        fox = FoxgloveEncoder.for_infos(infos)
        own = {"/tf", "/scene", "/trails", *(f"/{rid}/tracking" for rid in ids)}
        current: Tick | None = None  # the tick being gathered, written once its states are all read

        def flush() -> None:
            if current is not None and len(current.states) == len(ids):
                snap = player.snapshot(current)
                for topic, message in fox.tick(current.log_time + shift, snap.sample, current.seq):
                    writer.write(topic, encode(message), current.log_time + shift, current.seq)

        for record in rec.records():
            if record.key in own:
                continue
            if record.kind == "state" and record.robot in ids and isinstance(record.data, dict):
                seq = record.data.get("seq", record.sequence)
                if current is not None and (current.seq != seq or record.robot in current.states):
                    flush()
                    current = None
                if current is None:
                    current = Tick(record.log_time, seq, {})
                current.states[record.robot] = record.data
            writer.write(record.key, record.data, record.log_time + shift, record.sequence)
        flush()
        return writer.count


def _accepted_velocities(rec: RecordingReader) -> list[Record]:
    """The recorded ``velocity`` commands the twin accepted, in file order."""
    return [r for r in rec.records(kinds=["command"])
            if isinstance(r.data, dict) and r.data.get("verb") == "velocity" and isinstance(r.data.get("request"), dict)
            and isinstance(r.data.get("reply"), dict) and r.data["reply"].get("ok")]


def _write_bag(rec: RecordingReader, player: Player, writer: RecordingWriter, bag: BagEncoder, shift: int) -> None:
    """Every complete tick as the bag's messages, the accepted velocity commands as cmd_vel
    between the ticks they came between."""
    ids = player.robot_ids
    commands = iter(_accepted_velocities(rec))
    command = next(commands, None)

    def commands_until(log_time: float) -> None:
        nonlocal command
        while command is not None and command.log_time <= log_time:
            topic, message = bag.cmd_vel(command.robot or ids[0], command.data["request"])
            writer.write(topic, message, command.log_time + shift)
            command = next(commands, None)

    for tick in player.ticks():
        commands_until(tick.log_time)
        if len(tick.states) == len(ids):
            snap = player.snapshot(tick)
            for topic, message in bag.tick(tick.log_time + shift, snap.sample, tick.seq):
                writer.write(topic, message, tick.log_time + shift, tick.seq)
    commands_until(math.inf)
