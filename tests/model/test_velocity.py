"""Velocity mode's reference: the jerk-limited shaping of one axis, and the world-frame
reference made from three of them (twin.model.shaping, twin.model.velocity)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from twin.model.shaping import advance, shape
from twin.model.velocity import BodyState, Shaping, VelocityReference, check_deadman

pytestmark = pytest.mark.timeout(60)


@dataclass(frozen=True)
class Profile:
    """The tests' own evaluation of pieces of constant jerk (independent of the reference's
    merged table): a velocity from time ``starts[0]`` on.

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
    def from_pieces(cls, t0: float, v0: float, a0: float, pieces: list[tuple[float, float]]) -> Profile:
        """The profile starting at ``t0`` [s] with velocity ``v0`` and acceleration ``a0`` whose
        pieces are (duration [s], jerk) in order (zero-length ones dropped); after them the
        last velocity holds (the acceleration is then 0 if the pieces end at rest)."""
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

A, J = 0.5, 2.0


def dense(profile: Profile, t0: float, t1: float, n: int = 20001) -> tuple[np.ndarray, ...]:
    t = np.linspace(t0, t1, n)
    return (t, *profile.at(t))


@pytest.mark.parametrize("v0, a0, target", [
    (0.0, 0.0, 0.2),    # reaches the acceleration limit: a plateau
    (0.0, 0.0, 0.05),   # too small a change to reach it: a triangle of acceleration
    (0.3, 0.4, 0.0),    # accelerating away from the target: turns round first
    (0.1, -0.5, 0.1),   # at the target but decelerating: undershoots and comes back
    (-1.0, 0.0, 1.0),
    (0.2, 0.45, 0.2 + 0.45 * 0.45 / (2 * J)),  # exactly where bringing a to 0 at once ends
])
def test_a_shaped_velocity_reaches_its_target_at_rest_within_the_limits(v0, a0, target):
    pieces = shape(v0, a0, target, A, J)
    profile = Profile.from_pieces(0.0, v0, a0, pieces)
    _, d, v, a = dense(profile, 0.0, profile.end + 1.0)
    assert abs(v[-1] - target) < 1e-12 and abs(a[-1]) < 1e-12
    assert np.all(np.abs(a) <= A + 1e-12)
    assert all(abs(jerk) <= J for _, jerk in pieces)
    # continuous: no jump of velocity or acceleration between samples 1e-4 s or less apart
    step = (profile.end + 1.0) / 20000
    assert np.abs(np.diff(v)).max() <= (A + 1e-9) * step and np.abs(np.diff(a)).max() <= (J + 1e-9) * step
    # the displacement is the velocity's integral (trapezoid on the dense grid)
    integral = np.concatenate([[0.0], np.cumsum((v[1:] + v[:-1]) / 2 * step)])
    assert np.abs(d - integral).max() < 1e-6
    # and advance() follows the same pieces to the same end
    end = profile.end + 1.0
    assert np.allclose(advance(v0, a0, pieces, end), (d[-1], v[-1], a[-1]), atol=1e-12)


def test_the_shaping_is_time_optimal_for_a_rest_to_rest_change():
    # 0 -> 0.2 m/s: 0.25 s of jerk up, 0.15 s at 0.5 m/s^2, 0.25 s of jerk down = 0.65 s
    pieces = shape(0.0, 0.0, 0.2, A, J)
    assert math.isclose(sum(d for d, _ in pieces), 0.65, rel_tol=1e-12)
    # 0 -> 0.05 m/s: triangle, peak sqrt(J dv) = 0.316 m/s^2, 2 sqrt(dv / J) = 0.316 s
    pieces = shape(0.0, 0.0, 0.05, A, J)
    assert math.isclose(sum(d for d, _ in pieces), 2 * math.sqrt(0.05 / J), rel_tol=1e-12)


def test_an_acceleration_beyond_the_limit_is_first_brought_back_to_it():
    pieces = shape(0.0, 0.9, 0.5, A, J)
    profile = Profile.from_pieces(0.0, 0.0, 0.9, pieces)
    _, _, v, a = dense(profile, 0.0, profile.end + 1)
    assert abs(v[-1] - 0.5) < 1e-12
    assert np.all(a[np.searchsorted(np.linspace(0, profile.end + 1, 20001), 0.2):] <= A + 1e-12)


def test_bad_limits_are_refused():
    with pytest.raises(ValueError, match="positive"):
        shape(0.0, 0.0, 1.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="three positive numbers"):
        Shaping(acceleration=(1.0, -1.0, 1.0))
    with pytest.raises(ValueError, match=r"between 0\.02 and 60"):
        check_deadman(0.0)
    assert check_deadman(2) == 2.0


START = BodyState(np.array([1.0, -2.0, 0.7]), np.array([0.05, -0.02, 0.1]), np.array([0.1, 0.0, -0.2]))


