"""The prototype's interface board and drives (Section 5.2), emulated: voltages in, pulse counts out.

On the prototype the controller never sees torques or the true state. It turns each torque
into a D/A voltage through the *driving restorative property* (Eqs 37-41), reads the pulses
the encoders produced during the sampling period (Eqs 42-46), and reconstructs the steering
angles (Eqs 47-49) and the pose (dead reckoning with Eq 6). Two sides, as in Fig. 8:

- the board and the drives, here (what :mod:`twin.hardware.bridge` serves): :func:`dac` (the
  D/A converter), :class:`Drive` (voltage to wheel torque), :class:`Encoders` (pulse
  counters), composed in :class:`Board`;
- the PC's control program, in :mod:`twin.hardware.prototype`.

Pure NumPy, batched over any leading shape (one robot: wheel arrays (4,), steering arrays
(2,); a fleet: (N, 4), (N, 2)); no I/O.

Wheel order r1, l1, r2, l2; steering order 1, 2. Voltages in V, torques in N m, angles in
rad, rates in rad/s, counts in pulses (integers).

The emulated drive
------------------
Eq 37 says the drive makes the wheel's *velocity* proportional to its voltage,
w = V / G'. The paper then treats the wheel as a free inertia (Eq 38, u = Iw w') and inverts
that (Eqs 39-41): the voltage is the running sum of the controller's torques, V_n =
GO sum_k u_k, so V / G' is the velocity the torques would give a free wheel. The plant of the
twin is torque-driven (Eq 26), so the emulated drive turns the voltage sequence back into
the torque the plant sees, by inverting Eq 40 exactly: it holds the commanded velocity
w_c = f(V) / G' and delivers the torque that moves it from one period to the next,

    u_n = Iw (f(V_n) - f(V_{n-1})) / (G' T)                 (inverse of Eq 40)

where f is the drive's voltage curve (Fig. 9: f(V) = V within about +-4 V, flatter beyond;
see :attr:`BoardParams.drive_curve`). With a linear curve and no D/A quantization this
returns the controller's torque exactly; with the D/A the error is under one LSB / GO in a
period and does not accumulate (the sum telescopes). A held voltage gives zero torque, so a
stale command never keeps accelerating the wheel. The torque is bounded by the drive's
``torque_limit``: a larger step is delivered over several periods (the drive keeps w_c as
its state). At the D/A's rails (+-8 V) the voltage cannot grow, so a torque that would push
it further is not delivered: that is the board's saturation.

Because the robot's mass loads the wheels, the torques' running sum is not the wheels'
momentum: V drifts away from G' w even when the robot is at rest (in the ideal table3 run
the sum reaches about 7 V on wheel l1 in 60 s). The accumulator is therefore clamped to the
D/A range (anti-windup, an assumption: the paper does not say) and :class:`Board` reports
when a wheel is at a rail.

When the drive loses its command (the bridge's watchdog sets the D/A to 0 V), zero volts is
read the way Eq 37 reads it: zero wheel velocity. The drive then brakes the wheel towards
rest from its measured rate with a bounded torque (:func:`brake_torque`); it re-arms on the
next command, taking that voltage as its new reference so that it does not jump.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass, fields
from typing import Any, ClassVar, NamedTuple

import numpy as np

from twin.model.params import ParameterError, ParameterSet, RobotParams

__all__ = [
    "TWO_PI",
    "WHEELS",
    "Board",
    "BoardParams",
    "Counts",
    "Drive",
    "Encoders",
    "brake_torque",
    "counter",
    "dac",
    "drive_curve",
    "relative_steering",
]

WHEELS = ("r1", "l1", "r2", "l2")
TWO_PI = 2.0 * math.pi

_DESCRIPTIONS = {
    "G_r1": "Eq 37 voltage per wheel rate of wheel r1, G'_r1 [V s/rad]",
    "G_l1": "Eq 37 voltage per wheel rate of wheel l1, G'_l1 [V s/rad]",
    "G_r2": "Eq 37 voltage per wheel rate of wheel r2, G'_r2 [V s/rad]",
    "G_l2": "Eq 37 voltage per wheel rate of wheel l2, G'_l2 [V s/rad]",
    "Qw": "encoder pulses per wheel revolution, Qw (Eq 45) [pulses]",
    "Qs": "encoder pulses per steering-axis revolution, Qs (Eq 46) [pulses]",
    "dac_range": "D/A output range, +-dac_range [V]",
    "dac_bits": "D/A resolution [bits]",
    "drive_curve": "drive's voltage curve: knots (V, f(V)) for V > 0, odd-symmetric [V, V]",
    "torque_limit": "largest torque a drive delivers in one period [N m]",
    "brake_gain": "braking torque per wheel rate when a drive has no command [N m s/rad]",
    "brake_limit": "largest braking torque [N m]",
    "encoder_phase": "where each encoder sits between two edges at angle zero [pulses, 0..1)",
    "angle_noise": "standard deviation of the encoders' edge jitter [rad]",
    "voltage_noise": "standard deviation of the noise on the D/A output [V]",
    "count_latency": "periods between an encoder sample and its reading by the controller",
    "dac_latency": "periods between a D/A write and the drive's response",
    "seed": "seed of the noise generator",
}

_INTEGERS = {"Qw", "Qs", "dac_bits", "count_latency", "dac_latency", "seed"}
_NON_NEGATIVE = {"angle_noise", "voltage_noise", "count_latency", "dac_latency", "seed"}


@dataclass(frozen=True)
class BoardParams(ParameterSet):
    """The interface board and drives of the prototype (Section 5.2).

    From the paper: G' per wheel (Eq 37), the +-8 V D/A range, and the detecting restorative
    constants GI = 0.223 and GIs = 0.126 1/s at T = 20 ms (Eqs 45-46), from which the
    encoder resolutions are derived: Qw = 2 pi / (GI T) = 1408.8, Qs = 2 pi / (GIs T) =
    2493.3, rounded to the integers 1409 and 2493 (which give back GI = 0.2230 and
    GIs = 0.1260).

    Assumptions where the paper gives no figure (documented defaults):

    - ``dac_bits = 12``: a 12-bit bipolar D/A, LSB = 16 V / 4096 = 3.9 mV, 0 V a code;
    - ``drive_curve = ((4, 4), (8, 6))``: the wheel rate is linear in the voltage up to 4 V
      (Fig. 9) and rises at half the slope beyond, reaching 75 % of the linear rate at
      8 V; ``((8, 8),)`` is a linear drive;
    - ``torque_limit = 0.5`` N m, about six times the largest torque of the paper's runs;
    - ``brake_gain = 0.05`` N m s/rad and ``brake_limit = 0.1`` N m: a drive without
      command stops the robot from table3's speeds in well under a second;
    - ``encoder_phase = 0.5``: an encoder reads zero pulses within half a pulse either side
      of angle zero, so its quantization error is symmetric;
    - no noise, no latency.
    """

    _TABLE: ClassVar[str] = "board"
    _KIND: ClassVar[str] = "board parameter"
    _DESCRIPTIONS: ClassVar[dict[str, str]] = _DESCRIPTIONS

    G_r1: float = 0.8254
    G_l1: float = 0.8390
    G_r2: float = 0.7915
    G_l2: float = 0.8653
    Qw: int = 1409
    Qs: int = 2493
    dac_range: float = 8.0
    dac_bits: int = 12
    drive_curve: tuple[tuple[float, float], ...] = ((4.0, 4.0), (8.0, 6.0))
    torque_limit: float = 0.5
    brake_gain: float = 0.05
    brake_limit: float = 0.1
    encoder_phase: float = 0.5
    angle_noise: float = 0.0
    voltage_noise: float = 0.0
    count_latency: int = 0
    dac_latency: int = 0
    seed: int = 0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "drive_curve":
                object.__setattr__(self, f.name, _check_curve(value))
            elif f.name in _INTEGERS:
                if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                    raise ParameterError(f.name, f"must be an integer, got {value!r}")
                if value < 0 or (value == 0 and f.name not in _NON_NEGATIVE):
                    raise ParameterError(f.name, f"must be {'non-negative' if f.name in _NON_NEGATIVE else 'positive'}"
                                                 f", got {value!r}")
                object.__setattr__(self, f.name, int(value))
            else:
                if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
                    raise ParameterError(f.name, f"must be a number, got {value!r}")
                if not math.isfinite(value):
                    raise ParameterError(f.name, f"must be finite, got {value!r}")
                if value < 0 or (value == 0 and f.name not in _NON_NEGATIVE):
                    raise ParameterError(f.name, f"must be {'non-negative' if f.name in _NON_NEGATIVE else 'positive'}"
                                                 f", got {value!r}")
                object.__setattr__(self, f.name, float(value))
        if self.dac_bits > 32:
            raise ParameterError("dac_bits", f"must be at most 32, got {self.dac_bits}")
        if self.encoder_phase >= 1.0:
            raise ParameterError("encoder_phase", f"must be in [0, 1), got {self.encoder_phase}")
        if self.drive_curve[-1][0] < self.dac_range:
            raise ParameterError("drive_curve", f"must reach the D/A range ({self.dac_range} V); "
                                                f"its last knot is at {self.drive_curve[-1][0]} V")

    # -- construction, like RobotParams ----------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """Every field by name (the drive curve as a list of [V, f(V)] pairs)."""
        out = dataclasses.asdict(self)
        out["drive_curve"] = [list(knot) for knot in self.drive_curve]
        return out

    @classmethod
    def ideal(cls, **changes: Any) -> BoardParams:
        """A transparent board: linear drive, no torque limit in practice, 32-bit D/A.

        The encoders keep the prototype's resolution; change ``Qw``, ``Qs`` to refine them.
        """
        base = cls(drive_curve=((8.0, 8.0),), dac_bits=32, torque_limit=1e6)
        return base.replace(**changes) if changes else base

    # -- derived constants -------------------------------------------------------------------

    @property
    def G_prime(self) -> np.ndarray:
        """G' per wheel (Eq 37), shape (4,) [V s/rad]."""
        return np.array([self.G_r1, self.G_l1, self.G_r2, self.G_l2])

    @property
    def lsb(self) -> float:
        """The D/A's step, 2 dac_range / 2^dac_bits [V]."""
        return 2.0 * self.dac_range / 2**self.dac_bits

    def GO(self, robot: RobotParams, period: float) -> np.ndarray:
        """Driving restorative constants GO = G' T / Iw per wheel (Eq 41), shape (4,) [V/(N m)]."""
        return self.G_prime * period / _wheel_inertia(robot)

    def GI(self, period: float) -> float:
        """Wheel detecting restorative constant GI = 2 pi / (Qw T) (Eq 45) [1/s]."""
        return TWO_PI / (self.Qw * period)

    def GIs(self, period: float) -> float:
        """Steering detecting restorative constant GIs = 2 pi / (Qs T) (Eq 46) [1/s]."""
        return TWO_PI / (self.Qs * period)


