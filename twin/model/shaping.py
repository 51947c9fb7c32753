"""Jerk-limited shaping of one velocity: from where it is to where it is asked to go.

A velocity v with acceleration a (one axis) is steered to a target velocity by a
piecewise-constant jerk, time-optimally under two limits: |a| <= ``acceleration`` and
|jerk| <= ``jerk``. The motion is a list of pieces (duration, jerk) of constant jerk
(:func:`shape`), so the velocity is piecewise quadratic, the acceleration piecewise linear and
continuous (no jump), and the displacement piecewise cubic; all are exact polynomials
(:func:`advance` follows them), nothing is integrated numerically.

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

__all__ = ["advance", "shape"]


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
