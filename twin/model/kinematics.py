"""Kinematic model of the robot (Eqs 1-9).

Frames: world Xw-Yw; platform X-Y with origin at the platform's centre of gravity p = (x, y)
and X at angle phi from Xw; caster frame Xi-Yi with origin on steering axis i and Xi at the
caster's absolute posture phi_i. Steering axis 1 sits at p + L1 X, axis 2 at p - L2 X; each
axle trails its steering axis by s_i along -Xi; the right wheel is at -d_i Yi, the left at
+d_i Yi from the axle midpoint.

Shapes: every function takes a leading batch shape ``...``: one robot is q of shape (5,),
a fleet q of shape (N, 5). q = [x, y, phi, phi1, phi2] (m, m, rad, rad, rad),
xv = [x', y', phi'] (m/s, m/s, rad/s), w = [w_r1, w_l1, w_r2, w_l2] (rad/s).

``params`` is a :class:`~twin.model.params.RobotParams`, or for a fleet whose robots differ, any
object with the same attribute names holding arrays of the batch shape (see
:func:`stack_params`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from types import ModuleType, SimpleNamespace
from typing import Any

import numpy as np

from twin.model.params import RobotParams

__all__ = [
    "A_i",
    "A_i_inv",
    "A_inv",
    "B",
    "B_star",
    "assemble",
    "axis_velocities",
    "backend",
    "caster_frame_velocities",
    "caster_rates",
    "components",
    "frame_from_trig",
    "platform_velocity",
    "stack_params",
    "wheel_rates_from_frame",
    "wheel_speeds",
]


def stack_params(params: Sequence[RobotParams]) -> SimpleNamespace:
    """One set of parameters per robot, as arrays of shape (N,) under Table 1's names."""
    if not params:
        raise ValueError("stack_params needs at least one RobotParams")
    return SimpleNamespace(
        **{name: np.array([getattr(p, name) for p in params]) for name in RobotParams.names()}
    )


def backend(*arrays: np.ndarray) -> tuple[ModuleType, bool]:
    """The math namespace for these inputs: ``math`` for one robot (Python floats), else NumPy.

    A single robot runs on Python floats, which is several times faster than NumPy on
    0-d arrays; a batch runs on NumPy arrays of the batch shape. The model's formulas are
    written once and run on either.
    """
    single = all(np.ndim(a) == 1 for a in arrays)
    return (math, True) if single else (np, False)


def components(a: np.ndarray, single: bool) -> list[Any]:
    """The last axis of ``a`` as a list of floats (one robot) or of arrays (a batch)."""
    if single:
        return np.asarray(a, dtype=float).tolist()
    a = np.asarray(a, dtype=float)
    return list(np.moveaxis(a, -1, 0))


def assemble(parts: Sequence[Any], single: bool, batch: tuple[int, ...] = ()) -> np.ndarray:
    """Stack per-component results back into an array with the components last."""
    if single:
        return np.array(parts, dtype=float)
    return np.stack([np.broadcast_to(part, batch) for part in parts], axis=-1)


def caster_frame_velocities(xp: ModuleType, p: Any, phi, phi1, phi2, vx, vy, wz) -> tuple:
    """Steering-axis velocities (Eq 8) resolved in each caster frame.

    Returns (cp, sp, c1, n1, vX1, vY1, c2, n2, vX2, vY2): the platform's cos/sin phi, each
    caster's cos/sin phi_i, and the components of steering axis i's velocity along Xi and Yi.
    """
    return frame_from_trig(p, xp.cos(phi), xp.sin(phi), xp.cos(phi1), xp.sin(phi1), xp.cos(phi2), xp.sin(phi2),
                           vx, vy, wz)


