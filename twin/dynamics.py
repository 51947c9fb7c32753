"""Dynamic models of the robot: the paper's (Eqs 10-32) and, beside it, the machine's.

Both models share one interface, vectorised over any leading batch shape:

- ``forward(q, xv, u) -> xv'``: platform acceleration [m/s^2, m/s^2, rad/s^2], shape (..., 3),
  from the pose q (..., 5), the velocity xv (..., 3) and wheel torques u (..., 4) [N m],
  order r1, l1, r2, l2;
- ``inverse(q, xv, a) -> u``: the wheel torques that produce the acceleration a; four torques
  drive three degrees of freedom, and the redundancy is resolved by Eq 29 (equal forces along
  the platform's X axis at the two steering axes).

:class:`PaperModel` is the paper's model, Eq 28 and Eq 32 with E* of Eq 30. It is computed in
closed form, caster by caster (each caster acts at its steering axis as an effective mass
``mu_X`` along Xi and ``mu_Y`` along Yi), which is algebraically the same as the matrix
products of Eq 28 and Eq 32; the literal matrices are kept below (``G1``, ``G2``, ``H1``,
``H2``...) as the reference the fast path is tested against.

:class:`ExactModel` is the same machine derived from first principles (Kane's method with
exact inertial accelerations; docs/exact-model.md): the same mass matrix, plus the
velocity-product terms of the casters' centres of gravity that the paper's Eqs 10-14 drop.
It also gives the constraint forces (:class:`ConstraintForces`), M(q), h(q, xv), J(q)^T K
and the kinetic energy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from types import ModuleType
from typing import Any, NamedTuple

import numpy as np

from twin import kinematics
from twin.kinematics import A_inv, B_star, assemble, backend, caster_frame_velocities, components
from twin.params import RobotParams

__all__ = [
    "G1",
    "G2",
    "H1",
    "H2",
    "MODELS",
    "C",
    "ConstraintForces",
    "D",
    "Dinv",
    "E",
    "E_star",
    "ExactModel",
    "F",
    "Model",
    "PaperModel",
    "make_model",
]


class Model:
    """Common shape handling for the dynamic models.

    A subclass implements two kernels on per-component values (Python floats for one robot,
    arrays of the batch shape for a fleet), given the caster-frame velocities ``f`` from
    :func:`twin.kinematics.caster_frame_velocities`:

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
        ``frame``: :func:`~twin.kinematics.caster_frame_velocities` at this state with this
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


@dataclass(frozen=True, slots=True)
class _PaperCaster:
    """Constants of one caster in the paper's model (floats, or arrays of the fleet's shape)."""

    arm: Any  # position of the steering axis along the platform's X axis: L1 or -L2 [m]
    s_inv: Any  # 1 / s [1/m]
    muX: Any  # effective mass along Xi at the steering axis, m + 2 Iw / r^2 [kg]
    muY: Any  # effective mass along Yi, (I + m sg^2 + 2 Iw d^2 / r^2) / s^2 [kg]
    dmu: Any  # muY - muX [kg]
    tX: Any  # k / r: drive force along Xi per unit of (u_r + u_l) [1/m]
    tY: Any  # k d / (r s): drive force along Yi per unit of (u_r - u_l) [1/m]
    uX: Any  # 1 / (2 tX) [m]
    uY: Any  # 1 / (2 tY) [m]
    shareY: Any  # the axis's force along the platform's Y per unit of its acceleration aY (Eq 30) [kg]
    shareT: Any  # the same per unit of phi'' (Eq 30) [kg m]


@dataclass(frozen=True, slots=True)
class _PaperPlatform:
    """Platform constants of the paper's model (floats, or arrays of the fleet's shape)."""

    m: Any  # platform mass [kg]
    I: Any  # its inertia [kg m^2]
    L1: Any  # c.g. to steering axis 1 [m]
    L2: Any  # c.g. to steering axis 2 [m]
    trace: Any  # m00 + m11 of the platform-frame mass matrix, 2 m + sum_i (muX_i + muY_i) [kg]
    half_m: Any  # m / 2 [kg]


def _operands(constants: Any) -> Any:
    """The same constants with each float as a 0-d array, for the fleet path: NumPy applies a
    0-d array to an array without converting a Python float on every operation (on 1000
    robots, a product by a float costs 0.58 us, by a 0-d array 0.43 us)."""
    return type(constants)(*(np.asarray(getattr(constants, f.name), dtype=float) for f in fields(constants)))


def _paper_caster(p: Any, arm, other_arm, sign, m, I, Iw, r, d, s, sg, k) -> _PaperCaster:
    muX = m + 2 * Iw / r**2
    muY = (I + m * sg**2 + 2 * Iw * d**2 / r**2) / s**2
    tX, tY = k / r, k * d / (r * s)
    L = p.L1 + p.L2
    return _PaperCaster(arm, 1 / s, muX, muY, muY - muX, tX, tY, 0.5 / tX, 0.5 / tY, p.m * other_arm / L,
                        sign * p.I / L)


