"""The paper's plant against the exact plant: one scenario on both, and the model error.

The same controller (the paper's model by default) drives both plants through the same
scenario. :class:`Comparison` holds both runs and tells how far apart they end up (pose,
caster angles, torques), how well each tracks, and the paper model's error along the exact
run: at every sampling instant, for the torques applied there, the acceleration the paper's
model predicts against the exact model's.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from twin import sim
from twin.model import kinematics, trajectory
from twin.model.exact import ExactModel
from twin.model.paper import PaperModel
from twin.model.params import RobotParams

__all__ = ["COLUMNS", "Comparison", "compare", "model_error", "scaled_scenario"]

COLUMNS = (
    "t",
    "dx", "dy", "dphi", "dphi1", "dphi2",  # exact-plant run minus paper-plant run [m, m, rad x3]
    "dur1", "dul1", "dur2", "dul2",  # torque difference [N m]
    "ex_paper", "ey_paper", "ephi_paper", "ex_exact", "ey_exact", "ephi_exact",  # tracking errors
    "ax_paper", "ay_paper", "aphi_paper", "ax_exact", "ay_exact", "aphi_exact",  # model accelerations
)


def _wrap(angle: np.ndarray) -> np.ndarray:
    """An angle difference brought into (-pi, pi] [rad]."""
    return np.pi - np.mod(np.pi - angle, 2 * np.pi)


def model_error(params: RobotParams, q: np.ndarray, xv: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Accelerations (..., 3) the paper's model and the exact model give for states q (..., 5),
    xv (..., 3) and torques u (..., 4): (a_paper, a_exact) [m/s^2, m/s^2, rad/s^2]."""
    return PaperModel(params).forward(q, xv, u), ExactModel(params).forward(q, xv, u)


