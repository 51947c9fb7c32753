"""The fields of one tick of the twin, in one table: every per-tick layout is derived from it.

A tick is a sampling instant k (time t = k T) of one robot: its state, the torque held from
that instant and the desired values. :data:`TICK_ARRAYS` lists the per-robot arrays in order,
with their sizes and meaning; :class:`Sample` (the simulator's view of an instant), the
simulator's flat rows (:data:`ROW_SLICES`), :class:`twin.sim.Run`, the state messages of
:mod:`twin.protocol` and the recorder's and replay's layouts are all built from it, so adding
a field is one line here.

Frames and units (see docs/model.md section 1): world frame Xw-Yw, SI units; wheel order
r1, l1, r2, l2.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["ROW_SIZE", "ROW_SLICES", "TICK_ARRAYS", "Field", "Sample", "describe"]


class Field(NamedTuple):
    """One per-robot array of a tick: its length and what it holds (with units)."""

    size: int
    description: str


TICK_ARRAYS: dict[str, Field] = {
    "q": Field(5, "pose [x m, y m, phi rad, phi1 rad, phi2 rad] (world frame; phi_i absolute caster postures)"),
    "xv": Field(3, "platform velocity [x' m/s, y' m/s, phi' rad/s] (world frame)"),
    "theta": Field(4, "wheel angles [r1, l1, r2, l2] rad, integrated from t = 0 or the last reset"),
    "w": Field(4, "wheel rates [r1, l1, r2, l2] rad/s"),
    "u": Field(4, "wheel torques [u_r1, u_l1, u_r2, u_l2] N m held from this instant (zero-order hold); in "
                  "hardware mode the torques the bridge's drives held over the period that ended at this instant"),
    "xd": Field(3, "desired pose [x m, y m, phi rad]"),
    "xvd": Field(3, "desired velocity [m/s, m/s, rad/s]"),
    "xad": Field(3, "desired acceleration [m/s^2, m/s^2, rad/s^2]"),
    "e": Field(3, "tracking error xd - (x, y, phi) [m, m, rad] (Eq 33)"),
}
"""The per-robot arrays of a tick, in order: name -> (length, description)."""


def _row_slices() -> dict[str, slice]:
    out, start = {}, 1  # a row starts with t
    for name, spec in TICK_ARRAYS.items():
        out[name] = slice(start, start + spec.size)
        start += spec.size
    return out


ROW_SLICES: dict[str, slice] = _row_slices()
"""Where each array sits in a flat row ``[t, q..., xv..., ...]`` (:meth:`twin.sim.Simulation.row`)."""
ROW_SIZE: int = 1 + sum(spec.size for spec in TICK_ARRAYS.values())
"""Length of a flat row: t and every array."""


def describe(prefix: str = "") -> str:
    """The arrays as a line of ``name (size)``, for docstrings and messages."""
    return ", ".join(f"{prefix}{name} ({spec.size})" for name, spec in TICK_ARRAYS.items())


Sample = NamedTuple("Sample", [("k", int), ("t", float), *((name, np.ndarray) for name in TICK_ARRAYS)])
Sample.__doc__ = (
    "The twin at one sampling instant: state, the torque held from now, desired values.\n\n"
    f"k, t, then the arrays of :data:`TICK_ARRAYS`; shapes for one robot: {describe()}; a fleet adds a "
    "leading robot axis.")
Sample.__module__ = __name__
