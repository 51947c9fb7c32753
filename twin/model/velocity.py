"""Velocity mode: a commanded platform velocity shaped into the desired trajectory the
resolved acceleration controller tracks (Eqs 33-34 take x_d, x_d', x_d'').

A velocity command gives the platform's velocity in its own frame Sigma_o (docs/model.md
section 1): ``vx`` along X (towards steering axis 1, "forward"), ``vy`` along Y (to the
left), ``wz`` = phi' (anticlockwise) [m/s, m/s, rad/s]. :class:`VelocityReference` shapes each
of the three body-frame components on its own (:mod:`twin.model.shaping`: jerk-limited,
time-optimal, continuous acceleration) from the reference's state when the command arrives
to the commanded value; at ``stop`` (the command's time plus the deadman) it shapes all three
to rest the same way, and then holds the pose it has reached. So the reference never jumps:
pose, velocity and acceleration are continuous across commands and at the deadman.

Why per axis in the body frame: a command is a body-frame velocity (a ROS ``cmd_vel`` is
one), so "forward" stays forward while the robot turns, and each component's limit is the
one that axis of the platform sees; the price is that the world-frame acceleration adds the
turning term phi' J v (up to |wz| |v| beyond the per-axis limits) and that a diagonal change
reaches its two components at different times.

From body to world (R(phi) the rotation by phi, J = R(pi/2)):

    x_d'  = R(phi_d) v_b,               phi_d' = wz
    x_d'' = R(phi_d) (a_b + wz J v_b),   phi_d'' = wz'
    x_d   = x_d(t0) + integral of R(phi_d) v_b dt

phi_d is the exact integral of the shaped wz (a piecewise cubic); the position integral has
no closed form when the turn rate varies, so it is computed by 4-point Gauss-Legendre
quadrature on pieces at most :data:`QUADRATURE_STEP` long that never straddle a change of
jerk (the integrand is smooth on each; at 10 rad/s and 5 m/s the error bound is 6e-13 m a
piece).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from twin.model.shaping import advance, shape
from twin.model.trajectory import Trajectory

__all__ = ["ACCELERATION", "DEADMAN", "DEADMAN_MAX", "DEADMAN_MIN", "JERK", "QUADRATURE_STEP", "TIME_TOLERANCE",
           "BodyState", "Shaping", "VelocityReference", "check_deadman"]

DEADMAN = 0.5
"""Default deadman [s of simulated time]: with no velocity command for this long, the reference
is shaped to rest."""
DEADMAN_MIN = 0.02
"""Shortest deadman a server or a command may set [s]."""
DEADMAN_MAX = 60.0
"""Longest deadman a server or a command may set [s]: a scripted client may say "this velocity
for a minute", never "for ever"."""

ACCELERATION = (0.5, 0.5, 1.0)
"""Default acceleration limits of the shaped body velocity per axis [m/s^2, m/s^2, rad/s^2]:
0.5 m/s^2 moves Table 1's 22 kg platform with about 0.15 N m per wheel, a third of the
drives' limit; 0 to 0.2 m/s takes 0.65 s."""
JERK = (2.0, 2.0, 4.0)
"""Default jerk limits per axis [m/s^3, m/s^3, rad/s^3]: the acceleration limit is reached in 0.25 s."""
QUADRATURE_STEP = 0.05
"""Longest piece of the position quadrature [s] (at 10 rad/s a piece turns 0.5 rad)."""
TIME_TOLERANCE = 1e-9
"""Instants this close [s] count as one: t = k T and t0 + deadman differ by a rounding error
(0.1 + 0.2 != 15 * 0.02), and the deadman runs out at the sampling instant it falls on."""
_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(4)


