"""What learning costs (``omnitwin bench --only learning``): the online estimator per
robot-step beside the plain step, the adaptive controller's step, batch identification.

Medians in one process (:func:`twin.bench.simulation.median_time`), so the ratios hold on a
shared machine.
"""

from __future__ import annotations

import statistics
import time

from twin import sim
from twin.bench.simulation import Report, median_time
from twin.learn.adaptive import adaptive
from twin.learn.batch import identify
from twin.learn.data import from_states
from twin.learn.regressor import platform_frame
from twin.learn.rls import RecursiveEstimator
from twin.model.machine import Machine, MachineModel
from twin.model.params import RobotParams

__all__ = ["run"]


def run(report: Report, quick: bool = False) -> None:
    """Report the figures of the module docstring."""
    params = RobotParams()
    machine = Machine(payload_mass=10.0, payload_inertia=0.4, payload_x=0.1, payload_y=-0.05)
    n = 200 if quick else 1000

    def plain() -> sim.Simulation:
        s = sim.build("figure8", plant="exact", controller="exact", backend="python")
        s.set_plant(MachineModel(params, machine))
        return s

    s = plain()
    step = median_time(s.step, n)
    report("plain step, one robot (machine plant, exact controller, python backend)", step * 1e6, "us")
    states = []
    for _ in range(n + 1):  # consecutive periods, as the estimator meets them
        states.append((s.state, s.observe().u.tolist()))
        s.step()
    ends = [[*(x for part in platform_frame(y[:5], y[5:8]) for x in part.tolist())] for y, _ in states]
    estimator = RecursiveEstimator(params, s.period)
    times = []
    for _ in range(3 if quick else 7):
        estimator.reset()
        start = time.perf_counter()
        for k in range(n):
            estimator.update(ends[k], ends[k + 1], states[k][1])
        times.append((time.perf_counter() - start) / n)
    update = statistics.median(times)
    report("online estimator (RLS) update, per robot-step", update * 1e6, "us")
    report("  the estimator's cost over the plain step", update / step, "x")
    adapted = adaptive(plain(), params)
    step_adaptive = median_time(adapted.step, n)
    report("adaptive step, one robot (plain step + estimator + the controller's new model)", step_adaptive * 1e6,
           "us")
    report("  the adaptive step over the plain step", step_adaptive / step, "x")
    run_ = sim.run(plain(), 30.0)
    series = from_states(run_.q, run_.xv, run_.u, run_.period)
    batch = median_time(lambda: identify(series, params), 1, repeat=3 if quick else 5)
    report("batch identification of 30 s (1500 periods, from the state)", batch * 1e3, "ms")
    report("  per period", batch / len(series.u) * 1e6, "us")
