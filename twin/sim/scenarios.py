"""Scenarios: the conditions of a run, the paper's Section 6 among them, and building a simulation.

:data:`SCENARIOS` holds the paper's two runs (``table2``: Section 6.1's simulation,
``table3``: Section 6.2's experiment); :func:`scenario` also makes one of any trajectory of
:mod:`twin.model.trajectory`; :func:`build` turns a scenario into a :class:`twin.sim.Simulation`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from twin.model import trajectory
from twin.model.control import Gains, ResolvedAccelerationController
from twin.model.models import make_model
from twin.model.params import RobotParams
from twin.sim.simulation import Simulation

__all__ = ["SCENARIOS", "Scenario", "ScenarioError", "build", "scenario"]


class ScenarioError(ValueError):
    """An unknown scenario name."""


@dataclass(frozen=True)
class Scenario:
    """The conditions of a run: what to track, the robot, the controller, where it starts."""

    name: str
    trajectory: trajectory.Trajectory
    plant_params: RobotParams = field(default_factory=RobotParams)
    controller_params: RobotParams = field(default_factory=RobotParams)
    kp: tuple[float, float, float] = (1.69, 1.69, 1.69)
    kv: tuple[float, float, float] = (2.6, 2.6, 2.6)
    q0: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)
    xv0: tuple[float, float, float] = (0.0, 0.0, 0.0)
    duration: float = 60.0
    period: float = 0.02
    description: str = ""


def _paper_scenarios() -> dict[str, Scenario]:
    unit_gain = RobotParams(k1=1.0, k2=1.0)
    half_pi = math.pi / 2
    return {
        "table2": Scenario(
            "table2", trajectory.Table2(), unit_gain, unit_gain, (1.0, 1.0, 1.0), (2.0, 2.0, 2.0),
            (0.0, 0.0, half_pi, half_pi, half_pi), duration=30.0,
            description="Section 6.1 simulation: Table 2's straight line, k1 = k2 = 1, Kv = 2, Kp = 1",
        ),
        "table3": Scenario(
            "table3", trajectory.Table3(), RobotParams(), RobotParams(), (1.69, 1.69, 1.69), (2.6, 2.6, 2.6),
            duration=60.0,
            description="Section 6.2 experiment: Table 3's quarter circles, Table 1, Kv = 2.6, Kp = 1.69",
        ),
    }


SCENARIOS: dict[str, Scenario] = _paper_scenarios()


def scenario(name: str) -> Scenario:
    """The scenario ``name``: ``table2``, ``table3``, or any trajectory of :mod:`twin.model.trajectory`
    run from rest at its start pose with Table 1's robot and Section 6.2's gains."""
    if name in SCENARIOS:
        return SCENARIOS[name]
    if name in trajectory.TRAJECTORIES:
        traj = trajectory.make(name)
        x, y, phi = traj.start_pose().tolist()
        return Scenario(name, traj, q0=(x, y, phi, phi, phi), duration=float(traj.nominal_duration),
                        description=f"{name} with default parameters, Table 1 robot, Section 6.2 gains")
    known = ", ".join([*SCENARIOS, *(n for n in trajectory.TRAJECTORIES if n not in SCENARIOS)])
    raise ScenarioError(f"unknown scenario {name!r}; known: {known}")


def build(
    spec: Scenario | str,
    *,
    plant: str = "paper",
    controller: str = "paper",
    plant_params: RobotParams | None = None,
    controller_params: RobotParams | None = None,
    kp: Any = None,
    kv: Any = None,
    substeps: int = 1,
    n_robots: int | None = None,
    backend: str = "auto",
) -> Simulation:
    """A :class:`Simulation` of a scenario, with optional overrides.

    ``plant`` and ``controller`` name the models (see :data:`twin.model.MODELS`);
    ``n_robots`` makes a fleet of identical robots starting at the scenario's pose;
    ``backend`` as in :class:`Simulation`. Gains that make the sampled loop unstable at the
    scenario's period are refused (:meth:`twin.model.control.Gains.sampled`, ``GainError``).
    """
    sc = scenario(spec) if isinstance(spec, str) else spec
    sc = replace(sc, kp=sc.kp if kp is None else kp, kv=sc.kv if kv is None else kv)
    plant_model = make_model(plant, plant_params or sc.plant_params)
    ctrl_model = make_model(controller, controller_params or sc.controller_params)
    q0 = np.asarray(sc.q0, dtype=float)
    xv0 = np.asarray(sc.xv0, dtype=float)
    if n_robots is not None:
        q0 = np.tile(q0, (n_robots, 1))
        xv0 = np.tile(xv0, (n_robots, 1))
    gains = Gains(sc.kp, sc.kv)
    gains.sampled(sc.period)
    return Simulation(plant_model, ResolvedAccelerationController(ctrl_model, gains), sc.trajectory, q0, xv0,
                      period=sc.period, substeps=substeps, backend=backend)
