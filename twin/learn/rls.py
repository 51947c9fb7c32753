"""Online estimation: recursive least squares with forgetting on the period equations.

:class:`RecursiveEstimator` takes one sampling period at a time (the state at its two ends in
the platform frame and the torque held over it) and updates its estimate of the machine's
parameters (:data:`twin.learn.regressor.PARAMETERS`) from that period's three equations
(:func:`twin.learn.regressor.period_row`, the momentum form: no acceleration needed),
exactly as :func:`twin.learn.batch.identify` uses them for a whole run (docs/learning.md
section 6):

    K = P Phi^T (lambda R + Phi P Phi^T)^-1,   theta += K (y - Phi theta),
    P = (P - K Phi P) / lambda,

rows weighted as in batch identification (the moment row divided by the half wheelbase). P
is the estimate's covariance, from a prior spread of each parameter of its nominal size (a
tenth of m for mx, my); R the equations' noise, the running mean square of the recent
innovations (at least :data:`NOISE_FLOOR`), so the standard errors sqrt(diag P) stay at the
prior's for a parameter the motion does not excite.
``lambda`` < 1 forgets: the estimate follows a machine that changes (a payload picked up),
with a memory of T / (1 - lambda) seconds. P is kept below its initial value (no wind-up
while the motion excites nothing) and the estimate is projected after every update onto
physically possible parameters (:func:`project`).

Each update also gives the twin-vs-machine residual: the measured acceleration over the
period minus the one the model (the estimate before the update) predicts for the same state
and torques, platform frame [m/s^2, m/s^2, rad/s^2], and its normalised size against the
spread the recent residuals had: a divergence flag when it exceeds what noise explains, on
which the covariance goes back to its initial value (covariance resetting: the machine has
changed, what was learnt no longer holds).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from twin.learn.regressor import PARAMETERS, columns, free_parameters, nominal_theta, period_row
from twin.model.params import RobotParams

__all__ = ["DIVERGENCE", "FORGETTING_TIME", "RecursiveEstimator", "Residual", "project"]

FORGETTING_TIME = 5.0
"""The estimator's memory T / (1 - lambda) [s] by default."""
DIVERGENCE = 25.0
"""The divergence flag's threshold on the residual's normalised square (three rows): far
beyond chi-square's 99.99 % point for three degrees of freedom (21.1)."""
NOISE_FLOOR = 1e-14
"""The least noise variance [(N s)^2] of one period's equations the estimator assumes (a
residual of 1e-7 N s: round-off and quadrature for an exact state)."""
NOISE_TIME = 2.0
"""The time constant [s] of the residual's running spread, against which a residual is judged."""
_FRICTION = ("bw", "cw", "bs", "cs")
_INDEX = {name: i for i, name in enumerate(PARAMETERS)}


def project(theta: np.ndarray) -> np.ndarray:
    """``theta`` (14,) moved onto physically possible parameters: masses and inertias
    positive (m at least 0.1 kg, I at least 1e-4 kg m^2 and at least (mx^2 + my^2) / m, the
    platform's inertia about its own centre of gravity being non-negative; J_i at least 1e-6
    kg m^2), friction non-negative; a copy."""
    t = np.array(theta, dtype=float)
    m = max(t[_INDEX["m"]], 0.1)
    t[_INDEX["m"]] = m
    t[_INDEX["I"]] = max(t[_INDEX["I"]], 1e-4, (t[_INDEX["mx"]] ** 2 + t[_INDEX["my"]] ** 2) / m)
    for name in ("J1", "J2"):
        t[_INDEX[name]] = max(t[_INDEX[name]], 1e-6)
    for name in _FRICTION:
        t[_INDEX[name]] = max(t[_INDEX[name]], 0.0)
    return t


@dataclass(frozen=True)
class Residual:
    """One period's twin-vs-machine residual: ``acceleration`` (3,) measured minus predicted,
    platform frame [m/s^2, m/s^2, rad/s^2]; ``normalised``: its square against the recent
    residuals' spread (about 3 while the model explains the machine); ``diverged``: above
    :data:`DIVERGENCE`."""

    acceleration: np.ndarray
    normalised: float
    diverged: bool


