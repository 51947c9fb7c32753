"""What identification reads: a run's instants and the torques held between them.

A :class:`Series` holds, for K periods of length T, the state at the K + 1 instants that bound
them in the platform frame (steering angles relative to the platform psi, platform-frame
velocity v) and the torque held over each period, with a mask of the periods that can be
used. Two sources make one:

- :func:`from_states`: the recorded state (q, xv) and torques (u), exactly as the twin had them;
- :func:`from_counts`: only what the prototype's PC had (Section 5.2-5.3): the encoders'
  free-running counters at every instant and the D/A voltages it wrote. The steering angles
  are the steering counters (Eq 44 summed, absolute since the counters are functions of the
  angle), the wheel rates the slope at each instant of a quadratic fitted by least squares to
  the wheel counters over the ``2 H`` periods around it (a Savitzky-Golay differentiator,
  centred: no lag; Eq 42 is its one-period, one-sided case), the platform velocity Eq 6 of those,
  and the torques the board's model of the drives (:mod:`twin.hardware.board`: the D/A's
  quantization and rails, the drive's curve, the inverse of Eq 40) makes of the voltages.

Pure NumPy; no files (:mod:`twin.io.learning` reads recordings into these).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.signal import savgol_coeffs

from twin.hardware.board import TWO_PI, BoardParams, Drive, dac
from twin.learn.regressor import PeriodEquations, period_equations, platform_frame
from twin.model.kinematics import platform_velocity
from twin.model.params import RobotParams

__all__ = ["HALF_WINDOW", "POLY_ORDER", "STATUSES", "Series", "drive_torques", "from_counts", "from_states"]

HALF_WINDOW = 6
"""H: the wheel rates at an instant come from the counters over H periods either side
(docs/learning.md section 4)."""
POLY_ORDER = 2
"""The degree of the polynomial fitted to the wheel angles over those 2H + 1 readings, whose
slope at the middle is the rate (a Savitzky-Golay differentiator)."""


@dataclass(frozen=True)
class Series:
    """K periods of a run, for identification.

    ``psi`` (K+1, 2) [rad], ``v`` (K+1, 3) [m/s, m/s, rad/s]: the state at the instants t0 + k T
    in the platform frame; ``u`` (K, 4) [N m]: the torque held over each period; ``valid``
    (K,): the periods whose data are complete; ``source``: ``state`` or ``counts``.
    """

    period: float
    t0: float
    psi: np.ndarray
    v: np.ndarray
    u: np.ndarray
    valid: np.ndarray
    source: str

    def __post_init__(self) -> None:
        k = len(self.u)
        if self.psi.shape != (k + 1, 2) or self.v.shape != (k + 1, 3) or self.valid.shape != (k,):
            raise ValueError(f"a series of {k} periods needs psi ({k + 1}, 2), v ({k + 1}, 3) and valid ({k},); got "
                             f"{self.psi.shape}, {self.v.shape}, {self.valid.shape}")

    def equations(self, params: RobotParams) -> tuple[PeriodEquations, np.ndarray]:
        """The period equations of every period (:func:`twin.learn.regressor.period_equations`)
        and which of them hold (valid, complete data); those that do not are zeros, so a filter
        over the sequence stays linear and aligned."""
        good = np.isfinite(self.psi).all(1) & np.isfinite(self.v).all(1)
        periods = self.valid & good[1:] & good[:-1] & np.isfinite(self.u).all(1)
        psi, v, u = np.nan_to_num(self.psi), np.nan_to_num(self.v), np.nan_to_num(self.u)
        eq = period_equations(params, psi, v, u, self.period, self.t0)
        eq.Phi[~periods] = 0.0
        eq.y[~periods] = 0.0
        return PeriodEquations(eq.Phi, eq.y, eq.t), periods

    def window(self, start: float | None, end: float | None) -> Series:
        """The periods that lie within [start, end] [s] (None: from the first, to the last)."""
        t = self.t0 + self.period * np.arange(len(self.u) + 1)
        lo = 0 if start is None else int(np.searchsorted(t, start - 1e-9 * self.period))
        hi = len(t) - 1 if end is None else int(np.searchsorted(t, end + 1e-9 * self.period, side="right")) - 1
        if hi - lo < 1:
            raise ValueError(f"no whole period between {start} and {end} s (the run covers {t[0]:g} to {t[-1]:g} s)")
        return Series(self.period, float(t[lo]), self.psi[lo:hi + 1], self.v[lo:hi + 1], self.u[lo:hi],
                      self.valid[lo:hi], self.source)


def from_states(q: np.ndarray, xv: np.ndarray, u: np.ndarray, period: float, t0: float = 0.0,
                held_from: bool = True) -> Series:
    """A series from recorded states: poses q (K+1, 5), velocities xv (K+1, 3) and torques u
    (K+1, 4) at the instants t0 + k T. ``held_from``: each u is the torque held from its
    instant (ideal mode); False: over the period that ended there (hardware mode)."""
    q, xv, u = (np.asarray(a, dtype=float) for a in (q, xv, u))
    psi, v = platform_frame(q, xv)
    torques = u[:-1] if held_from else u[1:]
    return Series(float(period), float(t0), psi, v, torques, np.ones(len(torques), dtype=bool), "state")


STATUSES = ("ok", "hold", "watchdog", "power-up")
"""What the drives did in a period, as the PC learns it from the counts that follow: a fresh
command, the D/A holding its last voltage, the watchdog braking (no known torque), or a
power-up of the board (a new boot or a reset of the robot) before this period's command."""


