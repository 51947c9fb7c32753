"""The machine as it may really be: a payload on the platform and friction in its axles.

:class:`MachineModel` is the exact model (docs/exact-model.md) written in the fourteen
parameters its equations of motion are linear in (:data:`PARAMETERS`, docs/learning.md
section 2), with what Table 1 leaves out:

- a payload (:class:`Machine`: mass, inertia about its own centre of gravity, and where
  that centre of gravity sits in the platform frame), which makes the platform's centre
  of gravity leave O, the point the steering axes are measured from (L1, L2);
- viscous and Coulomb friction at the eight axles: each wheel's spin axle and each
  steering axis. Coulomb friction is smoothed, ``c tanh(w / COULOMB_RATE)``, so the
  equations stay smooth for the integrator.

The parameters ("theta") are, in order: the platform's mass ``m``, its first moments
``mx`` and ``my`` about O along its own axes (mass times the offset of its centre of
gravity), its inertia ``I`` about O; per caster i, ``mu<i>`` (its effective mass along Xi,
m_i + 2 Iw_i / r_i^2), ``J<i>`` (its inertia about the axle's midpoint with the wheels'
spin, I_i + m_i sg_i^2 + 2 Iw_i d_i^2 / r_i^2) and ``ms<i>`` (its first moment about the
axle, m_i sg_i); the wheels' viscous and Coulomb coefficients ``bw``, ``cw`` and the
steering axes' ``bs``, ``cs``. With ``ms1 = ms2 = 0`` the casters are the paper's
(Eqs 10-19 drop exactly those terms, docs/exact-model.md section 7), so one kernel is the
paper's model, the exact model and the machine: :class:`MachineModel` with a bare
:class:`Machine` equals :class:`~twin.model.exact.ExactModel` (``casters="exact"``) or
:class:`~twin.model.paper.PaperModel` (``casters="paper"``) to round-off.

Geometry (L1, L2, s, d, r) and the drives' gain factors k come from Table 1's
:class:`~twin.model.params.RobotParams`; the simulator's compiled backend does not know this
model, so a plant or controller of this kind runs on the python backend.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from types import ModuleType, SimpleNamespace
from typing import Any, ClassVar

import numpy as np

from twin.model.dynamics import Model, solve_symmetric3
from twin.model.exact import _exact_geometry
from twin.model.kinematics import assemble
from twin.model.params import ParameterError, ParameterSet, RobotParams

__all__ = [
    "CASTER_MODELS",
    "COULOMB_RATE",
    "MACHINE_RANGES",
    "PARAMETERS",
    "PARAMETER_UNITS",
    "Machine",
    "MachineModel",
    "machine_equations",
    "machine_theta",
    "machine_torques",
]

COULOMB_RATE = 0.05
"""The rate [rad/s] over which Coulomb friction builds up: ``c tanh(w / COULOMB_RATE)``
(95 % of ``c`` at 0.09 rad/s, a wheel rolling at 4.5 mm/s)."""

CASTER_MODELS = ("exact", "paper")
"""How the casters' inertia is written: exactly, or as the paper's Eqs 10-19 (no ``ms`` terms)."""

PARAMETERS: tuple[str, ...] = ("m", "mx", "my", "I", "mu1", "J1", "ms1", "mu2", "J2", "ms2", "bw", "cw", "bs", "cs")
"""The parameters the equations of motion are linear in, in the order of every theta vector."""

PARAMETER_UNITS: dict[str, str] = {
    "m": "kg", "mx": "kg m", "my": "kg m", "I": "kg m^2",
    "mu1": "kg", "J1": "kg m^2", "ms1": "kg m", "mu2": "kg", "J2": "kg m^2", "ms2": "kg m",
    "bw": "N m s/rad", "cw": "N m", "bs": "N m s/rad", "cs": "N m",
}

_DESCRIPTIONS = {
    "payload_mass": "mass of a payload on the platform [kg]",
    "payload_inertia": "the payload's inertia about the vertical through its own centre of gravity [kg m^2]",
    "payload_x": "the payload's centre of gravity along the platform's X axis, from O [m]",
    "payload_y": "the payload's centre of gravity along the platform's Y axis, from O [m]",
    "wheel_viscous": "viscous friction at every wheel's axle, torque per wheel rate [N m s/rad]",
    "wheel_coulomb": "Coulomb friction at every wheel's axle [N m]",
    "steer_viscous": "viscous friction at both steering axes, torque per relative steering rate [N m s/rad]",
    "steer_coulomb": "Coulomb friction at both steering axes [N m]",
}

MACHINE_RANGES: dict[str, tuple[float, float]] = {
    "payload_mass": (0.0, 1000.0),
    "payload_inertia": (0.0, 1000.0),
    "payload_x": (-1.0, 1.0),
    "payload_y": (-1.0, 1.0),
    "wheel_viscous": (0.0, 1.0),
    "wheel_coulomb": (0.0, 1.0),
    "steer_viscous": (0.0, 10.0),
    "steer_coulomb": (0.0, 10.0),
}
"""The range of each :class:`Machine` field [its unit]: up to a payload of a tonne within a
metre of O, and friction up to ten times a drive's torque (a machine that barely moves)."""


