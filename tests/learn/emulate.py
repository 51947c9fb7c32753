"""Runs for the identification tests: a machine with a payload drawn at random, tracked in
ideal mode (the recorded state and torques) or in hardware mode (the board's counts and D/A
voltages, with the prototype's controller reading counts and writing voltages).

Hardware mode here is the same code ``omnitwin serve --mode hardware`` and ``omnitwin
bridge`` run (:class:`twin.hardware.bridge.BridgeCore`, :class:`twin.hardware.prototype.
PrototypeController`), stepped in one process so a 30 s run takes seconds, not 30 s of wall
time (the served path, with Zenoh, is tested in tests/learn/test_identify_served.py).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from twin import sim
from twin.hardware.board import BoardParams
from twin.hardware.bridge import BridgeCore
from twin.hardware.prototype import PrototypeController
from twin.model.control import Gains, ResolvedAccelerationController
from twin.model.exact import ExactModel
from twin.model.kinematics import wheel_speeds
from twin.model.machine import Machine, MachineModel
from twin.model.params import RobotParams
from twin.protocol import DacMessage

PAYLOAD_RANGE = {"payload_mass": (5.0, 25.0), "radius_of_gyration": (0.1, 0.25),
                 "payload_x": (-0.15, 0.15), "payload_y": (-0.1, 0.1)}
"""The range a test's payload is drawn from, uniformly: up to a platform's mass more (Table 1's
m = 22 kg), a radius of gyration about its own c.g. [m], and its c.g. within the platform's
footprint [m]."""


def random_payload(seed: int) -> Machine:
    """A payload drawn from :data:`PAYLOAD_RANGE` by a generator of ``seed`` (not chosen to pass)."""
    rng = np.random.default_rng(seed)
    draw = {name: float(rng.uniform(*bounds)) for name, bounds in PAYLOAD_RANGE.items()}
    mass = draw["payload_mass"]
    return Machine(payload_mass=mass, payload_inertia=mass * draw["radius_of_gyration"] ** 2,
                   payload_x=draw["payload_x"], payload_y=draw["payload_y"])


def ideal_run(name: str, machine: Machine, duration: float, params: RobotParams = RobotParams()) -> sim.Run:
    """``name`` tracked for ``duration`` s by Table 1's exact-model controller on ``machine``."""
    sc = sim.scenario(name)
    simulation = sim.Simulation(MachineModel(params, machine), ResolvedAccelerationController(
        ExactModel(params), Gains(sc.kp, sc.kv)), sc.trajectory, np.array(sc.q0), period=sc.period, backend="python")
    run = sim.run(simulation, duration)
    run.scenario = name
    return run


def hardware_run(name: str, machine: Machine, duration: float, params: RobotParams = RobotParams(),
                 board: BoardParams = BoardParams()) -> tuple[list, dict[str, np.ndarray]]:
    """``name`` tracked for ``duration`` s in hardware mode on ``machine``: the counts
    messages the bridge published at every instant, and the truth: the twin's q, xv (K+1, ...)
    and the torques the drives delivered over each period, u (K, 4)."""
    sc = sim.scenario(name)
    controller = ResolvedAccelerationController(ExactModel(params), Gains(sc.kp, sc.kv))
    q0 = np.array(sc.q0)
    simulation = sim.Simulation(MachineModel(params, machine), controller, sc.trajectory, q0, period=sc.period,
                                backend="python")
    core = BridgeCore(board, params, sc.period, boot="test")
    prototype = PrototypeController(controller, board, sc.period, q0)
    counts, states, torques = [], [], []
    steps = round(duration / sc.period)
    for k in range(steps + 1):
        y = simulation.state
        w = wheel_speeds(params, y[:5], y[5:8])
        states.append(y)
        msg = core.on_state(SimpleNamespace(k=k, t=k * sc.period, q=y[:5].tolist(), theta=y[8:].tolist(),
                                            w=w.tolist(), resets=0))
        counts.append(msg)
        if k == steps:
            break
        d = sc.trajectory.sample(k * sc.period)
        volts = prototype.step(np.array(msg.wheel), np.array(msg.steer), d.position, d.velocity, d.acceleration)
        torque = core.on_dac(DacMessage(k, tuple(np.asarray(volts, dtype=float).tolist())))
        torques.append(torque.u)
        simulation.advance(list(torque.u))
    states = np.array(states)
    return counts, {"q": states[:, :5], "xv": states[:, 5:8], "u": np.array(torques)}
