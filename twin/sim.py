"""Sampled-data simulation: a plant and a controller on one clock.

At each sampling instant t_k = k T the controller reads the plant's state and the desired
values and computes u_k; the plant then integrates over [t_k, t_k + T) with u_k held (a
zero-order hold), by fixed-step RK4 with ``substeps`` steps per period. Time is k T with k
an integer, so it never drifts.

Two backends run the same equations: ``python`` (Python floats for one robot, NumPy arrays
for a fleet) and ``compiled`` (:mod:`twin.compiled`, the same functions compiled with Numba,
robot by robot). ``auto``, the default, takes the compiled kernels whenever they know both
models (the paper's and the machine's) and Numba is installed. For one robot the two
backends agree to the last bit.

The plant state is q (5), xv (3) and the wheels' integrated angles theta (4) [rad]. One
robot has q of shape (5,); a fleet of N robots (N, 5), stepped as one batch.

Scenarios (:data:`SCENARIOS`) carry the paper's Section 6 conditions; :func:`build` turns a
scenario into a :class:`Simulation`, and :func:`run` steps it and records a :class:`Run`.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from twin import dynamics, trajectory
from twin.control import Gains, ResolvedAccelerationController
from twin.dynamics import Model
from twin.kinematics import caster_frame_velocities, wheel_rates_from_frame
from twin.params import RobotParams

__all__ = [
    "BACKENDS",
    "CSV_COLUMNS",
    "SCENARIOS",
    "Run",
    "Sample",
    "Scenario",
    "ScenarioError",
    "Simulation",
    "build",
    "run",
    "scenario",
]

DESIRED_BLOCK = 256  # sampling instants of desired values evaluated at once
BACKENDS = ("auto", "compiled", "python")


class Sample(NamedTuple):
    """The twin at one sampling instant: state, the torque held from now, desired values.

    Shapes for one robot (a fleet adds a leading N): q (5), xv (3), theta (4) wheel angles,
    w (4) wheel rates, u (4), xd, xvd, xad, e (3).
    """

    k: int
    t: float
    q: np.ndarray
    xv: np.ndarray
    theta: np.ndarray
    w: np.ndarray
    u: np.ndarray
    xd: np.ndarray
    xvd: np.ndarray
    xad: np.ndarray
    e: np.ndarray


def _rk4(f: Callable[[Any], Any], y: Any, h: float, n: int, single: bool, first: Any = None) -> Any:
    """n classic RK4 steps of size h; y a list of floats (one robot) or a (12, N) array;
    ``first`` is f(y), if the caller has it already."""
    for i in range(n):
        if single:
            k1 = f(y) if i or first is None else first
            k2 = f([a + 0.5 * h * b for a, b in zip(y, k1)])
            k3 = f([a + 0.5 * h * b for a, b in zip(y, k2)])
            k4 = f([a + h * b for a, b in zip(y, k3)])
            y = [a + h / 6.0 * (b + 2.0 * (c + d) + e) for a, b, c, d, e in zip(y, k1, k2, k3, k4)]
        else:  # the same sums, in place: one stage buffer, k2 becomes the result
            k1 = np.array(f(y) if i or first is None else first)
            stage = y + (0.5 * h) * k1
            k2 = np.array(f(stage))
            np.multiply(k2, 0.5 * h, out=stage)
            stage += y
            k3 = np.array(f(stage))
            np.multiply(k3, h, out=stage)
            stage += y
            k4 = np.array(f(stage))
            k2 += k3
            k2 *= 2.0
            k2 += k1
            k2 += k4
            k2 *= h / 6.0
            k2 += y
            y = k2
    return y


class Simulation:
    """A plant model and a resolved acceleration controller stepped on one sampled clock.

    Parameters
    ----------
    plant : the model that moves (:class:`~twin.dynamics.PaperModel` or ``ExactModel``).
    controller : the controller, with its own model and gains.
    trajectory : one trajectory for every robot, or one per robot.
    q0 : initial pose, (5,) for one robot or (N, 5) for a fleet.
    xv0 : initial velocity, same leading shape (default at rest).
    period : sampling period T [s].
    substeps : RK4 steps per period.
    backend : ``auto``, ``compiled`` or ``python`` (see the module's docstring).
    """

    def __init__(
        self,
        plant: Model,
        controller: ResolvedAccelerationController,
        trajectory: trajectory.Trajectory | Sequence[trajectory.Trajectory],
        q0: np.ndarray,
        xv0: np.ndarray | None = None,
        period: float = 0.02,
        substeps: int = 1,
        backend: str = "auto",
    ) -> None:
        if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
            raise ValueError(f"period must be a positive number of seconds, got {period!r}")
        if not (isinstance(substeps, int) and substeps >= 1):
            raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
        if backend not in BACKENDS:
            raise ValueError(f"unknown backend {backend!r}; known: {', '.join(BACKENDS)}")
        q0 = np.asarray(q0, dtype=float)
        if q0.ndim not in (1, 2) or q0.shape[-1] != 5:
            raise ValueError(f"q0 must have shape (5,) or (N, 5), got {q0.shape}")
        self.fleet = q0.ndim == 2  # outputs carry a robot axis
        self.n_robots = q0.shape[0] if self.fleet else 1
        self.single = self.n_robots == 1  # one robot runs on Python floats, a fleet on arrays
        self.plant = plant
        self.controller = controller
        self.period = float(period)
        self.substeps = substeps
        self.k = 0
        self._cached: tuple | None = None
        self._gain_cache: tuple | None = None
        self._frame: tuple | None = None
        self._geometry: tuple | None = None
        self._desired: dict[int, tuple[int, np.ndarray, list]] = {}
        self._kernel_cache: tuple | None = None
        self._frames: tuple | None = None  # (k, kernels, u, its array, caster frames) from the compiled controller
        self._y_column: np.ndarray | None = None
        self._compiled = _load_compiled() if backend != "python" else None
        if backend == "compiled":
            if self._compiled is None:
                raise ValueError("backend 'compiled' needs Numba (pip install numba)")
            if self._kernels() is None:
                raise ValueError(f"backend 'compiled' knows the models {', '.join(_MODEL_NAMES)}; "
                                 f"got plant {type(plant).__name__}, controller {type(controller.model).__name__}")
        self.reset(q0, xv0)
        self.set_trajectory(trajectory)

    # -- state ---------------------------------------------------------------------------

    @property
    def backend(self) -> str:
        """The backend stepping the current plant and controller: ``compiled`` or ``python``."""
        return "python" if self._kernels() is None else "compiled"

    def _kernels(self) -> tuple | None:
        """(plant code, plant constants, controller code, controller constants) for
        :mod:`twin.compiled`, or None when the Python backend steps these models."""
        if self._compiled is None:
            return None
        plant, model = self.plant, self.controller.model
        cached = self._kernel_cache
        if (cached is None or cached[0] is not plant or cached[1] is not plant.p or cached[2] is not model
                or cached[3] is not model.p):
            codes = self._compiled.kind(plant), self._compiled.kind(model)
            kernels = None
            if None not in codes:
                kernels = (codes[0], self._compiled.constants(plant), codes[1], self._compiled.constants(model))
            cached = self._kernel_cache = (plant, plant.p, model, model.p, kernels)
        return cached[4]

    @property
    def t(self) -> float:
        """Simulated time [s] of the current sampling instant."""
        return self.k * self.period

    @property
    def state(self) -> np.ndarray:
        """The plant state [q, xv, theta], shape (12,) or (N, 12); a copy."""
        y = self._columns()
        return y.T.copy() if self.fleet else y[:, 0]

    def reset(self, q0: np.ndarray | None = None, xv0: np.ndarray | None = None, robots: Any = None) -> None:
        """Put robots (all, or the indices ``robots``) at pose q0, velocity xv0, wheels at 0.

        Time does not change; use :meth:`restart` to go back to t = 0.
        """
        q0 = np.zeros(5) if q0 is None else np.asarray(q0, dtype=float)
        xv0 = np.zeros(3) if xv0 is None else np.asarray(xv0, dtype=float)
        if not (np.all(np.isfinite(q0)) and np.all(np.isfinite(xv0))):
            raise ValueError("q0 and xv0 must be finite")
        y = self._columns() if hasattr(self, "_y") else np.zeros((12, self.n_robots))
        idx = np.arange(self.n_robots) if robots is None else np.atleast_1d(robots).astype(int)
        try:
            y[:5, idx] = np.broadcast_to(q0, (len(idx), 5)).T
            y[5:8, idx] = np.broadcast_to(xv0, (len(idx), 3)).T
        except ValueError:
            raise ValueError(f"q0 must have shape (5,) or ({len(idx)}, 5), xv0 (3,) or ({len(idx)}, 3)") from None
        y[8:, idx] = 0.0
        self._y = y[:, 0].tolist() if self.single else y
        self._cached = None
        self._frame = None
        self._frames = None
        self._y_column = None

    def restart(self, q0: np.ndarray | None = None, xv0: np.ndarray | None = None) -> None:
        """Back to t = 0 with every robot at q0, xv0."""
        self.k = 0
        self.reset(q0, xv0)

    def _columns(self) -> np.ndarray:
        """The state as a (12, N) array (a copy)."""
        return np.array(self._y, dtype=float).reshape(12, self.n_robots)

    # -- trajectory ----------------------------------------------------------------------

    def set_trajectory(self, traj: trajectory.Trajectory | Sequence[trajectory.Trajectory], robots: Any = None) -> None:
        """Track ``traj`` from now on: one for all robots, one per robot, or one for ``robots``."""
        if isinstance(traj, trajectory.Trajectory):
            new = [traj] * self.n_robots if robots is None else None
        else:
            new = list(traj)
            if len(new) != self.n_robots:
                raise ValueError(f"need one trajectory per robot ({self.n_robots}), got {len(new)}")
        if new is None:
            new = list(self.trajectories)
            for i in np.atleast_1d(robots):
                new[int(i)] = traj
        self.trajectories = new
        groups: dict[int, list[int]] = {}
        for i, tr in enumerate(new):
            groups.setdefault(id(tr), []).append(i)
        self._groups = [(new[idx[0]], np.array(idx)) for idx in groups.values()]
        self._desired = {key: val for key, val in self._desired.items() if key in groups}
        self._cached = None

    def _desired_values(self, k: int) -> tuple[tuple, np.ndarray]:
        """Desired pose, velocity, acceleration at instant k: per component (floats for one
        robot, else arrays) and as one (9, 1) or (9, N) array, [pose; velocity; acceleration]."""
        blocks = []
        arrays = []
        for tr, _ in self._groups:
            entry = self._desired.get(id(tr))
            if entry is None or not (entry[0] <= k < entry[0] + DESIRED_BLOCK):
                times = (k + np.arange(DESIRED_BLOCK)) * self.period
                block = np.stack(tr.sample(times), axis=1)  # (BLOCK, 3 [pos, vel, acc], 3)
                entry = (k, block, block.tolist() if self.single else [])  # floats for one robot
                self._desired[id(tr)] = entry
            arrays.append(entry[1][k - entry[0]])
            blocks.append(entry[2][k - entry[0]] if self.single else arrays[-1])
        if len(blocks) == 1:
            return blocks[0], arrays[0].reshape(9, 1)
        out = np.empty((3, 3, self.n_robots))
        for (_, idx), block in zip(self._groups, arrays):
            out[:, :, idx] = block[:, :, None]
        return (out[0], out[1], out[2]), out.reshape(9, self.n_robots)

    # -- control and stepping ------------------------------------------------------------

    def set_gains(self, gains: Gains) -> None:
        """New controller gains, in effect from the next step."""
        self.controller.gains = gains
        self._cached = None

    def invalidate(self) -> None:
        """Forget the cached control output (after changing the controller or plant)."""
        self._cached = None

    def _output(self) -> tuple:
        """(k, u, e, xd, xvd, xad) at the current instant, per component; cached per k."""
        if self._cached is None or self._cached[0] != self.k:
            (xd, xvd, xad), desired = self._desired_values(self.k)
            gains = self.controller.gains
            if self._gain_cache is None or self._gain_cache[0] is not gains:
                columns = [np.array(g.reshape(-1, 3).T, order="C") for g in (gains.kp, gains.kv)]  # (3, 1 or N)
                self._gain_cache = (gains, self.controller.gain_components(), columns)
            kernels = self._kernels()
            if kernels is None:
                kp, kv = self._gain_cache[1]
                frame = self._plant_frame() if self._same_geometry() else None
                u, e = self.controller.compute(math if self.single else np, self._y, xd, xvd, xad, kp, kv, frame)
            else:
                U, E, F = np.empty((4, self.n_robots)), np.empty((3, self.n_robots)), np.empty((10, self.n_robots))
                self._compiled.control(kernels[2], kernels[3], self._state_array(), desired, *self._gain_cache[2], U, E,
                                       F)
                u, e = (U[:, 0].tolist(), E[:, 0].tolist()) if self.single else (tuple(U), tuple(E))
                # For advance(): the torques as the kernel wants them and, if the plant's steering
                # axes are the controller's, the caster frames for the first RK4 stage.
                self._frames = (self.k, kernels, u, U, F if self._same_geometry() else None)
            self._cached = (self.k, u, e, xd, xvd, xad)
        return self._cached

    def _state_array(self) -> np.ndarray:
        """The state as a C-contiguous (12, N) array (for one robot, a copy kept until the state changes)."""
        if not self.single:
            return np.ascontiguousarray(self._y)
        if self._y_column is None:
            self._y_column = np.array(self._y).reshape(12, 1)
        return self._y_column

    def _plant_frame(self) -> tuple:
        """The plant's caster frames (caster_frame_velocities) at the current instant, computed
        once and shared by the controller (when its model has the plant's L1, L2), the first RK4
        stage and :meth:`row`."""
        p = self.plant.p
        cached = self._frame
        if cached is None or cached[0] != self.k or cached[1] is not p:
            cached = self._frame = (self.k, p, caster_frame_velocities(math if self.single else np, p, *self._y[2:8]))
        return cached[2]

    def _same_geometry(self) -> bool:
        """Whether the controller's model puts the steering axes where the plant has them."""
        a, b = self.plant.p, self.controller.model.p
        cached = self._geometry
        if cached is None or cached[0] is not a or cached[1] is not b:
            same = a is b or (np.array_equal(a.L1, b.L1) and np.array_equal(a.L2, b.L2))
            cached = self._geometry = (a, b, same)
        return cached[2]

    def row(self) -> list:
        """The current instant as one flat list in :class:`Sample` order (after k), per component:
        t, q (5), xv (3), theta (4), w (4), u (4), xd, xvd, xad, e (3 each)."""
        _, u, e, xd, xvd, xad = self._output()
        y = self._y
        f = self._plant_frame()
        w = wheel_rates_from_frame(self.plant.p, f[4], f[5], f[8], f[9])
        return [self.t, *y[:8], *y[8:12], *w, *u, *xd, *xvd, *xad, *e]

    def observe(self) -> Sample:
        """The current instant: state, the torque the controller holds from now, desired values."""
        row = np.array(self.row()) if self.single else np.array(np.broadcast_arrays(*self.row()))
        return _sample(self.k, row[:, None] if self.fleet and self.single else row)

    def step(self, n: int = 1) -> None:
        """Advance n sampling periods, the controller's torque held over each."""
        for _ in range(n):
            self.advance(self._output()[1])

    def advance(self, u: Sequence[Any]) -> None:
        """Integrate one period with torques u held (per component), bypassing the controller."""
        h = self.period / self.substeps
        kernels = self._kernels()
        if kernels is None:
            u = tuple(u)
            xp = math if self.single else np
            plant = self.plant
            first = plant.rates(xp, self._y, u, self._plant_frame())
            self._y = _rk4(lambda y: plant.rates(xp, y, u), self._y, h, self.substeps, self.single, first)
            self._y_column = None
        else:
            frames = self._frames
            if not (frames is not None and frames[0] == self.k and frames[1] is kernels):
                frames = (self.k, kernels, None, None, None)
            if frames[2] is u:  # the controller's own output
                torques = frames[3]
            elif self.single:
                torques = np.array(u, dtype=float).reshape(4, 1)
            else:
                torques = np.array(np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in u))).reshape(4, -1)
            y = self._state_array().copy()
            reuse = frames[4] is not None
            self._compiled.integrate(kernels[0], kernels[1], y, torques, h, self.substeps,
                                     frames[4] if reuse else _NO_FRAMES, reuse)
            if self.single:
                self._y, self._y_column = y[:, 0].tolist(), y
            else:
                self._y = y
        self.k += 1
        self._cached = None


