"""Batch identification: least squares on the period equations of a whole run.

:func:`identify` estimates the machine's parameters (:data:`twin.learn.regressor.PARAMETERS`)
from a :class:`twin.learn.data.Series` (docs/learning.md sections 4-5):

1. the period equations ``Phi theta = y`` of every period (momentum form, no acceleration);
2. for encoder counts, both sides through the same low-pass filter (:func:`lowpass`), which
   keeps the equations exact (a linear filter of both sides of a linear equation) and cuts
   the counters' quantization noise, which lies far above the motion's frequencies;
3. rows weighted to one unit (the moment row divided by the half wheelbase) and then by the
   inverse of each row's residual spread (two-step weighted least squares);
4. the parameters the data cannot determine refused: while the equilibrated regressor's
   condition number exceeds ``max_condition``, the parameter that weighs most in its weakest
   direction is fixed at its nominal value and reported as not determined;
5. standard errors: the larger of the least-squares ones robust to the residuals' correlation
   in time (Newey-West, Bartlett weights) and a delete-one-block jackknife's.

The casters' effective masses mu1, mu2 are never estimated: a point mass at a steering axis
moves with the platform and with the caster alike, so the equations cannot tell to which body
it belongs (an exact null direction of the regressor, docs/learning.md section 5); they are
taken from the nominal parameters.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import signal

from twin.learn.data import Series
from twin.learn.regressor import PARAMETER_UNITS, PARAMETERS, free_parameters, nominal_theta
from twin.model.params import RANGES, RobotParams

__all__ = [
    "FILTER_ORDER",
    "FILTER_RATE",
    "JACKKNIFE_BLOCKS",
    "MAX_CONDITION",
    "NOT_IDENTIFIABLE",
    "Identification",
    "identify",
    "lowpass",
    "params_from_estimate",
    "robot_params",
]

FILTER_RATE = 2.0
"""The low-pass filter's corner for encoder counts [rad/s] (docs/learning.md section 4)."""
FILTER_ORDER = 4
"""Its order: that many first-order sections in series."""
MAX_CONDITION = 100.0
"""The largest condition number of the equilibrated regressor accepted (each column scaled to
unit length): beyond it, the excitation does not separate the parameters."""
NOT_IDENTIFIABLE = {
    "mu1": "a mass at steering axis 1 moves with the platform and the caster alike: taken from the nominal values",
    "mu2": "a mass at steering axis 2 moves with the platform and the caster alike: taken from the nominal values",
}
"""The parameters no excitation determines, and why (docs/learning.md section 5)."""
_PAPER_DROPS = "not in the paper's model of the casters (Eqs 10-19 leave these terms out)"


def lowpass(x: np.ndarray, rate: float, period: float, order: int = FILTER_ORDER) -> np.ndarray:
    """``order`` first-order low-pass sections in series along axis 0, each y_k = a y_(k-1) +
    (1 - a) x_k with a = exp(-rate T): unit gain at rest, corner ``rate`` [rad/s]."""
    if not (rate > 0 and period > 0 and isinstance(order, int) and order >= 1):
        raise ValueError(f"need a positive rate, period and order; got {rate!r}, {period!r}, {order!r}")
    a = math.exp(-rate * period)
    return signal.lfilter([(1.0 - a) ** order], np.poly([a] * order), x, axis=0)


