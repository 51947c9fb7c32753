"""The common interface of the dynamic models, and what their kernels share.

Every model of :mod:`twin.model` (:class:`twin.model.paper.PaperModel`, the paper's Eqs
10-32, and :class:`twin.model.exact.ExactModel`, the machine from first principles) is a
:class:`Model`, vectorised over any leading batch shape:

- ``forward(q, xv, u) -> xv'``: platform acceleration [m/s^2, m/s^2, rad/s^2], shape (..., 3),
  from the pose q (..., 5), the velocity xv (..., 3) and wheel torques u (..., 4) [N m],
  order r1, l1, r2, l2;
- ``inverse(q, xv, a) -> u``: the wheel torques that produce the acceleration a; four torques
  drive three degrees of freedom, and the redundancy is resolved by Eq 29 (equal forces along
  the platform's X axis at the two steering axes);
- ``rates(xp, state, u)``: the plant state's time derivative, what the simulator integrates.

A subclass supplies two kernels on per-component values (see :class:`Model`); the kernels
are plain arithmetic, so one source serves the Python, NumPy and compiled paths
(:mod:`twin.sim.compiled`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import fields
from types import ModuleType
from typing import Any

import numpy as np

from twin.model import kinematics
from twin.model.kinematics import assemble, backend, caster_frame_velocities, components
from twin.model.params import RobotParams

__all__ = ["Model", "solve_symmetric3"]


class Model:
    """Common shape handling for the dynamic models.

    A subclass implements two kernels on per-component values (Python floats for one robot,
    arrays of the batch shape for a fleet), given the caster-frame velocities ``f`` from
    :func:`twin.model.kinematics.caster_frame_velocities`:

    - ``accelerations_from_frame(xp, f, wz, ur1, ul1, ur2, ul2) -> (ax, ay, az)``
    - ``torques_from_frame(xp, f, wz, ax, ay, az) -> (ur1, ul1, ur2, ul2)``
    """

    name = "model"

    def __init__(self, params: RobotParams | Sequence[RobotParams] = RobotParams()) -> None:
        if isinstance(params, RobotParams):
            self.params: RobotParams | tuple[RobotParams, ...] = params
            self.p: Any = params
        else:
            self.params = tuple(params)
            if not all(isinstance(p, RobotParams) for p in self.params):
                raise TypeError("params must be a RobotParams or a sequence of RobotParams")
            self.p = kinematics.stack_params(self.params)
        self._inv_s1, self._inv_s2 = 1 / self.p.s1, 1 / self.p.s2  # for phi_i' = vY_i / s_i (Eq 4)
        self._prepare(self.p)

    def _prepare(self, p: Any) -> None:
        """Precompute the constant coefficients of the kernels."""

    def accelerations_from_frame(self, xp: ModuleType, f: tuple, wz: Any, ur1, ul1, ur2, ul2) -> tuple:
        raise NotImplementedError

    def torques_from_frame(self, xp: ModuleType, f: tuple, wz: Any, ax, ay, az) -> tuple:
        raise NotImplementedError

    def rates(self, xp: ModuleType, state: Sequence[Any], u: Sequence[Any], frame: tuple | None = None) -> tuple:
        """Time derivative of the plant state, per component.

        ``state`` = (x, y, phi, phi1, phi2, x', y', phi', theta_r1, theta_l1, theta_r2,
        theta_l2), theta being the wheels' integrated angles. Returns the 12 derivatives.
        ``frame``: :func:`~twin.model.kinematics.caster_frame_velocities` at this state with this
        model's parameters, if the caller has it already.
        """
        p = self.p
        _, _, phi, phi1, phi2, vx, vy, wz = state[:8]
        f = caster_frame_velocities(xp, p, phi, phi1, phi2, vx, vy, wz) if frame is None else frame
        ax, ay, az = self.accelerations_from_frame(xp, f, wz, *u)
        wheels = kinematics.wheel_rates_from_frame(p, f[4], f[5], f[8], f[9])
        return (vx, vy, wz, f[5] * self._inv_s1, f[9] * self._inv_s2, ax, ay, az, *wheels)

    def _inputs(self, q: np.ndarray, xv: np.ndarray, other: np.ndarray, name: str):
        q = np.asarray(q, dtype=float)
        xv = np.asarray(xv, dtype=float)
        other = np.asarray(other, dtype=float)
        if q.shape[-1:] != (5,) or xv.shape[-1:] != (3,):
            raise ValueError(f"q must have shape (..., 5) and xv (..., 3); got {q.shape} and {xv.shape}")
        size = 4 if name == "u" else 3
        if other.shape[-1:] != (size,):
            raise ValueError(f"{name} must have shape (..., {size}); got {other.shape}")
        xp, single = backend(q, xv, other)
        batch = np.broadcast_shapes(q.shape[:-1], xv.shape[:-1], other.shape[:-1])
        _, _, phi, phi1, phi2 = components(q, single)
        vx, vy, wz = components(xv, single)
        f = caster_frame_velocities(xp, self.p, phi, phi1, phi2, vx, vy, wz)
        return xp, single, batch, f, wz, components(other, single)

    def forward(self, q: np.ndarray, xv: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Platform acceleration xv' (..., 3) for wheel torques u (..., 4) (direct model)."""
        xp, single, batch, f, wz, u = self._inputs(q, xv, u, "u")
        return assemble(self.accelerations_from_frame(xp, f, wz, *u), single, batch)

    def inverse(self, q: np.ndarray, xv: np.ndarray, xv_dd: np.ndarray) -> np.ndarray:
        """Wheel torques u (..., 4) that give the platform acceleration xv_dd (inverse model)."""
        xp, single, batch, f, wz, a = self._inputs(q, xv, xv_dd, "xv_dd")
        return assemble(self.torques_from_frame(xp, f, wz, *a), single, batch)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.params!r})"


def solve_symmetric3(m00, m01, m02, m11, m12, m22, b0, b1, b2) -> tuple:
    """Solve a symmetric positive definite 3x3 system (a mass matrix) by LDL^T elimination,
    per component (floats or arrays)."""
    r0 = 1.0 / m00
    l10, l20 = m01 * r0, m02 * r0
    d1 = m11 - l10 * m01
    e12 = m12 - l10 * m02  # d1 l21
    r1 = 1.0 / d1
    l21 = e12 * r1
    y1 = b1 - l10 * b0
    x2 = (b2 - l20 * b0 - l21 * y1) / (m22 - l20 * m02 - l21 * e12)
    x1 = (y1 - e12 * x2) * r1
    return (b0 - m01 * x1 - m02 * x2) * r0, x1, x2


def _operands(constants: Any) -> Any:
    """The same constants with each float as a 0-d array, for the fleet path: NumPy applies a
    0-d array to an array without converting a Python float on every operation (on 1000
    robots, a product by a float costs 0.58 us, by a 0-d array 0.43 us)."""
    return type(constants)(*(np.asarray(getattr(constants, f.name), dtype=float) for f in fields(constants)))