def _check_curve(value: Any) -> tuple[tuple[float, float], ...]:
    try:
        knots = tuple((float(v), float(f)) for v, f in value)
    except (TypeError, ValueError):
        raise ParameterError("drive_curve", f"must be a list of [V, f(V)] pairs, got {value!r}") from None
    if not knots:
        raise ParameterError("drive_curve", "needs at least one knot")
    previous = (0.0, 0.0)
    for v, f in knots:
        if not (math.isfinite(v) and math.isfinite(f)):
            raise ParameterError("drive_curve", f"knots must be finite, got {[v, f]}")
        if v <= previous[0] or f <= previous[1]:
            raise ParameterError("drive_curve", "knots must increase strictly in V and in f(V) from (0, 0), "
                                                f"got {[list(k) for k in knots]}")
        previous = (v, f)
    return knots


def _wheel_inertia(robot: RobotParams) -> np.ndarray:
    return np.array([robot.Iw1, robot.Iw1, robot.Iw2, robot.Iw2])

# -- the board's side: D/A, drive ----------------------------------------------------------


def dac(v: np.ndarray, board: BoardParams) -> tuple[np.ndarray, np.ndarray]:
    """The D/A converter: voltages (..., 4) [V] -> (output [V], at a rail (bool)).

    Bipolar, 2^bits codes from -range to range - LSB (0 V is a code); a voltage outside is
    clipped to the nearest rail. A channel whose output is a rail (the lowest or the highest
    code: clipped, or commanded exactly there, as the prototype's anti-windup leaves its sum)
    is flagged, since it cannot move further that way; NaN is treated as 0 V and flagged.
    """
    v = np.asarray(v, dtype=float)
    bad = ~np.isfinite(v)
    v = np.where(bad, 0.0, v)
    top = 2**board.dac_bits - 1
    code = np.rint((v + board.dac_range) / board.lsb)
    saturated = bad | (code <= 0) | (code >= top)
    return np.clip(code, 0, top) * board.lsb - board.dac_range, saturated


