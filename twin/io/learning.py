"""Recordings as identification data: a robot's recorded run as a :class:`twin.learn.data.Series`.

- :func:`series_from_states`: the state messages (``omnitwin/<id>/state``): pose, velocity and
  torque at every instant (in hardware mode the torque a state shows is the one the drives
  delivered over the period that ended there; in ideal mode the one held from there on);
- :func:`series_from_counts`: only the board's counts messages (``omnitwin/<id>/hw/counts``):
  the free-running encoder counters at every instant and, with the next instant's message,
  the D/A's output and what the drives did over each period. A new ``boot`` or ``resets`` is
  a power-up of the board; the counters' windows across it are not used.

:func:`nominal_params` is what the twin's controller believed (the recorded info), the
parameters identification starts from and keeps for what it cannot estimate.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from twin import protocol
from twin.hardware.board import BoardParams
from twin.io.recording import RecordingError, RecordingReader
from twin.learn.data import HALF_WINDOW, Series, from_counts, from_states
from twin.model.params import RobotParams

__all__ = ["SOURCES", "nominal_params", "robot_of_recording", "series", "series_from_counts", "series_from_states"]

SOURCES = ("state", "counts")
"""What identification reads from a recording: the recorded state, or only the board's counts."""


def robot_of_recording(rec: RecordingReader, robot: str | None) -> str:
    """``robot``, or the recording's only robot; a :class:`RecordingError` if that is ambiguous."""
    robots = list(dict.fromkeys([*rec.robots, *(protocol.parse_key(k).robot for k in rec.keys
                                                 if k.endswith("/hw/counts"))]))
    if robot is not None:
        if robot not in robots:
            raise RecordingError(f"{rec.path} holds no robot {robot!r}; it holds {', '.join(robots) or 'none'}")
        return robot
    if len(robots) != 1:
        raise RecordingError(f"{rec.path} holds the robots {', '.join(robots) or 'none'}: name one with --robot")
    return robots[0]


def nominal_params(rec: RecordingReader, robot: str) -> RobotParams:
    """The controller's parameters in the robot's last recorded info (Table 1's when none is recorded)."""
    found: dict[str, Any] | None = None
    for record in rec.records(keys=[protocol.info_key(robot)]):
        params = (record.data.get("controller") or {}).get("params") if isinstance(record.data, dict) else None
        if isinstance(params, dict):
            found = params
    return RobotParams() if found is None else RobotParams.from_dict(found)


def _period(rec: RecordingReader, times: np.ndarray) -> float:
    if "period" in rec.metadata:
        return float(rec.metadata["period"])
    if len(times) < 2:
        raise RecordingError(f"{rec.path}: too few instants to know the sampling period")
    return float(np.median(np.diff(times)))


def _by_instant(rec: RecordingReader, key: str) -> dict[int, dict[str, Any]]:
    out: dict[int, dict[str, Any]] = {}
    for record in rec.records(keys=[key]):
        k = record.data.get("k", record.data.get("seq"))
        if isinstance(k, int):
            out[k] = record.data
    return out


def series_from_states(rec: RecordingReader, robot: str) -> Series:
    """The robot's recorded states as a series (instants missing from the recording: NaN)."""
    states = _by_instant(rec, protocol.state_key(robot))
    if len(states) < 2:
        raise RecordingError(f"{rec.path}: fewer than two states of {robot}")
    ks = np.arange(min(states), max(states) + 1)

    def column(name: str, size: int) -> np.ndarray:
        return np.array([states[k].get(name, [math.nan] * size) if k in states else [math.nan] * size for k in ks],
                        dtype=float)

    t = np.array([states[k]["t"] for k in states], dtype=float)
    period = _period(rec, np.sort(t))
    hardware = any(s.get("mode") == "hardware" for s in states.values())
    return from_states(column("q", 5), column("xv", 3), column("u", 4), period, float(ks[0] * period),
                       held_from=not hardware)


def series_from_counts(rec: RecordingReader, robot: str, params: RobotParams, board: BoardParams = BoardParams(),
                       half_window: int = HALF_WINDOW) -> Series:
    """The robot's counts messages as a series: the board's view only (see the module docstring).
    ``params``: the PC's parameters (Eq 6 and the drive's model); ``board``: the board's model."""
    counts = _by_instant(rec, protocol.counts_key(robot))
    if len(counts) < 2:
        raise RecordingError(f"{rec.path}: fewer than two counts messages of {robot} (was it recorded in hardware "
                             "mode, with `omnitwin serve --mode hardware --record` and a bridge?)")
    ks = np.arange(min(counts), max(counts) + 1)
    n = len(ks)
    wheel, steer = np.full((n, 4), np.nan), np.full((n, 2), np.nan)
    volts, status = np.full((n - 1, 4), np.nan), np.full(n - 1, "watchdog", dtype=object)
    power = None
    for j, k in enumerate(ks):
        msg = counts.get(int(k))
        if msg is None:
            continue
        wheel[j], steer[j] = msg["wheel_total"], msg["steer_total"]
        if j:
            volts[j - 1], status[j - 1] = msg["voltage"], msg["status"]
        if power is not None and (msg["boot"], msg["resets"]) != power:  # a power-up before instant j
            wheel[j - 1] = steer[j - 1] = np.nan  # no rate window across it
            status[j - 1] = "watchdog"  # the period before: the twin moved the robot, its torque is not known
            if j < n - 1:
                status[j] = "power-up"
        power = (msg["boot"], msg["resets"])
    times = np.array([counts[int(k)]["t"] for k in ks if int(k) in counts], dtype=float)
    period = _period(rec, times)
    return from_counts(wheel, steer, volts, status.astype(str), params, board, period, float(ks[0] * period),
                       half_window)


def series(rec: RecordingReader, robot: str, source: str, params: RobotParams,
           board: BoardParams = BoardParams()) -> Series:
    """:func:`series_from_states` or :func:`series_from_counts`, by ``source`` (:data:`SOURCES`)."""
    if source == "state":
        return series_from_states(rec, robot)
    if source == "counts":
        return series_from_counts(rec, robot, params, board)
    raise ValueError(f"source must be one of {', '.join(SOURCES)}, got {source!r}")
