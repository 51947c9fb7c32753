"""A server's hardware mode: the plant takes its torques from a bridge per robot.

In hardware mode (``omnitwin serve --mode hardware``) each robot's plant holds the torques
that the emulated board's drives deliver (:mod:`twin.hardware.plant_link`), and the server's
own controller runs as on the prototype, from encoder counts and dead reckoning through the
bridge (:mod:`twin.hardware.controller_link`), unless an external controller takes its place.
:class:`HardwareMode` does one such period, called from the server's loop in place of the
ideal step.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import zenoh

from twin.hardware.board import BoardParams
from twin.hardware.controller_link import BoardClient, BoardController
from twin.hardware.plant_link import PlantLink, Supervisor
from twin.hardware.prototype import PrototypeController
from twin.model.control import Gains, ResolvedAccelerationController
from twin.model.machine import MachineModel
from twin.model.models import make_model
from twin.model.params import RobotParams
from twin.protocol import bridge_alive_key, counts_key, dac_key, torque_key
from twin.sim import Simulation

__all__ = ["HardwareConfig", "HardwareMode"]

@dataclass(frozen=True)
class HardwareConfig:
    """How a server runs in hardware mode.

    ``board``: what the server's own controller assumes of the board (G', Qw, Qs, the D/A
    range) and the brake it applies when a bridge is lost. ``external_controller``: the
    server runs no controller of its own; something else writes ``hw/dac``.
    ``lost_after``: missed periods in a row before a bridge counts as lost. ``timeout``: wall
    seconds a lockstep period waits for the bridge. ``wait_for_bridges``: the clock starts
    paused and runs once every robot's bridge is ready, so that no robot starts its trajectory
    behind (on the prototype, the program starts once the board answers); a clock command
    (pause, resume, step) before then takes over.
    """

    board: BoardParams = field(default_factory=BoardParams)
    external_controller: bool = False
    lost_after: int = 5
    timeout: float = 1.0
    wait_for_bridges: bool = False

    def __post_init__(self) -> None:
        if not (isinstance(self.lost_after, int) and self.lost_after >= 1):
            raise ValueError(f"lost_after must be a positive number of periods, got {self.lost_after!r}")
        if not (isinstance(self.timeout, (int, float)) and self.timeout > 0):
            raise ValueError(f"timeout must be a positive number of seconds, got {self.timeout!r}")
        if not isinstance(self.wait_for_bridges, bool):
            raise ValueError(f"wait_for_bridges must be true or false, got {self.wait_for_bridges!r}")


class HardwareMode:
    """A server's hardware mode: the plant takes its torques from the bridges.

    Per robot: a :class:`PlantLink` and a :class:`Supervisor`; unless the controller is
    external, the server's own controller runs as on the prototype, as a client of the
    bridge's controller side (a :class:`BoardClient` and a :class:`BoardController` with the
    server's gains and controller model), so an external controller can take its place.
    ``session`` is the server's open Zenoh session. Called from the server's loop thread only.
    """

    def __init__(self, session: zenoh.Session, robot_ids: list[str], simulation: Simulation, config: HardwareConfig,
                 lockstep: bool = False) -> None:
        self.ids = list(robot_ids)
        self.config = config
        self.lockstep = lockstep
        self.period = simulation.period
        n = len(self.ids)
        self.links = [PlantLink(session, rid) for rid in self.ids]
        self.supervisors = [Supervisor(config.board, config.lost_after) for _ in self.ids]
        self.applied = np.zeros((n, 4))  # torques held over the last period [N m]
        self._skip = [False] * n  # reset at this instant: one period without the bridge
        self._reinit = [False] * n  # reset one period ago: restart dead reckoning from the true pose
        self.clients: list[BoardClient] = []
        self.programs: list[BoardController] = []
        self._controller_key: tuple[Any, Any] | None = None
        if not config.external_controller:
            q0 = np.asarray(simulation.observe().q, dtype=float).reshape(n, 5)
            for i, rid in enumerate(self.ids):
                self.clients.append(BoardClient(session, rid, source="omnitwin serve"))
                rac = self._controller(simulation.controller, i)
                self.programs.append(BoardController(PrototypeController(rac, config.board, self.period, q0[i])))
            self._controller_key = (simulation.controller.model, simulation.controller.gains)

    @staticmethod
    def _controller(controller: ResolvedAccelerationController, i: int) -> ResolvedAccelerationController:
        """Robot i's share of the server's (fleet) controller: its model and its gains."""
        model = controller.model
        if isinstance(model, MachineModel) and model.theta.ndim == 2:  # an adaptive fleet: robot i's estimate
            model = MachineModel(model.params, casters=model.casters, theta=model.theta[i])
        elif not isinstance(model.params, RobotParams):
            model = make_model(model.name, model.params[i])
        kp, kv = np.atleast_2d(controller.gains.kp), np.atleast_2d(controller.gains.kv)
        return ResolvedAccelerationController(model, Gains(kp[min(i, len(kp) - 1)], kv[min(i, len(kv) - 1)]))

    @property
    def ready(self) -> bool:
        """True once every robot's bridge is ready."""
        return all(link.ready for link in self.links)

    def reset(self, i: int) -> None:
        """Robot i was just put elsewhere: one period without its bridge, then a fresh start."""
        self._skip[i] = True

    def step(self, simulation: Simulation, wall_period: float) -> None:
        """One period in hardware mode: the controller through the bridge, then the plant."""
        k = simulation.k
        sample = simulation.observe()
        n = len(self.ids)
        if self.lockstep and not self.ready:
            self._await_ready(self.period)  # a bridge missing or just started: keep the wall clock meanwhile
        grace = self.config.timeout if self.lockstep else 0.5 * (wall_period or self.period)
        deadline = time.monotonic() + grace
        ready = [link.ready for link in self.links]
        if self.programs:
            self._follow_controller(simulation.controller)
            for i in range(n):
                if self._reinit[i]:
                    self.programs[i].reset(np.asarray(sample.q[i]))
                    self._reinit[i] = False
                if self._skip[i] or not ready[i]:
                    continue
                counts = self.clients[i].read(k, deadline)
                if counts is not None and counts.seq == k:
                    self.clients[i].write(k, self.programs[i].step(counts, sample.xd[i], sample.xvd[i],
                                                                   sample.xad[i]))
        u = np.zeros((n, 4))
        for i in range(n):
            if self._skip[i]:
                self._skip[i], self._reinit[i] = False, True
                continue
            msg = self.links[i].wait(k, deadline) if ready[i] else None
            u[i] = self.supervisors[i].update(msg, self.links[i].alive, np.asarray(sample.w[i]))
        np.clip(u, -simulation.torque_limit, simulation.torque_limit, out=u)  # what the drives can deliver
        self.applied = u
        simulation.advance(tuple(u[0].tolist()) if simulation.single else tuple(u.T.copy()))

    def _follow_controller(self, controller: ResolvedAccelerationController) -> None:
        """Pick up new gains or a new controller model (commands applied by the server)."""
        key = self._controller_key
        if key is not None and key[0] is controller.model and key[1] is controller.gains:
            return
        for i, program in enumerate(self.programs):
            program.program.set_controller(self._controller(controller, i))
        self._controller_key = (controller.model, controller.gains)

    def _await_ready(self, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not self.ready:
            time.sleep(min(0.005, max(0.0, deadline - time.monotonic())))

    def status(self) -> dict[str, tuple]:
        """Per robot: ``bridge`` status, ``fault``, ``missed`` deadlines, ``saturated`` D/A (what the
        state carries)."""
        return {
            "bridge": tuple(s.status for s in self.supervisors),
            "fault": tuple(s.fault for s in self.supervisors),
            "missed": tuple(s.missed for s in self.supervisors),
            "saturated": tuple(s.saturated for s in self.supervisors),
        }

    def info(self, i: int) -> dict[str, Any]:
        """Robot i's hardware configuration and keys (part of the server's info)."""
        rid = self.ids[i]
        return {
            "board": self.config.board.to_dict(), "external_controller": self.config.external_controller,
            "lockstep": self.lockstep, "lost_after": self.config.lost_after, "timeout": self.config.timeout,
            "wait_for_bridges": self.config.wait_for_bridges, "bridge_ready": self.links[i].ready,
            "keys": {"dac": dac_key(rid), "counts": counts_key(rid), "torque": torque_key(rid),
                     "bridge_alive": bridge_alive_key(rid)},
        }

    def close(self) -> None:
        for entity in (*self.clients, *self.links):
            entity.close()