def paper_constants(p: Any) -> tuple[_PaperPlatform, _PaperCaster, _PaperCaster]:
    """The constants of the paper's model for parameters p: (platform, caster 1, caster 2)."""
    c1 = _paper_caster(p, p.L1, p.L2, 1.0, p.m1, p.I1, p.Iw1, p.r1, p.d1, p.s1, p.sg1, p.k1)
    c2 = _paper_caster(p, -p.L2, p.L1, -1.0, p.m2, p.I2, p.Iw2, p.r2, p.d2, p.s2, p.sg2, p.k2)
    platform = _PaperPlatform(p.m, p.I, p.L1, p.L2, 2 * p.m + c1.muX + c1.muY + c2.muX + c2.muY, 0.5 * p.m)
    return platform, c1, c2


class PaperModel(Model):
    """The paper's dynamic model: direct Eq 28, inverse Eq 32 with E* of Eq 30.

    Per caster i the model reduces to effective masses at the steering axis (from Eqs 16,
    19 and 26): ``mu_X = m_i + 2 Iw_i / r_i^2`` along Xi and
    ``mu_Y = (I_i + m_i sg_i^2 + 2 Iw_i d_i^2 / r_i^2) / s_i^2`` along Yi, acting on the
    time derivatives of the caster-frame velocity components (Eq 25), and driving forces
    ``k_i (u_ri + u_li) / r_i`` along Xi and ``k_i d_i (u_ri - u_li) / (r_i s_i)`` along Yi.
    """

    name = "paper"

    def _prepare(self, p: Any) -> None:
        constants = paper_constants(p)  # (platform, caster 1, caster 2) for the kernels, by math namespace
        self._constants = {math: constants, np: tuple(map(_operands, constants))}

    def accelerations_from_frame(self, xp, f, wz, ur1, ul1, ur2, ul2):
        return paper_accelerations(*self._constants[xp], f, wz, ur1, ul1, ur2, ul2)

    def torques_from_frame(self, xp, f, wz, ax, ay, az):
        return paper_torques(*self._constants[xp], f, wz, ax, ay, az)


# The kernels below are plain arithmetic on per-component values (floats, arrays, or inside
# twin.compiled, compiled scalars) and on constants read by attribute, so one source serves
# the Python, NumPy and compiled paths.


def _paper_caster_terms(k: _PaperCaster, c, n, vX, vY, cp, sp, w2, ur, ul) -> tuple:
    """One caster's part of the paper's equations of motion, platform frame.

    c, n: cos/sin phi_i; vX, vY: its steering axis's velocity along Xi, Yi [m/s]; cp, sp:
    cos/sin phi; w2 = phi'^2 [1/s^2]; ur, ul: its wheel torques [N m]. Returns (FX, FY, S01,
    S11): the force on the platform at zero platform acceleration along the platform's X and
    Y axes [N], and diag(muX, muY) turned into the platform frame, [[S00, S01], [S01, S11]]
    with S00 + S11 = muX + muY [kg].
    """
    g, h = c * cp + n * sp, c * sp - n * cp  # the platform's X axis along Xi and Yi
    om = vY * k.s_inv  # phi_i' (Eq 4)
    aw2 = k.arm * w2
    # Caster-frame force on the platform at zero platform acceleration (Eqs 19, 21): the drive
    # minus mu times the axis's caster-frame acceleration, AX = om vY - arm wz^2 g and
    # AY = -(om vX + arm wz^2 h) (Eq 25).
    FX = k.tX * (ur + ul) - k.muX * (om * vY - aw2 * g)
    FY = k.tY * (ur - ul) + k.muY * (om * vX + aw2 * h)
    return g * FX + h * FY, g * FY - h * FX, k.dmu * g * h, k.muX + k.dmu * (g * g)


def paper_accelerations(p: _PaperPlatform, c1: _PaperCaster, c2: _PaperCaster, f: tuple, wz, ur1, ul1, ur2,
                        ul2) -> tuple:
    """Eq 28: the platform acceleration (x'', y'', phi'') for wheel torques u, per component."""
    # Solved in the platform frame, for the platform's acceleration along its own X and Y axes
    # and phi''. With P_i = [[g, -h, -arm h], [h, g, arm g]] taking that frame's velocity to
    # steering axis i's in caster frame i, the mass matrix of Eq 28 is
    # diag(m, m, I) + sum_i P_i^T diag(muX, muY) P_i, and b = sum_i P_i^T F_i (Eq 20).
    cp, sp = f[0], f[1]
    w2 = wz * wz
    FX1, FY1, S01_1, S11_1 = _paper_caster_terms(c1, f[2], f[3], f[4], f[5], cp, sp, w2, ur1, ul1)
    FX2, FY2, S01_2, S11_2 = _paper_caster_terms(c2, f[6], f[7], f[8], f[9], cp, sp, w2, ur2, ul2)
    m11 = p.m + S11_1 + S11_2
    a1, a2 = p.L1 * S11_1, p.L2 * S11_2
    aX, aY, az = solve_symmetric3(
        p.trace - m11, S01_1 + S01_2, p.L1 * S01_1 - p.L2 * S01_2, m11, a1 - a2, p.I + p.L1 * a1 + p.L2 * a2,
        FX1 + FX2, FY1 + FY2, p.L1 * FY1 - p.L2 * FY2,
    )
    return cp * aX - sp * aY, sp * aX + cp * aY, az