def frame_from_trig(p: Any, cp, sp, c1, n1, c2, n2, vx, vy, wz) -> tuple:
    """:func:`caster_frame_velocities` from the cosines and sines of phi, phi1, phi2 (plain
    arithmetic on ``p.L1``, ``p.L2``, so :mod:`twin.sim.compiled` can compile it too)."""
    sw, cw = sp * wz, cp * wz
    v1x, v1y = vx - p.L1 * sw, vy + p.L1 * cw
    v2x, v2y = vx + p.L2 * sw, vy - p.L2 * cw
    return (
        cp, sp,
        c1, n1, c1 * v1x + n1 * v1y, c1 * v1y - n1 * v1x,
        c2, n2, c2 * v2x + n2 * v2y, c2 * v2y - n2 * v2x,
    )


def wheel_rates_from_frame(p: Any, vX1, vY1, vX2, vY2) -> tuple:
    """Wheel rates (Eq 3 applied to Eq 8, i.e. Eq 9) from caster-frame axis velocities."""
    a1 = p.d1 / p.s1 * vY1
    a2 = p.d2 / p.s2 * vY2
    i1, i2 = 1 / p.r1, 1 / p.r2
    return ((vX1 + a1) * i1, (vX1 - a1) * i1, (vX2 + a2) * i2, (vX2 - a2) * i2)


def _unpack(params: Any, q: np.ndarray, xv: np.ndarray):
    q = np.asarray(q, dtype=float)
    xv = np.asarray(xv, dtype=float)
    if q.shape[-1:] != (5,) or xv.shape[-1:] != (3,):
        raise ValueError(f"q must have shape (..., 5) and xv (..., 3); got {q.shape} and {xv.shape}")
    xp, single = backend(q, xv)
    batch = np.broadcast_shapes(q.shape[:-1], xv.shape[:-1])
    return xp, single, batch, components(q, single), components(xv, single)


def wheel_speeds(params: Any, q: np.ndarray, xv: np.ndarray) -> np.ndarray:
    """Wheel angular rates w = A^-1 B* xv (Eq 9), shape (..., 4), order r1, l1, r2, l2 [rad/s]."""
    xp, single, batch, (_, _, phi, phi1, phi2), (vx, vy, wz) = _unpack(params, q, xv)
    f = caster_frame_velocities(xp, params, phi, phi1, phi2, vx, vy, wz)
    return assemble(wheel_rates_from_frame(params, f[4], f[5], f[8], f[9]), single, batch)