@dataclass(frozen=True)
class Machine(ParameterSet):
    """What the machine has beyond Table 1: a payload and friction (all zero: none).

    Frames: the payload's offset is in the platform frame, from O (docs/model.md section 1).
    The payload is a rigid body fixed to the platform. Friction acts at each wheel's axle
    (between wheel and caster: ``bw w + cw tanh(w / COULOMB_RATE)`` against the wheel's rate
    w) and at each steering axis (between caster and platform, against the caster's rate
    relative to the platform). Every field is finite and within :data:`MACHINE_RANGES`; a
    payload's inertia or offset needs its mass.
    """

    payload_mass: float = 0.0
    payload_inertia: float = 0.0
    payload_x: float = 0.0
    payload_y: float = 0.0
    wheel_viscous: float = 0.0
    wheel_coulomb: float = 0.0
    steer_viscous: float = 0.0
    steer_coulomb: float = 0.0

    _TABLE: ClassVar[str] = "machine"
    _KIND: ClassVar[str] = "machine parameter"
    _DESCRIPTIONS: ClassVar[dict[str, str]] = _DESCRIPTIONS

    def __post_init__(self) -> None:
        for f in fields(self):
            self._check_number(f.name, *MACHINE_RANGES[f.name])
        if self.payload_mass == 0.0 and (self.payload_inertia or self.payload_x or self.payload_y):
            raise ParameterError("payload_mass", "a payload's inertia and offset need its mass (got 0 kg)")

    @property
    def bare(self) -> bool:
        """True when the machine adds nothing to Table 1 (no payload, no friction)."""
        return not any(self.to_dict().values())


def _stack(items: Sequence[Any], names: Sequence[str]) -> SimpleNamespace:
    return SimpleNamespace(**{name: np.array([getattr(x, name) for x in items]) for name in names})


def machine_theta(p: Any, machine: Any = Machine(), casters: str = "exact") -> tuple:
    """The fourteen parameters (:data:`PARAMETERS`) of Table 1's ``p`` carrying ``machine``,
    per component (floats, or arrays for stacked parameters); ``casters="paper"`` zeroes
    ``ms1`` and ``ms2``."""
    if casters not in CASTER_MODELS:
        raise ValueError(f"casters must be one of {', '.join(CASTER_MODELS)}, got {casters!r}")
    pm, px, py = machine.payload_mass, machine.payload_x, machine.payload_y
    out = [p.m + pm, pm * px, pm * py, p.I + machine.payload_inertia + pm * (px * px + py * py)]
    for m, I, Iw, r, d, sg in ((p.m1, p.I1, p.Iw1, p.r1, p.d1, p.sg1), (p.m2, p.I2, p.Iw2, p.r2, p.d2, p.sg2)):
        out += [m + 2 * Iw / r**2, I + m * sg * sg + 2 * Iw * d * d / r**2, m * sg * (casters == "exact")]
    return (*out, machine.wheel_viscous, machine.wheel_coulomb, machine.steer_viscous, machine.steer_coulomb)


@dataclass(frozen=True, slots=True)
class _Platform:
    """The platform's constants in a machine kernel (floats, or arrays of a common shape)."""

    m: Any  # mass, payload included [kg]
    mx: Any  # first moment about O along the platform's X axis [kg m]
    my: Any  # ... along its Y axis [kg m]
    I: Any  # inertia about O [kg m^2]
    L1: Any  # O to steering axis 1 [m]
    L2: Any  # O to steering axis 2 [m]
    bs: Any  # viscous friction at the steering axes [N m s/rad]
    cs: Any  # Coulomb friction at the steering axes [N m]