@dataclass(frozen=True)
class Identification:
    """What :func:`identify` found.

    ``theta`` (14,): every parameter, estimated or fixed; ``nominal`` (14,): the nominal
    values; ``std`` (14,): the standard errors of the estimated ones (NaN for the others);
    ``estimated``: the names estimated; ``refused``: name -> why it was not (not identifiable,
    not in the model, not determined by this excitation); ``condition``: the equilibrated
    regressor's condition number for the parameters estimated; ``periods``: periods used;
    ``residual``: RMS of the residual per row, as a mean force over a period [N, N, N m]
    (filtered, for counts);
    ``casters``, ``source``, ``params`` (the nominal Table 1 set), ``filter_rate`` [rad/s] or None.
    """

    theta: np.ndarray
    nominal: np.ndarray
    std: np.ndarray
    estimated: tuple[str, ...]
    refused: dict[str, str]
    condition: float
    periods: int
    residual: np.ndarray
    casters: str
    source: str
    params: RobotParams
    filter_rate: float | None = None

    def value(self, name: str) -> float:
        return float(self.theta[PARAMETERS.index(name)])

    def error(self, name: str) -> float:
        """The standard error of an estimated parameter (NaN for one not estimated)."""
        return float(self.std[PARAMETERS.index(name)])

    def table(self) -> str:
        """Nominal, estimate and standard error of every parameter, one line each."""
        lines = [f"{'parameter':10}{'unit':>11}{'nominal':>13}{'estimate':>13}{'std error':>12}  note",
                 "-" * 78]
        for i, name in enumerate(PARAMETERS):
            if name in self.estimated:
                est, err, note = f"{self.theta[i]:13.6g}", f"{self.std[i]:12.3g}", ""
            else:
                est, err, note = f"{'':13}", f"{'':12}", self.refused.get(name, "")
            lines.append(f"{name:10}{PARAMETER_UNITS[name]:>11}{self.nominal[i]:13.6g}{est}{err}  {note}")
        return "\n".join(lines)

    def summary(self) -> str:
        """Where the estimate comes from and how well the data determine it."""
        filt = "" if self.filter_rate is None else f", both sides low-passed at {self.filter_rate:g} rad/s"
        return (f"{self.periods} periods of {self.source}{filt}; model of the casters: {self.casters}; "
                f"condition number {self.condition:.3g} (at most {MAX_CONDITION:g} accepted); residual RMS "
                f" {', '.join(f'{r:.3g}' for r in self.residual)} [N, N, N m]")

    def robot_params(self) -> tuple[RobotParams, list[str]]:
        """Table 1's parameters that reproduce the estimate (:func:`robot_params`), and notes on
        what they cannot hold."""
        return robot_params(self.theta, self.params, self.estimated, self.casters)

    def to_toml(self, path: str | Path) -> list[str]:
        """Write :meth:`robot_params` as a params TOML (``--params``, ``--controller-params``),
        the table in its header as comments; returns the notes."""
        params, notes = self.robot_params()
        params.to_toml(path)
        body = Path(path).read_text()
        header = ["# omnitwin identify: " + self.summary(), *(f"# {line}" for line in self.table().splitlines()),
                  *(f"# note: {n}" for n in notes)]
        Path(path).write_text("\n".join(header) + "\n" + body)
        return notes


def robot_params(theta: np.ndarray, nominal: RobotParams, estimated: tuple[str, ...] = PARAMETERS,
                 casters: str = "exact") -> tuple[RobotParams, list[str]]:
    """Table 1's parameters closest to the fourteen ``theta``, and notes on what they cannot hold.

    The platform's m and I are theta's (its I is about O, the point the steering axes are
    measured from). A caster's estimated J and ms give its I_i and sg_i, with its mass and its
    wheels' spin inertia kept at their nominal values (theta cannot separate them, and mu_i is
    nominal). mx, my and friction have no place in Table 1: the notes say what they were. A
    value outside Table 1's range keeps its nominal value, with a note."""
    values = nominal.to_dict()
    notes: list[str] = []
    th = dict(zip(PARAMETERS, np.asarray(theta, dtype=float).tolist()))

    def put(name: str, value: float, why: str) -> None:
        lo, hi = RANGES[name]
        if lo <= value <= hi:
            values[name] = value
        else:
            notes.append(f"{name} = {value:.6g} from {why} is outside Table 1's range {lo:g}..{hi:g}: "
                         f"kept at {values[name]:g}")

    for name in ("m", "I"):
        if name in estimated:
            put(name, th[name], f"the estimate of {name}")
    for i in (1, 2):
        m_i, Iw, r, d = nominal.__getattribute__(f"m{i}"), getattr(nominal, f"Iw{i}"), getattr(nominal, f"r{i}"), \
            getattr(nominal, f"d{i}")
        sg = getattr(nominal, f"sg{i}")
        if casters == "exact" and f"ms{i}" in estimated:
            put(f"sg{i}", th[f"ms{i}"] / m_i, f"ms{i} / m{i}")
            sg = values[f"sg{i}"]
        if f"J{i}" in estimated:
            put(f"I{i}", th[f"J{i}"] - m_i * sg * sg - 2 * Iw * d * d / r**2,
                f"J{i} - m{i} sg{i}^2 - 2 Iw{i} d{i}^2 / r{i}^2")
    extra = [f"{n} = {th[n]:.6g} {PARAMETER_UNITS[n]}" for n in ("mx", "my", "bw", "cw", "bs", "cs") if n in estimated]
    if extra:
        notes.append("not in Table 1 (the paper's and the exact model have none): " + ", ".join(extra))
    return RobotParams.from_dict(values), notes


