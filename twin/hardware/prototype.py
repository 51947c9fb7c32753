"""The prototype's control program (Section 5.3): encoder pulses in, D/A voltages out.

On the prototype the PC never sees torques or the true state. It turns the pulses of each
sampling period into wheel and steering rates (Eqs 42-44), reconstructs the steering angles
(Eqs 47-49) and dead-reckons the pose with Eq 6 (:class:`DeadReckoning`), runs resolved
acceleration control on that estimate, and turns each torque into a D/A voltage through the
driving restorative property (Eqs 37-41, :class:`DrivingRestorative`);
:class:`PrototypeController` composes the three. The board it talks to is
:mod:`twin.hardware.board`. Pure NumPy, batched over a leading shape; no I/O.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from twin.hardware.board import TWO_PI, BoardParams, relative_steering
from twin.model.control import ResolvedAccelerationController
from twin.model.kinematics import platform_velocity
from twin.model.params import RobotParams

__all__ = [
    "DeadReckoning",
    "DrivingRestorative",
    "PrototypeController",
    "driving_voltage",
    "steering_increment",
    "steering_rates",
    "wheel_rates",
]

# -- the PC's side: torque to voltage (Eqs 37-41) -------------------------------------------


def driving_voltage(u: np.ndarray, GO: np.ndarray) -> np.ndarray:
    """Eq 40 over a sequence: V_n = GO sum_{k<=n} u_k, for torques u (K, ..., 4) [N m] -> V (K, ..., 4).

    The unclamped running sum; :class:`DrivingRestorative` is the same one step at a time.
    """
    return np.asarray(GO) * np.cumsum(np.asarray(u, dtype=float), axis=0)


class DrivingRestorative:
    """Eq 40 as it runs on the PC: each period's torques added to a per-wheel sum, times GO.

    ``GO`` is (4,) or (..., 4) [V/(N m)]; ``limit`` clamps the voltage (the D/A range;
    ``None`` for the literal, unbounded Eq 40). The sum is kept in volts, so a clamped wheel
    starts back from the rail as soon as its torque reverses (anti-windup).
    """

    def __init__(self, GO: np.ndarray, limit: float | None = None, shape: tuple[int, ...] = ()) -> None:
        self.GO = np.asarray(GO, dtype=float)
        self.limit = limit
        self.voltage = np.zeros(np.broadcast_shapes((*shape, 4), self.GO.shape))

    def update(self, u: np.ndarray) -> np.ndarray:
        """Add this period's torques u (..., 4) [N m]; returns the voltages V (..., 4) [V]."""
        v = self.voltage + self.GO * np.asarray(u, dtype=float)  # Eq 40
        if self.limit is not None:
            v = np.clip(v, -self.limit, self.limit)
        self.voltage = v
        return v.copy()

    def reset(self, robots: Any = None) -> None:
        """Back to 0 V (all robots, or the indices ``robots`` of a fleet)."""
        if robots is None:
            self.voltage = np.zeros_like(self.voltage)
        else:
            self.voltage[robots] = 0.0

def wheel_rates(P: np.ndarray, GI: float, periods: Any = 1) -> np.ndarray:
    """Eq 42: w = GI P from the pulses P (..., 4) of a period (or of ``periods`` periods) [rad/s]."""
    return GI * np.asarray(P, dtype=float) / periods


def steering_rates(Ps: np.ndarray, GIs: float, periods: Any = 1) -> np.ndarray:
    """Eq 43: phi'_rel,i = GIs Ps from the steering pulses Ps (..., 2) of a period [rad/s]."""
    return GIs * np.asarray(Ps, dtype=float) / periods


def steering_increment(Ps: np.ndarray, GIs: float, period: float) -> np.ndarray:
    """Eq 44: the relative steering angle turned in a period, GIs Ps T (..., 2) [rad]."""
    return GIs * np.asarray(Ps, dtype=float) * period

# -- the PC's side: steering angles and dead reckoning (Eqs 42-49, Eq 6) ----------------------


