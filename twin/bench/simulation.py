"""Benchmarks that print numbers for this machine (``omnitwin bench``).

Figures are medians over repeats, in one process, so ratios between them are meaningful
even on a shared, noisy machine. Nothing here asserts a speed: tests check correctness,
this module measures. The ``mujoco`` section measures MuJoCo on the same machine, in the same
process, interleaved round by round with the twin (:mod:`twin.bench.mujoco_robot`), and prints
the ratios; no figure comes from elsewhere.
"""

from __future__ import annotations

import math
import os
import platform
import statistics
import time
from collections.abc import Callable

import numpy as np

from twin import sim
from twin.model.exact import ExactModel
from twin.model.paper import PaperModel

__all__ = ["FLEET_SIZES", "SECTIONS", "Report", "machine", "median_time", "run"]

Report = Callable[[str, float, str], None]

FLEET_SIZES = (1, 10, 100, 1000, 10000)


def machine() -> str:
    """A one-line description of this machine and the numerical stack."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            names = [line.split(":", 1)[1].strip() for line in fh if line.startswith("model name")]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    return (f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, NumPy {np.__version__}, "
            f"{platform.system()} {platform.release()}")


def median_time(fn: Callable[[], object], number: int, repeat: int = 7) -> float:
    """Median over ``repeat`` runs of the wall time per call of ``fn``, called ``number`` times [s]."""
    fn()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - start) / number)
    return statistics.median(times)


def bench_model(report: Report, quick: bool = False) -> None:
    """One robot: forward and inverse model calls, a control step one call at a time (as the
    server steps), and many periods per call (as ``simulate`` and :func:`twin.sim.run` step)."""
    model = PaperModel()
    rng = np.random.default_rng(0)
    q, xv, u, a = rng.normal(size=5), rng.normal(size=3), rng.normal(size=4) * 0.1, rng.normal(size=3)
    n = 2000 if quick else 20000
    report("forward, one robot", median_time(lambda: model.forward(q, xv, u), n) * 1e6, "us")
    report("inverse, one robot", median_time(lambda: model.inverse(q, xv, a), n) * 1e6, "us")
    exact = ExactModel()
    report("forward, exact model, one robot", median_time(lambda: exact.forward(q, xv, u), n) * 1e6, "us")
    for substeps in (1, 2, 4):
        s = sim.build("table3", substeps=substeps)
        per_step = median_time(s.step, n // 10)
        report(f"control step, one robot, {substeps} RK4 substep(s), {s.backend} backend, one per call",
               per_step * 1e6, "us")
        report("  wall time per simulated second", per_step / s.period * 1e3, "ms")
    s = sim.build("table3")
    periods = 500
    per_step = median_time(lambda: s.step(periods), 5 if quick else 20) / periods
    report(f"control step, one robot, 1 RK4 substep, {s.backend} backend, {periods} per call", per_step * 1e6, "us")
    report("  wall time per simulated second", per_step / s.period * 1e3, "ms")
    s = sim.build("table3", backend="python")
    per_step = median_time(s.step, n // 10)
    report("control step, one robot, 1 RK4 substep(s), python backend", per_step * 1e6, "us")
    report("  wall time per simulated second", per_step / s.period * 1e3, "ms")


def bench_fleet(report: Report, quick: bool = False, substeps: int = 1) -> None:
    """Fleets stepped as one batch, one period per call (the server) and 50 per call (a
    simulated second, as ``simulate`` steps): time per robot-step and the real-time factor."""
    sizes = FLEET_SIZES[:-1] if quick else FLEET_SIZES
    runs = [(n_robots, "auto", 1) for n_robots in sizes] + [(n_robots, "auto", 50) for n_robots in sizes]
    runs.append((1000, "python", 1))
    for n_robots, backend, per_call in runs:
        s = sim.build("table3", n_robots=n_robots, substeps=substeps, backend=backend)
        calls = max(3, min(200, 20000 // (n_robots * per_call)))
        per_step = median_time(lambda s=s, per_call=per_call: s.step(per_call), calls, repeat=5) / per_call
        name = f"fleet of {n_robots}" + (", python backend" if backend == "python" else "") + f", {per_call} per call"
        report(f"{name}: per robot-step ({substeps} substep, {s.backend})", per_step / n_robots * 1e6, "us")
        report(f"{name}: simulated seconds per wall second", s.period / per_step, "x")
        report(f"{name}: wall time per robot per simulated second", per_step / s.period / n_robots * 1e6, "us")


def bench_accuracy(report: Report, quick: bool = False) -> None:
    """Table 3 over 60 s: position error against a 16-substep RK4 reference (RK4 error ~ h^4)."""
    duration = 10.0 if quick else 60.0
    reference = sim.run(sim.build("table3", substeps=16), duration)
    for substeps in (1, 2, 4):
        run = sim.run(sim.build("table3", substeps=substeps), duration)
        error = float(np.hypot(*(run.q[:, :2] - reference.q[:, :2]).T).max())
        report(f"table3 {duration:g} s, {substeps} substep(s): max position error", error, "m")


SECTIONS = ("model", "fleet", "accuracy", "mujoco", "zenoh", "learning", "recording")


def run(report: Report, quick: bool = False, sections: tuple[str, ...] = SECTIONS) -> None:
    """Run the chosen sections, reporting each figure as it is measured."""
    if "model" in sections:
        bench_model(report, quick)
    if "fleet" in sections:
        bench_fleet(report, quick)
    if "accuracy" in sections:
        bench_accuracy(report, quick)
    if "mujoco" in sections:
        from twin.bench import against_mujoco, mujoco_robot

        try:
            mujoco_robot.require()
        except mujoco_robot.MujocoMissingError as exc:
            report(f"mujoco section skipped: {exc}", math.nan, "")
        else:
            against_mujoco.run(report, quick)
    if "zenoh" in sections:
        try:
            from twin.bench import network
        except ImportError as exc:  # the server's benchmarks live beside the server
            report(f"zenoh benchmarks unavailable ({exc})", math.nan, "")
        else:
            network.run(report)
    if "learning" in sections:
        try:
            from twin.bench import learning
        except ImportError as exc:  # learning sits above the simulator, beside the server
            report(f"learning benchmarks unavailable ({exc})", math.nan, "")
        else:
            learning.run(report, quick)
    if "recording" in sections:
        from twin.bench import recording

        recording.run(report, quick)