def test_the_reference_starts_exactly_at_its_start_state():
    ref = VelocityReference.make(3.0, START, (0.3, 0.1, 0.8), 5.0)
    pos, vel, acc = ref.sample(3.0)
    c, s = math.cos(0.7), math.sin(0.7)
    vb, ab = START.velocity, START.acceleration
    assert np.allclose(pos, START.pose, atol=1e-15)
    assert np.allclose(vel, [c * vb[0] - s * vb[1], s * vb[0] + c * vb[1], vb[2]], atol=1e-15)
    turn = np.array([ab[0] - vb[2] * vb[1], ab[1] + vb[2] * vb[0]])  # a_b + wz J v_b
    assert np.allclose(acc, [c * turn[0] - s * turn[1], s * turn[0] + c * turn[1], ab[2]], atol=1e-15)
    back = BodyState.from_world(pos, vel, acc)  # the way back
    assert np.allclose(back.velocity, vb, atol=1e-15) and np.allclose(back.acceleration, ab, atol=1e-15)


def test_position_velocity_and_acceleration_are_consistent_derivatives():
    ref = VelocityReference.make(3.0, START, (0.3, 0.1, 0.8), 5.0)
    t = np.linspace(3.001, 8.0, 400)
    h = 1e-5
    p_plus, v_plus, _ = ref.sample(t + h)
    p_minus, v_minus, _ = ref.sample(t - h)
    _, v, a = ref.sample(t)
    assert np.abs((p_plus - p_minus) / (2 * h) - v).max() < 1e-8
    assert np.abs((v_plus - v_minus) / (2 * h) - a).max() < 1e-8


def test_the_body_velocity_reaches_the_command_then_rest_after_the_stop():
    ref = VelocityReference.make(0.0, START, (0.3, 0.1, 0.8), 4.0)
    for t in (2.5, 3.9):  # shaped within 2 s (0.3 m/s at 0.5 m/s^2 and 1 rad/s^2), held until the stop
        state = ref.state_at(t)
        assert np.allclose(state.velocity, [0.3, 0.1, 0.8], atol=1e-12)
        assert np.allclose(state.acceleration, 0.0, atol=1e-12)
    assert not ref.stopped(3.99) and ref.stopped(4.0)
    rest = ref.state_at(ref.rest)
    assert np.allclose(rest.velocity, 0.0, atol=1e-12) and np.allclose(rest.acceleration, 0.0, atol=1e-12)
    later_pos, later_vel, later_acc = ref.sample(ref.rest + 100.0)
    assert np.allclose(later_pos, rest.pose, atol=1e-12) and not later_vel.any() and not later_acc.any()


def test_a_constant_command_from_rest_follows_the_circle_it_describes():
    # body velocity v forward, turn rate w, held: a circle of radius v / w, centre to the left
    v, w = 0.2, 0.4
    rest = BodyState(np.zeros(3), np.zeros(3), np.zeros(3))
    ref = VelocityReference.make(0.0, rest, (v, 0.0, w), 30.0)
    t0 = 5.0  # well after the shaping (0.65 s and 0.65 s)
    start = ref.state_at(t0)
    tau = np.linspace(0.0, 20.0, 101)
    pos, _, _ = ref.sample(t0 + tau)
    phi = start.pose[2] + w * tau
    centre = start.pose[:2] + v / w * np.array([-math.sin(start.pose[2]), math.cos(start.pose[2])])
    expected = centre + v / w * np.stack([np.sin(phi), -np.cos(phi)], axis=-1)
    assert np.abs(pos[:, :2] - expected).max() < 1e-11
    assert np.abs(pos[:, 2] - phi).max() < 1e-12


def test_a_new_command_continues_the_reference_without_a_jump():
    first = VelocityReference.make(0.0, START, (0.3, 0.1, 0.8), 0.5)
    t = 0.37  # mid-shaping: acceleration not zero
    second = VelocityReference.make(t, first.state_at(t), (-0.2, 0.0, -0.5), t + 0.5)
    for a, b in zip(first.sample(t), second.sample(t)):
        assert np.abs(a - b).max() < 1e-13
    assert np.abs(first.state_at(t).acceleration).max() > 0.1  # the case is not a trivial one


def test_the_merged_table_is_each_axis_shaped_on_its_own():
    """The reference evaluates the three axes merged on their common breakpoints; each axis must
    be what shaping it alone gives (shape to the command, cut at the stop, shape to rest),
    evaluated by :class:`Profile` (200 random starts, commands and deadmen)."""
    rng = np.random.default_rng(1)
    shaping = Shaping()
    worst = 0.0
    for _ in range(200):
        start = BodyState(rng.normal(size=3), rng.normal(size=3) * 0.2,
                          np.clip(rng.normal(size=3) * 0.3, -0.5, 0.5))
        command = tuple(rng.normal(size=3) * 0.3)
        deadman = float(rng.uniform(0.02, 2.0))
        ref = VelocityReference.make(1.0, start, command, 1.0 + deadman, shaping)
        t = np.linspace(1.0, 1.0 + deadman + 4.0, 3001)
        body = ref._body(t)
        for axis in range(3):
            limits = shaping.acceleration[axis], shaping.jerk[axis]
            v0, a0 = start.velocity[axis], start.acceleration[axis]
            go = Profile.from_pieces(1.0, v0, a0, shape(v0, a0, command[axis], *limits))
            _, v_stop, a_stop = (float(x) for x in go.at(1.0 + deadman))
            alone = Profile.from_pieces(1.0, v0, a0, go.until(1.0 + deadman) + shape(v_stop, a_stop, 0.0, *limits))
            for merged, own in zip(body, alone.at(t)):
                worst = max(worst, float(np.abs(merged[:, axis] - own).max()))
    assert worst < 1e-12
