"""Resolved acceleration control (Eqs 33-35).

The controller owns a dynamic model with its own parameters, so it can be mismatched with
the plant it drives. At each sampling instant it reads the state and the desired values and
returns the wheel torques to hold until the next instant (a zero-order hold, applied by
:mod:`twin.sim`):

    e  = x_d - x                                  (33)
    a* = x_d'' + Kv e' + Kp e                     (34)
    u  = K^-1 (H1 xv + H2 a*) = model.inverse(q, xv, a*)   (35)

With a plant equal to the controller's model and in continuous time, the error obeys
e'' + Kv e' + Kp e = 0 (Eq 36): per axis a second-order system with natural frequency
sqrt(Kp) and damping ratio Kv / (2 sqrt(Kp)).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any

import numpy as np

from twin.model.dynamics import Model
from twin.model.kinematics import assemble, backend, caster_frame_velocities, components
from twin.model.paper import PaperModel

__all__ = ["GAIN_LIMITS", "KP_MAX", "KV_MAX", "POORLY_DAMPED", "GainError", "Gains", "ResolvedAccelerationController",
           "reference_acceleration"]


class GainError(ValueError):
    """Gains that are not finite and positive, or of the wrong shape."""


KP_MAX = 1e4
"""Largest Kp a controller takes [1/s^2] (a natural frequency of 100 rad/s)."""
KV_MAX = 1e3
"""Largest Kv a controller takes [1/s]."""
GAIN_LIMITS = {"kp": KP_MAX, "kv": KV_MAX}
POORLY_DAMPED = 0.3
"""A sampled closed loop whose damping ratio is below this is accepted with a warning."""


def _gain_vector(name: str, value: Any) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise GainError(f"{name}: must be numbers, got {value!r}") from None
    if arr.ndim == 0:
        arr = np.full(3, float(arr))
    if arr.shape[-1:] != (3,):
        raise GainError(f"{name}: must have 3 entries (x, y, phi) per robot, got shape {arr.shape}")
    low, high = (arr.min(), arr.max()) if arr.size else (1.0, 1.0)
    if not (low > 0 and high <= GAIN_LIMITS[name]):  # NaN fails both: one pass in the usual case
        if not np.all(np.isfinite(arr)):
            raise GainError(f"{name}: must be finite, got {arr.tolist()}")
        if low <= 0:
            raise GainError(f"{name}: must be positive, got {arr.tolist()}")
        raise GainError(f"{name}: must be at most {GAIN_LIMITS[name]:g}, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class Gains:
    """Diagonal gains Kp [1/s^2] and Kv [1/s] per axis (x, y, phi), shape (3,) or (N, 3)."""

    kp: np.ndarray
    kv: np.ndarray

    def __init__(self, kp: Any = (1.0, 1.0, 1.0), kv: Any = (2.0, 2.0, 2.0)) -> None:
        object.__setattr__(self, "kp", _gain_vector("kp", kp))
        object.__setattr__(self, "kv", _gain_vector("kv", kv))

    @property
    def natural_frequency(self) -> np.ndarray:
        """sqrt(Kp) per axis [rad/s] of the ideal closed loop (Eq 36)."""
        return np.sqrt(self.kp)

    @property
    def damping_ratio(self) -> np.ndarray:
        """Kv / (2 sqrt(Kp)) per axis [-] of the ideal closed loop (Eq 36)."""
        return self.kv / (2.0 * np.sqrt(self.kp))

    def sampled_damping(self, period: float) -> np.ndarray:
        """The damping ratio per axis [-] of the closed loop sampled at ``period`` T [s] (see
        :meth:`sampled`): the smaller of its two poles', negative when the loop is unstable;
        shape of ``kp``."""
        return _sampled_damping(self.kp, self.kv, float(period)).reshape(self.kp.shape)

    def to_dict(self) -> dict[str, list]:
        return {"kp": self.kp.tolist(), "kv": self.kv.tolist()}

    def sampled(self, period: float) -> list[str]:
        """Check the gains against the sampling period T: ``GainError`` if the sampled closed
        loop is unstable on some axis, else the warnings for poorly damped axes (maybe none).

        With the controller's model equal to the plant, the resolved acceleration a*_k of Eq 34
        is held over [t_k, t_k + T) (zero-order hold), so per axis the error e = x_d - x obeys
        e'' = -Kv e'_k - Kp e_k over the period (the desired acceleration held too). Over one
        period [e, e'] is multiplied by

            A = [[1 - Kp T^2/2,  T - Kv T^2/2],
                 [-Kp T,         1 - Kv T    ]],

        whose eigenvalues lie inside the unit circle (Jury's test on det A = 1 - Kv T + Kp T^2/2
        and tr A = 2 - Kv T - Kp T^2/2) exactly when ``Kp T / 2 < Kv < 2 / T``. The damping
        ratio of the sampled loop is that of s = ln(z) / T for its eigenvalues z
        (docs/protocol.md, "Gains").
        """
        verdict = _sampled_verdict(tuple(np.ravel(self.kp).tolist()), tuple(np.ravel(self.kv).tolist()), float(period))
        if isinstance(verdict, str):
            raise GainError(verdict)
        return list(verdict)


@functools.lru_cache(maxsize=256)
def _sampled_verdict(kp_flat: tuple[float, ...], kv_flat: tuple[float, ...], T: float) -> tuple[str, ...] | str:
    """:meth:`Gains.sampled` for gains given flat (x, y, phi per robot): the warnings, or why the
    loop is unstable; cached, since a server checks the same gains over and over."""
    kp_all, kv_all = np.reshape(kp_flat, (-1, 3)), np.reshape(kv_flat, (-1, 3))
    warnings = []
    for axis, kp, kv in zip(("x", "y", "phi"), kp_all.T, kv_all.T):
        low, high = kp * T / 2, 2 / T
        if np.any(kv <= low) or np.any(kv >= high):
            i = int(np.argmax((kv <= low) | (kv >= high)))
            return (f"gains on {axis}: Kp {kp[i]:g}, Kv {kv[i]:g} make the sampled loop unstable at T = {T:g} "
                             f"s: it needs Kp T/2 < Kv < 2/T, here {low[i]:g} < Kv < {high:g}")
        zeta = float(np.min(_sampled_damping(kp, kv, T)))
        if zeta < POORLY_DAMPED:
            warnings.append(f"gains on {axis}: the sampled loop is poorly damped at T = {T:g} s "
                            f"(damping ratio {zeta:.2f} < {POORLY_DAMPED:g})")
    return tuple(warnings)


def _sampled_damping(kp: np.ndarray, kv: np.ndarray, T: float) -> np.ndarray:
    """The smallest damping ratio of the sampled error loop's two poles, per gain pair."""
    a = np.stack([np.stack([1 - kp * T * T / 2, T - kv * T * T / 2], -1), np.stack([-kp * T, 1 - kv * T], -1)], -2)
    z = np.linalg.eigvals(a.reshape(-1, 2, 2)).astype(complex)
    s = np.log(z) / T
    return np.min(-s.real / np.maximum(np.abs(s), 1e-300), axis=-1)


@dataclass(frozen=True)
class ResolvedAccelerationController:
    """Resolved acceleration control (Eqs 33-35) on its own dynamic model.

    ``model`` is any :class:`~twin.model.dynamics.Model` (the paper's by default); ``gains`` a
    :class:`Gains`. Shapes as in :mod:`twin.model.dynamics`: one robot or a batch. Immutable:
    another model or other gains make another controller (``dataclasses.replace``).
    """

    model: Model = field(default_factory=PaperModel)
    gains: Gains = field(default_factory=Gains)

    def command(self, q: np.ndarray, xv: np.ndarray, xd: np.ndarray, xvd: np.ndarray, xad: np.ndarray) -> np.ndarray:
        """Wheel torques u (..., 4) [N m] for pose q (..., 5), velocity xv (..., 3) and the
        desired pose, velocity and acceleration xd, xvd, xad (..., 3)."""
        arrays = [np.asarray(a, dtype=float) for a in (q, xv, xd, xvd, xad)]
        xp, single = backend(*arrays)
        batch = np.broadcast_shapes(*(a.shape[:-1] for a in arrays))
        state = components(arrays[0], single) + components(arrays[1], single)
        desired = [components(a, single) for a in arrays[2:]]
        u, _ = self.compute(xp, state, *desired, *self.gain_components())
        return assemble(u, single, batch)

    def gain_components(self) -> tuple[list, list]:
        """Kp and Kv per axis: floats when every robot shares them, else arrays over robots."""

        def split(gain: np.ndarray) -> list:
            rows = gain.reshape(-1, 3)
            return rows[0].tolist() if len(rows) == 1 else list(rows.T)

        return split(self.gains.kp), split(self.gains.kv)

    def compute(
        self, xp: ModuleType, state: Sequence[Any], xd: Sequence[Any], xvd: Sequence[Any], xad: Sequence[Any],
        kp: Sequence[Any], kv: Sequence[Any], frame: tuple | None = None,
    ) -> tuple[tuple, tuple]:
        """The control law on per-component values; returns (u (4 components), e (3 components)).

        ``frame``: :func:`~twin.model.kinematics.caster_frame_velocities` at this state for steering
        axes at the model's L1, L2, if the caller has it already (a plant of the same geometry).
        """
        e, a = reference_acceleration(state, xd, xvd, xad, kp, kv)
        if frame is None:
            frame = caster_frame_velocities(xp, self.model.p, *state[2:8])
        return self.model.torques_from_frame(xp, frame, state[7], *a), e  # Eq 35


def reference_acceleration(state: Sequence[Any], xd: Sequence[Any], xvd: Sequence[Any], xad: Sequence[Any],
                           kp: Sequence[Any], kv: Sequence[Any]) -> tuple[tuple, tuple]:
    """(e, a*): the tracking error (Eq 33) and the acceleration to resolve (Eq 34), per
    component, from the state (x, y, phi, phi1, phi2, x', y', phi', ...)."""
    e = (xd[0] - state[0], xd[1] - state[1], xd[2] - state[2])  # Eq 33
    a = (
        xad[0] + kv[0] * (xvd[0] - state[5]) + kp[0] * e[0],  # Eq 34
        xad[1] + kv[1] * (xvd[1] - state[6]) + kp[1] * e[1],
        xad[2] + kv[2] * (xvd[2] - state[7]) + kp[2] * e[2],
    )
    return e, a
