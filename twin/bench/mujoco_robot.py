"""The robot in MuJoCo: the MJCF of :mod:`twin.assets.mjcf` loaded, a twin state put in, torques
replayed, the pose read back; what ``omnitwin bench`` compares the twin with.

MuJoCo is optional (``pip install 'omnitwin[bench]'``); :func:`require` imports it or raises
:class:`MujocoMissingError` with a one-line message saying how to install it.

Coordinates: MuJoCo's qpos is [x, y, z, quaternion (4), steer1, wheel_r1, wheel_l1, steer2,
wheel_r2, wheel_l2] and qvel [x', y', z', angular velocity in the platform frame (3), the six
hinge rates]; a steering hinge's angle is phi_i - phi. :func:`velocity_map` maps the twin's
xv = [x', y', phi'] to qvel under the wheels' constraints (Eqs 3, 4 and 8); the platform is
level and its height is what it settles to under its weight (:meth:`MujocoRobot.settle`).
"""

from __future__ import annotations

import math
from types import ModuleType
from typing import Any

import numpy as np

from twin.assets.mjcf import JOINTS, TIMESTEP, mjcf
from twin.model.params import RobotParams

__all__ = ["MujocoMissingError", "MujocoRobot", "require", "velocity_map"]

INSTALL_HINT = "MuJoCo is not installed: pip install 'omnitwin[bench]' (or pip install mujoco)"


class MujocoMissingError(ImportError):
    """MuJoCo is not installed; the message says how to install it."""


def require() -> ModuleType:
    """The ``mujoco`` module, or :class:`MujocoMissingError` with :data:`INSTALL_HINT`."""
    try:
        import mujoco
    except ImportError:
        raise MujocoMissingError(INSTALL_HINT) from None
    return mujoco


def velocity_map(params: RobotParams, q: np.ndarray) -> np.ndarray:
    """G(q), shape (12, 3): MuJoCo's qvel = G(q) xv for a robot rolling without slip at pose
    q = [x, y, phi, phi1, phi2] (the free joint's vertical and tilting rates zero). G^T M G is
    then the mass matrix of the platform's velocity, which is the exact model's M(q)."""
    _, _, phi, *casters = (float(v) for v in q)
    G = np.zeros((12, 3))
    G[0, 0] = G[1, 1] = G[5, 2] = 1.0
    for i, (phi_i, arm) in enumerate(zip(casters, (params.L1, -params.L2))):
        r, d, s = (getattr(params, f"{name}{i + 1}") for name in ("r", "d", "s"))
        c, n = math.cos(phi_i), math.sin(phi_i)
        g, h = math.cos(phi_i - phi), math.sin(phi - phi_i)
        vX = np.array([c, n, -arm * h])  # the steering axis's velocity along Xi, per unit xv (Eq 8)
        vY = np.array([-n, c, arm * g])  # ... along Yi
        rate = vY / s  # phi_i' (Eq 4)
        row = 6 + 3 * i
        G[row] = rate - G[5]  # the hinge turns at phi_i' - phi'
        G[row + 1] = (vX + d * rate) / r  # right wheel (Eq 3)
        G[row + 2] = (vX - d * rate) / r  # left wheel
    return G


