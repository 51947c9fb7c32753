"""Desired trajectories: position, velocity and acceleration of the platform, analytic.

Every trajectory maps time t [s] (a float or an array of any shape) to a :class:`Desired`
triple whose arrays have shape t.shape + (3,): [x_d, y_d, phi_d] in the world frame
(m, m, rad) and their first and second time derivatives. Nothing is differentiated
numerically.

- :class:`Table2` and :class:`Table3` are the paper's Section 6 trajectories, as its tables
  give them (desired velocities; positions are their integrals from the start pose).
- :class:`Circle`, :class:`FigureEight`, :class:`Spin`, :class:`Line`, :class:`Waypoints`
  and :class:`Move` (point to point) are a small library; all start at rest or ramp their
  speed in smoothly, with continuous acceleration.

:func:`make` builds any of them by name from keyword parameters, with validation; a
trajectory's parameters are its dataclass fields (:func:`parameters` lists them).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, NamedTuple

import numpy as np

from twin.model.limits import (
    ACCELERATION_MAX,
    ANGLE_MAX,
    ANGULAR_ACCELERATION_MAX,
    SPEED_MAX,
    TURN_RATE_MAX,
    WORKSPACE,
)

__all__ = [
    "TRAJECTORIES",
    "Anchored",
    "Circle",
    "Desired",
    "FigureEight",
    "Line",
    "Move",
    "Spin",
    "Table2",
    "Table3",
    "TimeScaled",
    "Trajectory",
    "TrajectoryError",
    "Waypoints",
    "make",
    "parameters",
]


class TrajectoryError(ValueError):
    """An unknown trajectory, an unknown parameter, or a parameter value out of range."""


class Desired(NamedTuple):
    """Desired position, velocity and acceleration, each of shape t.shape + (3,)."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


def _param(default: Any, help: str, unit: str = "", above: float | None = None, at_least: float | None = None,
           at_most: float | None = None) -> Any:
    """A parameter field; ``above`` / ``at_least`` / ``at_most`` bound it (JSON schema's
    exclusiveMinimum / minimum / maximum)."""
    return field(default=default, metadata={"help": help, "unit": unit, "exclusiveMinimum": above,
                                            "minimum": at_least, "maximum": at_most})


def _position(default: float, help: str) -> Any:
    return _param(default, help, "m", at_least=-WORKSPACE, at_most=WORKSPACE)


def _angle(default: float, help: str) -> Any:
    return _param(default, help, "rad", at_least=-ANGLE_MAX, at_most=ANGLE_MAX)


def _duration(default: float, help: str, above: float | None = 0.0, at_least: float | None = None) -> Any:
    return _param(default, help, "s", above, at_least, at_most=DURATION_MAX)


DURATION_MAX = 1e5
"""Longest time a trajectory parameter may give (a lap, a ramp, a blend) [s], about a day; a
trajectory whose own length follows from its parameters (a move, waypoints) may not last
longer either."""
LAP_MIN = 0.01
"""Shortest lap of a closed path [s]: half the paper's 20 ms sampling period (a controller
sampled at T cannot follow a lap shorter than 2 T; the speed and acceleration limits refuse
far longer laps of any but the tiniest paths)."""
SIZE_MAX = 100.0
"""Largest radius or half-size of a closed path [m]."""
POINTS_MAX = 1000
"""Most poses of a waypoints trajectory."""


