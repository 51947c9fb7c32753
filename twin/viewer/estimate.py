"""The online estimate of the selected robot, beside the plots: a table of the estimated
parameters, the twin-vs-machine residual over the plots' window, the divergence flag and an
"Adopt estimate" button (docs/learning.md section 6).

:class:`EstimateHistory` keeps the residual's window (pure NumPy, one entry per estimate);
:class:`EstimatePanel` draws it, with viser's markdown, uPlot and a button.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import viser
import viser.uplot as uplot

from twin.learn.regressor import PARAMETER_UNITS
from twin.protocol import EstimateMessage

__all__ = ["EstimateHistory", "EstimatePanel", "estimate_table"]

_PALETTE = ("#1f6fe5", "#e5611f", "#2ca02c")


class EstimateHistory:
    """The last ``window`` seconds of residuals at period ``period`` [s]: t, residual (3), diverged."""

    def __init__(self, window: float = 10.0, period: float = 0.02) -> None:
        if not (math.isfinite(window) and window > 0 and math.isfinite(period) and period > 0):
            raise ValueError(f"window and period must be positive seconds, got {window!r}, {period!r}")
        self.capacity = round(window / period) + 1
        self._data = np.full((self.capacity, 5), np.nan)
        self._next = self._count = 0
        self.last: EstimateMessage | None = None

    def __len__(self) -> int:
        return self._count

    def clear(self) -> None:
        self._next = self._count = 0
        self.last = None

    def push(self, msg: EstimateMessage) -> bool:
        """Add an estimate (not the one already last; a time that goes back clears the window);
        True if it was new."""
        if self.last is not None and msg.k == self.last.k and msg.updates == self.last.updates:
            return False
        if self.last is not None and msg.t < self.last.t - 1e-9:
            self._next = self._count = 0
        self._data[self._next] = (msg.t, *msg.residual, float(msg.diverged))
        self._next = (self._next + 1) % self.capacity
        self._count = min(self._count + 1, self.capacity)
        self.last = msg
        return True

    def arrays(self) -> np.ndarray:
        """The window in time order, (K, 5): t, residual x, y, phi, diverged (0 or 1)."""
        if self._count < self.capacity:
            return self._data[: self._count].copy()
        return np.roll(self._data, -self._next, axis=0)


def estimate_table(msg: EstimateMessage | None) -> str:
    """The estimate as a Markdown table: parameter, nominal, estimate, standard error."""
    if msg is None:
        return "*no estimate yet (a server run with `--estimate` publishes one per period)*"
    rows = ["| | nominal | estimate | std error |", "| --- | --- | --- | --- |"]
    for name, nominal, value, std in zip(msg.names, msg.nominal, msg.theta, msg.std):
        rows.append(f"| {name} [{PARAMETER_UNITS[name]}] | {nominal:.5g} | {value:.5g} | {std:.2g} |")
    return "\n".join(rows)


def _flag(msg: EstimateMessage | None) -> str:
    if msg is None:
        return ""
    now = "**diverged**: the machine is not the model" if msg.diverged else "the model explains the machine"
    last = "" if msg.diverged_at is None or msg.diverged else f" (last diverged at t = {msg.diverged_at:.2f} s)"
    return (f"t = {msg.t:.2f} s, {msg.updates} periods: {now}{last}; residual {msg.normalised:.3g} "
            "(about 3 is noise)")


class EstimatePanel:
    """The estimate's controls, added where ``gui`` adds now (inside ``with tab:``).

    ``source(robot)`` gives a robot's latest :class:`~twin.protocol.EstimateMessage` (or None);
    ``adopt(event, message)`` gives the controller the estimate (the GUI's command path).
    """

    def __init__(self, gui: viser.GuiApi, source: Callable[[str], EstimateMessage | None],
                 adopt: Callable[[Any, EstimateMessage], None], window: float = 10.0, period: float = 0.02) -> None:
        self.source, self._adopt = source, adopt
        self.history = EstimateHistory(window, period)
        self.flag = gui.add_markdown("")
        self.chart = gui.add_uplot(
            (np.zeros(0),) * 4,
            (uplot.Series(label="t [s]"),
             *(uplot.Series(label=label, stroke=c, width=1.5) for label, c in
               zip(("x [m/s^2]", "y [m/s^2]", "phi [rad/s^2]"), _PALETTE))),
            title="Twin vs machine: measured minus predicted acceleration",
            scales={"x": uplot.Scale(time=False, auto=True), "y": uplot.Scale(auto=True)},
            axes=(uplot.Axis(label="t [s]"), uplot.Axis(label="m/s^2, rad/s^2", size=60)),
            aspect=1.6,
        )
        self.button = gui.add_button("Adopt estimate", hint="give the controller the estimated parameters "
                                                            "(as Table 1's: a params command)")
        self.button.on_click(self._on_adopt)
        self.table = gui.add_markdown(estimate_table(None))
        self.robot: str | None = None

    def _on_adopt(self, event: Any) -> None:
        msg = None if self.robot is None else self.source(self.robot)
        if msg is not None:
            self._adopt(event, msg)

    def clear(self) -> None:
        self.history.clear()

    def update(self, robot: str) -> None:
        """Take the robot's latest estimate and redraw (a new robot starts a new window)."""
        if robot != self.robot:
            self.robot = robot
            self.history.clear()
        msg = self.source(robot)
        if msg is None or not self.history.push(msg):
            return
        data = self.history.arrays()
        self.chart.data = tuple(np.ascontiguousarray(data[:, k]) for k in range(4))
        self.flag.content = _flag(msg)
        self.table.content = estimate_table(msg)