def from_counts(wheel_total: np.ndarray, steer_total: np.ndarray, voltages: np.ndarray, status: np.ndarray,
                params: RobotParams, board: BoardParams, period: float, t0: float = 0.0,
                half_window: int = HALF_WINDOW) -> Series:
    """A series from what the prototype's PC had, at the instants t0 + k T, k = 0..K.

    ``wheel_total`` (K+1, 4) and ``steer_total`` (K+1, 2): the free-running counters read at
    each instant (NaN where missing); ``voltages`` (K, 4): what the PC wrote to the D/A for
    each period [V] (NaN where it wrote nothing); ``status`` (K,): what the drives did
    (:data:`STATUSES`). ``params``: the geometry for Eq 6 and the wheels' spin inertia in the
    drive's model (the PC's, i.e. nominal values); ``board``: the board's model (resolutions,
    D/A, drive curve, torque limit).
    """
    wheel_total, steer_total = np.asarray(wheel_total, dtype=float), np.asarray(steer_total, dtype=float)
    voltages, status = np.asarray(voltages, dtype=float), np.asarray(status)
    n = len(voltages)
    if wheel_total.shape != (n + 1, 4) or steer_total.shape != (n + 1, 2) or status.shape != (n,):
        raise ValueError("need counters at K + 1 instants and voltages and statuses for K periods")
    if not (isinstance(half_window, int) and half_window >= 1):
        raise ValueError(f"half_window must be a positive number of periods, got {half_window!r}")
    H = half_window
    theta = wheel_total * (TWO_PI / board.Qw)  # wheel angles [rad]
    psi = steer_total * (TWO_PI / board.Qs)  # steering angles relative to the platform (Eq 44, summed)
    w = np.full((n + 1, 4), np.nan)
    if n + 1 > 2 * H:  # a missing reading (NaN) spoils the rates of the window around it, no more
        slope = savgol_coeffs(2 * H + 1, POLY_ORDER, deriv=1, delta=period, use="dot")
        w[H:n + 1 - H] = sliding_window_view(theta, 2 * H + 1, axis=0) @ slope
    pose = np.zeros((n + 1, 5))
    pose[:, 3:] = np.nan_to_num(psi)
    v = platform_velocity(params, pose, np.nan_to_num(w))  # Eq 6, in the platform frame
    v[~np.isfinite(w).all(1) | ~np.isfinite(psi).all(1)] = np.nan
    u = drive_torques(voltages, status, params, board, period)
    return Series(float(period), float(t0), psi, v, u, np.isfinite(u).all(1), "counts")


def drive_torques(voltages: np.ndarray, status: np.ndarray, params: RobotParams, board: BoardParams,
                  period: float) -> np.ndarray:
    """The torques (K, 4) [N m] the board's drives deliver over each period, by the board's own
    model (:func:`twin.hardware.board.dac`, :class:`twin.hardware.board.Drive`), for the
    voltages (K, 4) written and what the drives did (:data:`STATUSES`): a hold keeps the D/A's
    last output; the watchdog's braking is not known (NaN) and the drive takes its next command
    as its new reference; a power-up starts a fresh drive at 0 V."""
    drive = Drive(board, params, period)
    last: np.ndarray | None = np.zeros(4)  # the D/A's output; None: nothing since the watchdog
    out = np.full(voltages.shape, np.nan)
    for j, (volts, what) in enumerate(zip(voltages, status)):
        if what not in STATUSES:
            raise ValueError(f"unknown drive status {what!r}; known: {', '.join(STATUSES)}")
        if what == "power-up":
            drive, last, what = Drive(board, params, period), np.zeros(4), "ok"
        if what == "ok" and np.all(np.isfinite(volts)):
            last = dac(volts, board)[0]
            out[j] = drive.torque(last)
        elif what == "hold":
            out[j] = np.zeros(4) if last is None else drive.torque(last)
        else:  # the watchdog braked the wheels (or no voltages came with an ok): no known torque
            drive.reset()
            last = None
    return out