class RecursiveEstimator:
    """RLS with forgetting on the period equations, for one robot (see the module docstring).

    ``params``: Table 1's geometry and gain factors, and the starting (nominal) values;
    ``casters``: ``exact`` or ``paper``; ``friction``: estimate the friction coefficients
    too; ``forgetting_time``: the memory [s]; ``period``: T [s]. The casters' effective
    masses mu_i are never estimated (docs/learning.md section 5).
    """

    def __init__(self, params: RobotParams, period: float, casters: str = "exact", friction: bool = False,
                 forgetting_time: float = FORGETTING_TIME) -> None:
        if not (isinstance(period, (int, float)) and period > 0):
            raise ValueError(f"period must be positive, got {period!r}")
        if not (isinstance(forgetting_time, (int, float)) and forgetting_time > period):
            raise ValueError(f"forgetting_time must exceed the period, got {forgetting_time!r}")
        self.params, self.period, self.casters = params, float(period), casters
        self.forgetting = 1.0 - period / forgetting_time
        self.nominal = nominal_theta(params, casters)
        self.free = [i for i in free_parameters(casters) if PARAMETERS[i] not in ("mu1", "mu2")
                     and (friction or PARAMETERS[i] not in _FRICTION)]
        self.names = tuple(PARAMETERS[i] for i in self.free)
        m = params.m
        scale = {"m": m, "mx": 0.1 * m, "my": 0.1 * m, "I": params.I, "bw": 0.01, "cw": 0.01, "bs": 0.01, "cs": 0.01}
        spread = np.array([scale.get(n, abs(self.nominal[i]) or 0.01) for n, i in zip(self.names, self.free)])
        self._row_scale = np.array([1.0, 1.0, 2.0 / (params.L1 + params.L2)])
        self._P0 = np.diag(spread**2)
        self.reset()

    def reset(self, theta: np.ndarray | None = None) -> None:
        """Start again from ``theta`` (14,) (default: the nominal values) with the initial covariance."""
        self.theta = self.nominal.copy() if theta is None else project(theta)
        self.P = self._P0.copy()
        self.noise = np.full(3, math.nan)  # the residuals' running mean square per row (weighted units)
        self._terms: dict = {}  # the last period's end, which the next one starts from
        self.updates = 0

    @property
    def std(self) -> np.ndarray:
        """The estimate's standard errors (14,): NaN for a parameter not estimated."""
        out = np.full(len(PARAMETERS), np.nan)
        out[self.free] = np.sqrt(np.maximum(np.diag(self.P), 0.0))
        return out

    @property
    def covariance(self) -> np.ndarray:
        """The covariance of the estimated parameters (p, p), in the order of :attr:`names`."""
        return self.P.copy()

    def update(self, before: Sequence[float], after: Sequence[float], u: Sequence[float]) -> Residual:
        """One period: ``before`` and ``after`` = (psi1, psi2, vx, vy, wz) at its two ends
        (steering angles relative to the platform [rad], platform-frame velocity), ``u`` the
        torques held over it [N m]. Returns the period's residual (before the update)."""
        Phi, y = period_row(self.params, before, after, u, self.period, self._terms)
        Phi, y = Phi * self._row_scale[:, None], y * self._row_scale
        innovation = y - Phi @ self.theta
        residual = self._residual(before, after, innovation)
        a = math.exp(-self.period / NOISE_TIME)
        square = innovation**2
        normalised = float(np.sum(square / np.maximum(self.noise, NOISE_FLOOR))) if self.updates > 2 / (1 - a) \
            else 0.0
        diverged = normalised > DIVERGENCE
        if diverged:  # the machine is not the model any more: start learning again from here
            self.P = self._P0.copy()
        self.noise = square if not self.updates else a * self.noise + (1 - a) * square
        A = Phi[:, self.free]
        PA = self.P @ A.T
        R = np.maximum(self.noise, NOISE_FLOOR) if self.updates else np.full(3, _IMPULSE**2)
        S = self.forgetting * np.diag(R) + A @ PA
        gain = np.linalg.solve(S, PA.T).T
        theta = self.theta.copy()
        theta[self.free] += gain @ innovation
        self.theta = project(theta)
        P = (self.P - gain @ PA.T) / self.forgetting
        P = 0.5 * (P + P.T)
        over = np.max(np.diag(P) / np.diag(self._P0))
        self.P = P / over if over > 1.0 else P  # no wind-up: never looser than at the start
        self.updates += 1
        return Residual(residual, normalised, diverged)

    def _residual(self, before: Sequence[float], after: Sequence[float], innovation: np.ndarray) -> np.ndarray:
        """Measured minus predicted acceleration over the period, platform frame: the period's
        impulse the model misses, -(y - Phi theta) / T, through the mass matrix at its middle."""
        mid = [0.5 * (a + b) for a, b in zip(before[:2], after[:2])]
        zero = 0.0
        M = np.empty((3, 3))
        theta = self.theta.tolist()  # floats: NumPy scalars would cost ten times as much here
        for j, unit in enumerate(((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))):  # M's columns
            cols = columns(math, self.params, *mid, zero, zero, zero, *unit)
            M[:, j] = [sum(t * col[r] for t, col in zip(theta, cols)) for r in range(3)]
        return -np.linalg.solve(M, innovation / self._row_scale) / self.period


_IMPULSE = 1e-3
"""The noise [N s] assumed for the first period's equations, before any innovation is seen."""