def caster_rates(params: Any, q: np.ndarray, xv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Absolute caster rates (phi1', phi2') from Eq 4 with Eq 8, each of the batch shape [rad/s]."""
    xp, _single, batch, (_, _, phi, phi1, phi2), (vx, vy, wz) = _unpack(params, q, xv)
    f = caster_frame_velocities(xp, params, phi, phi1, phi2, vx, vy, wz)
    rate1 = np.broadcast_to(np.asarray(f[5] / params.s1, dtype=float), batch)
    rate2 = np.broadcast_to(np.asarray(f[9] / params.s2, dtype=float), batch)
    return rate1, rate2


def axis_velocities(params: Any, q: np.ndarray, xv: np.ndarray) -> np.ndarray:
    """Steering-axis velocities xa' = B* xv (Eq 8), shape (..., 4): [x1', y1', x2', y2'] [m/s]."""
    return np.einsum("...ij,...j->...i", B_star(params, np.asarray(q)[..., 2]), xv)


def platform_velocity(params: Any, q: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Platform velocity xv = B A w from wheel rates (Eq 6), shape (..., 3): dead reckoning's rate."""
    q = np.asarray(q, dtype=float)
    w = np.asarray(w, dtype=float)
    xp, single = backend(q, w)
    batch = np.broadcast_shapes(q.shape[:-1], w.shape[:-1])
    _, _, phi, phi1, phi2 = components(q, single)
    wr1, wl1, wr2, wl2 = components(w, single)
    # Eq 1 in caster-frame components: speed along Xi and, through Eq 2, along Yi.
    vX1 = 0.5 * params.r1 * (wr1 + wl1)
    vY1 = 0.5 * params.r1 * params.s1 / params.d1 * (wr1 - wl1)
    vX2 = 0.5 * params.r2 * (wr2 + wl2)
    vY2 = 0.5 * params.r2 * params.s2 / params.d2 * (wr2 - wl2)
    c1, n1, c2, n2 = xp.cos(phi1), xp.sin(phi1), xp.cos(phi2), xp.sin(phi2)
    x1, y1 = c1 * vX1 - n1 * vY1, n1 * vX1 + c1 * vY1
    x2, y2 = c2 * vX2 - n2 * vY2, n2 * vX2 + c2 * vY2
    L = params.L1 + params.L2
    cp, sp = xp.cos(phi), xp.sin(phi)
    parts = (
        (params.L2 * x1 + params.L1 * x2) / L,  # Eq 5, row 1
        (params.L2 * y1 + params.L1 * y2) / L,  # Eq 5, row 2
        (-sp * x1 + cp * y1 + sp * x2 - cp * y2) / L,  # Eq 5, row 3
    )
    return assemble(parts, single, batch)


# Reference matrix forms, batched over the leading shape of the angle(s). They are the
# paper's equations written literally: the fast paths above and in twin.model.dynamics are tested
# against them.


def _caster(params: Any, i: int) -> tuple[Any, Any, Any]:
    if i not in (1, 2):
        raise ValueError(f"caster index must be 1 or 2, got {i}")
    return (params.r1, params.d1, params.s1) if i == 1 else (params.r2, params.d2, params.s2)


def _matrix(rows: list[list[Any]], like: np.ndarray) -> np.ndarray:
    shape = np.shape(like)
    return np.stack([np.stack([np.broadcast_to(e, shape) for e in row], -1) for row in rows], -2)


def A_i(params: Any, phi_i: np.ndarray, i: int) -> np.ndarray:
    """A_i of Eq 1, shape (..., 2, 2): caster i's steering-axis velocity from its wheel rates."""
    r, d, s = _caster(params, i)
    c, n = np.cos(phi_i), np.sin(phi_i)
    return (r / 2) * _matrix([[c - s / d * n, c + s / d * n], [n + s / d * c, n - s / d * c]], phi_i)


def A_i_inv(params: Any, phi_i: np.ndarray, i: int) -> np.ndarray:
    """A_i^-1 of Eq 3, shape (..., 2, 2)."""
    r, d, s = _caster(params, i)
    c, n = np.cos(phi_i), np.sin(phi_i)
    return (1 / r) * _matrix([[c - d / s * n, n + d / s * c], [c + d / s * n, n - d / s * c]], phi_i)


def A_inv(params: Any, phi1: np.ndarray, phi2: np.ndarray) -> np.ndarray:
    """blockdiag(A_1^-1, A_2^-1), shape (..., 4, 4) (Eq 9)."""
    out = np.zeros((*np.broadcast_shapes(np.shape(phi1), np.shape(phi2)), 4, 4))
    out[..., :2, :2] = A_i_inv(params, phi1, 1)
    out[..., 2:, 2:] = A_i_inv(params, phi2, 2)
    return out


def B(params: Any, phi: np.ndarray) -> np.ndarray:
    """B of Eq 5, shape (..., 3, 4): platform velocity from steering-axis velocities."""
    L = params.L1 + params.L2
    c, n = np.cos(phi), np.sin(phi)
    z = np.zeros_like(c)
    return _matrix(
        [[params.L2 / L + z, z, params.L1 / L + z, z],
         [z, params.L2 / L + z, z, params.L1 / L + z],
         [-n / L, c / L, n / L, -c / L]],
        phi,
    )


def B_star(params: Any, phi: np.ndarray) -> np.ndarray:
    """B* of Eq 8, shape (..., 4, 3): steering-axis velocities from the platform velocity."""
    c, n = np.cos(phi), np.sin(phi)
    one, z = np.ones_like(c), np.zeros_like(c)
    return _matrix(
        [[one, z, -params.L1 * n], [z, one, params.L1 * c], [one, z, params.L2 * n], [z, one, -params.L2 * c]],
        phi,
    )