def drive_curve(v: np.ndarray, board: BoardParams) -> np.ndarray:
    """The drive's curve f (Fig. 9): the linear-equivalent voltage of a voltage, odd-symmetric [V]."""
    knots = np.array(((0.0, 0.0), *board.drive_curve))
    v = np.asarray(v, dtype=float)
    return np.sign(v) * np.interp(np.abs(v), knots[:, 0], knots[:, 1])


def brake_torque(w: np.ndarray, gain: float, limit: float) -> np.ndarray:
    """A bounded braking torque -clip(gain w, +-limit) for wheel rates w (..., 4) [rad/s] -> [N m].

    It always opposes the wheel's rate, so it only takes energy out.
    """
    return -np.clip(gain * np.asarray(w, dtype=float), -limit, limit)


class Drive:
    """The four drives of one robot (or a fleet): voltages in, wheel torques out.

    Keeps the commanded wheel velocity w_c [rad/s] of each wheel; see the module docstring
    for the model. A drive powers up at rest with 0 V as its reference; after :meth:`stop`
    or :meth:`reset` it takes its next command as the reference. ``shape`` is the batch
    shape (``()`` for one robot).
    """

    def __init__(self, board: BoardParams, robot: RobotParams, period: float, shape: tuple[int, ...] = ()) -> None:
        self.board = board
        self.period = float(period)
        self.Iw = _wheel_inertia(robot)
        self.G = board.G_prime
        self.w_c = np.zeros((*shape, 4))
        self.armed = np.ones((*shape, 1), dtype=bool)  # powered up at rest, at 0 V

    def torque(self, v: np.ndarray) -> np.ndarray:
        """Torques (..., 4) [N m] for this period's D/A output v (..., 4) [V] (inverse of Eq 40)."""
        target = drive_curve(v, self.board) / self.G  # Eq 37: the velocity the voltage commands
        # A drive that was stopped takes its first command as its reference: no jump.
        w_c = np.where(self.armed, self.w_c, target)
        u = np.clip(self.Iw * (target - w_c) / self.period, -self.board.torque_limit, self.board.torque_limit)
        self.w_c = w_c + u * self.period / self.Iw
        self.armed = np.ones_like(self.armed)
        return u

    def stop(self, w: np.ndarray) -> np.ndarray:
        """No command (0 V from the watchdog): brake torques (..., 4) [N m] from the wheel rates w."""
        self.armed = np.zeros_like(self.armed)
        return brake_torque(w, self.board.brake_gain, self.board.brake_limit)

    def reset(self) -> None:
        """Forget the reference: the next command is taken as it is (no torque from it)."""
        self.armed = np.zeros_like(self.armed)