@dataclass(frozen=True, slots=True)
class _Caster:
    """One caster's constants in a machine kernel (floats, or arrays of a common shape)."""

    arm: Any  # position of the steering axis along the platform's X axis: L1 or -L2 [m]
    mu: Any  # effective mass along Xi [kg]
    J: Any  # inertia about the axle's midpoint, the wheels' spin included [kg m^2]
    ms: Any  # first moment about the axle, m sg [kg m]
    s: Any  # trail [m]
    d: Any  # half-track [m]
    r: Any  # wheel radius [m]
    k: Any  # driving gain factor [-]
    muY: Any  # J / s^2: effective mass along Yi at the steering axis [kg]
    tX: Any  # k / r [1/m]
    tY: Any  # k d / (r s) [1/m]
    bw: Any  # viscous friction at the wheels [N m s/rad]
    cw: Any  # Coulomb friction at the wheels [N m]


def _constants(p: Any, theta: Sequence[Any]) -> tuple[_Platform, _Caster, _Caster]:
    m, mx, my, I, mu1, J1, ms1, mu2, J2, ms2, bw, cw, bs, cs = theta
    platform = _Platform(m, mx, my, I, p.L1, p.L2, bs, cs)
    casters = tuple(
        _Caster(arm, mu, J, ms, s, d, r, k, J / s**2, k / r, k * d / (r * s), bw, cw)
        for arm, mu, J, ms, s, d, r, k in ((p.L1, mu1, J1, ms1, p.s1, p.d1, p.r1, p.k1),
                                           (-p.L2, mu2, J2, ms2, p.s2, p.d2, p.r2, p.k2)))
    return platform, casters[0], casters[1]


class MachineModel(Model):
    """The machine: the exact model with a payload and friction (see the module docstring).

    ``params``: Table 1's parameters (geometry, drives, the bodies without payload), one
    set or one per robot; ``machine``: a :class:`Machine` or one per robot; ``casters``:
    ``exact`` or ``paper`` (the paper's caster terms). ``theta``, if given, sets the fourteen
    parameters directly, shape (14,) or (N, 14) in :data:`PARAMETERS` order (an identified
    or adapted model): then only the geometry and the gain factors are read from ``params``.
    """

    name = "machine"

    def __init__(self, params: RobotParams | Sequence[RobotParams] = RobotParams(),
                 machine: Machine | Sequence[Machine] = Machine(), casters: str = "exact",
                 theta: np.ndarray | None = None) -> None:
        if casters not in CASTER_MODELS:
            raise ValueError(f"casters must be one of {', '.join(CASTER_MODELS)}, got {casters!r}")
        if isinstance(machine, Machine):
            self.machine: Machine | tuple[Machine, ...] = machine
        else:
            self.machine = tuple(machine)
            if not all(isinstance(x, Machine) for x in self.machine):
                raise TypeError("machine must be a Machine or a sequence of Machines")
        self.casters = casters
        if theta is not None:
            theta = np.array(theta, dtype=float)
            if theta.shape[-1:] != (len(PARAMETERS),) or theta.ndim > 2 or not np.all(np.isfinite(theta)):
                raise ValueError(f"theta must be finite with shape (14,) or (N, 14), got {theta.shape}")
            theta.setflags(write=False)
        self._given = theta
        super().__init__(params)

    def _prepare(self, p: Any) -> None:
        if self._given is not None:
            theta = self._given.tolist() if self._given.ndim == 1 else list(self._given.T)
        else:
            machine = self.machine if isinstance(self.machine, Machine) else _stack(self.machine, Machine.names())
            theta = list(machine_theta(p, machine, self.casters))
        self._theta = tuple(theta)
        scalar = _constants(p, theta)
        self._kernel = {math: scalar, np: tuple(_as_arrays(c) for c in scalar)}

    @property
    def theta(self) -> np.ndarray:
        """The fourteen parameters (:data:`PARAMETERS`), shape (14,), or (N, 14) for a fleet."""
        cols = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in self._theta))
        return np.stack(cols, axis=-1)

    def accelerations_from_frame(self, xp, f, wz, ur1, ul1, ur2, ul2):
        m00, m01, m02, m11, m12, m22, b0, b1, b2 = machine_equations(xp, *self._kernel[xp], f, wz, ur1, ul1, ur2,
                                                                     ul2)
        return solve_symmetric3(m00, m01, m02, m11, m12, m22, b0, b1, b2)

    def torques_from_frame(self, xp, f, wz, ax, ay, az):
        return machine_torques(xp, *self._kernel[xp], f, wz, ax, ay, az)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q), shape (..., 3, 3), world frame [kg, kg m, kg m^2]."""
        xp, single, batch, f, wz, _ = self._inputs(q, np.zeros(3), np.zeros(3), "xv_dd")
        m00, m01, m02, m11, m12, m22 = machine_equations(xp, *self._kernel[xp], f, wz, 0.0, 0.0, 0.0, 0.0)[:6]
        rows = [assemble(r, single, batch) for r in ((m00, m01, m02), (m01, m11, m12), (m02, m12, m22))]
        return np.stack(rows, axis=-2)

    def kinetic_energy(self, q: np.ndarray, xv: np.ndarray) -> np.ndarray:
        """xv^T M(q) xv / 2 [J], shape (...)."""
        xv = np.asarray(xv, dtype=float)
        return 0.5 * np.einsum("...i,...ij,...j->...", xv, self.mass_matrix(q), xv)

    def __repr__(self) -> str:
        return f"MachineModel({self.params!r}, {self.machine!r}, casters={self.casters!r})"


def _as_arrays(constants: Any) -> Any:
    """The same constants with each value as an array (for the NumPy path)."""
    return type(constants)(*(np.asarray(getattr(constants, f.name), dtype=float) for f in fields(constants)))


# -- the kernels: per-component arithmetic, world frame (as twin.model.exact's) ---------------------


def _wheel_friction(xp: ModuleType, k: _Caster, vX, vY) -> tuple:
    """(fr, fl): the friction torques at caster k's two wheel axles [N m], against their rates (Eq 3)."""
    a = k.d / k.s * vY
    wr, wl = (vX + a) / k.r, (vX - a) / k.r
    return (k.bw * wr + k.cw * xp.tanh(wr / COULOMB_RATE), k.bw * wl + k.cw * xp.tanh(wl / COULOMB_RATE))