def params_from_estimate(names: Sequence[str], values: Sequence[float], current: RobotParams
                         ) -> tuple[dict[str, float], list[str]]:
    """What adopting an estimate changes: the Table 1 parameters (:func:`robot_params`, from
    ``current``) of the estimated ``names`` and ``values`` that differ from ``current``, and the
    notes on what Table 1 cannot hold (an online estimate's "adopt")."""
    theta = np.zeros(len(PARAMETERS))
    for name, value in zip(names, values):
        theta[PARAMETERS.index(name)] = value
    params, notes = robot_params(theta, current, tuple(names))
    return {k: v for k, v in params.to_dict().items() if v != getattr(current, k)}, notes


def _hac(scores: np.ndarray, lags: int) -> np.ndarray:
    """Newey-West: sum of the scores' autocovariances up to ``lags``, Bartlett-weighted, (p, p)."""
    S = scores.T @ scores
    for lag in range(1, min(lags, len(scores) - 1) + 1):
        G = scores[lag:].T @ scores[:-lag]
        S += (1.0 - lag / (lags + 1.0)) * (G + G.T)
    return S


JACKKNIFE_BLOCKS = 6
"""The blocks of the delete-one-block jackknife that checks the standard errors (docs/learning.md section 5)."""


def _jackknife(X: np.ndarray, rhs: np.ndarray, blocks: int) -> np.ndarray:
    """The delete-one-block jackknife's standard errors (p,) of least squares on the rows
    X (K, 3, p), rhs (K, 3), cut in time into ``blocks`` consecutive blocks."""
    edges = np.linspace(0, len(X), blocks + 1).astype(int)
    XtX, Xty = np.einsum("kij,kil->jl", X, X), np.einsum("kij,ki->j", X, rhs)
    estimates = []
    for a, b in itertools.pairwise(edges):
        Xb, yb = X[a:b], rhs[a:b]
        estimates.append(np.linalg.solve(XtX - np.einsum("kij,kil->jl", Xb, Xb), Xty - np.einsum("kij,ki->j", Xb, yb)))
    est = np.array(estimates)
    return np.sqrt((blocks - 1) / blocks * np.sum((est - est.mean(axis=0)) ** 2, axis=0))