def _rotate(c: np.ndarray, s: np.ndarray, vx: np.ndarray, vy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return c * vx - s * vy, s * vx + c * vy


class DeadReckoning:
    """The prototype's estimate of q and xv from encoder pulses alone (Section 5.3).

    ``q0`` (..., 5) is the known initial pose; Eq 48 takes dphi_i = phi_i(0) - phi(0) from it.
    Each :meth:`update` takes the pulses of the last period (or of ``periods`` periods):

    - w = GI P (Eq 42); the relative steering angles phi_rel,i = sum of GIs Ps T (Eq 44),
      kept as an integer count so they do not drift;
    - phi' and the platform velocity from Eq 6 (:func:`twin.model.kinematics.platform_velocity`)
      with w and the steering angles at the middle of the period (Eq 49), integrated over the
      period by the midpoint rule (x, y rotated by the platform's posture at mid-period);
    - phi_i = phi + phi_rel,i + dphi_i (Eq 49), phi_i' = phi' + phi'_rel,i (Eq 47).

    ``params`` is the controller's :class:`~twin.model.params.RobotParams` (its r, d, s, L).
    """

    def __init__(self, params: RobotParams, board: BoardParams, period: float, q0: np.ndarray) -> None:
        self.params = params
        self.board = board
        self.period = float(period)
        self.GI = board.GI(period)
        self.GIs = board.GIs(period)
        self.reset(q0)

    def reset(self, q0: np.ndarray) -> None:
        """Start again from the known pose q0 (..., 5), at rest."""
        q0 = np.asarray(q0, dtype=float)
        if q0.shape[-1:] != (5,) or not np.all(np.isfinite(q0)):
            raise ValueError(f"q0 must be finite with shape (..., 5), got {q0.shape}")
        self.dphi = relative_steering(q0)  # Eq 48
        self.pose = q0[..., :3].copy()
        self.steer_count = np.zeros((*q0.shape[:-1], 2), dtype=np.int64)
        self.q = q0.copy()
        self.xv = np.zeros((*q0.shape[:-1], 3))
        self.w = np.zeros((*q0.shape[:-1], 4))

    def update(self, P: np.ndarray, Ps: np.ndarray, periods: Any = 1) -> tuple[np.ndarray, np.ndarray]:
        """Advance by the pulses P (..., 4), Ps (..., 2) of ``periods`` periods; returns (q (..., 5), xv (..., 3))."""
        P = np.asarray(P)
        Ps = np.asarray(Ps)
        dt = self.period * np.asarray(periods, dtype=float)
        w = wheel_rates(P, self.GI, periods)  # Eq 42
        before = self.steer_count * (TWO_PI / self.board.Qs)
        self.steer_count = self.steer_count + Ps.astype(np.int64)
        rel = self.steer_count * (TWO_PI / self.board.Qs)  # Eq 44, summed over the periods
        mid = 0.5 * (before + rel) + self.dphi  # phi_i - phi at mid-period (Eq 49)
        zero = np.zeros((*mid.shape[:-1], 1))
        v_platform = platform_velocity(self.params, np.concatenate([zero, zero, zero, mid], -1), w)  # Eq 6
        vX, vY, rate = v_platform[..., 0], v_platform[..., 1], v_platform[..., 2]
        x, y, phi = self.pose[..., 0], self.pose[..., 1], self.pose[..., 2]
        phi_mid = phi + 0.5 * dt * rate
        dx, dy = _rotate(np.cos(phi_mid), np.sin(phi_mid), vX, vY)
        phi_new = phi + dt * rate
        self.pose = np.stack([x + dt * dx, y + dt * dy, phi_new], -1)
        self.q = np.concatenate([self.pose, phi_new[..., None] + rel + self.dphi], -1)  # Eq 49
        vx, vy = _rotate(np.cos(phi_new), np.sin(phi_new), vX, vY)
        self.xv = np.stack([vx, vy, rate], -1)
        self.w = w
        return self.q.copy(), self.xv.copy()

    def caster_rates(self, Ps: np.ndarray, periods: Any = 1) -> np.ndarray:
        """Eq 47: phi_i' = phi' + phi'_rel,i from the last update's phi' and steering pulses Ps [rad/s]."""
        return self.xv[..., 2:3] + steering_rates(Ps, self.GIs, periods)


class PrototypeController:
    """The prototype's control program (Fig. 8): encoder pulses in, D/A voltages out.

    Dead reckoning (:class:`DeadReckoning`) gives q and xv; the resolved acceleration
    controller (Eqs 33-35) gives the torques; the driving restorative property (Eq 40,
    :class:`DrivingRestorative`, clamped to the D/A range) gives the voltages. It uses the
    controller model's parameters for dead reckoning and for GO.
    """

    def __init__(self, controller: ResolvedAccelerationController, board: BoardParams, period: float,
                 q0: np.ndarray) -> None:
        params = controller.model.params
        if not isinstance(params, RobotParams):
            raise TypeError("PrototypeController needs a controller model with one set of parameters")
        self.controller = controller
        self.board = board
        self.period = float(period)
        q0 = np.asarray(q0, dtype=float)
        self.dead_reckoning = DeadReckoning(params, board, period, q0)
        self.restorative = DrivingRestorative(board.GO(params, period), board.dac_range, q0.shape[:-1])
        self.u = np.zeros((*q0.shape[:-1], 4))

    def set_controller(self, controller: ResolvedAccelerationController) -> None:
        """Use another controller (new gains or model) from the next step; dead reckoning carries on
        with the new model's parameters."""
        params = controller.model.params
        if not isinstance(params, RobotParams):
            raise TypeError("PrototypeController needs a controller model with one set of parameters")
        self.controller = controller
        self.dead_reckoning.params = params
        self.restorative.GO = self.board.GO(params, self.period)

    def reset(self, q0: np.ndarray) -> None:
        """Start again from the known pose q0, with the voltages at 0."""
        self.dead_reckoning.reset(q0)
        self.restorative.reset()
        self.u = np.zeros_like(self.u)

    def step(self, P: np.ndarray, Ps: np.ndarray, xd: np.ndarray, xvd: np.ndarray, xad: np.ndarray,
             periods: Any = 1) -> np.ndarray:
        """Voltages (..., 4) [V] from this period's pulses and the desired pose, velocity, acceleration (..., 3)."""
        q, xv = self.dead_reckoning.update(P, Ps, periods)
        self.u = self.controller.command(q, xv, xd, xvd, xad)  # Eqs 33-35
        return self.restorative.update(self.u)  # Eq 40