@dataclass(frozen=True)
class Trajectory:
    """Base class: a frozen dataclass whose fields are the trajectory's parameters."""

    name: ClassVar[str] = ""
    nominal_duration: ClassVar[float] = 60.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(f.default, float) or f.type in ("float", float):
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise TrajectoryError(f"{self.name}.{f.name}: must be a number, got {value!r}")
                if not math.isfinite(value):
                    raise TrajectoryError(f"{self.name}.{f.name}: must be finite, got {value!r}")
                above, at_least = f.metadata.get("exclusiveMinimum"), f.metadata.get("minimum")
                at_most = f.metadata.get("maximum")
                if above is not None and value <= above:
                    raise TrajectoryError(f"{self.name}.{f.name}: must be greater than {above}, got {value!r}")
                if at_least is not None and value < at_least:
                    raise TrajectoryError(f"{self.name}.{f.name}: must be at least {at_least}, got {value!r}")
                if at_most is not None and value > at_most:
                    raise TrajectoryError(f"{self.name}.{f.name}: must be at most {at_most:g}, got {value!r}")
                object.__setattr__(self, f.name, float(value))

    def sample(self, t: float | np.ndarray) -> Desired:
        """Desired values at time(s) t [s]."""
        t = np.asarray(t, dtype=float)
        pos, vel, acc = self._evaluate(t)
        shape = (*t.shape, 3)
        return Desired(
            np.broadcast_to(pos, shape).copy(), np.broadcast_to(vel, shape).copy(), np.broadcast_to(acc, shape).copy()
        )

    def _evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError

    def start_pose(self) -> np.ndarray:
        """The desired pose at t = 0, shape (3,): where a robot should start to track it."""
        return self.sample(0.0).position

    def to_dict(self) -> dict[str, Any]:
        """``{"name": ..., **parameters}``: what :func:`make` takes back."""
        return {"name": self.name, **dataclasses.asdict(self)}

    def _peak_times(self) -> np.ndarray:
        """Times at which the desired motion is sampled to find its peaks (:meth:`peaks`)."""
        return np.linspace(0.0, float(self.nominal_duration), 6001)

    def peaks(self) -> tuple[float, float, float, float]:
        """The largest desired speed [m/s], turn rate [rad/s], acceleration [m/s^2] and angular
        acceleration [rad/s^2] it asks for, sampled finely enough for its shape."""
        _, vel, acc = self.sample(self._peak_times())
        return (float(np.hypot(vel[:, 0], vel[:, 1]).max()), float(np.abs(vel[:, 2]).max()),
                float(np.hypot(acc[:, 0], acc[:, 1]).max()), float(np.abs(acc[:, 2]).max()))

    def _pace(self) -> str:
        """The parameters that set how long the trajectory lasts, for a refusal to name."""
        return ""

    def check_motion(self) -> Trajectory:
        """This trajectory if what it asks of the robot is within the documented limits
        (:mod:`twin.model.limits`) and it lasts at most :data:`DURATION_MAX`, else
        :class:`TrajectoryError` saying what exceeds what."""
        duration = float(self.nominal_duration)
        if not duration <= DURATION_MAX:
            raise TrajectoryError(f"{self._pace() or self.name}: the {self.name} would take {duration:.3g} s, more "
                                  f"than the {DURATION_MAX:g} s a trajectory may last; make it faster")
        limits = (("speed", SPEED_MAX, "m/s"), ("turn rate", TURN_RATE_MAX, "rad/s"),
                  ("acceleration", ACCELERATION_MAX, "m/s^2"), ("angular acceleration", ANGULAR_ACCELERATION_MAX,
                                                               "rad/s^2"))
        with np.errstate(all="ignore"):  # a peak that overflows is refused below, not warned about
            peaks = self.peaks()
        for value, (what, limit, unit) in zip(peaks, limits):
            if not value <= limit:
                shown = f"{value:.3g} {unit}" if math.isfinite(value) else "no finite value"
                raise TrajectoryError(f"{self.name}: asks for a desired {what} of {shown}, more than the "
                                      f"limit of {limit:g} {unit}; make it larger or slower")
        return self


def _stack(*columns: Any) -> np.ndarray:
    return np.stack(np.broadcast_arrays(*columns), axis=-1)


@dataclass(frozen=True)
class Table2(Trajectory):
    """Section 6.1's straight line (Table 2).

    x_d' = y_d' = 0.008 t m/s for t < 10 s, then 0.08 m/s; phi_d' = -pi/60 rad/s. Starting
    at x_d = y_d = 0 and phi_d = ``phi0``. Past 30 s the last row of the table continues.
    """

    name: ClassVar[str] = "table2"
    nominal_duration: ClassVar[float] = 30.0
    phi0: float = _angle(math.pi / 2, "initial desired posture")

    def _evaluate(self, t):
        early = t < 10.0
        s = np.where(early, 0.004 * t**2, 0.4 + 0.08 * (t - 10.0))
        v = np.where(early, 0.008 * t, 0.08)
        a = np.where(early, 0.008, 0.0)
        rate = -math.pi / 60
        zero = np.zeros_like(t)
        return _stack(s, s, self.phi0 + rate * t), _stack(v, v, zero + rate), _stack(a, a, zero)