class MujocoRobot:
    """One robot in MuJoCo, built from ``params`` with MuJoCo step ``timestep`` [s].

    ``model`` and ``data`` are MuJoCo's own; :meth:`put` sets a twin state, :meth:`pose`
    reads the twin's q back, :meth:`replay` drives the wheels open loop.
    """

    def __init__(self, params: RobotParams = RobotParams(), timestep: float = TIMESTEP) -> None:
        self.mujoco = require()
        self.params = params
        self.timestep = float(timestep)
        self.model = self.mujoco.MjModel.from_xml_string(mjcf(params, timestep))
        self.data = self.mujoco.MjData(self.model)
        joint = self.mujoco.mjtObj.mjOBJ_JOINT
        ids = [self.mujoco.mj_name2id(self.model, joint, name) for name in JOINTS]
        self._qpos = [int(self.model.jnt_qposadr[j]) for j in ids]
        if self._qpos != list(range(7, 13)) or self.model.nv != 12:
            raise RuntimeError(f"unexpected joint layout in the MJCF: qpos addresses {self._qpos}, nv {self.model.nv}")
        self._height = float(self.model.body("platform").pos[2])
        self._datas: dict[int, list] = {}  # MjData per thread of rollout, by thread count
        self.settle()

    def put(self, q: np.ndarray, xv: np.ndarray | None = None) -> None:
        """Set the twin's pose q (5,) and velocity xv (3,) (default at rest), the wheels rolling
        without slip, the platform level at its settled height; wheel angles to zero."""
        q = np.asarray(q, dtype=float)
        xv = np.zeros(3) if xv is None else np.asarray(xv, dtype=float)
        d = self.data
        self.mujoco.mj_resetData(self.model, d)
        d.qpos[0:3] = q[0], q[1], self._height
        d.qpos[3:7] = math.cos(q[2] / 2), 0.0, 0.0, math.sin(q[2] / 2)
        d.qpos[7], d.qpos[10] = q[3] - q[2], q[4] - q[2]
        d.qvel[:] = velocity_map(self.params, q) @ xv
        self.mujoco.mj_forward(self.model, d)

    def settle(self, seconds: float = 0.25) -> None:
        """Let the robot sink into the floor under its weight at rest; later :meth:`put` calls
        start at the height it settled to (its tyres in contact, no vertical motion)."""
        self.put(np.zeros(5))
        for _ in range(round(seconds / self.timestep)):
            self.mujoco.mj_step(self.model, self.data)
        self._height = float(self.data.qpos[2])

    def pose(self) -> np.ndarray:
        """The twin's q = [x, y, phi, phi1, phi2] now (phi from the platform's yaw, in (-pi, pi])."""
        qpos = self.data.qpos
        phi = 2.0 * math.atan2(qpos[6], qpos[3])
        return np.array([qpos[0], qpos[1], phi, phi + qpos[7], phi + qpos[10]])

    def reduced_mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """G^T M G at pose q, shape (3, 3): MuJoCo's mass matrix seen by the platform's velocity."""
        self.put(q)
        M = np.zeros((self.model.nv, self.model.nv))
        self.mujoco.mj_fullM(self.model, self.data, M)
        G = velocity_map(self.params, q)
        return G.T @ M @ G

    def replay(self, u: np.ndarray, period: float) -> np.ndarray:
        """Hold each row of torques u (K, 4) [N m] for one ``period`` [s] (a whole number of
        MuJoCo steps), from the current state; the poses at the K + 1 instants, shape (K + 1, 5),
        with phi, phi1 and phi2 unwrapped in time."""
        steps = self.steps_per(period)
        poses = [self.pose()]
        for row in np.asarray(u, dtype=float):
            self.data.ctrl[:] = row
            for _ in range(steps):
                self.mujoco.mj_step(self.model, self.data)
            poses.append(self.pose())
        out = np.array(poses)
        out[:, 2:] = np.unwrap(out[:, 2:], axis=0)
        return out

    def steps_per(self, period: float) -> int:
        """MuJoCo steps in one ``period`` [s]; ValueError unless the step divides it."""
        steps = round(period / self.timestep)
        if steps < 1 or abs(steps * self.timestep - period) > 1e-12 * period:
            raise ValueError(f"the MuJoCo step {self.timestep:g} s does not divide the period {period:g} s")
        return steps

    def state(self) -> np.ndarray:
        """MuJoCo's full physics state now (what :meth:`rollout` starts from), shape (nstate,)."""
        spec = self.mujoco.mjtState.mjSTATE_FULLPHYSICS
        out = np.empty(self.mujoco.mj_stateSize(self.model, spec))
        self.mujoco.mj_getState(self.model, self.data, out, spec)
        return out

    def rollout(self, initial: np.ndarray, controls: np.ndarray, threads: int = 1, **kwargs: Any) -> np.ndarray:
        """MuJoCo's own loop (``mujoco.rollout``): robots from the states ``initial`` (N, nstate),
        each driven by ``controls`` (N or 1, steps, 4), on ``threads`` threads; the states
        (N, steps, nstate)."""
        from mujoco import rollout

        datas = self._datas.setdefault(threads, [self.mujoco.MjData(self.model) for _ in range(threads)])
        return rollout.rollout(self.model, datas if threads > 1 else datas[0], initial, controls,
                               persistent_pool=threads > 1, **kwargs)[0]