def _steer_moment(xp: ModuleType, pl: _Platform, om, wz) -> Any:
    """The friction moment on a caster at its steering axis [N m] (the platform takes its opposite),
    against the caster's rate om - wz relative to the platform."""
    rho = om - wz
    return -(pl.bs * rho + pl.cs * xp.tanh(rho / COULOMB_RATE))


def _caster_inertia(k: _Caster, aX, aY, om, vX) -> tuple:
    """(QX, QY): caster k's inertia at its steering axis, caster frame [N], for the axis's
    inertial acceleration (aX, aY) along Xi, Yi, om = phi_i' and the axis's speed vX along Xi
    (docs/learning.md section 2: QX = mu (aX + s om^2) - ms om^2, QY = J alpha / s + ms om vX / s)."""
    alpha = (aY - om * vX) / k.s  # phi_i''
    return k.mu * (aX + k.s * om * om) - k.ms * om * om, k.J * alpha / k.s + k.ms * om * vX / k.s


def _add_caster(xp, pl, k, c, n, vX, vY, cp, sp, wz, ur, ul, m00, m01, m02, m11, m12, m22, b0, b1, b2):
    """(m00, ..., b2) with caster k's part of M and b added (no in-place +=: the sums may start
    as parameter arrays)."""
    zX, zY = k.arm * (n * cp - c * sp), k.arm * (c * cp + n * sp)
    w2 = wz * wz
    om = vY / k.s
    QX, QY = _caster_inertia(k, -zY * w2, zX * w2, om, vX)  # at xv' = 0: the pin's centripetal acceleration
    fr, fl = _wheel_friction(xp, k, vX, vY)
    moment = _steer_moment(xp, pl, om, wz)
    FX = k.tX * (ur + ul) - (fr + fl) / k.r - QX
    FY = k.tY * (ur - ul) - k.d * (fr - fl) / (k.r * k.s) + moment / k.s - QY
    mx, my = k.mu, k.muY
    mxc, mxn, myc, myn = mx * c, mx * n, my * c, my * n
    return (m00 + mxc * c + myn * n, m01 + (mxc - myc) * n, m02 + mxc * zX - myn * zY, m11 + mxn * n + myc * c,
            m12 + mxn * zX + myc * zY, m22 + mx * zX * zX + my * zY * zY,
            b0 + c * FX - n * FY, b1 + n * FX + c * FY, b2 + zX * FX + zY * FY - moment)


