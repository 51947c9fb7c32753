"""A recorded run: every sampling instant of a simulation, as arrays with time first.

:func:`run` steps a :class:`twin.sim.Simulation` and records a :class:`Run`, whose arrays are
those of :data:`twin.sim.fields.TICK_ARRAYS`; :meth:`Run.write_csv` and :meth:`Run.read_csv`
write and read the paper's columns.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from twin.model.limits import Envelope
from twin.sim.fields import ROW_SLICES, TICK_ARRAYS, describe

if TYPE_CHECKING:
    from twin.sim.simulation import Simulation

__all__ = ["CSV_COLUMNS", "Run", "run"]

CSV_COLUMNS = (
    "t", "x", "y", "phi", "phi1", "phi2", "xdot", "ydot", "phidot",
    "ur1", "ul1", "ur2", "ul2", "ex", "ey", "ephi", "xd", "yd", "phid",
)
"""The CSV's columns, one row per sampling instant (the torques are those held from that instant)."""


class _RunMethods:
    """What a :class:`Run` does; its fields come from the tick table."""

    def summary(self) -> dict[str, Any]:
        """Max and final |error| per axis [m, m, rad] and max |torque| per wheel [N m]."""
        return {
            "max_abs_error": np.abs(self.e).max(axis=0).tolist(),
            "final_error": self.e[-1].tolist(),
            "max_abs_torque": np.abs(self.u).max(axis=0).tolist(),
        }

    def write_csv(self, path: str | Path) -> None:
        """One row per sampling instant, columns :data:`CSV_COLUMNS` (one robot only)."""
        if self.q.ndim != 2:
            raise ValueError("CSV output holds one robot; this run has a fleet")
        data = np.column_stack([self.t, self.q, self.xv, self.u, self.e, self.xd])
        with open(path, "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(CSV_COLUMNS)
            writer.writerows([[repr(float(v)) for v in row] for row in data])

    @classmethod
    def read_csv(cls, path: str | Path, period: float = 0.02) -> Run:
        """Read back what :meth:`write_csv` wrote (desired rates and wheel data are not kept: NaN)."""
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        arrays = {name: np.full((len(data), spec.size), np.nan) for name, spec in TICK_ARRAYS.items()}
        arrays.update(q=data[:, 1:6], xv=data[:, 6:9], u=data[:, 9:13], e=data[:, 13:16], xd=data[:, 16:19])
        return cls(scenario=Path(path).stem, period=period, t=data[:, 0], **arrays)


Run = dataclasses.make_dataclass(
    "Run", [("scenario", str), ("period", float), ("t", np.ndarray), *((name, np.ndarray) for name in TICK_ARRAYS),
            ("fault", str, dataclasses.field(default=""))],
    bases=(_RunMethods,))
Run.__module__ = __name__
Run.__doc__ = (
    "A recorded run: ``scenario`` name, sampling ``period`` T [s], times ``t`` (K+1,) and every array of the tick "
    f"table with time first: {describe()} for one robot (shape (K+1, size)); a fleet adds the robot axis after time.")


CHECK_EVERY = 500
"""Sampling periods between two checks of the envelope in :func:`run`, stepped in one call of
:meth:`Simulation.record` (10 s at T = 20 ms)."""
DEFAULT_ENVELOPE = Envelope()


def run(sim: Simulation, duration: float, progress: Callable[[int], None] | None = None,
        envelope: Envelope | None = DEFAULT_ENVELOPE,
        events: Sequence[tuple[float, Callable[[Simulation], None]]] = ()) -> Run:
    """Step ``sim`` for ``duration`` seconds and record every instant, both ends included.

    ``progress``, if given, is called with the number of periods done every few hundred. The
    run is checked against ``envelope`` as it goes (None: not at all): when a robot leaves it
    (diverged: non-finite, or too fast), the run stops at the first instant outside, which
    is the last one recorded, and ``fault`` says why. ``events``: (time [s], action) pairs;
    each action is called with ``sim`` once, at the first sampling instant at or after its
    time, before that instant is recorded (a payload picked up at t = 20 s: ``sim.set_plant``).
    """
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration >= 0):
        raise ValueError(f"duration must be a non-negative number of seconds, got {duration!r}")
    steps = round(duration / sim.period)
    chunks: list[np.ndarray] = []
    fault = ""
    pending = sorted(((math.ceil(t / sim.period - 1e-9), i, action) for i, (t, action) in enumerate(events)),
                     key=lambda e: e[:2])
    k = 0
    while True:  # up to CHECK_EVERY periods per call of the kernels (never past an event), then the last instant
        while pending and pending[0][0] <= sim.k:
            pending.pop(0)[2](sim)
        n = min(CHECK_EVERY, steps - k, *([pending[0][0] - sim.k] if pending else []))
        data = sim.record(n) if n else sim.rows_array([sim.row()])
        bad = None if envelope is None else _first_outside(envelope, data, sim)
        if bad is not None:
            index, reason = bad
            chunks.append(data[:index + 1])
            fault = f"stopped at t = {(k + index) * sim.period:g} s: {reason}"
            break
        chunks.append(data)
        if progress is not None and (n == 0 or (k + n) // 250 > k // 250):
            progress(k + n)
        if n == 0:
            break
        k += n
    data = np.concatenate(chunks)
    parts = {name: np.moveaxis(data[:, cols], 1, -1) for name, cols in ROW_SLICES.items()}
    t = data[:, 0, 0] if sim.fleet else data[:, 0]
    return Run("", sim.period, t, **parts, fault=fault)


def _first_outside(envelope: Envelope, data: np.ndarray, sim: Simulation) -> tuple[int, str] | None:
    """The first of these rows (:meth:`Simulation.record`'s layout) where a robot is outside
    ``envelope``: its index and why; None if every robot is inside at every one."""
    if not sim.fleet:
        data = data[:, :, None]
    n = data.shape[2]
    flat = {name: np.moveaxis(data[:, sl], 1, -1).reshape(-1, sl.stop - sl.start) for name, sl in ROW_SLICES.items()}
    bad = envelope.outside(flat["q"], flat["xv"], flat["w"], flat["u"])
    if not bad.any():
        return None
    first = int(np.argmax(bad))  # row-major: the earliest instant, then the first robot at it
    j, i = divmod(first, n)
    reason = envelope.reason(*(flat[name][first] for name in ("q", "xv", "w", "u")))
    return j, (f"robot {i}: " if sim.fleet else "") + str(reason)
