"""The fleet a server steps: one simulation of every robot, and each robot's settings.

:class:`Fleet` turns a :class:`twin.service.ServerConfig` into one
:class:`twin.sim.Simulation` of every robot (q0 of shape (N, 5): the simulator runs a fleet
of one on its faster float path) and applies the per-robot commands to it. It is touched only
by the server's loop thread.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from twin import protocol, sim
from twin.learn.adaptive import AdaptiveSimulation, adaptive
from twin.learn.rls import RecursiveEstimator
from twin.model import trajectory as trajectories
from twin.model.control import Gains, ResolvedAccelerationController
from twin.model.dynamics import Model
from twin.model.limits import Envelope, check_period
from twin.model.machine import MachineModel
from twin.model.models import make_model
from twin.model.params import RobotParams
from twin.model.velocity import TIME_TOLERANCE, BodyState, Shaping, VelocityReference
from twin.service.config import ServerConfig

__all__ = ["ADAPTIVE_CONTROLLER_PARAMS", "Fleet", "RefusedError"]

ADAPTIVE_CONTROLLER_PARAMS = ("m", "I", "m1", "I1", "Iw1", "m2", "I2", "Iw2")
"""The controller parameters a ``params`` command may change under the adaptive controller:
its estimator starts again from them. Its geometry and gain factors (L, s, sg, d, r, k) are
the model's own, not estimated, and are kept."""


class RefusedError(ValueError):
    """A command that is well formed but cannot be applied as it stands: refused, nothing changed."""


