"""Live plots of one robot over a sliding window: tracking errors, wheel torques, caster angles.

Errors and torques are drawn in the SI scale that suits the window (m or mm or µm ..., the
labels say which), so their ticks stay readable from metres to micrometres.

:class:`PlotHistory` keeps the window (pure NumPy ring buffers, one entry per sampling
instant); :class:`LivePlots` draws it with viser's uPlot charts.
"""

from __future__ import annotations

import math

import numpy as np
import viser
import viser.uplot as uplot

__all__ = ["SI_PREFIXES", "LivePlots", "PlotHistory", "relative_caster_angles", "si_scale"]

SI_PREFIXES = ((1.0, ""), (1e-3, "m"), (1e-6, "µ"), (1e-9, "n"))
"""The scales a chart's values are shown in, with their prefixes: m, mm, µm, nm (and rad, mrad ...)."""


def si_scale(values: np.ndarray, current: float | None = None) -> tuple[float, str]:
    """The scale and SI prefix to show ``values`` in: the largest of :data:`SI_PREFIXES` not above
    their largest magnitude, so ticks read 1 to 999 (uPlot writes at most three decimals:
    a sub-millimetre error in metres would read "0 / -0"). NaN ignored; all zero: no prefix.

    With the ``current`` scale given, it is kept while the values stay within a factor of two
    of its range, so labels do not flip back and forth on values near a boundary.
    """
    finite = np.abs(np.asarray(values, dtype=float))
    finite = finite[np.isfinite(finite)]
    peak = float(finite.max()) if finite.size else 0.0
    if peak == 0.0:
        return SI_PREFIXES[0]
    for k, entry in enumerate(SI_PREFIXES):
        if entry[0] == current and peak >= current / 2 and (k == 0 or peak < 2000 * current):
            return entry
    return next((entry for entry in SI_PREFIXES if peak >= entry[0]), SI_PREFIXES[-1])


def relative_caster_angles(q: np.ndarray) -> np.ndarray:
    """Caster angles relative to the platform, phi_i - phi wrapped to [-pi, pi) [rad], shape q.shape[:-1] + (2,)."""
    q = np.asarray(q, dtype=float)
    return (q[..., 3:5] - q[..., 2:3] + math.pi) % (2 * math.pi) - math.pi


class PlotHistory:
    """The last ``window`` seconds at period ``period`` [s]: t, e (3), u (4), relative caster angles (2).

    A time that goes back (a restart) clears the window; a repeated time (to 1 ns) is ignored.
    """

    def __init__(self, window: float = 10.0, period: float = 0.02) -> None:
        if not (math.isfinite(window) and window > 0 and math.isfinite(period) and period > 0):
            raise ValueError(f"window and period must be positive seconds, got {window!r}, {period!r}")
        self.window = window
        self.capacity = round(window / period) + 1
        self._data = np.full((self.capacity, 10), np.nan)  # t, e(3), u(4), rel(2)
        self._next = 0
        self._count = 0

    def __len__(self) -> int:
        return self._count

    @property
    def last_t(self) -> float | None:
        return None if self._count == 0 else float(self._data[(self._next - 1) % self.capacity, 0])

    def clear(self) -> None:
        self._next = self._count = 0

    def push(self, t: float, e: np.ndarray, u: np.ndarray, q: np.ndarray) -> None:
        """Add the instant t [s]: error e (3), torque u (4) and pose q (5) of one robot."""
        last = self.last_t
        if last is not None:
            if t < last - 1e-9:
                self.clear()
            elif t <= last + 1e-9:
                return
        row = self._data[self._next]
        row[0] = t
        row[1:4] = e
        row[4:8] = u
        row[8:10] = relative_caster_angles(q)
        self._next = (self._next + 1) % self.capacity
        self._count = min(self._count + 1, self.capacity)

    def arrays(self) -> np.ndarray:
        """The window in time order, shape (K, 10): t, e_x, e_y, e_phi, u_r1, u_l1, u_r2, u_l2, rel1, rel2."""
        if self._count < self.capacity:
            return self._data[: self._count].copy()
        return np.roll(self._data, -self._next, axis=0)


_PALETTE = ("#1f6fe5", "#e5611f", "#2ca02c", "#9467bd")


def _series(label: str, colour: str) -> uplot.Series:
    return uplot.Series(label=label, stroke=colour, width=1.5)


