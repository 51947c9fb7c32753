"""The ``mujoco`` section of ``omnitwin bench``: the twin and MuJoCo, measured side by side.

Both simulate Table 3 on this robot (:mod:`twin.assets.mjcf` for MuJoCo), in this process,
in interleaved rounds (each round times every contender once, so a change in the machine's
load hits them alike); figures are medians over the rounds and ratios are of those medians.

- The twin: the exact plant under the paper's controller, closed loop, 1 RK4 substep per
  20 ms period, compiled backend: one robot stepped a whole run per call (``simulate``,
  :func:`twin.sim.run`) and one period per call (the real-time server), a fleet a simulated second
  per call, on every core (the parallel kernel) and on one (the serial one).
- MuJoCo: the robot driven open loop by the twin's recorded torques (no controller at all,
  which only flatters MuJoCo), at the MJCF's step (:data:`twin.assets.mjcf.TIMESTEP`), in
  MuJoCo's own C loop (``mujoco.rollout``): one robot, and the fleet on one thread and on
  as many as the machine has cores.
- Accuracy, against the exact plant with 16 RK4 substeps per period: the twin's closed loop
  (the position error of its 1-substep run), and both simulators' open-loop replay of the
  reference's torques (the position error of the replayed path): the same test for both.
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable

import numpy as np

from twin import sim
from twin.bench.mujoco_robot import MujocoRobot

__all__ = ["FLEET", "QUICK_FLEET", "run"]

FLEET = 1000
"""Robots in the fleet both simulators step (a simulated second per call)."""
QUICK_FLEET = 100
"""The same, with ``--quick``."""

Report = Callable[[str, float, str], None]


def _timed(fn: Callable[[], object]) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def _interleaved(contenders: dict[str, Callable[[], object]], rounds: int) -> dict[str, float]:
    """Median wall time [s] of each contender over ``rounds`` rounds, each round calling every
    contender once, in turn (after one warm-up call each)."""
    for fn in contenders.values():
        fn()
    times: dict[str, list[float]] = {name: [] for name in contenders}
    for _ in range(rounds):
        for name, fn in contenders.items():
            times[name].append(_timed(fn))
    return {name: statistics.median(values) for name, values in times.items()}


def _max_position_error(q: np.ndarray, reference: np.ndarray) -> float:
    return float(np.hypot(*(q[:, :2] - reference[:, :2]).T).max())


def _replay_twin(reference: sim.Run) -> np.ndarray:
    """The exact plant, 1 RK4 substep, driven open loop by the reference's torques: poses (K+1, 5)."""
    s = sim.build("table3", plant="exact")
    poses = [s.state[:5]]
    for u in reference.u[:-1]:
        s.advance(list(u))
        poses.append(s.state[:5])
    return np.array(poses)


def run(report: Report, quick: bool = False) -> None:
    """Measure, then report each figure and the ratios."""
    duration = 4.0 if quick else 60.0  # the one-robot run and the accuracy run [s]
    fleet = QUICK_FLEET if quick else FLEET
    rounds = 3 if quick else 7
    cores = os.cpu_count() or 1
    reference = sim.run(sim.build("table3", plant="exact", substeps=16), duration)
    periods = len(reference.t) - 1

    robot = MujocoRobot()
    steps = robot.steps_per(reference.period)
    robot.put(reference.q[0], reference.xv[0])
    mujoco_poses = robot.replay(reference.u[:-1], reference.period)
    robot.put(reference.q[0], reference.xv[0])
    start = robot.state()
    controls = np.repeat(reference.u[:-1], steps, axis=0)[None]  # (1, steps per run, 4), held per period
    second = round(1.0 / reference.period)  # periods in a simulated second
    fleet_controls = np.ascontiguousarray(controls[:, :second * steps])
    fleet_start = np.tile(start, (fleet, 1))
    one_out = np.empty((1, controls.shape[1], start.size))
    fleet_out = np.empty((fleet, fleet_controls.shape[1], start.size))

    one = sim.build("table3", plant="exact")
    stepped = sim.build("table3", plant="exact")
    many = sim.build("table3", plant="exact", n_robots=fleet)
    serial = sim.build("table3", plant="exact", n_robots=fleet)
    serial.parallel = False
    q0 = np.asarray(sim.scenario("table3").q0)

    def one_twin() -> None:
        one.restart(q0)
        one.step(periods)

    def one_twin_stepped() -> None:
        stepped.restart(q0)
        for _ in range(periods):
            stepped.step()

    contenders = {
        "twin, one robot, a run per call": one_twin,
        "twin, one robot, a period per call": one_twin_stepped,
        "mujoco, one robot": lambda: robot.rollout(start[None], controls, state=one_out),
        "twin, fleet, parallel": lambda: many.step(second),
        "twin, fleet, serial": lambda: serial.step(second),
        "mujoco, fleet, 1 thread": lambda: robot.rollout(fleet_start, fleet_controls, state=fleet_out),
    }
    if cores > 1:
        contenders[f"mujoco, fleet, {cores} threads"] = lambda: robot.rollout(fleet_start, fleet_controls, cores,
                                                                              state=fleet_out)
    medians = _interleaved(contenders, rounds)

    per_second = {name: t / duration for name, t in medians.items() if "one robot" in name}
    per_robot = {name: t / fleet for name, t in medians.items() if "fleet" in name}  # a simulated second each
    report(f"mujoco {robot.mujoco.__version__}, step {robot.timestep * 1e3:g} ms; twin: exact plant, closed loop, "
           f"1 RK4 substep; {rounds} interleaved rounds, medians", float("nan"), "")
    for name, value in per_second.items():
        report(f"{name}: wall time per simulated second", value * 1e3, "ms")
    mujoco_one = per_second["mujoco, one robot"]
    report("  ratio, one robot: mujoco / twin, a run per call", mujoco_one / per_second[
        "twin, one robot, a run per call"], "x")
    report("  ratio, one robot: mujoco / twin, a period per call", mujoco_one / per_second[
        "twin, one robot, a period per call"], "x")
    for name, value in per_robot.items():
        report(f"{name} of {fleet}: wall time per robot per simulated second", value * 1e6, "us")
    twin_best = min(value for name, value in per_robot.items() if name.startswith("twin"))
    mujoco_best = min(value for name, value in per_robot.items() if name.startswith("mujoco"))
    report(f"  ratio, fleet of {fleet}: mujoco's fastest / the twin's fastest", mujoco_best / twin_best, "x")
    report(f"  ratio, fleet of {fleet}, one thread each: mujoco / twin", per_robot["mujoco, fleet, 1 thread"]
           / per_robot["twin, fleet, serial"], "x")
    if cores > 1:
        report(f"  ratio, fleet of {fleet}, {cores} threads each: mujoco / twin",
               per_robot[f"mujoco, fleet, {cores} threads"] / per_robot["twin, fleet, parallel"], "x")
    report(f"  twin's fleet: serial / parallel ({cores} cores)", per_robot["twin, fleet, serial"]
           / per_robot["twin, fleet, parallel"], "x")

    closed = sim.run(sim.build("table3", plant="exact"), duration)
    report(f"accuracy over {duration:g} s against 16 substeps: twin, closed loop, 1 substep: max position error",
           _max_position_error(closed.q, reference.q), "m")
    report("  twin, open-loop replay of the reference's torques, 1 substep",
           _max_position_error(_replay_twin(reference), reference.q), "m")
    report(f"  mujoco, open-loop replay of the reference's torques, {robot.timestep * 1e3:g} ms step",
           _max_position_error(mujoco_poses, reference.q), "m")