class Fleet:
    """The simulation of every robot and each robot's settings; touched only by the loop.

    The simulation is always built as a fleet (q0 of shape (N, 5)), so its outputs carry the
    robot axis; :class:`twin.sim.Simulation` runs a fleet of one on its faster float path.

    Faults: after every step :meth:`check` holds any robot that left ``envelope`` (diverged)
    where it was before that step, and ``faults[i]`` says why; its torques read 0 (the drives
    are stopped) and it does not move until a reset. The gains are checked against the period
    (:meth:`twin.model.control.Gains.sampled`); ``warnings`` holds what the initial ones drew.
    """

    def __init__(self, config: ServerConfig, ids: list[str], envelope: Envelope | None = None) -> None:
        sc = sim.scenario(config.scenario)
        self.scenario = sc
        self.ids = ids
        n = len(ids)
        period = check_period(sc.period if config.period is None else config.period)
        gains = Gains(sc.kp if config.kp is None else config.kp, sc.kv if config.kv is None else config.kv)
        self.warnings = gains.sampled(period)
        self.kp = np.tile(gains.kp, (n, 1))
        self.kv = np.tile(gains.kv, (n, 1))
        self.plant_params = [config.plant_params or sc.plant_params] * n
        self.controller_params = [config.controller_params or sc.controller_params] * n
        self.plant_name, self.controller_name = config.plant, config.controller
        self.machine = config.machine
        cols = math.ceil(math.sqrt(n))
        offsets = config.spacing * np.array([[i % cols, i // cols] for i in range(n)], dtype=float)
        self.q0 = np.tile(np.asarray(sc.q0, dtype=float), (n, 1))
        self.q0[:, :2] += offsets
        self.xv0 = np.tile(np.asarray(sc.xv0, dtype=float), (n, 1))
        start = sc.trajectory.start_pose()
        trajs: list[trajectories.Trajectory] = []
        self.trajectory_info: list[dict[str, Any]] = []
        for off in offsets:
            if np.any(off):
                origin = (float(start[0] + off[0]), float(start[1] + off[1]), float(start[2]))
                trajs.append(trajectories.Anchored(sc.trajectory, 0.0, origin))
            else:
                origin = tuple(float(v) for v in start)
                trajs.append(sc.trajectory)  # one shared object: its desired values are computed once
            info = {**sc.trajectory.to_dict(), "frame": "world", "t0": 0.0, "origin": list(origin)}
            self.trajectory_info.append(info)
        adapting = config.controller == "adaptive"
        controller = ResolvedAccelerationController(
            self._model("exact" if adapting else config.controller, self.controller_params), Gains(self.kp, self.kv))
        self.sim = sim.Simulation(
            self._plant(config.plant, self.plant_params), controller, trajs, self.q0, self.xv0,
            period=period, substeps=config.substeps,
        )
        if adapting:  # the exact model on each robot's online estimate, from the controller's parameters
            self.sim = adaptive(self.sim, self.controller_params[0])
        self.envelope = envelope or Envelope()
        self.deadman = config.deadman
        self.shaping = Shaping()
        self.motion = ["trajectory"] * n  # per robot: protocol.MOTIONS
        self.velocity: list[VelocityReference | None] = [None] * n  # the reference of velocity mode
        self.stop_at = np.full(n, math.inf)  # when each robot's deadman runs out [s] (inf: trajectory mode)
        self.faults = [""] * n
        self._changes = 0
        self._cache: tuple[tuple[int, int], sim.Sample] | None = None

    @property
    def period(self) -> float:
        return self.sim.period

    @staticmethod
    def _model(name: str, params: list[RobotParams]) -> Model:
        """One model for the fleet: shared parameters when every robot has the same (faster)."""
        return make_model(name, params[0] if len(set(params)) == 1 else params)

    def _plant(self, name: str, params: list[RobotParams]) -> Model:
        """The fleet's plant: the model ``name``, or with a machine the machine model of its casters."""
        if self.machine is None:
            return self._model(name, params)
        return MachineModel(params[0] if len(set(params)) == 1 else params, self.machine, casters=name)

    def sample(self) -> sim.Sample:
        """The current instant, read-only, robot axis first; computed once per step or change."""
        key = (self.sim.k, self._changes)
        if self._cache is None or self._cache[0] != key:
            raw = self.sim.observe()
            held = self.sim.held
            if held.any():  # a stopped robot's drives deliver nothing
                u = raw.u.copy()
                u[held] = 0.0
                raw = raw._replace(u=u)
            for a in raw[2:]:
                a.setflags(write=False)
            self._cache = (key, raw)
        return self._cache[1]

    def check(self) -> list[int]:
        """Hold every robot that left the envelope at this instant (where it was one step
        before), and say why in ``faults``; returns the indices newly faulted."""
        s = self.sample()
        outside = self.envelope.outside(s.q, s.xv, s.w, s.u) & ~self.sim.held
        if not outside.any():
            return []
        newly = [int(i) for i in np.flatnonzero(outside)]
        for i in newly:
            reason = self.envelope.reason(s.q[i], s.xv[i], s.w[i], s.u[i]) or "diverged"
            self.faults[i] = f"{reason} (at t = {s.t:g} s; stopped where it was at t = {s.t - self.period:g} s)"
        self.sim.hold(newly, restore=True)
        self._changes += 1
        return newly

    # -- per-robot commands: each validates everything before it changes anything ------------

    def reset(self, i: int, cmd: protocol.Reset) -> dict[str, Any]:
        """Put robot i at q0, xv0; in velocity mode its reference starts again there, shaped to rest."""
        q0 = self.q0[i] if cmd.q0 is None else np.array(cmd.q0)
        xv0 = self.xv0[i] if cmd.xv0 is None else np.array(cmd.xv0)
        self.sim.reset(q0, xv0, robots=[i])
        self.sim.hold([i], held=False)  # a reset recovers a faulted robot
        self.faults[i] = ""
        if self.motion[i] == "velocity":
            self._drive(i, BodyState.from_world(q0[:3], xv0, np.zeros(3)), (0.0, 0.0, 0.0), 0.0)
        self._changes += 1
        return {"q": q0.tolist(), "xv": xv0.tolist()}

    def set_velocity(self, i: int, cmd: protocol.SetVelocity) -> dict[str, Any]:
        """Velocity mode for robot i (:mod:`twin.model.velocity`): already in it, the new reference
        continues the current one exactly (pose, body velocity and acceleration at this instant);
        coming from a trajectory, it starts where the robot is, at its pose and velocity (so the
        controller's error starts at zero), with the old reference's acceleration (within the
        shaping limits: the feedforward goes on smoothly)."""
        t = self.sim.t
        current = self.velocity[i]
        if current is not None:
            start = current.state_at(t)
        else:
            s = self.sample()
            start = BodyState.from_world(s.q[i, :3], s.xv[i], s.xad[i])
            limit = np.array(self.shaping.acceleration)
            start = BodyState(start.pose, start.velocity, np.clip(start.acceleration, -limit, limit))
        deadman = self.deadman if cmd.deadman is None else cmd.deadman
        ref = self._drive(i, start, (cmd.vx, cmd.vy, cmd.wz), deadman)
        self._changes += 1
        return {"motion": "velocity", "velocity": list(ref.command), "deadman": deadman, "stop": ref.stop}

    def _drive(self, i: int, start: BodyState, command: tuple[float, float, float], deadman: float
               ) -> VelocityReference:
        """Robot i tracks a velocity reference from ``start`` now, to ``command``, to rest after ``deadman`` [s]."""
        t = self.sim.t
        ref = VelocityReference.make(t, start, command, t + deadman, self.shaping)
        self.sim.set_trajectory(ref, robots=[i])
        self.velocity[i], self.motion[i], self.stop_at[i] = ref, "velocity", ref.stop
        self.trajectory_info[i] = {**ref.to_dict(), "t0": t, "origin": start.pose.tolist()}
        return ref

    def deadman_out(self, t: float) -> np.ndarray:
        """Which robots (bool (N,)) are in velocity mode with their deadman run out at time ``t`` [s]."""
        return self.stop_at <= t + TIME_TOLERANCE

    def set_trajectory(self, i: int, cmd: protocol.SetTrajectory) -> dict[str, Any]:
        base = cmd.trajectory
        if cmd.frame == "robot":
            origin = tuple(float(v) for v in self.sample().q[i, :3])
        else:
            origin = tuple(float(v) for v in base.start_pose())
        t0 = self.sim.t
        self.sim.set_trajectory(trajectories.Anchored(base, t0, origin), robots=[i])
        self.velocity[i], self.motion[i], self.stop_at[i] = None, "trajectory", math.inf
        self._changes += 1
        self.trajectory_info[i] = {**cmd.to_payload(), "t0": t0, "origin": list(origin)}
        return {"trajectory": self.trajectory_info[i]}

    def set_gains(self, i: int, cmd: protocol.SetGains) -> dict[str, Any]:
        kp, kv = self.kp.copy(), self.kv.copy()
        if cmd.kp is not None:
            kp[i] = cmd.kp
        if cmd.kv is not None:
            kv[i] = cmd.kv
        warnings = Gains(kp[i], kv[i]).sampled(self.period)  # GainError (refused) if unstable
        self.sim.set_gains(Gains(kp, kv))
        self.kp, self.kv = kp, kv
        self._changes += 1
        return {"gains": self.gains(i), **({"warnings": warnings} if warnings else {})}

    def set_params(self, i: int, cmd: protocol.SetParams) -> dict[str, Any]:
        if self.controller_name == "adaptive":
            now = self.controller_params[i]
            kept = sorted(name for name, value in cmd.changes("controller").items()
                          if name not in ADAPTIVE_CONTROLLER_PARAMS and value != getattr(now, name))
            if kept:
                raise RefusedError(f"controller.{kept[0]}: the adaptive controller keeps its geometry and gain factors "
                              f"(it may restart from new {', '.join(ADAPTIVE_CONTROLLER_PARAMS)})")
        plant_params, controller_params = list(self.plant_params), list(self.controller_params)
        plant = controller = None
        if cmd.plant is not None:
            plant_params[i] = plant_params[i].replace(**cmd.changes("plant"))
            plant = self._plant(self.plant_name, plant_params)
        restart = None
        if cmd.controller is not None:
            controller_params[i] = controller_params[i].replace(**cmd.changes("controller"))
            if self.controller_name == "adaptive":  # the estimator starts again from the new values
                restart = RecursiveEstimator(controller_params[i], self.period)
            else:
                controller = self._model(self.controller_name, controller_params)
        if plant is not None:
            self.sim.set_plant(plant)
        if controller is not None:
            self.sim.set_controller_model(controller)
        if restart is not None:
            self.sim.estimators[i] = restart
        self.plant_params, self.controller_params = plant_params, controller_params
        self._changes += 1
        return {"plant": plant_params[i].to_dict(), "controller": controller_params[i].to_dict()}

    def set_model(self, i: int, cmd: protocol.SetModel) -> dict[str, Any]:
        """Another dynamic model for the plant and/or controller of every robot (one batch)."""
        plant = None if cmd.plant is None else self._plant(cmd.plant, self.plant_params)
        controller = None if cmd.controller is None else self._model(cmd.controller, self.controller_params)
        if plant is not None:
            self.sim.set_plant(plant)
            self.plant_name = cmd.plant
        if controller is not None:
            if isinstance(self.sim, AdaptiveSimulation):
                self.sim.adapting = False  # a named model from now on
            self.sim.set_controller_model(controller)
            self.controller_name = cmd.controller
        self._changes += 1
        return {"plant": self.plant_name, "controller": self.controller_name, "robots": list(self.ids)}

    def gains(self, i: int) -> dict[str, list[float]]:
        return {"kp": self.kp[i].tolist(), "kv": self.kv[i].tolist()}

    def robot_info(self, i: int) -> dict[str, Any]:
        """The static part of :meth:`TwinServer.info` for robot i."""
        rid = self.ids[i]
        return {
            "plant": {"model": self.plant_name, "params": self.plant_params[i].to_dict(),
                      **({"machine": self.machine.to_dict()} if self.machine is not None else {})},
            "controller": {"model": self.controller_name, "params": self.controller_params[i].to_dict()},
            "gains": self.gains(i),
            "trajectory": dict(self.trajectory_info[i]),
            "motion": self.motion[i],
            "initial": {"q0": self.q0[i].tolist(), "xv0": self.xv0[i].tolist()},
            "fault": self.faults[i],
            "keys": {"state": protocol.state_key(rid), "cmd": protocol.cmd_key(rid, "<verb>"),
                     "info": protocol.info_key(rid), "alive": protocol.alive_key(rid)},
        }


