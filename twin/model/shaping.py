"""Jerk-limited shaping of one velocity: from where it is to where it is asked to go.

A velocity v with acceleration a (one axis) is steered to a target velocity by a
piecewise-constant jerk, time-optimally under two limits: |a| <= ``acceleration`` and
|jerk| <= ``jerk``. The motion is a :class:`Profile`: pieces of constant jerk, so the
velocity is piecewise quadratic, the acceleration piecewise linear and continuous (no jump),
and the displacement piecewise cubic; all are exact polynomials, nothing is integrated
numerically.

The time-optimal law (the classic "S-curve" for a double integrator in v): bring the
acceleration towards a peak ``a_p`` at full jerk, hold the acceleration limit if the peak
reaches it, then bring the acceleration back to 0 at full jerk so that the velocity arrives
at the target exactly as the acceleration reaches 0. From (v0, a0) towards a target above
v0 + a0|a0|/(2J) (what bringing a to 0 at once would give), with J the jerk limit:

    a_p = sqrt((2 J dv + a0^2) / 2),  dv = target - v0     (no plateau; clipped to A)

and a plateau at A of duration (dv - (2 A^2 - a0^2) / (2 J)) / A when a_p > A. A target
below mirrors it (signs flipped). Units are the caller's: m/s, m/s^2, m/s^3 for a
translation, rad/s, rad/s^2, rad/s^3 for a rotation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Profile", "advance", "shape"]


@dataclass(frozen=True)
class Profile:
    """A velocity made of pieces of constant jerk, from time ``starts[0]`` on.

    Piece k starts at ``starts[k]`` [s] with velocity ``v[k]``, acceleration ``a[k]`` and holds
    jerk ``j[k]`` until the next piece starts; the last piece lasts for ever. Arrays of shape
    (K,); ``d[k]`` is the displacement from ``starts[0]`` to ``starts[k]`` (the integral of the
    velocity).
    """

    starts: np.ndarray
    v: np.ndarray
    a: np.ndarray
    j: np.ndarray
    d: np.ndarray

    @classmethod
    def from_pieces(cls, t0: float, v0: float, a0: float, pieces: list[tuple[float, float]],
                    settle: float | None = None) -> Profile:
        """The profile starting at ``t0`` [s] with velocity ``v0`` and acceleration ``a0`` whose
        pieces are (duration [s], jerk) in order (zero-length ones dropped); after them the
        last velocity holds (the acceleration is then 0 if the pieces end at rest). ``settle``:
        the velocity the pieces end at, at rest (as :func:`shape` made them), written exactly
        (the sums leave a rounding error of about 1e-16)."""
        starts, v, a, j, d = [t0], [v0], [a0], [], [0.0]
        for duration, jerk in pieces:
            if duration <= 0.0:
                continue
            j.append(jerk)
            tau = duration
            v.append(v[-1] + a[-1] * tau + jerk * tau * tau / 2)
            d.append(d[-1] + v[-2] * tau + a[-1] * tau * tau / 2 + jerk * tau ** 3 / 6)
            a.append(a[-1] + jerk * tau)
            starts.append(starts[-1] + tau)
        j.append(0.0)
        if settle is not None:
            v[-1], a[-1] = settle, 0.0
        return cls(*(np.array(x, dtype=float) for x in (starts, v, a, j, d)))

    @property
    def end(self) -> float:
        """When the last piece starts [s]: from then on the velocity is constant (if it ends at rest)."""
        return float(self.starts[-1])

    def at(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(displacement from ``starts[0]``, velocity, acceleration) at time(s) ``t`` [s], each of
        ``t``'s shape; before ``starts[0]`` as at ``starts[0]``."""
        t = np.asarray(t, dtype=float)
        k = np.maximum(np.searchsorted(self.starts, t, side="right") - 1, 0)
        tau = np.maximum(t - self.starts[k], 0.0)
        v, a, j = self.v[k], self.a[k], self.j[k]
        half = tau * tau / 2
        return self.d[k] + v * tau + a * half + j * half * tau / 3, v + a * tau + j * half, a + j * tau

    def until(self, t: float) -> list[tuple[float, float]]:
        """Its pieces (duration, jerk) cut at time ``t`` [s] (what it does from its start until ``t``)."""
        out = []
        for k in range(len(self.j) - 1):
            start, stop = self.starts[k], min(self.starts[k + 1], t)
            if stop > start:
                out.append((float(stop - start), float(self.j[k])))
        last = float(self.starts[-1])
        if t > last:
            out.append((t - last, 0.0))
        return out


def advance(v: float, a: float, pieces: list[tuple[float, float]], duration: float) -> tuple[float, float, float]:
    """(displacement, velocity, acceleration) after ``duration`` [s] along ``pieces`` (duration,
    jerk) from velocity ``v`` and acceleration ``a``; past the last piece the acceleration is held."""
    d = 0.0
    for length, jerk in (*pieces, (math.inf, 0.0)):
        tau = min(length, duration)
        if tau > 0.0:
            d += v * tau + a * tau * tau / 2 + jerk * tau ** 3 / 6
            v += a * tau + jerk * tau * tau / 2
            a += jerk * tau
            duration -= tau
        if duration <= 0.0:
            break
    return d, v, a


def shape(v0: float, a0: float, target: float, acceleration: float, jerk: float) -> list[tuple[float, float]]:
    """The pieces (duration [s], jerk) that take velocity ``v0`` with acceleration ``a0`` to
    ``target`` at rest (acceleration 0) in the shortest time with |a| <= ``acceleration`` and
    |jerk| <= ``jerk`` (module docstring). ``a0`` beyond the limit is first brought back to it."""
    if not (acceleration > 0 and jerk > 0):
        raise ValueError(f"acceleration and jerk limits must be positive, got {acceleration!r}, {jerk!r}")
    pieces: list[tuple[float, float]] = []
    if abs(a0) > acceleration:  # not reached by a profile of these limits; come back to the limit first
        back = math.copysign(acceleration, a0)
        duration = (abs(a0) - acceleration) / jerk
        pieces.append((duration, -math.copysign(jerk, a0)))
        v0 += (a0 + back) / 2 * duration
        a0 = back
    settle = v0 + a0 * abs(a0) / (2 * jerk)  # where bringing a to 0 at once ends
    sign = 1.0 if target >= settle else -1.0
    dv, a0s = sign * (target - v0), sign * a0  # in the mirrored frame the velocity rises
    peak = math.sqrt(max(0.0, (2 * jerk * dv + a0s * a0s) / 2))
    plateau = 0.0
    if peak > acceleration:
        peak = acceleration
        plateau = (dv - (2 * peak * peak - a0s * a0s) / (2 * jerk)) / peak
    pieces += [((peak - a0s) / jerk, sign * jerk), (max(plateau, 0.0), 0.0), (peak / jerk, -sign * jerk)]
    return pieces