@dataclass
class Comparison:
    """Two runs of one scenario and the paper model's error along the exact one.

    ``params`` are the plants' parameters; ``paper`` and ``exact`` the runs on each plant
    (same instants); ``a_paper`` and ``a_exact`` (K+1, 3) the accelerations each model gives
    for the exact run's state and applied torques at each instant.
    """

    name: str
    controller: str
    params: RobotParams
    paper: sim.Run
    exact: sim.Run
    a_paper: np.ndarray
    a_exact: np.ndarray

    @property
    def pose_difference(self) -> np.ndarray:
        """Exact-plant minus paper-plant pose (K+1, 5) [m, m, rad, rad, rad], angles wrapped."""
        d = self.exact.q - self.paper.q
        d[:, 2:] = _wrap(d[:, 2:])
        return d

    @property
    def torque_difference(self) -> np.ndarray:
        """Exact-plant minus paper-plant torques (K+1, 4) [N m]."""
        return self.exact.u - self.paper.u

    @property
    def acceleration_error(self) -> np.ndarray:
        """a_paper - a_exact (K+1, 3) along the exact run [m/s^2, m/s^2, rad/s^2]."""
        return self.a_paper - self.a_exact

    def summary(self) -> dict[str, Any]:
        """Max |.| of the differences, each run's max and final tracking error, the model error's
        max and RMS (with the RMS acceleration for scale), the largest caster rates [rad/s]."""
        err = self.acceleration_error
        return {
            "max_pose_difference": np.abs(self.pose_difference).max(axis=0).tolist(),
            "max_torque_difference": np.abs(self.torque_difference).max(axis=0).tolist(),
            "max_error_paper_plant": np.abs(self.paper.e).max(axis=0).tolist(),
            "max_error_exact_plant": np.abs(self.exact.e).max(axis=0).tolist(),
            "final_error_paper_plant": self.paper.e[-1].tolist(),
            "final_error_exact_plant": self.exact.e[-1].tolist(),
            "max_model_error": np.abs(err).max(axis=0).tolist(),
            "rms_model_error": np.sqrt(np.mean(err**2, axis=0)).tolist(),
            "rms_acceleration": np.sqrt(np.mean(self.a_exact**2, axis=0)).tolist(),
            "max_caster_rate": np.abs(kinematics.caster_rates(self.params, self.exact.q, self.exact.xv)).max(axis=1)
            .tolist(),
        }

    def format(self) -> str:
        """The summary as a table."""
        s = self.summary()

        def row(label: str, values: list[float]) -> str:
            return f"{label:32}" + "".join(f"{v:13.4g}" for v in values)

        pose = s["max_pose_difference"]
        return "\n".join([
            f"{self.name}: {self.exact.t[-1]:.2f} s at T = {self.exact.period * 1e3:g} ms, controller "
            f"{self.controller}, on the paper plant and on the exact plant",
            f"{'':32}{'x [m]':>13}{'y [m]':>13}{'phi [rad]':>13}",
            row("max |e|, paper plant", s["max_error_paper_plant"]),
            row("max |e|, exact plant", s["max_error_exact_plant"]),
            row("final e, paper plant", s["final_error_paper_plant"]),
            row("final e, exact plant", s["final_error_exact_plant"]),
            row("max |exact - paper| pose", pose[:3]),
            f"{'':32}{'phi1 [rad]':>13}{'phi2 [rad]':>13}",
            row("max |exact - paper| caster", pose[3:]),
            row("max |phi_i'| exact run [rad/s]", s["max_caster_rate"]),
            f"{'':32}{'u_r1':>13}{'u_l1':>13}{'u_r2':>13}{'u_l2':>13}",
            row("max |exact - paper| u [N m]", s["max_torque_difference"]),
            "model error along the exact run, a_paper - a_exact for the applied torques:",
            f"{'':32}{'x [m/s2]':>13}{'y [m/s2]':>13}{'phi [rad/s2]':>13}",
            row("max |a_paper - a_exact|", s["max_model_error"]),
            row("rms (a_paper - a_exact)", s["rms_model_error"]),
            row("rms a_exact (for scale)", s["rms_acceleration"]),
        ])

    def write_csv(self, path: str | Path) -> None:
        """One row per sampling instant, columns :data:`COLUMNS`."""
        data = np.column_stack([self.exact.t, self.pose_difference, self.torque_difference, self.paper.e, self.exact.e,
                                self.a_paper, self.a_exact])
        with open(path, "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(COLUMNS)
            writer.writerows([[repr(float(v)) for v in row] for row in data])


def scaled_scenario(name: str, speed: float = 1.0) -> sim.Scenario:
    """Scenario ``name`` with its trajectory run ``speed`` times as fast (same path, duration / speed)."""
    sc = sim.scenario(name)
    if speed == 1.0:
        return sc
    traj = trajectory.TimeScaled(sc.trajectory, speed)
    return replace(sc, name=f"{sc.name} x{speed:g}", trajectory=traj, duration=sc.duration / speed)


def compare(
    scenario: sim.Scenario,
    duration: float | None = None,
    *,
    controller: str = "paper",
    plant_params: RobotParams | None = None,
    controller_params: RobotParams | None = None,
    kp: Any = None,
    kv: Any = None,
    substeps: int = 1,
    runner: Any = sim.run,
) -> Comparison:
    """Run ``scenario`` on both plants with the same controller and compare (see :class:`Comparison`).

    ``runner(simulation, duration)`` steps a simulation and returns its :class:`~twin.sim.Run`.
    """
    duration = scenario.duration if duration is None else duration
    runs = {}
    for plant in ("paper", "exact"):
        simulation = sim.build(scenario, plant=plant, controller=controller, plant_params=plant_params,
                               controller_params=controller_params, kp=kp, kv=kv, substeps=substeps)
        runs[plant] = runner(simulation, duration)
        runs[plant].scenario = scenario.name
    exact, params = runs["exact"], plant_params or scenario.plant_params
    a_paper, a_exact = model_error(params, exact.q, exact.xv, exact.u)
    return Comparison(scenario.name, controller, params, runs["paper"], exact, a_paper, a_exact)
