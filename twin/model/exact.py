"""The machine from first principles: :class:`ExactModel` (derived in docs/exact-model.md).

Kane's method on the platform, the two caster assemblies and the four wheels, with every
inertial acceleration exact: the paper's mass matrix, plus the velocity-product terms of the
casters' centres of gravity that the paper's Eqs 10-14 drop. It also gives the constraint
forces (:class:`ConstraintForces`), M(q), h(q, xv), J(q)^T K and the kinetic energy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import ModuleType
from typing import Any, NamedTuple

import numpy as np

from twin.model import kinematics
from twin.model.dynamics import Model, _operands, solve_symmetric3
from twin.model.kinematics import assemble

__all__ = ["ConstraintForces", "ExactModel", "exact_accelerations", "exact_constants", "exact_torques"]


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
