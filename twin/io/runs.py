"""Headless runs as recordings, and recordings as runs.

:func:`write_run` writes a :class:`twin.sim.Run` as a recording of the state messages a server
would have published; :func:`run_from_recording` reads the recorded states back as a Run
(for plotting or the web export).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from twin import protocol
from twin.io import foxglove
from twin.io.foxglove import FoxgloveEncoder
from twin.io.recording import RecordingError, RecordingReader, RecordingWriter
from twin.model.params import RobotParams
from twin.sim import TICK_ARRAYS, Run, Sample

__all__ = ["run_from_recording", "write_run"]


def write_run(run: Run, path: str | Path, robot_ids: list[str] | None = None,
              metadata: Mapping[str, str] | None = None, *, params: Sequence[RobotParams] | None = None,
              epoch_ns: int | None = None, profile: str = "foxglove") -> int:
    """Write a :class:`twin.sim.Run` as a recording; returns the number of messages written.

    ``log_time`` is ``epoch_ns + t`` [ns]: the simulated time from an epoch, by default the
    wall time when writing starts (``omnitwin simulate`` passes the run's wall start), so tools
    that show dates show the day of the run; the metadata says ``clock: sim`` and ``epoch_ns``.
    Profile ``foxglove``: every sampling instant as the state messages of ``omnitwin/<id>/state``
    (ids ``robot0``... by default) in the server's shape (:func:`twin.protocol.encode_states`;
    ``rate`` 0: as fast as possible, ``wall`` when written) and the Foxglove channels
    (:class:`twin.io.foxglove.FoxgloveEncoder`, robots of ``params``: one per robot, the
    defaults if None). Profile ``ros2``: a rosbag2 file (:mod:`twin.io.rosbag`)."""
    fleet = run.q.ndim == 3
    n = run.q.shape[1] if fleet else 1
    ids = robot_ids or [f"robot{i}" for i in range(n)]
    if len(ids) != n:
        raise ValueError(f"need {n} robot ids, got {len(ids)}")
    if profile not in ("foxglove", "ros2"):
        raise ValueError(f"profile must be foxglove or ros2, got {profile!r}")
    epoch = time.time_ns() if epoch_ns is None else int(epoch_ns)
    meta = {"source": "simulate", "scenario": run.scenario, "period": repr(run.period), "robots": ",".join(ids),
            "epoch_ns": str(epoch), "profile": profile, **(metadata or {})}
    arrays = {name: getattr(run, name) for name in TICK_ARRAYS}
    keys = [protocol.state_key(rid) for rid in ids]
    robots = list(params) if params is not None else [RobotParams()] * n
    if profile == "ros2":
        from twin.io.rosbag import BagEncoder

        extra = BagEncoder(ids, robots).tick
    else:
        extra = FoxgloveEncoder(ids, robots).tick
    with RecordingWriter(path, clock="sim", metadata=meta, profile="ros2" if profile == "ros2" else "") as writer:
        for i in range(len(run.t)):
            t = float(run.t[i])
            stamp = epoch + round(t * 1e9)
            tick = {name: a[i] for name, a in arrays.items()}
            if profile == "foxglove":
                payloads = protocol.encode_states(
                    ids, {name: tick[name] for name in protocol.STATE_ARRAYS}, seq=i, k=i, t=t, wall=time.time(),
                    period=run.period, running=True, clock="running", mode="ideal", rate=0.0, overruns=0,
                    late=0.0, dropped=0)
                for key, payload in zip(keys, payloads):
                    writer.write(key, payload, stamp, i)
            sample = Sample(i, t, **{name: np.reshape(a, (n, -1)) for name, a in tick.items()})
            for topic, message in extra(stamp, sample, i):
                writer.write(topic, foxglove.encode(message) if profile == "foxglove" else message, stamp, i)
        return writer.count


def run_from_recording(rec: RecordingReader, robots: list[str] | None = None) -> Run:
    """The recorded states as a :class:`twin.sim.Run` (a fleet if several robots), for
    plotting or :func:`twin.io.export.export_run`. Instants where any robot's state is missing
    are dropped; fields a state lacks are NaN."""
    ids = robots or rec.robots
    if not ids:
        raise RecordingError(f"{rec.path} holds no state messages")
    by_seq: dict[int, dict[str, Any]] = {}
    wanted = {protocol.state_key(rid): rid for rid in ids}
    for record in rec.records(keys=wanted):
        by_seq.setdefault(record.data.get("seq", record.sequence), {})[wanted[record.key]] = record.data
    seqs = [k for k in sorted(by_seq) if len(by_seq[k]) == len(ids)]
    if not seqs:
        raise RecordingError(f"{rec.path}: no instant holds the states of all of {', '.join(ids)}")

    def column(name: str) -> np.ndarray:
        rows = [[by_seq[k][rid].get(name, [math.nan] * TICK_ARRAYS[name].size) for rid in ids] for k in seqs]
        a = np.array(rows, dtype=float)
        return a[:, 0] if len(ids) == 1 else a

    t = np.array([by_seq[k][ids[0]]["t"] for k in seqs], dtype=float)
    period = float(rec.metadata.get("period", np.median(np.diff(t)) if len(t) > 1 else 0.02))
    return Run(rec.metadata.get("scenario", rec.path.stem), period, t, **{name: column(name) for name in TICK_ARRAYS})