def _paper_caster_torques(k: _PaperCaster, c, n, vX, vY, cp, sp, w2, aX, aY, az, fX) -> tuple:
    """One caster's wheel torques (u_r, u_l) for the platform acceleration aX, aY (platform
    frame), az = phi''; fX is the pin force along the platform's X axis (Eq 29)."""
    g, h = c * cp + n * sp, c * sp - n * cp  # the platform's X axis along Xi and Yi
    om = vY * k.s_inv  # phi_i' (Eq 4)
    # The steering axis's acceleration along the platform's X and Y, then caster frame (Eq 25).
    sX, sY = aX - k.arm * w2, aY + k.arm * az
    AX = g * sX - h * sY + om * vY
    AY = h * sX + g * sY - om * vX
    fY = k.shareY * aY + k.shareT * az  # the axis's force on the platform along Y (Eq 30)
    # Drive needed along Xi and Yi (Eq 31) and the torques (Eqs 26, 32).
    total = (g * fX - h * fY + k.muX * AX) * k.uX  # (u_r + u_l) / 2
    diff = (h * fX + g * fY + k.muY * AY) * k.uY  # (u_r - u_l) / 2
    return total + diff, total - diff


def paper_torques(p: _PaperPlatform, c1: _PaperCaster, c2: _PaperCaster, f: tuple, wz, ax, ay, az) -> tuple:
    """Eq 32 with E* of Eq 30: the wheel torques (u_r1, u_l1, u_r2, u_l2) for the platform
    acceleration (ax, ay, az), per component."""
    # In the platform frame. The steering-axis forces f = E* M xv' (Eq 30) there are m aX / 2
    # along X at both axes (Eq 29) and, along Y, the shares of m aY and I phi'' that balance
    # the platform (Eq 20).
    cp, sp = f[0], f[1]
    aX, aY = cp * ax + sp * ay, cp * ay - sp * ax
    fX = p.half_m * aX
    w2 = wz * wz
    ur1, ul1 = _paper_caster_torques(c1, f[2], f[3], f[4], f[5], cp, sp, w2, aX, aY, az, fX)
    ur2, ul2 = _paper_caster_torques(c2, f[6], f[7], f[8], f[9], cp, sp, w2, aX, aY, az, fX)
    return ur1, ul1, ur2, ul2


# The paper's matrices, literally (batched over the leading shape of the angles). These are
# the reference that PaperModel's closed form is tested against, and a reader's way in.


def _stack(rows: list[list[Any]], shape: tuple[int, ...]) -> np.ndarray:
    return np.stack([np.stack([np.broadcast_to(e, shape) for e in row], -1) for row in rows], -2)