# -- the board's side: encoders (Eqs 42-46) -------------------------------------------------


def counter(angle: np.ndarray, Q: int, phase: float = 0.5) -> np.ndarray:
    """An encoder's pulse counter from its absolute angle [rad]: floor(angle Q / 2 pi + phase), int64.

    A function of the angle alone, so counts never drift whatever the sampling; the pulses of
    a period are the difference of two readings.
    """
    return np.floor(np.asarray(angle, dtype=float) * (Q / TWO_PI) + phase).astype(np.int64)


def relative_steering(q: np.ndarray) -> np.ndarray:
    """The steering axes' angles relative to the platform, phi_i - phi, (..., 2) [rad] from q (..., 5)."""
    q = np.asarray(q, dtype=float)
    return q[..., 3:5] - q[..., 2:3]

class Counts(NamedTuple):
    """What the board's counters read at a sampling instant.

    ``wheel`` (..., 4) and ``steer`` (..., 2): pulses counted during the last period (P of
    Eq 42, Ps of Eq 43); ``wheel_total``, ``steer_total``: the free-running counters. All int64.
    """

    wheel: np.ndarray
    steer: np.ndarray
    wheel_total: np.ndarray
    steer_total: np.ndarray


class Encoders:
    """The wheel and steering encoders and their counters (the board's UPP).

    The wheel encoders turn with the wheels' angles theta (..., 4); the steering encoders
    with the steering axes relative to the platform, phi_i - phi (Eq 43). Each counter is
    floor(angle Q / 2 pi + phase) of its true angle, plus the board's edge jitter if any, so
    counts are integers and accumulate without drift. ``rng`` feeds the jitter.
    """

    def __init__(self, board: BoardParams, rng: np.random.Generator | None = None) -> None:
        self.board = board
        self.rng = rng if rng is not None else np.random.default_rng(board.seed)
        self._last: tuple[np.ndarray, np.ndarray] | None = None

    def totals(self, theta: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The counters (wheel (..., 4), steering (..., 2)) for wheel angles theta and pose q."""
        wheel = np.asarray(theta, dtype=float)
        steer = relative_steering(q)
        if self.board.angle_noise > 0:
            wheel = wheel + self.board.angle_noise * self.rng.standard_normal(wheel.shape)
            steer = steer + self.board.angle_noise * self.rng.standard_normal(steer.shape)
        return (counter(wheel, self.board.Qw, self.board.encoder_phase),
                counter(steer, self.board.Qs, self.board.encoder_phase))

    def read(self, theta: np.ndarray, q: np.ndarray) -> Counts:
        """Sample the counters: the pulses since the previous reading (zero at the first) and the totals."""
        wheel, steer = self.totals(theta, q)
        last = self._last if self._last is not None else (wheel, steer)
        self._last = (wheel, steer)
        return Counts(wheel - last[0], steer - last[1], wheel, steer)

    def reset(self) -> None:
        """Forget the previous reading (the next one counts zero pulses)."""
        self._last = None


class _Delay:
    """A FIFO of ``n`` periods: push this period's value, get the one from n periods ago."""

    def __init__(self, n: int) -> None:
        self.n = n
        self._queue: deque[Any] = deque()

    def __call__(self, value: Any, idle: Any) -> Any:
        if self.n == 0:
            return value
        self._queue.append(value)
        return self._queue.popleft() if len(self._queue) > self.n else idle

    def clear(self) -> None:
        self._queue.clear()


class Board:
    """The emulated interface board with its drives: what the prototype's PC was wired to.

    ``sample(theta, q)`` reads the encoders at a sampling instant (after ``count_latency``
    periods); ``output(v)`` writes the D/A and returns the wheel torques the drives deliver
    over the period (after ``dac_latency`` periods, with the D/A's quantization, saturation
    and noise); ``stop(w)`` is the D/A at 0 V with no command: the drives brake from the
    wheel rates w. ``shape`` is the batch shape.

    ``last_voltage`` (..., 4) is the D/A's output and ``saturated`` (..., 4) whether a wheel
    was at a rail, both for the latest ``output``.
    """

    def __init__(self, board: BoardParams, robot: RobotParams, period: float, shape: tuple[int, ...] = ()) -> None:
        self.params = board
        self.period = float(period)
        self.shape = shape
        self.rng = np.random.default_rng(board.seed)
        self.encoders = Encoders(board, self.rng)
        self.drive = Drive(board, robot, period, shape)
        self._count_delay = _Delay(board.count_latency)
        self._dac_delay = _Delay(board.dac_latency)
        self._first: Counts | None = None
        self.last_voltage = np.zeros((*shape, 4))
        self.saturated = np.zeros((*shape, 4), dtype=bool)

    def sample(self, theta: np.ndarray, q: np.ndarray) -> Counts:
        """The counts the controller reads at this instant (delayed by ``count_latency`` periods)."""
        counts = self.encoders.read(theta, q)
        if self._first is None:  # what a delayed reading shows before the first sample comes through
            self._first = counts
        return self._count_delay(counts, self._first)

    def output(self, v: np.ndarray) -> np.ndarray:
        """Write voltages v (..., 4) [V] to the D/A; returns the drives' torques (..., 4) [N m]."""
        out, saturated = dac(v, self.params)
        if self.params.voltage_noise > 0:
            out = out + self.params.voltage_noise * self.rng.standard_normal(out.shape)
        self.last_voltage, self.saturated = out, saturated
        delayed = self._dac_delay(out, None)
        if delayed is None:  # the drives have not seen a command yet
            return np.zeros_like(out)
        return self.drive.torque(delayed)

    def stop(self, w: np.ndarray) -> np.ndarray:
        """The D/A at 0 V, no command: brake torques (..., 4) [N m] from the wheel rates w (..., 4)."""
        self.last_voltage = np.zeros((*self.shape, 4))
        self.saturated = np.zeros((*self.shape, 4), dtype=bool)
        self._dac_delay.clear()
        return self.drive.stop(w)
