"""The paper's dynamic model: direct Eq 28 and inverse Eq 32 (with E* of Eq 30), in closed form.

:class:`PaperModel` computes Eqs 28 and 32 caster by caster: each caster acts at its
steering axis as an effective mass ``mu_X`` along Xi and ``mu_Y`` along Yi, which is
algebraically the same as the matrix products of the paper; the literal matrices are in
:mod:`twin.model.reference`, the reference this closed form is tested against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from twin.model.dynamics import Model, _operands, solve_symmetric3

__all__ = ["PaperModel", "paper_accelerations", "paper_constants", "paper_torques"]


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
# twin.sim.compiled, compiled scalars) and on constants read by attribute, so one source serves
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
