"""Nominal, matched and adaptive control of one machine, side by side.

:func:`adaptation` runs one scenario three times on the same machine (a
:class:`twin.model.machine.MachineModel`, possibly changing during the run): with the
controller on Table 1's values (nominal), on the machine's true values (matched: it follows
every change), and adaptive (:class:`twin.learn.adaptive.AdaptiveSimulation`). It reports
each one's max and final position errors, the max over the run's second half, and, for the
adaptive one, when each estimated parameter came within 2 % of the truth for good.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from twin import sim
from twin.learn.adaptive import AdaptiveSimulation, adaptive
from twin.learn.regressor import PARAMETERS
from twin.model.machine import Machine, MachineModel
from twin.model.params import RobotParams

__all__ = ["CONTROLLERS", "TOLERANCE", "Adaptation", "adaptation"]

CONTROLLERS = ("nominal", "matched", "adaptive")
TOLERANCE = 0.02
"""An estimate is within this fraction of the truth (the platform's mass's, for a first moment)."""


@dataclass(frozen=True)
class Adaptation:
    """What :func:`adaptation` found: per controller, ``errors[name]`` = (max, final, max over
    the second half) of the position error |(e_x, e_y)| [m]; ``settled[name]``: the time [s]
    from which that parameter's estimate stays within :data:`TOLERANCE` of the truth (inf:
    it never does), for the estimated parameters, judging the model the controller used over
    each period against the machine over that period; ``estimate`` and ``truth`` (14,) at the end."""

    scenario: str
    duration: float
    errors: dict[str, tuple[float, float, float]]
    settled: dict[str, float]
    estimate: np.ndarray
    truth: np.ndarray

    def format(self) -> str:
        lines = [f"{self.scenario}: {self.duration:g} s on the same machine; position error |(e_x, e_y)| [mm]",
                 f"{'controller':12}{'max':>12}{'final':>12}{'max, 2nd half':>16}"]
        for name in CONTROLLERS:
            top, final, half = (1e3 * v for v in self.errors[name])
            lines.append(f"{name:12}{top:12.4f}{final:12.4f}{half:16.4f}")
        lines.append(f"adaptive estimates within {TOLERANCE:.0%} of the truth:")
        for name, at in self.settled.items():
            i = PARAMETERS.index(name)
            when = "never" if math.isinf(at) else f"from {at:.2f} s"
            lines.append(f"  {name:6} {when:>14}   estimate {self.estimate[i]:.6g}, truth {self.truth[i]:.6g}")
        return "\n".join(lines)


def _errors(run: sim.Run) -> tuple[float, float, float]:
    e = np.hypot(run.e[:, 0], run.e[:, 1])
    return float(e.max()), float(e[-1]), float(e[run.t >= run.t[-1] / 2].max())


def adaptation(name: str, simulation: Callable[[], sim.Simulation], plant_params: RobotParams, machine: Machine,
               controller_params: RobotParams, duration: float, casters: str = "exact",
               changes: Sequence[tuple[float, Machine]] = ()) -> Adaptation:
    """The three controllers on ``machine`` (changing to each of ``changes`` at its time [s]).

    ``simulation`` makes a fresh simulation of the scenario (its controller's gains and
    trajectory are used; its plant and controller's model are set here); ``plant_params``:
    the machine's Table 1 part; ``controller_params``: what the nominal controller believes
    and where the adaptive one starts.
    """
    plants = [(0.0, MachineModel(plant_params, machine, casters))] + [
        (t, MachineModel(plant_params, m, casters)) for t, m in sorted(changes, key=lambda c: c[0])]
    errors: dict[str, tuple[float, float, float]] = {}
    for kind in CONTROLLERS:
        s = simulation()
        s.set_plant(plants[0][1])
        nominal = MachineModel(controller_params, casters=casters)
        events: list[tuple[float, Callable[[sim.Simulation], None]]] = [
            (t, lambda x, p=p: x.set_plant(p)) for t, p in plants[1:]]
        if kind == "matched":
            s.set_controller_model(plants[0][1])
            events += [(t, lambda x, p=p: x.set_controller_model(p)) for t, p in plants[1:]]
        elif kind == "nominal":
            s.set_controller_model(nominal)
        else:
            s = adaptive(s, controller_params, casters=casters, keep_history=True)
        run = sim.run(s, duration, events=events)
        errors[kind] = _errors(run)
        if isinstance(s, AdaptiveSimulation):  # the model the controller used over each period: the one before it
            est = s.estimators[0]
            history = np.array([est.nominal, *(h[0] for h in s.history[:-1])])
    starts = [math.ceil(t / run.period - 1e-9) for t, _ in plants]  # the instant each plant takes over
    truth_at = np.array([plants[max(j for j, start in enumerate(starts) if start <= k)][1].theta
                         for k in range(len(history))])  # the plant over period k
    tolerance = TOLERANCE * np.abs(truth_at[:, [PARAMETERS.index("m")]])
    scale = np.where(np.isin(np.arange(len(PARAMETERS)), [PARAMETERS.index("mx"), PARAMETERS.index("my")]),
                     tolerance, TOLERANCE * np.abs(truth_at))
    settled = {}
    for i in est.free:
        bad = np.flatnonzero(np.abs(history[:, i] - truth_at[:, i]) > scale[:, i])
        settled[PARAMETERS[i]] = 0.0 if not len(bad) else (
            math.inf if bad[-1] == len(history) - 1 else (bad[-1] + 1) * run.period)
    return Adaptation(name, duration, errors, settled, est.theta.copy(), plants[-1][1].theta)