@dataclass(frozen=True)
class Table3(Trajectory):
    """Section 6.2's four quarter circles (Table 3), starting at the origin with phi_d = 0.

    Each 15 s piece gives x_d', y_d' as (pi/60) times a cosine or sine of pi t / 30 and a
    constant phi_d'; the velocity jumps at 0, 15, 30 and 45 s while the path (radius 0.5 m)
    stays continuous. Past 60 s the last piece continues.
    """

    name: ClassVar[str] = "table3"
    nominal_duration: ClassVar[float] = 60.0

    # Per piece: (alpha, beta) with x_d' = (pi/60)(alpha cos + beta sin)(pi t/30), likewise
    # y_d', and phi_d' [rad/s]. Rows of Table 3.
    _X: ClassVar = ((1.0, 0.0), (0.0, -1.0), (0.0, 1.0), (1.0, 0.0))
    _Y: ClassVar = ((0.0, 1.0), (-1.0, 0.0), (1.0, 0.0), (0.0, 1.0))
    _PHI: ClassVar = (0.0, math.pi / 60, 0.0, -math.pi / 60)
    _STARTS: ClassVar = (0.0, 15.0, 30.0, 45.0)
    _W: ClassVar = math.pi / 30
    _V: ClassVar = math.pi / 60

    @classmethod
    def _harmonic(cls, coeffs, t):
        a, b = coeffs
        c, s = np.cos(cls._W * t), np.sin(cls._W * t)
        pos = cls._V / cls._W * (a * s - b * c)  # antiderivative of the velocity
        return pos, cls._V * (a * c + b * s), cls._V * cls._W * (b * c - a * s)

    @classmethod
    def _offsets(cls):
        """Integration constants making each piece start where the last one ended."""
        x = [0.0 - cls._harmonic(cls._X[0], 0.0)[0]]
        y = [0.0 - cls._harmonic(cls._Y[0], 0.0)[0]]
        phi = [0.0]
        for k in range(1, 4):
            tk = cls._STARTS[k]
            x.append(x[-1] + cls._harmonic(cls._X[k - 1], tk)[0] - cls._harmonic(cls._X[k], tk)[0])
            y.append(y[-1] + cls._harmonic(cls._Y[k - 1], tk)[0] - cls._harmonic(cls._Y[k], tk)[0])
            phi.append(phi[-1] + cls._PHI[k - 1] * (tk - cls._STARTS[k - 1]))
        return x, y, phi

    def _evaluate(self, t):
        piece = np.clip(np.searchsorted(self._STARTS, t, side="right") - 1, 0, 3)
        x0, y0, phi0 = (np.asarray(v)[piece] for v in self._offsets())
        alpha_x, beta_x = (np.asarray(v)[piece] for v in zip(*self._X))
        alpha_y, beta_y = (np.asarray(v)[piece] for v in zip(*self._Y))
        xp, xv, xa = self._harmonic((alpha_x, beta_x), t)
        yp, yv, ya = self._harmonic((alpha_y, beta_y), t)
        rate = np.asarray(self._PHI)[piece]
        start = np.asarray(self._STARTS)[piece]
        return (
            _stack(x0 + xp, y0 + yp, phi0 + rate * (t - start)),
            _stack(xv, yv, rate),
            _stack(xa, ya, np.zeros_like(t)),
        )


