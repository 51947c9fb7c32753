"""The paper's matrices, literally: C, D, Dinv, E, E*, F, G1, G2, H1, H2 (Eqs 16-32).

Batched over the leading shape of the angles. These are the reference that
:class:`twin.model.paper.PaperModel`'s closed form is tested against, and a reader's way in:
:func:`reference_forward` is Eq 28 and :func:`reference_inverse` Eq 32, term by term.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from twin.model import kinematics
from twin.model.kinematics import A_inv, B_star

__all__ = ["G1", "G2", "H1", "H2", "C", "D", "Dinv", "E", "E_star", "F", "reference_forward", "reference_inverse"]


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
