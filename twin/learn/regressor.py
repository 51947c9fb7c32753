"""The equations of motion written linear in the parameters: Y(q, xv, xv') theta = J^T K u.

The machine's equations (:class:`twin.model.machine.MachineModel`) are linear in the fourteen
parameters of :data:`PARAMETERS`: the platform's mass, first moments and inertia about O,
each caster's effective mass, inertia and first moment, and the friction coefficients. So
for any state (q, xv) and acceleration xv',

    M(q) xv' + h(q, xv) = Y(q, xv, xv') theta = J(q)^T K u,

with Y of shape (3, 14). docs/learning.md section 2 derives each column; :func:`columns` is
that derivation, in the platform frame, as plain arithmetic on per-component values (Python
floats for one sample, NumPy arrays for many). :func:`regressor` turns it into the world
frame, :func:`drive_force` gives the right-hand side.

:func:`period_equations` integrates the same equations over each sampling period in the
momentum form that identification and estimation use (docs/learning.md section 3): from the
states at the period's two ends and the torque held over it, with no acceleration needed.

Frames: the platform frame puts the platform at phi = 0 (its X, Y axes, the steering angles
relative to it, psi_i = phi_i - phi); :func:`regressor` and :func:`drive_force` take and give
world-frame values. Rows: force along X, along Y [N] and moment about the vertical [N m].
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from types import ModuleType
from typing import Any

import numpy as np

from twin.model.machine import CASTER_MODELS, COULOMB_RATE, PARAMETER_UNITS, PARAMETERS, machine_theta
from twin.model.params import RobotParams

__all__ = [
    "PARAMETERS",
    "PARAMETER_UNITS",
    "PeriodEquations",
    "columns",
    "drive_force",
    "free_parameters",
    "momentum_terms",
    "nominal_theta",
    "period_equations",
    "period_row",
    "platform_frame",
    "predicted_acceleration",
    "regressor",
]

_P = len(PARAMETERS)


def free_parameters(casters: str = "exact") -> tuple[int, ...]:
    """The indices (into :data:`PARAMETERS`) a model of the casters ``exact`` or ``paper`` has:
    all fourteen, or all but ``ms1`` and ``ms2`` (which the paper's Eqs 10-19 leave out)."""
    if casters not in CASTER_MODELS:
        raise ValueError(f"casters must be one of {', '.join(CASTER_MODELS)}, got {casters!r}")
    dropped = () if casters == "exact" else ("ms1", "ms2")
    return tuple(i for i, name in enumerate(PARAMETERS) if name not in dropped)


def nominal_theta(params: RobotParams, casters: str = "exact") -> np.ndarray:
    """Table 1's ``params`` as the fourteen parameters, shape (14,): no payload, no friction."""
    return np.array(machine_theta(params, casters=casters), dtype=float)


def _casters(p: Any) -> tuple[tuple, tuple]:
    """(arm, s, d, r, k) of each caster."""
    return (p.L1, p.s1, p.d1, p.r1, p.k1), (-p.L2, p.s2, p.d2, p.r2, p.k2)


def _axis(arm, c, n, vx, vy, wz) -> tuple:
    """Steering axis i's velocity in caster frame i from the platform-frame velocity: P_i v."""
    return c * vx + n * vy + arm * n * wz, -n * vx + c * vy + arm * c * wz


def _back(arm, c, n, X, Y) -> tuple:
    """P_i^T [X, Y]: a caster-frame force at steering axis i as a platform-frame generalised force."""
    return c * X - n * Y, n * X + c * Y, arm * (n * X + c * Y)


def columns(xp: ModuleType, p: Any, psi1, psi2, vx, vy, wz, ax, ay, az) -> list[tuple]:
    """Y's fourteen columns in the platform frame, each (F_X, F_Y, T): the generalised force per
    unit of each parameter, for relative steering angles psi_i [rad], the platform-frame velocity
    (vx, vy, wz) and the platform-frame inertial acceleration (ax, ay, az) (world acceleration
    turned into the platform frame). ``p``: Table 1's geometry and gain factors by attribute."""
    w2 = wz * wz
    zero = 0.0 * wz
    out = [(ax, ay, zero), (-w2, az, ay), (-az, -w2, -ax), (zero, zero, az)]  # m, mx, my, I: Newton-Euler about O
    bw, cw, bs, cs = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    for psi, (arm, s, d, r, _) in zip((psi1, psi2), _casters(p)):
        c, n = xp.cos(psi), xp.sin(psi)
        vX, vY = _axis(arm, c, n, vx, vy, wz)
        aX = c * ax + n * ay + arm * n * az - arm * c * w2  # the axis's inertial acceleration in frame i
        aY = -n * ax + c * ay + arm * c * az + arm * n * w2
        om = vY / s  # phi_i' (Eq 4)
        alpha = (aY - om * vX) / s  # phi_i''
        out.append(_back(arm, c, n, aX + s * om * om, 0.0))  # mu_i
        out.append(_back(arm, c, n, 0.0, alpha / s))  # J_i
        out.append(_back(arm, c, n, -om * om, om * vX / s))  # ms_i
        a = d / s * vY
        wr, wl = (vX + a) / r, (vX - a) / r  # wheel rates (Eq 3)
        tr, tl = xp.tanh(wr / COULOMB_RATE), xp.tanh(wl / COULOMB_RATE)
        rho = om - wz  # the caster's rate relative to the platform
        for acc, col in ((bw, _back(arm, c, n, (wr + wl) / r, d * (wr - wl) / (r * s))),
                         (cw, _back(arm, c, n, (tr + tl) / r, d * (tr - tl) / (r * s))),
                         (bs, _back(arm, c, n, 0.0, rho / s)),
                         (cs, _back(arm, c, n, 0.0, xp.tanh(rho / COULOMB_RATE) / s))):
            for j in range(3):
                acc[j] = acc[j] + col[j]
        bs[2] = bs[2] - rho
        cs[2] = cs[2] - xp.tanh(rho / COULOMB_RATE)
    return [*out, tuple(bw), tuple(cw), tuple(bs), tuple(cs)]


def _drive(xp: ModuleType, p: Any, psi1, psi2, ur1, ul1, ur2, ul2) -> tuple:
    """J^T K u in the platform frame, (F_X, F_Y, T) (Eqs 9 and 26)."""
    total = [0.0, 0.0, 0.0]
    for psi, (arm, s, d, r, k), ur, ul in zip((psi1, psi2), _casters(p), (ur1, ur2), (ul1, ul2)):
        col = _back(arm, xp.cos(psi), xp.sin(psi), k * (ur + ul) / r, k * d * (ur - ul) / (r * s))
        total = [a + b for a, b in zip(total, col)]
    return tuple(total)


def _stack_columns(cols: Sequence[tuple], shape: tuple[int, ...]) -> np.ndarray:
    """Columns of (F_X, F_Y, T) as an array (..., 3, len(cols))."""
    return np.stack([np.stack([np.broadcast_to(np.asarray(x, dtype=float), shape) for x in col], -1)
                     for col in cols], -1)


def _inputs(*arrays: tuple[np.ndarray, int]) -> tuple[list[np.ndarray], tuple[int, ...]]:
    out = [np.asarray(a, dtype=float) for a, _ in arrays]
    for a, (_, width) in zip(out, arrays):
        if a.shape[-1:] != (width,):
            raise ValueError(f"expected an array of shape (..., {width}), got {a.shape}")
    batch = np.broadcast_shapes(*(a.shape[:-1] for a in out))
    return [np.broadcast_to(a, (*batch, a.shape[-1])) for a in out], batch


def platform_frame(q: np.ndarray, xv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(psi, v): steering angles relative to the platform (..., 2) [rad] and the platform-frame
    velocity (..., 3) of world-frame states q (..., 5), xv (..., 3)."""
    (q, xv), _ = _inputs((q, 5), (xv, 3))
    phi = q[..., 2]
    c, s = np.cos(phi), np.sin(phi)
    v = np.stack([c * xv[..., 0] + s * xv[..., 1], c * xv[..., 1] - s * xv[..., 0], xv[..., 2]], axis=-1)
    return q[..., 3:5] - q[..., 2:3], v


def _to_world(phi: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Platform-frame rows (..., 3, ...) turned into the world frame by the posture phi (...)."""
    c, s = np.cos(phi)[..., None], np.sin(phi)[..., None]
    fx, fy, t = rows[..., 0, :], rows[..., 1, :], rows[..., 2, :]
    return np.stack([c * fx - s * fy, s * fx + c * fy, t], axis=-2)


def regressor(params: RobotParams, q: np.ndarray, xv: np.ndarray, xv_dd: np.ndarray) -> np.ndarray:
    """Y(q, xv, xv'), shape (..., 3, 14), world frame, such that Y theta = M xv' + h = J^T K u.

    ``params``: Table 1's geometry (L1, L2, s, d, r) and gain factors k (its masses are not
    used); q (..., 5), xv (..., 3), xv_dd (..., 3). Rows: force along Xw, Yw [N] and moment
    about the vertical [N m]; column j is the generalised force per unit of ``PARAMETERS[j]``.
    """
    (q, xv, a), batch = _inputs((q, 5), (xv, 3), (xv_dd, 3))
    psi, v = platform_frame(q, xv)
    _, ap = platform_frame(q, a)  # the acceleration's components along the platform's axes
    cols = columns(np, params, psi[..., 0], psi[..., 1], *np.moveaxis(v, -1, 0), *np.moveaxis(ap, -1, 0))
    return _to_world(q[..., 2], _stack_columns(cols, batch))


def drive_force(params: RobotParams, q: np.ndarray, u: np.ndarray) -> np.ndarray:
    """J(q)^T K u, shape (..., 3), world frame [N, N, N m]: the generalised force of the wheel
    torques u (..., 4) [N m] (Eqs 9 and 26)."""
    (q, u), batch = _inputs((q, 5), (u, 4))
    psi = q[..., 3:5] - q[..., 2:3]
    rows = _stack_columns([_drive(np, params, psi[..., 0], psi[..., 1], *np.moveaxis(u, -1, 0))], batch)
    return _to_world(q[..., 2], rows)[..., 0]


def momentum_terms(xp: ModuleType, p: Any, psi1, psi2, vx, vy, wz) -> tuple[list[tuple], list[tuple]]:
    """(G, N), fourteen columns each, platform frame, per component: G theta = M v is the
    generalised momentum and N theta = M (Omega v) - (dM/dt) v + h(v) the velocity terms of
    M (v' + Omega v) + h = J^T K u, where Omega v = (-wz vy, wz vx, 0) is the frame's turning
    (docs/learning.md section 3)."""
    zero = 0.0 * wz
    G = columns(xp, p, psi1, psi2, zero, zero, zero, vx, vy, wz)
    turning = columns(xp, p, psi1, psi2, zero, zero, zero, -wz * vy, wz * vx, zero)
    h = columns(xp, p, psi1, psi2, vx, vy, wz, zero, zero, zero)
    N = [tuple(a + b for a, b in zip(t, hh)) for t, hh in zip(turning, h)]
    # dM/dt v: the casters' part of M turns with psi_i, d P_i / dt = psi_i' [[0, 1], [-1, 0]] P_i, so
    # d/dt (P^T diag(mu, J / s^2) P) v = psi_i' P^T [vY, vX] (mu - J / s^2) (the platform's part is constant).
    for i, (psi, (arm, s, _, _, _)) in enumerate(zip((psi1, psi2), _casters(p))):
        c, n = xp.cos(psi), xp.sin(psi)
        vX, vY = _axis(arm, c, n, vx, vy, wz)
        rate = vY / s - wz  # psi_i' (Eq 4)
        col = _back(arm, c, n, rate * vY, rate * vX)
        j = 4 + 3 * i
        N[j] = tuple(a - b for a, b in zip(N[j], col))
        N[j + 1] = tuple(a + b / (s * s) for a, b in zip(N[j + 1], col))
    return G, N


class PeriodEquations:
    """The equations of motion integrated over sampling periods: ``Phi theta = y``.

    ``Phi`` (K, 3, 14) and ``y`` (K, 3), one triple of rows per period [N s, N s, N m s]:
    platform frame, the generalised momentum's change plus the integral of the velocity
    terms, against the impulse of the drives (docs/learning.md section 3). ``t`` (K,) is each
    period's middle [s].
    """

    def __init__(self, Phi: np.ndarray, y: np.ndarray, t: np.ndarray) -> None:
        self.Phi, self.y, self.t = Phi, y, t

    def __len__(self) -> int:
        return len(self.y)

    def select(self, keep: Any) -> PeriodEquations:
        """The periods where ``keep`` (a bool array or indices) holds."""
        return PeriodEquations(self.Phi[keep], self.y[keep], self.t[keep])


def period_equations(params: RobotParams, psi: np.ndarray, v: np.ndarray, u: np.ndarray, period: float,
                     t0: float = 0.0) -> PeriodEquations:
    """The equations of K periods from the states at their K + 1 ends and their torques.

    ``psi`` (K+1, 2): steering angles relative to the platform at the instants [rad]; ``v``
    (K+1, 3): platform-frame velocities there; ``u`` (K, 4): the torque held over each period
    [N m]; ``period`` T [s]; ``t0`` the first instant's time [s]. Per period, the trapezoid rule
    for the velocity terms and the middle of the period for the drive:
    ``(G1 - G0 + T (N0 + N1) / 2) theta = T J^T K u``.
    """
    psi, v, u = (np.asarray(x, dtype=float) for x in (psi, v, u))
    if psi.ndim != 2 or psi.shape[1] != 2 or v.shape != (len(psi), 3) or u.shape != (len(psi) - 1, 4):
        raise ValueError(f"need psi (K+1, 2), v (K+1, 3) and u (K, 4); got {psi.shape}, {v.shape}, {u.shape}")
    G, N = momentum_terms(np, params, psi[:, 0], psi[:, 1], v[:, 0], v[:, 1], v[:, 2])
    G, N = _stack_columns(G, (len(psi),)), _stack_columns(N, (len(psi),))
    Phi = G[1:] - G[:-1] + 0.5 * period * (N[1:] + N[:-1])
    mid = 0.5 * (psi[1:] + psi[:-1])
    y = period * _stack_columns([_drive(np, params, mid[:, 0], mid[:, 1], *u.T)], (len(u),))[..., 0]
    t = t0 + period * (np.arange(len(u)) + 0.5)
    return PeriodEquations(Phi, y, t)


def period_row(p: Any, before: Sequence[float], after: Sequence[float], u: Sequence[float],
               period: float, cache: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One period's (Phi (3, 14), y (3,)) from (psi1, psi2, vx, vy, wz) at its two ends and its
    torques u (4), on Python floats (what the online estimator calls every period). ``cache``:
    a dict that keeps the last end's momentum terms, which the next period starts from."""
    key0, key1 = tuple(before), tuple(after)
    cached = None if cache is None else cache.get(key0)
    G0, N0 = cached if cached is not None else momentum_terms(math, p, *before)
    G1, N1 = momentum_terms(math, p, *after)
    if cache is not None:
        cache.clear()
        cache[key1] = (G1, N1)
    h = 0.5 * period
    Phi = np.array([[g1[j] - g0[j] + h * (n0[j] + n1[j]) for g0, g1, n0, n1 in zip(G0, G1, N0, N1)]
                    for j in range(3)])
    drive = _drive(math, p, 0.5 * (before[0] + after[0]), 0.5 * (before[1] + after[1]), *u)
    return Phi, period * np.array(drive)


def predicted_acceleration(theta: np.ndarray, p: Any, psi: Sequence[float], v: Sequence[float],
                           u: Sequence[float]) -> np.ndarray:
    """The platform-frame inertial acceleration (3,) [m/s^2, m/s^2, rad/s^2] a model of
    parameters theta (14,) predicts at relative steering angles psi (2) and platform-frame
    velocity v (3) for torques u (4): M^-1 (J^T K u - h), on Python floats."""
    zero = 0.0
    M = np.array([[sum(t * col[j] for t, col in zip(theta, columns(math, p, *psi, zero, zero, zero, *e)))
                   for e in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))] for j in range(3)])
    h = np.array([sum(t * col[j] for t, col in zip(theta, columns(math, p, *psi, *v, zero, zero, zero)))
                  for j in range(3)])
    return np.linalg.solve(M, np.array(_drive(math, p, *psi, *u)) - h)