def _smooth_ramp(t: np.ndarray, rate: float, ramp: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A phase theta(t) whose rate rises from 0 to ``rate`` over ``ramp`` seconds.

    The rate follows the smoothstep 3u^2 - 2u^3 (u = t/ramp), so the phase's second
    derivative is continuous. Returns theta, theta', theta''. Before t = 0 the phase is 0.
    """
    t = np.maximum(t, 0.0)
    if ramp <= 0.0:
        return rate * t, np.full_like(t, rate), np.zeros_like(t)
    u = np.minimum(t / ramp, 1.0)
    during = t < ramp
    theta = np.where(during, rate * ramp * (u**3 - 0.5 * u**4), rate * (0.5 * ramp + (t - ramp)))
    theta_d = rate * (3 * u**2 - 2 * u**3)
    theta_dd = np.where(during, rate * (6 * u - 6 * u**2) / ramp, 0.0)
    return theta, theta_d, theta_dd


@dataclass(frozen=True)
class _PhaseTrajectory(Trajectory):
    """A path P(theta) traversed with a smoothly ramped phase rate."""

    def _rate(self) -> float:
        raise NotImplementedError

    def _ramp(self) -> float:
        return self.ramp  # type: ignore[attr-defined]

    def _path(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError

    def _peak_times(self) -> np.ndarray:
        ramp, rate = self._ramp(), abs(self._rate())
        lap = min(2 * math.pi / rate, DURATION_MAX) if rate > 0 else 1.0  # a barely turning spin: a day of it
        return np.concatenate([np.linspace(0.0, ramp, 401), ramp + np.linspace(0.0, lap, 4001)])

    def _evaluate(self, t):
        theta, theta_d, theta_dd = _smooth_ramp(t, self._rate(), self._ramp())
        p, dp, ddp = self._path(theta)
        return p, dp * theta_d[..., None], ddp * (theta_d**2)[..., None] + dp * theta_dd[..., None]


@dataclass(frozen=True)
class Circle(_PhaseTrajectory):
    """A circle through the start point, counter-clockwise, centre ``radius`` to the left.

    ``heading`` "fixed" keeps phi_d = ``phi0``; "tangent" turns the platform with the path.
    """

    name: ClassVar[str] = "circle"
    radius: float = _param(0.5, "radius", "m", 0.0, at_most=SIZE_MAX)
    period: float = _duration(30.0, "time for one lap", None, LAP_MIN)
    x0: float = _position(0.0, "start x")
    y0: float = _position(0.0, "start y")
    phi0: float = _angle(0.0, "initial posture")
    ramp: float = _duration(3.0, "time to reach full speed", None, 0.0)
    heading: str = field(default="fixed", metadata={"help": "fixed or tangent", "choices": ("fixed", "tangent")})

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.heading not in ("fixed", "tangent"):
            raise TrajectoryError(f"circle.heading: must be 'fixed' or 'tangent', got {self.heading!r}")

    def _rate(self) -> float:
        return 2 * math.pi / self.period

    def _path(self, theta):
        r, c, s = self.radius, np.cos(theta), np.sin(theta)
        turn = 1.0 if self.heading == "tangent" else 0.0
        zero = np.zeros_like(theta)
        return (
            _stack(self.x0 + r * s, self.y0 + r * (1 - c), self.phi0 + turn * theta),
            _stack(r * c, r * s, zero + turn),
            _stack(-r * s, r * c, zero),
        )


@dataclass(frozen=True)
class FigureEight(_PhaseTrajectory):
    """A figure eight (lemniscate of Gerono) through the start point, posture fixed."""

    name: ClassVar[str] = "figure8"
    width: float = _param(1.0, "half-length along x", "m", 0.0, at_most=SIZE_MAX)
    height: float = _param(0.5, "half-width along y", "m", 0.0, at_most=SIZE_MAX)
    period: float = _duration(40.0, "time for one full eight", None, LAP_MIN)
    x0: float = _position(0.0, "centre x")
    y0: float = _position(0.0, "centre y")
    phi0: float = _angle(0.0, "posture")
    ramp: float = _duration(3.0, "time to reach full speed", None, 0.0)

    def _rate(self) -> float:
        return 2 * math.pi / self.period

    def _path(self, theta):
        a, b = self.width, self.height
        s, c = np.sin(theta), np.cos(theta)
        s2, c2 = np.sin(2 * theta), np.cos(2 * theta)
        zero = np.zeros_like(theta)
        return (
            _stack(self.x0 + a * s, self.y0 + 0.5 * b * s2, zero + self.phi0),
            _stack(a * c, b * c2, zero),
            _stack(-a * s, -2 * b * s2, zero),
        )


@dataclass(frozen=True)
class Spin(_PhaseTrajectory):
    """Turning in place at ``x0``, ``y0`` at ``rate`` rad/s (negative turns clockwise)."""

    name: ClassVar[str] = "spin"
    rate: float = _param(0.3, "yaw rate", "rad/s", at_least=-TURN_RATE_MAX, at_most=TURN_RATE_MAX)
    x0: float = _position(0.0, "x")
    y0: float = _position(0.0, "y")
    phi0: float = _angle(0.0, "initial posture")
    ramp: float = _duration(3.0, "time to reach full rate", None, 0.0)

    def _rate(self) -> float:
        return self.rate

    def _path(self, theta):
        zero = np.zeros_like(theta)
        pose = _stack(zero + self.x0, zero + self.y0, self.phi0 + theta)
        return pose, _stack(zero, zero, zero + 1.0), _stack(zero, zero, zero)


def _blended_polyline(points: np.ndarray, speed: float, yaw_rate: float, blend: float):
    """Breakpoints and velocity jumps of a polyline traversed at constant rates.

    Segment k runs from points[k] to points[k+1] in a time set by ``speed`` [m/s] and
    ``yaw_rate`` [rad/s] (whichever is slower), at least ``blend``. Returns (t0 (K+1,),
    jumps (K+1, 3)): the velocity changes at each corner, start and end included.
    """
    deltas = np.diff(points, axis=0)
    durations = np.maximum.reduce(
        [np.hypot(deltas[:, 0], deltas[:, 1]) / speed, np.abs(deltas[:, 2]) / yaw_rate, np.full(len(deltas), blend)]
    )
    velocities = deltas / durations[:, None]
    corners = np.concatenate([[0.0], np.cumsum(durations)]) + 0.5 * blend
    jumps = np.diff(np.vstack([np.zeros(3), velocities, np.zeros(3)]), axis=0)
    return corners, jumps


@dataclass(frozen=True)
class Waypoints(Trajectory):
    """Piecewise-linear through poses [x, y, phi], each corner blended with continuous acceleration.

    Every velocity change (start, corners, stop) is spread over ``blend`` seconds by a
    smoothstep, symmetric about the corner time, so the trajectory starts and ends at rest,
    cuts each corner by a little, and ends exactly at the last pose.
    """

    name: ClassVar[str] = "waypoints"
    points: tuple = field(
        default=((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (1.0, 1.0, math.pi / 2), (0.0, 1.0, math.pi / 2), (0.0, 0.0, 0.0)),
        metadata={"help": "poses [x m, y m, phi rad], at least two"},
    )
    speed: float = _param(0.1, "travel speed", "m/s", 0.0, at_most=SPEED_MAX)
    yaw_rate: float = _param(0.2, "turning rate", "rad/s", 0.0, at_most=TURN_RATE_MAX)
    blend: float = _duration(2.0, "corner blend time", 1e-3)

    def __post_init__(self) -> None:
        super().__post_init__()
        try:
            pts = np.asarray(self.points, dtype=float)
        except (TypeError, ValueError):
            raise TrajectoryError(f"waypoints.points: must be a list of [x, y, phi], got {self.points!r}") from None
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2:
            raise TrajectoryError(f"waypoints.points: need at least two [x, y, phi] poses, got shape {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise TrajectoryError("waypoints.points: every coordinate must be finite")
        if len(pts) > POINTS_MAX:
            raise TrajectoryError(f"waypoints.points: at most {POINTS_MAX} poses, got {len(pts)}")
        if np.abs(pts[:, :2]).max() > WORKSPACE or np.abs(pts[:, 2]).max() > ANGLE_MAX:
            raise TrajectoryError(f"waypoints.points: x and y must be within +-{WORKSPACE:g} m, phi within "
                                  f"+-{ANGLE_MAX:g} rad")
        object.__setattr__(self, "points", tuple(tuple(float(v) for v in p) for p in pts))

    @property
    def nominal_duration(self) -> float:  # type: ignore[override]
        with np.errstate(all="ignore"):  # a speed so small that the time overflows: inf, refused by check_motion
            corners, _ = _blended_polyline(np.asarray(self.points), self.speed, self.yaw_rate, self.blend)
        return float(corners[-1] + 0.5 * self.blend)

    def _pace(self) -> str:
        return f"{self.name}.speed, {self.name}.yaw_rate"

    def _peak_times(self) -> np.ndarray:
        corners, _ = _blended_polyline(np.asarray(self.points), self.speed, self.yaw_rate, self.blend)
        around = np.linspace(-0.5, 0.5, 41) * self.blend
        return (corners[:, None] + around).ravel()

    def _evaluate(self, t):
        pts = np.asarray(self.points)
        corners, jumps = _blended_polyline(pts, self.speed, self.yaw_rate, self.blend)
        b = self.blend
        u = np.clip((t[..., None] - corners) / b + 0.5, 0.0, 1.0)  # (..., K+1)
        after = (t[..., None] - corners) / b + 0.5 > 1.0
        step = 3 * u**2 - 2 * u**3
        integral = np.where(after, b * (0.5 + ((t[..., None] - corners) / b + 0.5 - 1.0)), b * (u**3 - 0.5 * u**4))
        slope = np.where((u > 0) & (u < 1), (6 * u - 6 * u**2) / b, 0.0)
        return pts[0] + integral @ jumps, step @ jumps, slope @ jumps


@dataclass(frozen=True)
class Line(Waypoints):
    """A straight run of ``length`` metres along ``direction``, from rest to rest."""

    name: ClassVar[str] = "line"
    points: tuple = field(default=((0.0, 0.0, 0.0), (1.0, 0.0, 0.0)), metadata={"help": "derived", "derived": True})
    length: float = _param(1.0, "distance", "m", 0.0, at_most=2 * WORKSPACE)
    direction: float = _angle(0.0, "direction of travel from Xw")
    x0: float = _position(0.0, "start x")
    y0: float = _position(0.0, "start y")
    phi0: float = _angle(0.0, "posture")

    def __post_init__(self) -> None:
        end = (
            self.x0 + self.length * math.cos(self.direction),
            self.y0 + self.length * math.sin(self.direction),
            self.phi0,
        )
        object.__setattr__(self, "points", ((self.x0, self.y0, self.phi0), end))
        super().__post_init__()

    def to_dict(self) -> dict[str, Any]:
        d = super().to_dict()
        d.pop("points")
        return d


QUINTIC_SPEED = 1.875
"""Peak of s'(u) for the quintic s(u) = 10 u^3 - 15 u^4 + 6 u^5 (at u = 1/2): a move of D in T
peaks at 1.875 D / T."""
QUINTIC_ACCELERATION = 10 / math.sqrt(3)
"""Peak of |s''(u)| of the same quintic (at u = 1/2 -+ sqrt(3)/6): 5.774 D / T^2."""


@dataclass(frozen=True)
class Move(Trajectory):
    """A point-to-point move from (``x0``, ``y0``, ``phi0``) to (``x1``, ``y1``, ``phi1``), from rest
    to rest along the straight line, on the quintic s(u) = 10 u^3 - 15 u^4 + 6 u^5 (u = t / T):
    position, velocity and acceleration are continuous, and zero velocity and acceleration at both
    ends. T is the shortest time that keeps the peak speed within ``speed``, the peak turn rate
    within ``yaw_rate`` and the peak acceleration within ``acceleration`` (at least 0.5 s); after
    T the pose holds. The viewer's click-to-go sends one from the robot's pose to the point clicked.
    """

    name: ClassVar[str] = "move"
    x0: float = _position(0.0, "start x")
    y0: float = _position(0.0, "start y")
    phi0: float = _angle(0.0, "start posture")
    x1: float = _position(1.0, "target x")
    y1: float = _position(0.0, "target y")
    phi1: float = _angle(0.0, "target posture")
    speed: float = _param(0.2, "peak speed", "m/s", 0.0, at_most=SPEED_MAX)
    yaw_rate: float = _param(0.5, "peak turn rate", "rad/s", 0.0, at_most=TURN_RATE_MAX)
    acceleration: float = _param(0.5, "peak acceleration", "m/s^2", 0.0, at_most=ACCELERATION_MAX)

    MIN_DURATION: ClassVar[float] = 0.5

    def _times(self) -> dict[str, float]:
        """The time [s] each limit alone would give the move (inf where it overflows)."""
        distance = math.hypot(self.x1 - self.x0, self.y1 - self.y0)

        def ratio(a: float, b: float) -> float:
            try:
                return a / b
            except (OverflowError, ZeroDivisionError):
                return math.inf

        return {"speed": QUINTIC_SPEED * ratio(distance, self.speed),
                "yaw_rate": QUINTIC_SPEED * ratio(abs(self.phi1 - self.phi0), self.yaw_rate),
                "acceleration": math.sqrt(QUINTIC_ACCELERATION * ratio(distance, self.acceleration))}

    @property
    def duration(self) -> float:
        """T [s]: see the class docstring."""
        return max(*self._times().values(), self.MIN_DURATION)

    def _pace(self) -> str:
        times = self._times()
        return f"{self.name}.{max(times, key=lambda name: times[name])}"

    @property
    def nominal_duration(self) -> float:  # type: ignore[override]
        return self.duration

    def _evaluate(self, t):
        T = self.duration
        u = np.clip(t / T, 0.0, 1.0)
        moving = (t > 0.0) & (t < T)
        s = u**3 * (10 - 15 * u + 6 * u * u)
        ds = np.where(moving, 30 * u * u * (1 - u) ** 2 / T, 0.0)
        dds = np.where(moving, 60 * u * (1 - u) * (1 - 2 * u) / (T * T), 0.0)
        start = np.array([self.x0, self.y0, self.phi0])
        delta = np.array([self.x1, self.y1, self.phi1]) - start
        return start + s[..., None] * delta, ds[..., None] * delta, dds[..., None] * delta


@dataclass(frozen=True)
class Anchored(Trajectory):
    """Another trajectory started at time ``t0`` from pose ``origin`` [x, y, phi].

    The base trajectory's own start pose is moved to ``origin`` (translated and rotated
    about it); before ``t0`` the desired pose holds at its start, at rest.
    """

    name: ClassVar[str] = "anchored"
    base: Trajectory = field(default_factory=Table3)
    t0: float = 0.0
    origin: tuple = (0.0, 0.0, 0.0)

    def _evaluate(self, t):
        tau = np.maximum(t - self.t0, 0.0)
        waiting = (t < self.t0)[..., None]
        pos, vel, acc = self.base.sample(tau)
        start = self.base.start_pose()
        yaw = self.origin[2] - start[2]
        c, s = math.cos(yaw), math.sin(yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        pos = (pos - start) @ rot.T + np.asarray(self.origin)
        return pos, np.where(waiting, 0.0, vel @ rot.T), np.where(waiting, 0.0, acc @ rot.T)

    def to_dict(self) -> dict[str, Any]:
        return {**self.base.to_dict(), "t0": self.t0, "origin": list(self.origin)}

    def _peak_times(self) -> np.ndarray:
        return self.t0 + self.base._peak_times()


TRAJECTORIES: dict[str, type[Trajectory]] = {
    cls.name: cls for cls in (Table2, Table3, Circle, FigureEight, Line, Spin, Waypoints, Move)
}


def parameters(name: str) -> dict[str, dict[str, Any]]:
    """The parameters of trajectory ``name``: {field: {"default", "help", "unit", ...}}."""
    cls = _lookup(name)
    out = {}
    for f in dataclasses.fields(cls):
        if f.metadata.get("derived"):
            continue
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
        out[f.name] = {"default": default, **{k: v for k, v in f.metadata.items() if v is not None}}
    return out


def _lookup(name: str) -> type[Trajectory]:
    if not isinstance(name, str) or name not in TRAJECTORIES:
        raise TrajectoryError(f"unknown trajectory {name!r}; known: {', '.join(TRAJECTORIES)}")
    return TRAJECTORIES[name]


def make(name: str, **params: Any) -> Trajectory:
    """Build trajectory ``name`` with the given parameters (the rest keep their defaults)."""
    cls = _lookup(name)
    known = parameters(name)
    for key in params:
        if key not in known:
            raise TrajectoryError(f"{name}: unknown parameter {key!r}; known: {', '.join(known) or 'none'}")
    try:
        return cls(**params)
    except TypeError as exc:
        raise TrajectoryError(f"{name}: {exc}") from None


@dataclass(frozen=True)
class TimeScaled(Trajectory):
    """Another trajectory run ``speed`` times as fast along the same path.

    x_d(t) = base(speed t): desired velocities scale by ``speed`` and accelerations by
    ``speed``^2; the nominal duration is the base's divided by ``speed``.
    """

    name: ClassVar[str] = "scaled"
    base: Trajectory = field(default_factory=Table3)
    speed: float = _param(1.0, "speed factor", "", 0.0, at_most=100.0)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.base, Trajectory):
            raise TrajectoryError(f"scaled.base: must be a Trajectory, got {self.base!r}")

    @property
    def nominal_duration(self) -> float:  # type: ignore[override]
        return float(self.base.nominal_duration) / self.speed

    def _peak_times(self) -> np.ndarray:
        return self.base._peak_times() / self.speed

    def _evaluate(self, t):
        pos, vel, acc = self.base.sample(self.speed * t)
        return pos, self.speed * vel, self.speed**2 * acc

    def to_dict(self) -> dict[str, Any]:
        return {**self.base.to_dict(), "speed": self.speed}
