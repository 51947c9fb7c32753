"""A tick of a running twin, as its observers see it, and its state messages on the wire.

The server's loop hands a :class:`Snapshot` to every observer after each tick (the Zenoh
publisher, the viewer, the recorder); a replay hands out the same from a recording.
:func:`encode_snapshot` and :func:`encode_fleet_snapshot` turn one into the state messages of
:mod:`twin.protocol.state`; :func:`snapshot_from_states` is the way back, from recorded ones.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from twin import protocol
from twin.sim import TICK_ARRAYS, Sample

__all__ = ["Snapshot", "encode_fleet_snapshot", "encode_snapshot", "snapshot_from_states"]


@dataclass(frozen=True)
class Snapshot:
    """The twin after one tick of the clock, handed to every observer (read-only).

    ``sample`` is the batched :class:`twin.sim.Sample` at instant ``k`` with a leading robot
    axis (q (N, 5), xv (N, 3), theta w u (N, 4), xd xvd xad e (N, 3)), in ``robot_ids``
    order; its ``u`` is the torque held from this instant. ``seq`` counts ticks from 0 (one
    per snapshot, paused ticks included), ``t = k * period`` [s], ``wall`` is ``time.time()``
    [s], ``late`` how late the tick started after its deadline [s]. Per robot: ``resets``
    since start; in hardware mode ``bridge`` (what the bridge did for the period that ended
    here), ``missed`` deadlines and ``saturated`` (a D/A channel at its rail over that period),
    and the sample's ``u`` is the torque the bridge's drives held over that period. ``fault``
    says which robots are stopped (diverged, or their bridge lost) and ``fault_reason`` why;
    ``motion`` whether each robot follows a trajectory or velocity commands, and ``deadman``
    which ones in velocity mode are being brought to rest for want of a command. ``replay``
    marks a tick played back from a recording.
    """

    seq: int
    k: int
    t: float
    wall: float
    period: float
    robot_ids: tuple[str, ...]
    sample: Sample
    running: bool
    clock: str
    mode: str
    rate: float
    overruns: int
    skipped: int
    late: float
    lockstep: bool = False
    resets: tuple[int, ...] = ()
    bridge: tuple[str, ...] = ()
    fault: tuple[bool, ...] = ()
    fault_reason: tuple[str, ...] = ()
    missed: tuple[int, ...] = ()
    saturated: tuple[bool, ...] = ()
    motion: tuple[str, ...] = ()
    deadman: tuple[bool, ...] = ()
    replay: bool = False


def encode_snapshot(snap: Snapshot, dropped: int = 0) -> list[bytes]:
    """Every robot's state message at ``snap``, as published on ``omnitwin/<id>/state``
    (``dropped``: ticks the publisher has dropped so far)."""
    return protocol.encode_states(snap.robot_ids, **_state_fields(snap, dropped), replay=snap.replay)


def encode_fleet_snapshot(snap: Snapshot, server: str, dropped: int = 0, encoding: str = "json") -> bytes:
    """The fleet message at ``snap``, as published on ``omnitwin/@fleet/<server>/state``, in
    ``encoding`` (one of :data:`twin.protocol.FLEET_ENCODINGS`)."""
    encode = protocol.encode_fleet_state_binary if encoding == "binary" else protocol.encode_fleet_state
    return encode(server, snap.robot_ids, **_state_fields(snap, dropped))


def _state_fields(snap: Snapshot, dropped: int) -> dict[str, Any]:
    s = snap.sample
    n = len(snap.robot_ids)
    per_robot: dict[str, Any] = {"resets": snap.resets or (0,) * n, "fault": snap.fault or (False,) * n,
                                 "fault_reason": snap.fault_reason or ("",) * n,
                                 "motion": snap.motion or ("trajectory",) * n, "deadman": snap.deadman or (False,) * n}
    if snap.bridge:
        per_robot.update(bridge=snap.bridge, missed=snap.missed, saturated=snap.saturated or (False,) * n)
    return dict(
        arrays={name: getattr(s, name) for name in TICK_ARRAYS},
        seq=snap.seq, k=snap.k, t=snap.t, wall=snap.wall, period=snap.period, running=snap.running,
        clock=snap.clock, mode=snap.mode, rate=snap.rate, overruns=snap.overruns, late=snap.late,
        dropped=dropped, per_robot=per_robot, lockstep=snap.lockstep,
    )


def snapshot_from_states(robot_ids: Sequence[str], states: Mapping[str, Mapping[str, Any]], *, seq: int,
                         period: float, running: bool, clock: str, rate: float, replay: bool = True) -> Snapshot:
    """A snapshot of recorded state messages (decoded JSON objects, one per robot of
    ``robot_ids``): their values as recorded, the clock (``running``, ``clock``, ``rate``) of
    whoever plays them back. A missing number is NaN; missing hardware fields take their
    ideal-mode values, and a recording made before velocity mode existed reads as trajectory mode."""
    first = states[robot_ids[0]]

    def column(name: str, size: int) -> np.ndarray:
        rows = [states[rid].get(name) or [math.nan] * size for rid in robot_ids]
        return np.array([[math.nan if v is None else v for v in row] for row in rows], dtype=float)

    def per_robot(name: str, default: Any) -> tuple:
        return tuple(states[rid].get(name, default) for rid in robot_ids)

    k, t = int(first.get("k", seq)), float(first.get("t", 0.0))
    sample = Sample(k, t, *(column(name, spec.size) for name, spec in TICK_ARRAYS.items()))
    hardware = first.get("mode") == "hardware"
    return Snapshot(
        seq=seq, k=k, t=t, wall=float(first.get("wall", time.time())), period=period, robot_ids=tuple(robot_ids),
        sample=sample, running=running, clock=clock, mode=str(first.get("mode", "ideal")), rate=rate,
        overruns=int(first.get("overruns", 0)), skipped=0, late=float(first.get("late", 0.0)),
        lockstep=bool(first.get("lockstep", False)), resets=per_robot("resets", 0),
        bridge=per_robot("bridge", "none") if hardware else (), fault=per_robot("fault", False),
        fault_reason=per_robot("fault_reason", ""), missed=per_robot("missed", 0) if hardware else (),
        saturated=per_robot("saturated", False) if hardware else (),
        motion=per_robot("motion", "trajectory"), deadman=per_robot("deadman", False), replay=replay)