def identify(series: Series, params: RobotParams, casters: str = "exact", *, friction: bool = True,
             filter_rate: float | None = None, max_condition: float = MAX_CONDITION,
             lags: int | None = None, blocks: int = JACKKNIFE_BLOCKS) -> Identification:
    """Least squares on the period equations of ``series`` (see the module docstring).

    ``params``: the nominal Table 1 values (geometry, gain factors, what is not estimated);
    ``casters``: ``exact`` or ``paper``; ``friction``: estimate the four friction coefficients
    (else they are fixed at 0); ``filter_rate``: the low-pass corner [rad/s] (default: none for
    states, :data:`FILTER_RATE` for counts); ``lags``: the standard errors' correlation window
    [periods] (default: one second, plus the filter's memory); ``blocks``: the jackknife's
    blocks (docs/learning.md section 5).
    """
    if filter_rate is None and series.source == "counts":
        filter_rate = FILTER_RATE
    T = series.period
    nominal = nominal_theta(params, casters)
    eq, used = series.equations(params)
    if used.sum() < 2 * len(PARAMETERS):
        raise ValueError(f"only {int(used.sum())} usable periods: too few to identify anything")
    Phi, y = eq.Phi, eq.y
    if filter_rate is not None:
        Phi, y = lowpass(Phi, filter_rate, T), lowpass(y, filter_rate, T)
        used = np.arange(len(y)) >= int(np.argmax(used))  # every equation from the first valid period holds
    scale = np.array([1.0, 1.0, 2.0 / (params.L1 + params.L2)])  # the moment row in newtons
    Phi, y = Phi[used] * scale[:, None], y[used] * scale
    refused = {name: why for name, why in NOT_IDENTIFIABLE.items()}
    for i, name in enumerate(PARAMETERS):
        if i not in free_parameters(casters):
            refused[name] = _PAPER_DROPS
        elif not friction and name in ("bw", "cw", "bs", "cs"):
            refused[name] = "friction not estimated (fixed at 0)"
    free = [i for i, name in enumerate(PARAMETERS) if name not in refused]
    rows = len(y)
    X3, y3 = Phi, y  # (K, 3, 14), (K, 3)
    weights = np.ones(3)
    theta = nominal.copy()
    condition = math.inf
    for _ in range(2):  # ordinary, then weighted by each row's residual spread
        W = weights[None, :, None]
        while True:
            fixed = [i for i in range(len(PARAMETERS)) if i not in free]
            X = (X3 * W)[:, :, free].reshape(-1, len(free))
            rhs = ((y3 - X3[:, :, fixed] @ nominal[fixed]) * W[..., 0]).reshape(-1)
            norms = np.linalg.norm(X, axis=0)
            dead = [free[j] for j in np.flatnonzero(norms == 0)]
            for i in dead:
                refused[PARAMETERS[i]] = "not excited at all by this run (its column is zero)"
                free.remove(i)
            if dead:
                continue
            _, S, Vt = np.linalg.svd(X / norms, full_matrices=False)
            condition = float(S[0] / S[-1])
            if condition <= max_condition or len(free) == 1:
                break
            worst = free[int(np.argmax(np.abs(Vt[-1])))]
            refused[PARAMETERS[worst]] = (f"not determined by this run's excitation (with it the condition number is "
                                          f"{condition:.3g} > {max_condition:g}): kept at its nominal value")
            free.remove(worst)
        solution = np.linalg.lstsq(X, rhs, rcond=None)[0]
        theta = nominal.copy()
        theta[free] = solution
        residual = (y3 - X3 @ theta)  # (K, 3), unweighted
        spread = np.sqrt(np.mean(residual**2, axis=0))
        weights = 1.0 / np.maximum(spread, 1e-12 * max(spread.max(), 1e-300))
    W = weights[None, :, None]
    X = (X3 * W)[:, :, free]
    r = (y3 - X3 @ theta) * weights
    if lags is None:
        lags = round(1.0 / T) + (0 if filter_rate is None else round((FILTER_ORDER + 4) / filter_rate / T))
    scores = np.einsum("kij,ki->kj", X, r)
    XtX_inv = np.linalg.inv(np.einsum("kij,kil->jl", X, X))
    cov = XtX_inv @ _hac(scores, lags) @ XtX_inv
    std = np.full(len(PARAMETERS), np.nan)
    fixed = [i for i in range(len(PARAMETERS)) if i not in free]
    rhs = (y3 - X3[:, :, fixed] @ theta[fixed]) * weights
    std[free] = np.sqrt(np.maximum(np.diag(cov), _jackknife(X, rhs, blocks) ** 2))
    estimated = tuple(PARAMETERS[i] for i in free)
    residual_rms = np.sqrt(np.mean((y3 - X3 @ theta) ** 2, axis=0)) / (scale * T)  # [N, N, N m]
    refused = {name: refused[name] for name in PARAMETERS if name in refused}
    return Identification(theta, nominal, std, estimated, refused, condition, rows, residual_rms, casters,
                          series.source, params, filter_rate)
