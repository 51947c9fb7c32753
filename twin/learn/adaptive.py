"""Adaptive control: the resolved acceleration controller on the online estimate.

:class:`AdaptiveSimulation` is a :class:`twin.sim.Simulation` whose controller's model is,
from each sampling instant on, the machine model (:class:`twin.model.machine.MachineModel`)
with the parameters a :class:`twin.learn.rls.RecursiveEstimator` per robot has estimated from
every period so far: certainty equivalence (docs/learning.md section 7). The estimator reads
what the plant did over each period: the state at its two ends and the torques it was given
(the controller's, or another's through :meth:`advance`, as in hardware mode).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from twin.learn.regressor import platform_frame
from twin.learn.rls import FORGETTING_TIME, RecursiveEstimator, Residual
from twin.model.machine import MachineModel
from twin.model.params import RobotParams
from twin.sim.simulation import Simulation

__all__ = ["AdaptiveSimulation", "adaptive"]


class AdaptiveSimulation(Simulation):
    """A simulation whose controller adapts (see the module docstring).

    As :class:`twin.sim.Simulation`, plus ``params``: the controller's starting parameters
    (Table 1's, say: what it believes before it learns; also the geometry and gain factors of
    its model), ``casters``, ``friction`` and ``forgetting_time`` for the estimators. The
    controller given is used for its gains; its model is replaced at once by the machine
    model of ``params``. ``estimators`` holds one estimator per robot, ``residuals`` the
    latest residual of each (None before the first period); with ``keep_history``,
    ``history`` gets every robot's estimate (N, 14) after each period. ``adapting`` False
    stops giving the controller the estimate (the estimators keep learning): another model
    set with :meth:`set_controller_model` then stays.
    """

    def __init__(self, plant: Any, controller: Any, trajectory: Any, q0: np.ndarray, xv0: np.ndarray | None = None,
                 period: float = 0.02, substeps: int = 1, backend: str = "python", *,
                 params: RobotParams = RobotParams(), casters: str = "exact", friction: bool = False,
                 forgetting_time: float = FORGETTING_TIME, keep_history: bool = False, **kwargs: Any) -> None:
        super().__init__(plant, controller, trajectory, q0, xv0, period, substeps, backend, **kwargs)
        self.params, self.casters = params, casters
        self.estimators = [RecursiveEstimator(params, self.period, casters, friction, forgetting_time)
                           for _ in range(self.n_robots)]
        self.residuals: list[Residual | None] = [None] * self.n_robots
        self.history: list[np.ndarray] | None = [] if keep_history else None
        self.adapting = True
        self._adopt()

    def _adopt(self) -> None:
        theta = np.array([e.theta for e in self.estimators])
        self.set_controller_model(MachineModel(self.params, casters=self.casters,
                                               theta=theta[0] if self.single else theta))  # one robot: floats

    def advance(self, u: Sequence[Any]) -> None:
        """One period with torques u held, then every estimator's update and the controller's new model."""
        before = self.state.reshape(self.n_robots, 12)
        held = self.held
        super().advance(u)
        after = self.state.reshape(self.n_robots, 12)
        torques = np.clip(np.array(np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in u))).reshape(4, -1),
                          -self.torque_limit, self.torque_limit)
        ends = [platform_frame(y[:, :5], y[:, 5:8]) for y in (before, after)]
        for i, estimator in enumerate(self.estimators):
            if held[i]:
                continue
            b = [*ends[0][0][i].tolist(), *ends[0][1][i].tolist()]
            a = [*ends[1][0][i].tolist(), *ends[1][1][i].tolist()]
            self.residuals[i] = estimator.update(b, a, torques[:, i % torques.shape[1]].tolist())
        if self.history is not None:
            self.history.append(np.array([e.theta for e in self.estimators]))
        if self.adapting:
            self._adopt()


def adaptive(simulation: Simulation, params: RobotParams, **options: Any) -> AdaptiveSimulation:
    """An :class:`AdaptiveSimulation` of ``simulation``'s plant, trajectories, state, period,
    substeps, torque limit and gains, starting from ``params`` (``options``: ``casters``,
    ``friction``, ``forgetting_time``), on the python backend."""
    state = simulation.state.reshape(simulation.n_robots, 12)
    q0, xv0 = state[:, :5], state[:, 5:8]
    if not simulation.fleet:
        q0, xv0 = q0[0], xv0[0]
    trajectories = simulation.trajectories if simulation.fleet else simulation.trajectories[0]
    return AdaptiveSimulation(simulation.plant, simulation.controller, trajectories, q0, xv0, simulation.period,
                              simulation.substeps, "python", torque_limit=simulation.torque_limit, params=params,
                              **options)