def _dots(label: str, colour: str) -> uplot.Series:
    """Points without a line: a wrapped angle jumping from pi to -pi draws no false stroke."""
    return uplot.Series(label=label, stroke=colour, width=0,
                        points=uplot.Series_Points(show=True, size=2.5, width=0, fill=colour))


class LivePlots:
    """Three uPlot charts, fed from a :class:`PlotHistory`, added where ``gui`` adds now
    (inside ``with folder:`` or ``with tab:`` to place them)."""

    def __init__(self, gui: viser.GuiApi, window: float = 10.0, period: float = 0.02) -> None:
        self.history = PlotHistory(window, period)
        empty = np.zeros(0)
        time_axis = uplot.Axis(label="t [s]")
        x_scale = uplot.Scale(time=False, auto=True)
        self._time_axis = time_axis
        self._scale = {"errors": (1.0, ""), "torques": (1.0, "")}
        self.errors = gui.add_uplot(
            (empty,) * 4, self._error_series(""),
            title="Tracking error (Eq 33)",
            scales={"x": x_scale, "y": uplot.Scale(auto=True)},
            axes=(time_axis, uplot.Axis(label="m, rad", size=60)),
            aspect=1.6,
        )
        self.torques = gui.add_uplot(
            (empty,) * 5, self._torque_series(""),
            title="Wheel torques",
            scales={"x": x_scale, "y": uplot.Scale(auto=True)},
            axes=(time_axis, uplot.Axis(label="N m", size=60)),
            aspect=1.6,
        )
        self.casters = gui.add_uplot(
            (empty,) * 3,
            (uplot.Series(label="t [s]"), _dots("phi1 - phi [rad]", _PALETTE[0]),
             _dots("phi2 - phi [rad]", _PALETTE[1])),
            title="Caster angles relative to the platform",
            scales={"x": x_scale, "y": uplot.Scale(auto=False, range=(-math.pi, math.pi))},
            axes=(time_axis, uplot.Axis(label="rad", size=60)),
            aspect=1.6,
        )

    @staticmethod
    def _error_series(prefix: str) -> tuple[uplot.Series, ...]:
        return (uplot.Series(label="t [s]"), _series(f"e_x [{prefix}m]", _PALETTE[0]),
                _series(f"e_y [{prefix}m]", _PALETTE[1]), _series(f"e_phi [{prefix}rad]", _PALETTE[2]))

    @staticmethod
    def _torque_series(prefix: str) -> tuple[uplot.Series, ...]:
        return (uplot.Series(label="t [s]"),
                *(_series(f"u_{w} [{prefix}N m]", c) for w, c in zip(("r1", "l1", "r2", "l2"), _PALETTE)))

    def _rescale(self, name: str, values: np.ndarray) -> np.ndarray:
        """``values`` in the chart's SI scale (:func:`si_scale`); the labels follow a new prefix."""
        scale, prefix = si_scale(values, self._scale[name][0])
        if prefix != self._scale[name][1]:
            self._scale[name] = (scale, prefix)
            chart = getattr(self, name)
            if name == "errors":
                chart.series = self._error_series(prefix)
                chart.axes = (self._time_axis, uplot.Axis(label=f"{prefix}m, {prefix}rad", size=60))
            else:
                chart.series = self._torque_series(prefix)
                chart.axes = (self._time_axis, uplot.Axis(label=f"{prefix}N m", size=60))
        return values / scale

    def push(self, t: float, e: np.ndarray, u: np.ndarray, q: np.ndarray) -> None:
        """Add one instant of one robot (see :meth:`PlotHistory.push`)."""
        self.history.push(t, e, u, q)

    def clear(self) -> None:
        self.history.clear()
        self.refresh()

    def refresh(self) -> None:
        """Send the current window to the charts, errors and torques each in the SI scale that
        makes their ticks readable."""
        data = self.history.arrays()
        errors = self._rescale("errors", data[:, 1:4])
        torques = self._rescale("torques", data[:, 4:8])
        data = np.concatenate([data[:, :1], errors, torques, data[:, 8:10]], axis=1)
        columns = tuple(np.ascontiguousarray(data[:, k]) for k in range(data.shape[1]))
        self.errors.data = columns[0:4]
        self.torques.data = (columns[0], *columns[4:8])
        self.casters.data = (columns[0], *columns[8:10])