def check_deadman(value: float) -> float:
    """``value`` [s] if it is a deadman the twin takes, else ``ValueError`` with the range."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or not (
            DEADMAN_MIN <= value <= DEADMAN_MAX):
        raise ValueError(f"deadman must be between {DEADMAN_MIN:g} and {DEADMAN_MAX:g} s, got {value!r}")
    return float(value)


def _ends(pieces: list[tuple[float, float]]) -> list[float]:
    """When each of ``pieces`` (duration, jerk) ends, from their start [s] (those of :func:`_live`)."""
    ends, t = [], 0.0
    for duration, _ in _live(pieces):
        t += duration
        ends.append(t)
    return ends


def _live(pieces: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """``pieces`` without those shorter than :data:`TIME_TOLERANCE` (rounding leftovers of
    :func:`shape`, 1e-17 s long, that change nothing)."""
    return [p for p in pieces if p[0] > TIME_TOLERANCE]


def _walk(pieces: list[tuple[float, float]], v: float, a: float, times: list[float]
          ) -> list[tuple[float, float, float, float]]:
    """(displacement, velocity, acceleration, jerk from there on) at each of ``times`` [s from
    the start, ascending] along ``pieces`` (duration, jerk) from velocity ``v``, acceleration
    ``a``; past the last piece the motion is at rest (it ends there, as :func:`shape` makes it)."""
    live = _live(pieces)
    k, spent, d, now, out = 0, 0.0, 0.0, 0.0, []
    for t in times:
        left = t - now
        while left > 0.0 and k < len(live):
            length, jerk = live[k]
            tau = min(length - spent, left)
            d += v * tau + a * tau * tau / 2 + jerk * tau ** 3 / 6
            v += a * tau + jerk * tau * tau / 2
            a += jerk * tau
            left -= tau
            spent += tau
            if spent >= length - TIME_TOLERANCE:
                k, spent = k + 1, 0.0
        now = t
        if k >= len(live):
            v, a = 0.0, 0.0  # at rest, exactly (the sums leave about 1e-16)
        out.append((d, v, a, live[k][1] if k < len(live) else 0.0))
    return out


def _until(pieces: list[tuple[float, float]], duration: float) -> list[tuple[float, float]]:
    """``pieces`` cut at ``duration`` [s] from their start, held (jerk 0) beyond their end."""
    out, t = [], 0.0
    for length, jerk in pieces:
        if length > 0.0 and t < duration:
            out.append((min(length, duration - t), jerk))
            t += length
    if duration > t:
        out.append((duration - t, 0.0))
    return out


@dataclass(frozen=True)
class Shaping:
    """The limits a velocity command is shaped with, per body axis (vx, vy, wz):
    ``acceleration`` [m/s^2, m/s^2, rad/s^2] and ``jerk`` [m/s^3, m/s^3, rad/s^3], all positive."""

    acceleration: tuple[float, float, float] = ACCELERATION
    jerk: tuple[float, float, float] = JERK

    def __post_init__(self) -> None:
        for name in ("acceleration", "jerk"):
            values = tuple(float(v) for v in getattr(self, name))
            if len(values) != 3 or not all(math.isfinite(v) and v > 0 for v in values):
                raise ValueError(f"shaping {name}: need three positive numbers (x, y, phi), got {values!r}")
            object.__setattr__(self, name, values)


@dataclass(frozen=True, eq=False)
class BodyState:
    """Where a velocity reference is at one instant: world pose [x m, y m, phi rad], body-frame
    velocity and acceleration (vx, vy, wz) and their rates, each of shape (3,)."""

    pose: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray

    @classmethod
    def from_world(cls, pose: Any, velocity: Any, acceleration: Any) -> BodyState:
        """From world-frame values (x, y, phi), (x', y', phi'), (x'', y'', phi''): v_b = R^T x',
        a_b = R^T x'' - phi' J v_b."""
        pose, xv, xa = (np.asarray(v, dtype=float).reshape(3) for v in (pose, velocity, acceleration))
        c, s = math.cos(pose[2]), math.sin(pose[2])
        vb = np.array([c * xv[0] + s * xv[1], -s * xv[0] + c * xv[1], xv[2]])
        ab = np.array([c * xa[0] + s * xa[1] + xv[2] * vb[1], -s * xa[0] + c * xa[1] - xv[2] * vb[0], xa[2]])
        return cls(pose, vb, ab)


@dataclass(frozen=True, eq=False)
class VelocityReference(Trajectory):
    """Desired motion of velocity mode (module docstring): from ``start`` at time ``t0`` [s],
    the body velocity shaped to ``command`` (vx, vy, wz), then to rest from ``stop`` [s] on.

    Made with :meth:`make`; ``table`` holds the three axes' shaped motions (pieces of constant
    jerk, :mod:`twin.model.shaping`) merged on their common breakpoints: starts (K,), then
    displacement from t0, velocity, acceleration and jerk at each start, each (K, 3). Sampled
    like every trajectory (:meth:`sample`), in the world frame.
    """

    name: ClassVar[str] = "velocity"
    t0: float = 0.0
    stop: float = 0.5
    command: tuple = (0.0, 0.0, 0.0)
    start: BodyState = field(default_factory=lambda: BodyState(np.zeros(3), np.zeros(3), np.zeros(3)))
    table: tuple = ()

    @classmethod
    def make(cls, t0: float, start: BodyState, command: tuple[float, float, float], stop: float,
             shaping: Shaping = Shaping()) -> VelocityReference:
        """The reference from ``start`` at ``t0`` [s] to body velocity ``command`` [m/s, m/s,
        rad/s], shaped to rest from ``stop`` >= t0 [s] on, with ``shaping``'s limits."""
        if not stop >= t0:
            raise ValueError(f"stop ({stop!r}) must not come before t0 ({t0!r})")
        axes = []  # per axis: its pieces (duration, jerk) from t0, and its velocity and acceleration at t0
        for axis in range(3):
            limits = shaping.acceleration[axis], shaping.jerk[axis]
            v0, a0 = float(start.velocity[axis]), float(start.acceleration[axis])
            go = shape(v0, a0, float(command[axis]), *limits)
            _, v_stop, a_stop = advance(v0, a0, go, stop - t0)
            if stop - t0 >= sum(d for d, _ in go):  # the command was reached: it holds exactly
                v_stop, a_stop = float(command[axis]), 0.0
            axes.append((_until(go, stop - t0) + shape(v_stop, a_stop, 0.0, *limits), v0, a0))
        breaks = sorted({t0, *(t0 + b for pieces, _, _ in axes for b in _ends(pieces))})
        rows = [_walk(pieces, v0, a0, [b - t0 for b in breaks]) for pieces, v0, a0 in axes]
        columns = np.array(rows).transpose(2, 1, 0)  # (4 [d, v, a, j], K, 3 axes)
        return cls(t0=float(t0), stop=float(stop), command=tuple(float(c) for c in command), start=start,
                   table=(np.array(breaks), *columns))

    @property
    def rest(self) -> float:
        """When every axis is at rest after the stop [s]: the pose holds from then on."""
        return float(self.table[0][-1])

    def _body(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Displacement, velocity, acceleration of the body axes at ``t``: each t.shape + (3,)."""
        starts, d, v, a, j = self.table
        k = np.maximum(np.searchsorted(starts, t, side="right") - 1, 0)
        tau = np.maximum(t - starts[k], 0.0)[..., None]
        vk, ak, jk = v[k], a[k], j[k]
        half = tau * tau / 2
        return d[k] + vk * tau + ak * half + jk * (half * tau / 3), vk + ak * tau + jk * half, ak + jk * tau

    def _positions(self, t: np.ndarray) -> np.ndarray:
        """x_d, y_d at times ``t`` (flat, within [t0, rest]): the quadrature of R(phi_d) v_b from t0."""
        top = float(t.max(initial=self.t0))
        breaks = self.table[0]
        grid = np.unique(np.concatenate([[self.t0], t, breaks[(breaks > self.t0) & (breaks < top)]]))
        if len(grid) > 1 and float(np.diff(grid).max()) > QUADRATURE_STEP:  # pieces too long: a finer grid
            pieces = math.ceil((top - self.t0) / QUADRATURE_STEP)
            grid = np.unique(np.concatenate([grid, np.linspace(self.t0, top, pieces + 1)]))
        a, b = grid[:-1], grid[1:]
        nodes = (a + b)[:, None] / 2 + (b - a)[:, None] / 2 * _NODES  # (M, 8)
        d, v, _ = self._body(nodes)
        phi = self.start.pose[2] + d[..., 2]
        c, s = np.cos(phi), np.sin(phi)
        integrand = np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)  # (M, 8, 2)
        steps = (b - a)[:, None] / 2 * np.einsum("k,mkc->mc", _WEIGHTS, integrand)
        cumulative = np.vstack([np.zeros((1, 2)), np.cumsum(steps, axis=0)])
        return self.start.pose[:2] + cumulative[np.searchsorted(grid, t)]

    def _evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.clip(t, self.t0, self.rest)  # before t0 as at t0; from the rest on, the rest pose, still
        moving = t < self.rest
        if moving.all():
            return self._evaluate_moving(t)
        # the moving part and the rest pose, in one evaluation (a simulator's block is mostly at rest)
        pos, vel, acc = self._evaluate_moving(np.append(t[moving], self.rest))
        position = np.empty((*t.shape, 3))
        position[...] = pos[-1]
        velocity, acceleration = np.zeros((*t.shape, 3)), np.zeros((*t.shape, 3))
        position[moving], velocity[moving], acceleration[moving] = pos[:-1], vel[:-1], acc[:-1]
        return position, velocity, acceleration

    def _evaluate_moving(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity, acceleration at times ``t`` within [t0, rest]."""
        d, v, a = self._body(t)
        phi = self.start.pose[2] + d[..., 2]
        c, s = np.cos(phi), np.sin(phi)
        wz = v[..., 2]
        xy = self._positions(t.ravel()).reshape(*t.shape, 2)
        ax, ay = a[..., 0] - wz * v[..., 1], a[..., 1] + wz * v[..., 0]  # a_b + wz J v_b
        position = np.concatenate([xy, phi[..., None]], axis=-1)
        velocity = np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1], wz], axis=-1)
        acceleration = np.stack([c * ax - s * ay, s * ax + c * ay, a[..., 2]], axis=-1)
        return position, velocity, acceleration

    def state_at(self, t: float) -> BodyState:
        """The reference at time ``t`` [s] as a :class:`BodyState`: where a new command continues from."""
        if t <= self.t0:  # a second command at the same instant
            return self.start
        d, v, a = (x.reshape(3) for x in self._body(np.array(max(t, self.t0))))
        xy = self._positions(np.array([min(max(t, self.t0), self.rest)]))[0]
        return BodyState(np.array([xy[0], xy[1], self.start.pose[2] + d[2]]), v, a)

    def stopped(self, t: float) -> bool:
        """True from the stop on (within :data:`TIME_TOLERANCE`): the deadman has run out and
        the reference is shaped to rest."""
        return t >= self.stop - TIME_TOLERANCE

    def to_dict(self) -> dict[str, Any]:
        vx, vy, wz = self.command
        return {"name": self.name, "vx": vx, "vy": vy, "wz": wz, "deadman": self.stop - self.t0}

    def _peak_times(self) -> np.ndarray:
        return np.linspace(self.t0, self.rest + 1.0, 2001)
