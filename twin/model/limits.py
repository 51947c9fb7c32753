"""The documented ranges of the twin: where a robot may be, how fast it may go, what its drives deliver.

These bound what a command may ask for (:mod:`twin.protocol`) and what a running twin may
become before it is stopped as diverged (:class:`Envelope`). They are physical, generous
for a robot of Table 1's class (a 22 kg platform on 0.05 m wheels whose runs in the paper
stay under 0.2 m/s and 0.1 N m), and tight enough that no accepted value can overflow the
arithmetic. SI units throughout; docs/protocol.md lists them with their reasons.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "ACCELERATION_MAX",
    "ANGLE_MAX",
    "ANGULAR_ACCELERATION_MAX",
    "DRIVE_TORQUE_LIMIT",
    "PERIOD_MAX",
    "PERIOD_MIN",
    "SPEED_MAX",
    "TURN_RATE_MAX",
    "WORKSPACE",
    "Envelope",
    "check_period",
]

WORKSPACE = 1000.0
"""Largest |x|, |y| of a pose a command may ask for [m]: a large building's floor, and room for
a fleet of 10 000 on a 10 m grid."""
ANGLE_MAX = 1000.0
"""Largest |phi|, |phi_i| a command may ask for [rad]: postures are not wrapped, so a robot
that spins for an hour at 0.3 rad/s is at about 1000 rad."""
SPEED_MAX = 5.0
"""Largest platform speed a command may ask for (|x'|, |y'|, and a trajectory's) [m/s]: 25
times the paper's runs, a brisk run for the prototype's 0.05 m wheels (100 rad/s)."""
TURN_RATE_MAX = 10.0
"""Largest |phi'| a command may ask for [rad/s]."""
ACCELERATION_MAX = 20.0
"""Largest platform acceleration a trajectory may ask for [m/s^2] (2 g)."""
ANGULAR_ACCELERATION_MAX = 100.0
"""Largest |phi''| a trajectory may ask for [rad/s^2]."""
DRIVE_TORQUE_LIMIT = 0.5
"""Largest torque a wheel's drive delivers [N m], at the plant and at the emulated board: six
times the largest torque of the paper's runs. Any torque a plant is given is clamped to it."""
PERIOD_MIN = 1e-4
"""Shortest sampling period a twin runs at [s]."""
PERIOD_MAX = 1.0
"""Longest sampling period a twin runs at [s] (the paper's is 0.02 s)."""


@dataclass(frozen=True)
class Envelope:
    """Where a running robot may be before it counts as diverged and its step is stopped.

    Everything must be finite, and: platform speed |(x', y')| <= ``speed``, |phi'| <=
    ``turn_rate``, caster rates |phi_i'| <= ``caster_rate``, wheel rates |w| <= ``wheel_rate``,
    the controller's torques |u| <= ``torque`` (far above :data:`DRIVE_TORQUE_LIMIT`: a
    controller asking for this much has lost the robot, whatever the drives deliver), and the
    position within ``distance`` of the origin. The defaults are four times the command limits.
    """

    speed: float = 4 * SPEED_MAX
    turn_rate: float = 4 * TURN_RATE_MAX
    caster_rate: float = 1000.0
    wheel_rate: float = 1000.0
    torque: float = 1000.0
    distance: float = 1e6

    def _checks(self, q: np.ndarray, xv: np.ndarray, w: np.ndarray, u: np.ndarray,
                caster_rates: np.ndarray | None) -> list[tuple[np.ndarray, float, str, str]]:
        checks = [
            (np.hypot(xv[:, 0], xv[:, 1]), self.speed, "platform speed", "m/s"),
            (np.abs(xv[:, 2]), self.turn_rate, "turn rate |phi'|", "rad/s"),
            (np.abs(w).max(axis=1), self.wheel_rate, "wheel rate", "rad/s"),
            (np.abs(u).max(axis=1), self.torque, "torque", "N m"),
            (np.hypot(q[:, 0], q[:, 1]), self.distance, "distance from the origin", "m"),
        ]
        if caster_rates is not None:
            checks.append((np.abs(caster_rates).max(axis=1), self.caster_rate, "caster rate", "rad/s"))
        return checks

    def outside(self, q: np.ndarray, xv: np.ndarray, w: np.ndarray, u: np.ndarray,
                caster_rates: np.ndarray | None = None) -> np.ndarray:
        """Which robots are outside the envelope: arrays with a leading robot axis (q (N, 5),
        xv (N, 3), w u (N, 4), caster rates (N, 2)) in, a bool array (N,) out."""
        parts = _parts(q, xv, w, u, caster_rates)
        with np.errstate(invalid="ignore"):
            bad = ~np.logical_and.reduce([np.isfinite(a).all(axis=1) for a in parts])
            for values, limit, _, _ in self._checks(*parts[:4], parts[4] if len(parts) > 4 else None):
                bad |= values > limit
        return bad

    def reason(self, q: np.ndarray, xv: np.ndarray, w: np.ndarray, u: np.ndarray,
               caster_rates: np.ndarray | None = None) -> str | None:
        """Why one robot (1-D arrays) is outside the envelope, or None if it is inside."""
        parts = _parts(q, xv, w, u, caster_rates)
        names = ("pose", "velocity", "wheel rates", "torques", "caster rates")
        bad = [name for name, a in zip(names, parts) if not np.isfinite(a).all()]
        if bad:
            return f"diverged: non-finite {', '.join(bad)}"
        for values, limit, what, unit in self._checks(*parts[:4], parts[4] if len(parts) > 4 else None):
            if values[0] > limit:
                return f"diverged: {what} {values[0]:.3g} {unit} beyond the envelope's {limit:g} {unit}"
        return None


def _parts(q: np.ndarray, xv: np.ndarray, w: np.ndarray, u: np.ndarray,
           caster_rates: np.ndarray | None) -> list[np.ndarray]:
    arrays = [q, xv, w, u] + ([caster_rates] if caster_rates is not None else [])
    return [np.atleast_2d(np.asarray(a, dtype=float)) for a in arrays]


def check_period(period: float) -> float:
    """``period`` if it is a sampling period the twin runs at, else ``ValueError`` with the range."""
    if isinstance(period, bool) or not isinstance(period, (int, float)) or not math.isfinite(period) or not (
            PERIOD_MIN <= period <= PERIOD_MAX):
        raise ValueError(f"period must be between {PERIOD_MIN:g} and {PERIOD_MAX:g} s, got {period!r}")
    return float(period)