def machine_equations(xp: ModuleType, pl: _Platform, c1: _Caster, c2: _Caster, f: tuple, wz, ur1, ul1, ur2,
                      ul2) -> tuple:
    """M xv' = b, world frame, per component: (m00, m01, m02, m11, m12, m22, b0, b1, b2), with
    b = J^T K u minus the velocity-product and friction terms."""
    cp, sp = f[0], f[1]
    w2 = wz * wz
    # The platform about O: [[m, 0, -my], [0, m, mx], [-my, mx, I]] in its own frame, and the
    # centripetal force of its offset centre of gravity, -w2 (mx, my), turned into the world frame.
    m02, m12 = -(cp * pl.my + sp * pl.mx), cp * pl.mx - sp * pl.my
    b0, b1 = w2 * m12, -w2 * m02
    sums = _add_caster(xp, pl, c1, f[2], f[3], f[4], f[5], cp, sp, wz, ur1, ul1, pl.m, 0.0, m02, pl.m, m12, pl.I,
                       b0, b1, 0.0)
    return _add_caster(xp, pl, c2, f[6], f[7], f[8], f[9], cp, sp, wz, ur2, ul2, *sums)


def _caster_torques(xp, pl, k, c, n, vX, vY, cp, sp, wz, ax, ay, az, fX, fY) -> tuple:
    """Caster k's (u_r, u_l) for the platform acceleration (ax, ay, az), given the pin's force
    on the platform fX, fY along the platform's X and Y axes [N]."""
    g, h, zX, zY, aX0, aY0 = _exact_geometry(k, cp, sp, c, n, wz)
    aX = c * ax + n * ay + zX * az + aX0
    aY = -n * ax + c * ay + zY * az + aY0
    om = vY / k.s
    QX, QY = _caster_inertia(k, aX, aY, om, vX)
    moment = _steer_moment(xp, pl, om, wz)
    total = (g * fX - h * fY + QX) / k.tX  # (u_r + u_l) the axles must pass on, friction aside
    diff = (h * fX + g * fY + QY - moment / k.s) / k.tY
    fr, fl = _wheel_friction(xp, k, vX, vY)
    return 0.5 * (total + diff) + fr / k.k, 0.5 * (total - diff) + fl / k.k


def machine_torques(xp: ModuleType, pl: _Platform, c1: _Caster, c2: _Caster, f: tuple, wz, ax, ay, az) -> tuple:
    """The wheel torques (u_r1, u_l1, u_r2, u_l2) for the platform acceleration (ax, ay, az),
    the fourth resolved by Eq 29 on the pin forces, per component."""
    cp, sp = f[0], f[1]
    aX, aY = cp * ax + sp * ay, cp * ay - sp * ax
    w2 = wz * wz
    # The pins' force and moment on the platform, its own frame (Newton-Euler about O), the
    # steering friction's moments on the platform made up by the pins too; Eq 29 shares them.
    FX = pl.m * aX - pl.my * az - pl.mx * w2
    FY = pl.m * aY + pl.mx * az - pl.my * w2
    Tz = pl.I * az + pl.mx * aY - pl.my * aX
    Tz = Tz + _steer_moment(xp, pl, f[5] / c1.s, wz) + _steer_moment(xp, pl, f[9] / c2.s, wz)
    L = pl.L1 + pl.L2
    fX = 0.5 * FX
    ur1, ul1 = _caster_torques(xp, pl, c1, f[2], f[3], f[4], f[5], cp, sp, wz, ax, ay, az, fX, (pl.L2 * FY + Tz) / L)
    ur2, ul2 = _caster_torques(xp, pl, c2, f[6], f[7], f[8], f[9], cp, sp, wz, ax, ay, az, fX, (pl.L1 * FY - Tz) / L)
    return ur1, ul1, ur2, ul2
