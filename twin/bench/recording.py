"""What the recordings' Foxglove channels and the ROS 2 profile cost (``omnitwin bench --only recording``).

- the encoder's work per tick (:class:`twin.io.foxglove.FoxgloveEncoder` and its protobuf
  encoding, :class:`twin.io.rosbag.BagEncoder`), per robot: what the recorder's thread does
  beside writing the twin's JSON;
- the served loop with a recorder of the twin's JSON only against one with the Foxglove
  channels (alternated, in this process): the process's CPU per tick (loop and recorder
  threads), the loop's work per tick p50 and its overruns;
- the file: bytes per tick per robot of a headless run's recording, JSON channels only, with
  the Foxglove channels, and as a ROS 2 bag.
"""

from __future__ import annotations

import socket
import statistics
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from twin import protocol, sim
from twin.bench.simulation import Report, median_time
from twin.io.foxglove import FoxgloveEncoder, encode
from twin.io.recorder import Recorder, record_server
from twin.io.recording import RecordingWriter, open_recording
from twin.io.rosbag import BagEncoder
from twin.io.runs import write_run
from twin.model.params import RobotParams
from twin.service import ServerConfig, TwinServer, encode_snapshot

__all__ = ["run"]


def _sample(n: int, k: int) -> sim.Sample:
    rng = np.random.default_rng(k)
    return sim.Sample(k, k * 0.02, **{name: rng.normal(size=(n, spec.size)) for name, spec in sim.TICK_ARRAYS.items()})


def _encoders(report: Report, fleets: Sequence[int], quick: bool) -> None:
    for n in fleets:
        ids = [f"robot{i}" for i in range(n)]
        samples = [_sample(n, k) for k in range(50)]
        fox = FoxgloveEncoder(ids, [RobotParams()] * n)
        bag = BagEncoder(ids)
        counter = iter(range(10**9))

        def fox_tick(fox: FoxgloveEncoder = fox, samples: list = samples, counter=counter) -> None:
            i = next(counter)
            for _, message in fox.tick(i * 20_000_000, samples[i % 50], i):
                encode(message)

        def bag_tick(bag: BagEncoder = bag, samples: list = samples, counter=counter) -> None:
            i = next(counter)
            bag.tick(i * 20_000_000, samples[i % 50], i)

        number = 20 if quick else 100
        report(f"recording: Foxglove channels, encoder work per tick per robot ({n} robots)",
               median_time(fox_tick, number) / n * 1e6, "us")
        report(f"recording: ROS 2 bag messages, encoder work per tick per robot ({n} robots)",
               median_time(bag_tick, number) / n * 1e6, "us")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _served_window(n: int, seconds: float, foxglove: bool, folder: Path) -> dict[str, float]:
    """A server of ``n`` robots at rate 1 recording ``seconds`` of wall time: JSON only, or with
    the Foxglove channels (the profile ``omnitwin serve --record`` writes)."""
    server = TwinServer(ServerConfig(scenario="table3", robots=n, rate=1.0, listen=[f"tcp/127.0.0.1:{_free_port()}"]))
    path = folder / f"{n}-{foxglove}-{time.monotonic_ns()}.mcap"
    if foxglove:
        recorder = record_server(server, path)
    else:
        keys = [protocol.state_key(rid) for rid in server.robot_ids]
        recorder = Recorder(RecordingWriter(path, clock="wall"),
                            lambda snap: zip(keys, encode_snapshot(snap), [snap.seq] * len(keys)))
        server.add_observer(recorder.observe)
    server.start()
    try:
        time.sleep(0.5)  # past the start: the figures are of the steady state
        seq0, cpu0 = server.latest().seq, time.process_time()
        time.sleep(seconds)  # a measurement window of wall time, not a wait for an event
        seq1, cpu1 = server.latest().seq, time.process_time()
        stats = server.stats()
    finally:
        server.stop()
        recorder.close()
    return {"cpu": (cpu1 - cpu0) / max(seq1 - seq0, 1), "work": stats["work_p50"], "overruns": stats["overruns"]}


def _loop(report: Report, fleets: Sequence[int], seconds: float) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        for n in fleets:
            figures: dict[bool, list[dict[str, float]]] = {False: [], True: []}
            for foxglove in (False, True, False, True):  # alternated: both see the same machine load
                figures[foxglove].append(_served_window(n, seconds, foxglove, Path(tmp)))
            for foxglove, windows in figures.items():
                label = "with the Foxglove channels" if foxglove else "JSON only"
                report(f"recording: served {n} robot(s), {label}: process CPU per tick (median of 2), overruns "
                       f"{sum(w['overruns'] for w in windows):g}",
                       statistics.median(w["cpu"] for w in windows) * 1e3, "ms")
                report(f"recording: served {n} robot(s), {label}: loop work per tick p50 (median of 2)",
                       statistics.median(w["work"] for w in windows) * 1e3, "ms")


def _sizes(report: Report, fleets: Sequence[int], duration: float) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        for n in fleets:
            run = sim.run(sim.build("table3", n_robots=n if n > 1 else None), duration)
            run.scenario = "table3"
            ticks = len(run.t)
            ids = [f"robot{i}" for i in range(n)]
            fox, ros = Path(tmp) / f"fox{n}.mcap", Path(tmp) / f"ros{n}.mcap"
            write_run(run, fox, ids)
            write_run(run, ros, ids, profile="ros2")
            json_only = Path(tmp) / f"json{n}.mcap"
            with RecordingWriter(json_only, clock="sim", metadata=open_recording(fox).metadata) as writer:
                for record in open_recording(fox).records(kinds=["state"]):
                    writer.write(record.key, record.data, record.log_time, record.sequence)
            for label, path in (("JSON channels only", json_only), ("with the Foxglove channels", fox),
                                ("ROS 2 bag", ros)):
                report(f"recording: file size per tick per robot, {label} ({n} robots, {duration:g} s headless)",
                       path.stat().st_size / ticks / n, "B")


def run(report: Report, quick: bool = False) -> None:
    """Measure and report (see the module docstring)."""
    import os

    fleets = (1, 16)
    report("recording: load average over the last minute before these runs", os.getloadavg()[0], "")
    _encoders(report, fleets, quick)
    _sizes(report, fleets, 10.0 if quick else 30.0)
    _loop(report, fleets, 2.0 if quick else 5.0)