def _blockdiag(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    shape = np.broadcast_shapes(a.shape[:-2], b.shape[:-2])
    out = np.zeros((*shape, a.shape[-2] + b.shape[-2], a.shape[-1] + b.shape[-1]))
    out[..., : a.shape[-2], : a.shape[-1]] = a
    out[..., a.shape[-2] :, a.shape[-1] :] = b
    return out


def _angles(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    q = np.asarray(q, dtype=float)
    return q[..., 2], q[..., 3], q[..., 4]


def _rotation(phi: np.ndarray) -> np.ndarray:
    c, n = np.cos(phi), np.sin(phi)
    return _stack([[c, -n], [n, c]], np.shape(phi))  # T_i, Eq 17


def E(params: Any, phi: np.ndarray) -> np.ndarray:
    """E of Eq 20, shape (..., 3, 4) (= B*^T)."""
    return np.swapaxes(B_star(params, phi), -1, -2)


def E_star(params: Any, phi: np.ndarray) -> np.ndarray:
    """E* of Eq 30, shape (..., 4, 3): a right inverse of E satisfying Eq 29."""
    L = params.L1 + params.L2
    c, n = np.cos(phi), np.sin(phi)
    h = 0.5 * (params.L1 - params.L2)
    ass, asc, acc = h * n * n, h * n * c, h * c * c
    return _stack(
        [
            [params.L2 + acc, asc, -n],
            [asc, params.L2 + ass, c],
            [params.L1 - acc, -asc, n],
            [-asc, params.L1 - ass, -c],
        ],
        np.shape(phi),
    ) / L


def C(params: Any) -> np.ndarray:
    """C = blockdiag(C_1, C_2) of Eqs 16 and 21, shape (4, 4)."""
    blocks = []
    casters = ((params.m1, params.I1, params.sg1, params.d1), (params.m2, params.I2, params.sg2, params.d2))
    for m_i, I_i, sg, d in casters:
        j = (I_i + m_i * sg**2) / d
        blocks.append(0.5 * np.array([[m_i, j], [m_i, -j]]))
    return _blockdiag(*blocks)


def _D_i(d: float, s: float) -> np.ndarray:
    return 0.5 * np.array([[1.0, s / d], [1.0, -s / d]])  # Eq 16


def D(params: Any, phi1: np.ndarray, phi2: np.ndarray) -> np.ndarray:
    """D = blockdiag(D_1 T_1^T, D_2 T_2^T) of Eq 31, shape (..., 4, 4)."""
    t1 = np.swapaxes(_rotation(phi1), -1, -2)
    t2 = np.swapaxes(_rotation(phi2), -1, -2)
    return _blockdiag(_D_i(params.d1, params.s1) @ t1, _D_i(params.d2, params.s2) @ t2)


def Dinv(params: Any, phi1: np.ndarray, phi2: np.ndarray) -> np.ndarray:
    """Dinv = blockdiag(T_1 D_1^-1, T_2 D_2^-1) of Eq 21, shape (..., 4, 4)."""
    d1 = np.array([[1.0, 1.0], [params.d1 / params.s1, -params.d1 / params.s1]])  # Eq 19
    d2 = np.array([[1.0, 1.0], [params.d2 / params.s2, -params.d2 / params.s2]])
    return _blockdiag(_rotation(phi1) @ d1, _rotation(phi2) @ d2)


def F(params: Any, phi1: np.ndarray, phi2: np.ndarray) -> np.ndarray:
    """F = blockdiag(F_1, F_2) of Eq 22, shape (..., 4, 4)."""
    blocks = []
    for phi, s in ((phi1, params.s1), (phi2, params.s2)):
        c, n = np.cos(phi), np.sin(phi)
        blocks.append(_stack([[c, n], [-n / s, c / s]], np.shape(phi)))
    return _blockdiag(*blocks)


def _F_dot(params: Any, phi1, phi2, rate1, rate2) -> np.ndarray:
    blocks = []
    for phi, s, rate in ((phi1, params.s1, rate1), (phi2, params.s2, rate2)):
        c, n = np.cos(phi), np.sin(phi)
        blocks.append(rate[..., None, None] * _stack([[-n, c], [-c / s, -n / s]], np.shape(phi)))
    return _blockdiag(*blocks)


def _A_inv_dot(params: Any, phi1, phi2, rate1, rate2) -> np.ndarray:
    blocks = []
    casters = ((phi1, params.r1, params.d1, params.s1, rate1), (phi2, params.r2, params.d2, params.s2, rate2))
    for phi, r, d, s, rate in casters:
        c, n = np.cos(phi), np.sin(phi)
        rows = [[-n - d / s * c, c - d / s * n], [-n + d / s * c, c + d / s * n]]
        blocks.append((rate / r)[..., None, None] * _stack(rows, np.shape(phi)))
    return _blockdiag(*blocks)


def _B_star_dot(params: Any, phi, rate) -> np.ndarray:
    c, n = np.cos(phi), np.sin(phi)
    z = np.zeros_like(c)
    rows = [[z, z, -params.L1 * c], [z, z, -params.L1 * n], [z, z, params.L2 * c], [z, z, params.L2 * n]]
    return np.asarray(rate)[..., None, None] * _stack(rows, np.shape(phi))


def _diagonals(params: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    Iw = np.diag([params.Iw1, params.Iw1, params.Iw2, params.Iw2])  # Eq 26
    R = np.diag([params.r1, params.r1, params.r2, params.r2])
    K = np.diag([params.k1, params.k1, params.k2, params.k2])
    M = np.diag([params.m, params.m, params.I])  # Eq 20
    return Iw, R, K, M


def G1(params: Any, q: np.ndarray) -> np.ndarray:
    """G1 of Eq 28, shape (..., 3, 4)."""
    phi, phi1, phi2 = _angles(q)
    Iw, R, _, M = _diagonals(params)
    ED = E(params, phi) @ Dinv(params, phi1, phi2)
    N = (np.linalg.inv(R) @ Iw @ A_inv(params, phi1, phi2) + C(params) @ F(params, phi1, phi2)) @ B_star(params, phi)
    return np.linalg.solve(M + ED @ N, ED)


def _rates(params: Any, q: np.ndarray, xv: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rate1, rate2 = kinematics.caster_rates(params, q, xv)
    return rate1, rate2, np.asarray(xv, dtype=float)[..., 2]


def G2(params: Any, q: np.ndarray, xv: np.ndarray) -> np.ndarray:
    """G2 of Eq 28, shape (..., 4, 3); it depends on the velocity through phi', phi1', phi2'."""
    phi, phi1, phi2 = _angles(q)
    rate1, rate2, rate = _rates(params, q, xv)
    Iw, R, _, _ = _diagonals(params)
    Rinv_Iw = np.linalg.inv(R) @ Iw
    A_inv_dot = _A_inv_dot(params, phi1, phi2, rate1, rate2)
    F_dot = _F_dot(params, phi1, phi2, rate1, rate2)
    first = (Rinv_Iw @ A_inv_dot + C(params) @ F_dot) @ B_star(params, phi)
    second = (Rinv_Iw @ A_inv(params, phi1, phi2) + C(params) @ F(params, phi1, phi2)) @ _B_star_dot(params, phi, rate)
    return first + second


def H1(params: Any, q: np.ndarray, xv: np.ndarray) -> np.ndarray:
    """H1 of Eq 32, shape (..., 4, 3) (= R G2)."""
    phi, phi1, phi2 = _angles(q)
    rate1, rate2, rate = _rates(params, q, xv)
    Iw, R, _, _ = _diagonals(params)
    A_inv_dot = _A_inv_dot(params, phi1, phi2, rate1, rate2)
    F_dot = _F_dot(params, phi1, phi2, rate1, rate2)
    first = (Iw @ A_inv_dot + R @ C(params) @ F_dot) @ B_star(params, phi)
    second = (Iw @ A_inv(params, phi1, phi2) + R @ C(params) @ F(params, phi1, phi2)) @ _B_star_dot(params, phi, rate)
    return first + second


def H2(params: Any, q: np.ndarray) -> np.ndarray:
    """H2 of Eq 32, shape (..., 4, 3)."""
    phi, phi1, phi2 = _angles(q)
    Iw, R, _, M = _diagonals(params)
    N = (Iw @ A_inv(params, phi1, phi2) + R @ C(params) @ F(params, phi1, phi2)) @ B_star(params, phi)
    return R @ D(params, phi1, phi2) @ E_star(params, phi) @ M + N


def reference_forward(params: Any, q: np.ndarray, xv: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Eq 28 by its matrices: xv' = G1 (R^-1 K u - G2 xv), shape (..., 3)."""
    _, R, K, _ = _diagonals(params)
    u = np.asarray(u, dtype=float)[..., None]
    rhs = np.linalg.inv(R) @ K @ u - G2(params, q, xv) @ np.asarray(xv, dtype=float)[..., None]
    return (G1(params, q) @ rhs)[..., 0]


def reference_inverse(params: Any, q: np.ndarray, xv: np.ndarray, xv_dd: np.ndarray) -> np.ndarray:
    """Eq 32 by its matrices: u = K^-1 (H1 xv + H2 xv''), shape (..., 4)."""
    _, _, K, _ = _diagonals(params)
    xv = np.asarray(xv, dtype=float)[..., None]
    a = np.asarray(xv_dd, dtype=float)[..., None]
    return (np.linalg.inv(K) @ (H1(params, q, xv[..., 0]) @ xv + H2(params, q) @ a))[..., 0]


# The machine from first principles (docs/exact-model.md): Kane's method on the platform, the
# two caster assemblies and the four wheels, with every inertial acceleration exact.


class ConstraintForces(NamedTuple):
    """The forces that hold the machine together, from :meth:`ExactModel.constraint_forces`.

    Shapes for a batch shape ``...``: xv_dd (..., 3) platform acceleration [m/s^2, m/s^2,
    rad/s^2]; joint (..., 4) = [f1x, f1y, f2x, f2y] [N], world components of the force each
    caster exerts on the platform at its steering axis (the pin's reaction; -f acts on the
    caster); traction (..., 4) [N], the ground's force on each wheel (r1, l1, r2, l2) along
    Xi; lateral (..., 2) [N], the ground's force along Yi on each caster's pair of wheels
    (both wheels push along the same line, so only their sum is determined).
    """

    xv_dd: np.ndarray
    joint: np.ndarray
    traction: np.ndarray
    lateral: np.ndarray


@dataclass(frozen=True, slots=True)
class _Caster:
    """Constants of one caster assembly (floats, or arrays of the fleet's shape)."""

    arm: Any  # position of the steering axis along the platform's X axis: L1 or -L2 [m]
    m: Any  # mass of the assembly, wheels included [kg]
    I: Any  # its inertia about its c.g. [kg m^2]
    Iw: Any  # spin inertia of one wheel [kg m^2]
    r: Any  # wheel radius [m]
    d: Any  # lateral half-track [m]
    s: Any  # steering axis to axle [m]
    e: Any  # steering axis to the assembly's c.g., s - sg [m]
    k: Any  # driving gain factor [-]
    msg_s: Any  # m sg / s [kg]
    J_s: Any  # (I + 2 Iw d^2 / r^2) / s [kg m]
    wX: Any  # 2 Iw / r^2 [kg]: the wheels' spin, seen as a mass along Xi
    muX: Any  # effective mass along Xi at the steering axis [kg]
    muY: Any  # effective mass along Yi at the steering axis [kg]
    tX: Any  # k / r: drive force along Xi per unit of (u_r + u_l) [1/m]
    tY: Any  # k d / (r s): drive force along Yi per unit of (u_r - u_l) [1/m]


def _caster_constants(arm, m, I, Iw, r, d, s, sg, k) -> _Caster:
    J = I + 2 * Iw * d**2 / r**2
    wX = 2 * Iw / r**2
    return _Caster(arm, m, I, Iw, r, d, s, s - sg, k, m * sg / s, J / s, wX, m + wX, (J + m * sg**2) / s**2,
                   k / r, k * d / (r * s))


def exact_constants(p: Any) -> tuple[_Caster, _Caster]:
    """The constants of the machine's two caster assemblies for parameters p."""
    return (_caster_constants(p.L1, p.m1, p.I1, p.Iw1, p.r1, p.d1, p.s1, p.sg1, p.k1),
            _caster_constants(-p.L2, p.m2, p.I2, p.Iw2, p.r2, p.d2, p.s2, p.sg2, p.k2))


class ExactModel(Model):
    """The machine from first principles, with the same bodies and parameters as the paper's.

    Bodies: the platform (m, I about its c.g.); two caster assemblies pinned at the steering
    axes (m_i, I_i about their own c.g., which sits at -(s_i - sg_i) Xi from the axis; the
    wheels' mass is part of m_i); four wheels of spin inertia Iw_i rolling without slip or
    lateral slip, driven by k_i u. The independent velocities are xv; the caster rates and
    wheel rates follow from the no-slip constraints (Eqs 4 and 9, exact kinematics). Kane's
    method gives

        M(q) xv' + h(q, xv) = J(q)^T K u,    J = A^-1 B* (Eq 9),

    with M = diag(m, m, I) + sum_i P_i^T diag(muX_i, muY_i) P_i symmetric positive definite
    (P_i maps xv to steering axis i's velocity in caster frame i) and h the velocity-product
    terms, from every body's exact inertial acceleration (each caster c.g.'s is its steering
    axis's plus e_i phi_i'^2 towards the axis and e_i phi_i'' across it, e_i = s_i - sg_i,
    resolved in the rotating caster frame). M equals the paper's mass
    matrix, so at zero velocity the two models agree; h differs from the paper's by, per
    caster, -m_i sg_i phi_i'^2 along Xi and m_i sg_i phi_i' vX_i / s_i along Yi (what the
    paper's Eqs 10-14 drop). The inverse resolves the fourth torque by Eq 29 applied to the
    true pin reactions. Derivation: docs/exact-model.md.
    """

    name = "exact"

    def _prepare(self, p: Any) -> None:
        self.c1, self.c2 = exact_constants(p)
        self._casters = {math: (self.c1, self.c2), np: (_operands(self.c1), _operands(self.c2))}  # by namespace

    def _equations(self, xp: ModuleType, f: tuple, wz: Any, ur1, ul1, ur2, ul2) -> tuple:
        return exact_equations(self.p, *self._casters[xp], f, wz, ur1, ul1, ur2, ul2)

    def accelerations_from_frame(self, xp, f, wz, ur1, ul1, ur2, ul2):
        return exact_accelerations(self.p, *self._casters[xp], f, wz, ur1, ul1, ur2, ul2)

    def torques_from_frame(self, xp, f, wz, ax, ay, az):
        return exact_torques(self.p, *self._casters[xp], f, wz, ax, ay, az)

    # -- what the equations of motion are made of (for tests and for users) -------------------

    def _state(self, q: np.ndarray, xv: np.ndarray | None):
        xv = np.zeros(3) if xv is None else xv
        xp, single, batch, f, wz, _ = self._inputs(q, xv, np.zeros(3), "xv_dd")
        return xp, single, batch, f, wz

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q), shape (..., 3, 3) [kg, kg m, kg m^2]: symmetric positive definite."""
        xp, single, batch, f, wz = self._state(q, None)
        m00, m01, m02, m11, m12, m22 = self._equations(xp, f, wz, 0.0, 0.0, 0.0, 0.0)[:6]
        rows = [assemble(r, single, batch) for r in ((m00, m01, m02), (m01, m11, m12), (m02, m12, m22))]
        return np.stack(rows, axis=-2)

    def bias(self, q: np.ndarray, xv: np.ndarray) -> np.ndarray:
        """h(q, xv), shape (..., 3) [N, N, N m]: the velocity-product terms."""
        xp, single, batch, f, wz = self._state(q, xv)
        return -assemble(self._equations(xp, f, wz, 0.0, 0.0, 0.0, 0.0)[6:], single, batch)

    def input_matrix(self, q: np.ndarray) -> np.ndarray:
        """J(q)^T K, shape (..., 3, 4) [1/m, 1/m, 1]: generalised force per unit wheel torque."""
        xp, single, batch, f, wz = self._state(q, None)  # at rest h = 0, so b = J^T K u
        units = np.eye(4)
        cols = [assemble(self._equations(xp, f, wz, *units[j])[6:], single, batch) for j in range(4)]
        return np.stack(cols, axis=-1)

    def kinetic_energy(self, q: np.ndarray, xv: np.ndarray) -> np.ndarray:
        """Kinetic energy of all seven bodies [J], shape (...) (a float array for one robot)."""
        p = self.p
        _, _, batch, f, wz = self._state(q, xv)
        vx, vy = np.asarray(xv, dtype=float)[..., 0], np.asarray(xv, dtype=float)[..., 1]
        energy = 0.5 * p.m * (vx * vx + vy * vy) + 0.5 * p.I * wz * wz
        wheels = kinematics.wheel_rates_from_frame(p, f[4], f[5], f[8], f[9])
        for k, vX, vY, (wr, wl) in ((self.c1, f[4], f[5], wheels[:2]), (self.c2, f[8], f[9], wheels[2:])):
            om = vY / k.s
            vgY = vY - k.e * om  # the c.g.'s velocity along Yi (along Xi it is vX)
            energy = energy + 0.5 * (k.m * (vX * vX + vgY * vgY) + k.I * om * om + k.Iw * (wr * wr + wl * wl))
        return np.broadcast_to(np.asarray(energy, dtype=float), batch).copy()

    def constraint_forces(self, q: np.ndarray, xv: np.ndarray, u: np.ndarray) -> ConstraintForces:
        """The platform's acceleration and every constraint force for torques u (direct model)."""
        xp, single, batch, f, wz, u = self._inputs(q, xv, u, "u")
        a = self.accelerations_from_frame(xp, f, wz, *u)
        ax, ay, az = a
        cp, sp = f[0], f[1]
        joint, traction, lateral = [], [], []
        for k, c, n, vX, vY, ur, ul in ((self.c1, f[2], f[3], f[4], f[5], u[0], u[1]),
                                        (self.c2, f[6], f[7], f[8], f[9], u[2], u[3])):
            _, _, zX, zY, aX0, aY0 = _exact_geometry(k, cp, sp, c, n, wz)
            aX = c * ax + n * ay + zX * az + aX0
            aY = -n * ax + c * ay + zY * az + aY0
            om = vY / k.s
            QX, QY, alpha = _exact_inertia(k, aX, aY, om, vX, vY)
            fX, fY = k.tX * (ur + ul) - QX, k.tY * (ur - ul) - QY  # on the platform, frame i
            joint += [c * fX - n * fY, n * fX + c * fY]
            spin = aX + om * vY
            for uj, sign in ((ur, 1.0), (ul, -1.0)):  # Eq 26: Iw w' + r f = k u
                w_dot = (spin + sign * k.d * alpha) / k.r
                traction.append((k.k * uj - k.Iw * w_dot) / k.r)
            lateral.append(k.m * (aY - k.e * alpha) + fY)  # Yi: m a_g = ground - pin
        parts = (a, joint, traction, lateral)
        return ConstraintForces(*(assemble(part, single, batch) for part in parts))



def _exact_inertia(k: _Caster, aX, aY, om, vX, vY) -> tuple:
    """Generalised inertia force of one caster assembly at its steering axis, caster frame.

    aX, aY: inertial acceleration of the steering axis along Xi, Yi [m/s^2]; om = phi_i'
    [rad/s]; vX, vY: the axis's velocity along Xi, Yi [m/s]. Returns (QX, QY, alpha): the
    force at the steering axis, along Xi and Yi, that accelerates the assembly and spins its
    wheels (wheels' drive = pin reaction on the platform + Q) [N], and phi_i'' [rad/s^2].
    """
    alpha = (aY - om * vX) / k.s  # phi_i'': Eq 4 differentiated in the rotating frame
    spin = aX + om * vY  # r (w_r' + w_l') / 2, from Eq 3
    QX = k.m * (aX + k.e * om * om) + k.wX * spin  # c.g. acceleration along Xi, wheel spin
    QY = k.msg_s * (aY - k.e * alpha) + k.J_s * alpha  # c.g. along Yi, turning, wheel spin
    return QX, QY, alpha


def _exact_geometry(k: _Caster, cp, sp, c, n, wz) -> tuple:
    """(g, h, zX, zY, aX0, aY0): the platform's X axis along Xi and Yi, the yaw column of
    P_i, and the steering axis's acceleration in frame i when xv' = 0 (centripetal)."""
    g, h = c * cp + n * sp, c * sp - n * cp
    w2 = wz * wz
    return g, h, -k.arm * h, k.arm * g, -k.arm * w2 * g, -k.arm * w2 * h


def _exact_add_caster(k: _Caster, c, n, vX, vY, cp, sp, w2, ur, ul, m00, m01, m02, m11, m12, m22, b0, b1, b2):
    """(m00, m01, m02, m11, m12, m22, b0, b1, b2) with one caster's part of M and b added."""
    zX, zY = k.arm * (n * cp - c * sp), k.arm * (c * cp + n * sp)  # as in _exact_geometry
    QX, QY, _ = _exact_inertia(k, -zY * w2, zX * w2, vY / k.s, vX, vY)  # pin's centripetal
    # Caster-frame force left for the platform at xv' = 0: the drive minus the velocity-product
    # part of the caster's inertia.
    FX = k.tX * (ur + ul) - QX
    FY = k.tY * (ur - ul) - QY
    # With P_i = [[c, n, zX], [-n, c, zY]]: b += P_i^T F_i, M += P_i^T diag(muX, muY) P_i (no
    # in-place +=: for a fleet, m00 starts as the parameter array p.m itself).
    mx, my = k.muX, k.muY
    mxc, mxn, myc, myn = mx * c, mx * n, my * c, my * n
    return (m00 + mxc * c + myn * n, m01 + (mxc - myc) * n, m02 + mxc * zX - myn * zY, m11 + mxn * n + myc * c,
            m12 + mxn * zX + myc * zY, m22 + mx * zX * zX + my * zY * zY,
            b0 + c * FX - n * FY, b1 + n * FX + c * FY, b2 + zX * FX + zY * FY)


def exact_equations(p: Any, c1: _Caster, c2: _Caster, f: tuple, wz, ur1, ul1, ur2, ul2) -> tuple:
    """M xv' = b with b = J^T K u - h, per component: (m00, m01, m02, m11, m12, m22, b0, b1, b2).
    ``p``: the platform's m, I (and L1, L2) by attribute."""
    cp, sp = f[0], f[1]
    w2 = wz * wz
    first = _exact_add_caster(c1, f[2], f[3], f[4], f[5], cp, sp, w2, ur1, ul1, p.m, 0.0, 0.0, p.m, 0.0, p.I,
                              0.0, 0.0, 0.0)
    m00, m01, m02, m11, m12, m22, b0, b1, b2 = first
    return _exact_add_caster(c2, f[6], f[7], f[8], f[9], cp, sp, w2, ur2, ul2, m00, m01, m02, m11, m12, m22,
                             b0, b1, b2)


def exact_accelerations(p: Any, c1: _Caster, c2: _Caster, f: tuple, wz, ur1, ul1, ur2, ul2) -> tuple:
    """The machine's platform acceleration (x'', y'', phi'') for wheel torques u, per component."""
    m00, m01, m02, m11, m12, m22, b0, b1, b2 = exact_equations(p, c1, c2, f, wz, ur1, ul1, ur2, ul2)
    return solve_symmetric3(m00, m01, m02, m11, m12, m22, b0, b1, b2)


def _exact_caster_torques(k: _Caster, c, n, vX, vY, cp, sp, wz, ax, ay, az, fX, fY) -> tuple:
    """One caster's (u_r, u_l) for the platform acceleration (ax, ay, az), world frame, given
    the pin reaction on the platform, fX and fY along the platform's X and Y axes [N]."""
    g, h, zX, zY, aX0, aY0 = _exact_geometry(k, cp, sp, c, n, wz)
    aX = c * ax + n * ay + zX * az + aX0  # steering axis's acceleration in frame i
    aY = -n * ax + c * ay + zY * az + aY0
    QX, QY, _ = _exact_inertia(k, aX, aY, vY / k.s, vX, vY)
    # Drive needed along Xi and Yi: the pin reaction on the caster plus its inertia.
    total = (g * fX - h * fY + QX) / k.tX  # u_r + u_l
    diff = (h * fX + g * fY + QY) / k.tY  # u_r - u_l
    return 0.5 * (total + diff), 0.5 * (total - diff)


def exact_torques(p: Any, c1: _Caster, c2: _Caster, f: tuple, wz, ax, ay, az) -> tuple:
    """The machine's wheel torques (u_r1, u_l1, u_r2, u_l2) for the platform acceleration
    (ax, ay, az), the fourth resolved by Eq 29 on the true pin reactions, per component."""
    cp, sp = f[0], f[1]
    # Pin reactions on the platform, platform-frame components: Newton-Euler of the platform
    # (Eq 20) with Eq 29, equal X components at the two steering axes.
    FX, FY, Tz = p.m * (cp * ax + sp * ay), p.m * (cp * ay - sp * ax), p.I * az
    L = p.L1 + p.L2
    fX = 0.5 * FX
    ur1, ul1 = _exact_caster_torques(c1, f[2], f[3], f[4], f[5], cp, sp, wz, ax, ay, az, fX, (p.L2 * FY + Tz) / L)
    ur2, ul2 = _exact_caster_torques(c2, f[6], f[7], f[8], f[9], cp, sp, wz, ax, ay, az, fX, (p.L1 * FY - Tz) / L)
    return ur1, ul1, ur2, ul2


MODELS: dict[str, type[Model]] = {"paper": PaperModel, "exact": ExactModel}


def make_model(name: str, params: RobotParams | Sequence[RobotParams] = RobotParams()) -> Model:
    """The dynamic model called ``name`` (a key of :data:`MODELS`) with these parameters."""
    if name not in MODELS:
        raise ValueError(f"unknown model {name!r}; known: {', '.join(MODELS)}")
    return MODELS[name](params)