_MODEL_NAMES = tuple(dynamics.MODELS)
_NO_FRAMES = np.empty((10, 1))  # stands for the frames when the compiled integrator computes its own


def _load_compiled() -> Any:
    """:mod:`twin.compiled`, or None when Numba is not installed (the Python backend then steps)."""
    try:
        from twin import compiled
    except ImportError:
        return None
    compiled.ensure_ready()
    return compiled


_SLICES = {"q": (1, 6), "xv": (6, 9), "theta": (9, 13), "w": (13, 17), "u": (17, 21), "xd": (21, 24),
           "xvd": (24, 27), "xad": (27, 30), "e": (30, 33)}


def _sample(k: int, row: np.ndarray) -> Sample:
    """A Sample from a row of :meth:`Simulation.row` as an array, components first: (33,) or (33, N)."""
    parts = {name: np.moveaxis(row[a:b], 0, -1) for name, (a, b) in _SLICES.items()}
    return Sample(k, float(row.flat[0]), **parts)


@dataclass
class Run:
    """A recorded run: every sampling instant, arrays with time first.

    Shapes for one robot (K+1 instants): t (K+1,), q (K+1, 5), xv (K+1, 3), theta and w and
    u (K+1, 4), xd xvd xad e (K+1, 3). A fleet adds the robot axis after time.
    """

    scenario: str
    period: float
    t: np.ndarray
    q: np.ndarray
    xv: np.ndarray
    theta: np.ndarray
    w: np.ndarray
    u: np.ndarray
    xd: np.ndarray
    xvd: np.ndarray
    xad: np.ndarray
    e: np.ndarray

    def summary(self) -> dict[str, Any]:
        """Max and final |error| per axis [m, m, rad] and max |torque| per wheel [N m]."""
        return {
            "max_abs_error": np.abs(self.e).max(axis=0).tolist(),
            "final_error": self.e[-1].tolist(),
            "max_abs_torque": np.abs(self.u).max(axis=0).tolist(),
        }

    def write_csv(self, path: str | Path) -> None:
        """One row per sampling instant, columns :data:`CSV_COLUMNS` (one robot only)."""
        if self.q.ndim != 2:
            raise ValueError("CSV output holds one robot; this run has a fleet")
        data = np.column_stack([self.t, self.q, self.xv, self.u, self.e, self.xd])
        with open(path, "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(CSV_COLUMNS)
            writer.writerows([[repr(float(v)) for v in row] for row in data])

    @classmethod
    def read_csv(cls, path: str | Path, period: float = 0.02) -> Run:
        """Read back what :meth:`write_csv` wrote (desired rates and wheel data are not kept)."""
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        n = len(data)
        nan3, nan4 = np.full((n, 3), np.nan), np.full((n, 4), np.nan)
        return cls(Path(path).stem, period, data[:, 0], data[:, 1:6], data[:, 6:9], nan4, nan4, data[:, 9:13],
                   data[:, 16:19], nan3, nan3, data[:, 13:16])


CSV_COLUMNS = (
    "t", "x", "y", "phi", "phi1", "phi2", "xdot", "ydot", "phidot",
    "ur1", "ul1", "ur2", "ul2", "ex", "ey", "ephi", "xd", "yd", "phid",
)


def run(sim: Simulation, duration: float, progress: Callable[[int], None] | None = None) -> Run:
    """Step ``sim`` for ``duration`` seconds and record every instant, both ends included.

    ``progress``, if given, is called with the number of periods done every few hundred.
    """
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration >= 0):
        raise ValueError(f"duration must be a non-negative number of seconds, got {duration!r}")
    steps = round(duration / sim.period)
    rows = []
    for k in range(steps + 1):
        rows.append(sim.row())
        if k < steps:
            sim.step()
        if progress is not None and (k % 250 == 0 or k == steps):
            progress(k)
    data = np.array(rows) if sim.single else np.array([np.broadcast_arrays(*r) for r in rows])
    if sim.fleet and sim.single:
        data = data[:, :, None]
    parts = {name: np.moveaxis(data[:, a:b], 1, -1) for name, (a, b) in _SLICES.items()}
    t = data[:, 0, 0] if sim.fleet else data[:, 0]
    return Run("", sim.period, t, **parts)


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
    """The scenario ``name``: ``table2``, ``table3``, or any trajectory of :mod:`twin.trajectory`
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

    ``plant`` and ``controller`` name the models (see :data:`twin.dynamics.MODELS`);
    ``n_robots`` makes a fleet of identical robots starting at the scenario's pose;
    ``backend`` as in :class:`Simulation`.
    """
    sc = scenario(spec) if isinstance(spec, str) else spec
    sc = replace(sc, kp=sc.kp if kp is None else kp, kv=sc.kv if kv is None else kv)
    plant_model = dynamics.make_model(plant, plant_params or sc.plant_params)
    ctrl_model = dynamics.make_model(controller, controller_params or sc.controller_params)
    q0 = np.asarray(sc.q0, dtype=float)
    xv0 = np.asarray(sc.xv0, dtype=float)
    if n_robots is not None:
        q0 = np.tile(q0, (n_robots, 1))
        xv0 = np.tile(xv0, (n_robots, 1))
    gains = Gains(sc.kp, sc.kv)
    return Simulation(plant_model, ResolvedAccelerationController(ctrl_model, gains), sc.trajectory, q0, xv0,
                      period=sc.period, substeps=substeps, backend=backend)
