"""Sampled-data simulation: a plant and a controller on one clock.

At each sampling instant t_k = k T the controller reads the plant's state and the desired
values and computes u_k; the plant then integrates over [t_k, t_k + T) with u_k held (a
zero-order hold), by fixed-step RK4 with ``substeps`` steps per period. Time is k T with k
an integer, so it never drifts.

Two backends run the same equations: ``python`` (Python floats for one robot, NumPy arrays
for a fleet) and ``compiled`` (:mod:`twin.sim.compiled`, the same functions compiled with
Numba, robot by robot). ``auto``, the default, takes the compiled kernels whenever they know
both models (the paper's and the machine's) and Numba is installed. For one robot the two
backends agree to the last bit.

The plant state is q (5), xv (3) and the wheels' integrated angles theta (4) [rad]. One
robot has q of shape (5,); a fleet of N robots (N, 5), stepped as one batch.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np

from twin.model import trajectory
from twin.model.control import Gains, ResolvedAccelerationController
from twin.model.dynamics import Model
from twin.model.kinematics import caster_frame_velocities, wheel_rates_from_frame
from twin.model.limits import DRIVE_TORQUE_LIMIT
from twin.model.models import MODELS
from twin.sim.fields import ROW_SIZE, ROW_SLICES, Sample

__all__ = ["BACKENDS", "PARALLEL_FROM", "SUBSTEPS_MAX", "Simulation"]

DESIRED_BLOCK = 256  # sampling instants of desired values evaluated at once, per trajectory of several
LONE_BLOCK = 3000  # the same, when every robot tracks one trajectory (60 s at T = 20 ms)
PARALLEL_FROM = 64
"""Fleets of at least this many robots are stepped on every core Numba is given
(``NUMBA_NUM_THREADS``, by default all) when periods are stepped several per call (see
:attr:`Simulation.parallel`); smaller ones, and one robot, on one."""
BACKENDS = ("auto", "compiled", "python")
SUBSTEPS_MAX = 100
"""Most RK4 steps per sampling period: six times the 16 that the accuracy figures take as the
exact solution (whose error at 20 ms is already at round-off), and each costs a period's step."""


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


class _Kernels(NamedTuple):
    """What :mod:`twin.sim.compiled` needs to step the current models: their kernel codes and constants."""

    plant: int
    plant_constants: np.ndarray
    controller: int
    controller_constants: np.ndarray


class _ControlOutput(NamedTuple):
    """The controller's output at instant ``k``, per component (floats for one robot, else arrays)."""

    k: int
    u: Any
    e: Any
    xd: Any
    xvd: Any
    xad: Any


class _CompiledControl(NamedTuple):
    """What the compiled controller left for :meth:`Simulation.advance` at instant ``k``: the
    torques ``u`` it returned, the same as a (4, N) array, and, when the plant's steering axes
    are the controller's, the caster frames (10, N) for the first RK4 stage (else None)."""

    k: int
    u: Any
    torques: np.ndarray
    frames: np.ndarray | None


class Simulation:
    """A plant model and a resolved acceleration controller stepped on one sampled clock.

    Parameters
    ----------
    plant : the model that moves (:class:`~twin.model.paper.PaperModel` or ``ExactModel``).
    controller : the controller, with its own model and gains.
    trajectory : one trajectory for every robot, or one per robot.
    q0 : initial pose, (5,) for one robot or (N, 5) for a fleet.
    xv0 : initial velocity, same leading shape (default at rest).
    period : sampling period T [s].
    substeps : RK4 steps per period.
    backend : ``auto``, ``compiled`` or ``python`` (see the module's docstring).
    torque_limit : the drives' limit [N m]: every torque the plant is given, the controller's
        or another's (:meth:`advance`), is clamped to +-limit (default
        :data:`twin.model.limits.DRIVE_TORQUE_LIMIT`).

    The plant, the controller's model and its gains change only through :meth:`set_plant`,
    :meth:`set_controller_model` and :meth:`set_gains`, which keep what is precomputed from
    them right; ``plant`` and ``controller`` are read-only. :meth:`hold` stops some robots
    where they are (a fault): they are neither driven nor integrated until released.

    ``parallel`` (True from :data:`PARALLEL_FROM` robots on) chooses the compiled kernel that
    :meth:`step` with n > 1 and :meth:`record` use: the parallel one, a loop over robots spread
    over the cores, or the serial one; each robot gets the same bits from both.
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
        torque_limit: float = DRIVE_TORQUE_LIMIT,
    ) -> None:
        if not (isinstance(torque_limit, (int, float)) and torque_limit > 0):
            raise ValueError(f"torque_limit must be a positive number of N m, got {torque_limit!r}")
        if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
            raise ValueError(f"period must be a positive number of seconds, got {period!r}")
        if not (isinstance(substeps, int) and 1 <= substeps <= SUBSTEPS_MAX):
            raise ValueError(f"substeps must be an integer from 1 to {SUBSTEPS_MAX}, got {substeps!r}")
        if backend not in BACKENDS:
            raise ValueError(f"unknown backend {backend!r}; known: {', '.join(BACKENDS)}")
        q0 = np.asarray(q0, dtype=float)
        if q0.ndim not in (1, 2) or q0.shape[-1] != 5:
            raise ValueError(f"q0 must have shape (5,) or (N, 5), got {q0.shape}")
        self.fleet = q0.ndim == 2  # outputs carry a robot axis
        self.n_robots = q0.shape[0] if self.fleet else 1
        self.single = self.n_robots == 1  # one robot runs on Python floats, a fleet on arrays
        self.period = float(period)
        self.substeps = substeps
        self.torque_limit = float(torque_limit)
        self.parallel = self.n_robots >= PARALLEL_FROM
        self.k = 0
        self._held: np.ndarray | None = None  # robots stopped where they are (None: none)
        self._y_previous: Any = None  # the state before the last step
        self._output_at: _ControlOutput | None = None
        self._plant_frame_at: tuple[int, tuple] | None = None
        self._compiled_control: _CompiledControl | None = None
        self._desired: dict[int, list] = {}  # by id of trajectory: see _desired_block
        self._y_column: np.ndarray | None = None
        self._compiled = _load_compiled() if backend != "python" else None
        self._plant = plant
        self._controller = controller
        self._configure()
        self._set_gain_layouts()
        if backend == "compiled":
            if self._compiled is None:
                raise ValueError("backend 'compiled' needs Numba (pip install numba)")
            if self._kernels is None:
                raise ValueError(f"backend 'compiled' knows the models {', '.join(_MODEL_NAMES)}; "
                                 f"got plant {type(plant).__name__}, controller {type(controller.model).__name__}")
        self.reset(q0, xv0)
        self.set_trajectory(trajectory)

    # -- the models ------------------------------------------------------------------------

    @property
    def plant(self) -> Model:
        """The model that moves (read-only: :meth:`set_plant`)."""
        return self._plant

    @property
    def controller(self) -> ResolvedAccelerationController:
        """The controller (read-only: :meth:`set_controller_model`, :meth:`set_gains`)."""
        return self._controller

    def set_plant(self, plant: Model) -> None:
        """Another plant model (new parameters, or another model), from this instant on."""
        self._plant = plant
        self._configure()

    def set_controller_model(self, model: Model) -> None:
        """Another model for the controller, gains kept, from this instant on."""
        self._controller = dataclasses.replace(self._controller, model=model)
        self._configure()

    def set_gains(self, gains: Gains) -> None:
        """New controller gains, in effect from this instant on."""
        self._controller = dataclasses.replace(self._controller, gains=gains)
        self._set_gain_layouts()
        self._output_at = None

    def _configure(self) -> None:
        """What follows from the two models: the compiled kernels (or None for the Python
        backend) and whether the controller's steering axes are the plant's."""
        plant, model = self._plant, self._controller.model
        self._kernels: _Kernels | None = None
        if self._compiled is not None:
            codes = self._compiled.kind(plant), self._compiled.kind(model)
            if None not in codes:
                self._kernels = _Kernels(codes[0], self._compiled.constants(plant), codes[1],
                                         self._compiled.constants(model))
        a, b = plant.p, model.p
        self._same_geometry = a is b or bool(np.array_equal(a.L1, b.L1) and np.array_equal(a.L2, b.L2))
        self._output_at = None
        self._plant_frame_at = None
        self._compiled_control = None

    def _set_gain_layouts(self) -> None:
        """The gains as the Python backend takes them (per component) and as the kernels do (3, 1 or N)."""
        gains = self._controller.gains
        self._gain_components = self._controller.gain_components()
        self._gain_columns = [np.array(g.reshape(-1, 3).T, order="C") for g in (gains.kp, gains.kv)]

    @property
    def backend(self) -> str:
        """The backend stepping the current plant and controller: ``compiled`` or ``python``."""
        return "python" if self._kernels is None else "compiled"

    # -- state ---------------------------------------------------------------------------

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
        self._state_changed()

    def _state_changed(self) -> None:
        """Forget what was computed from the state at this instant."""
        self._output_at = None
        self._plant_frame_at = None
        self._compiled_control = None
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
        self._output_at = None

    def _desired_block(self, tr: trajectory.Trajectory, k: int, n: int) -> list:
        """The cached block of ``tr``'s desired values that holds instants k .. k + n - 1, as
        [first instant, array (B, 3 [pose, velocity, acceleration], 3), its floats or None];
        sampled anew, from k on, when the cache does not hold them. A simulation that tracks
        one trajectory samples :data:`LONE_BLOCK` instants at once (a call costs some 100 us
        whatever its length), one that tracks several :data:`DESIRED_BLOCK` of each."""
        entry = self._desired.get(id(tr))
        if entry is None or not (entry[0] <= k and k + n <= entry[0] + len(entry[1])):
            size = max(n, LONE_BLOCK if len(self._groups) == 1 else DESIRED_BLOCK)
            entry = [k, np.stack(tr.sample((k + np.arange(size)) * self.period), axis=1), None]
            self._desired[id(tr)] = entry
        return entry

    def _desired_values(self, k: int) -> tuple[tuple, np.ndarray]:
        """Desired pose, velocity, acceleration at instant k: per component (floats for one
        robot, else arrays) and as one (9, 1) or (9, N) array, [pose; velocity; acceleration]."""
        blocks = []
        arrays = []
        for tr, _ in self._groups:
            entry = self._desired_block(tr, k, 1)
            arrays.append(entry[1][k - entry[0]])
            if self.single:
                if entry[2] is None:
                    entry[2] = entry[1].tolist()  # floats for one robot
                blocks.append(entry[2][k - entry[0]])
            else:
                blocks.append(arrays[-1])
        if len(blocks) == 1:
            return blocks[0], arrays[0].reshape(9, 1)
        out = np.empty((3, 3, self.n_robots))
        for (_, idx), block in zip(self._groups, arrays):
            out[:, :, idx] = block[:, :, None]
        return (out[0], out[1], out[2]), out.reshape(9, self.n_robots)

    # -- control and stepping ------------------------------------------------------------

    def _output(self) -> _ControlOutput:
        """The controller's output at the current instant; computed once per instant."""
        out = self._output_at
        if out is None or out.k != self.k:
            (xd, xvd, xad), desired = self._desired_values(self.k)
            kernels = self._kernels
            if kernels is None:
                kp, kv = self._gain_components
                frame = self._plant_frame() if self._same_geometry else None
                u, e = self._controller.compute(math if self.single else np, self._y, xd, xvd, xad, kp, kv, frame)
                u = self._clamp(u)
            else:
                U, E, F = np.empty((4, self.n_robots)), np.empty((3, self.n_robots)), np.empty((10, self.n_robots))
                self._compiled.control(kernels.controller, kernels.controller_constants, self._state_array(), desired,
                                       *self._gain_columns, U, E, F, self.torque_limit)
                u, e = (U[:, 0].tolist(), E[:, 0].tolist()) if self.single else (tuple(U), tuple(E))
                self._compiled_control = _CompiledControl(self.k, u, U, F if self._same_geometry else None)
            out = self._output_at = _ControlOutput(self.k, u, e, xd, xvd, xad)
        return out

    def _clamp(self, u: Sequence[Any]) -> Any:
        """Torques per component clamped to the drives' limit (the same values when inside it)."""
        limit = self.torque_limit
        if self.single:
            return [min(max(x, -limit), limit) for x in u]
        return tuple(np.clip(np.asarray(x, dtype=float), -limit, limit) for x in u)

    def hold(self, robots: Any, held: bool = True, restore: bool = False) -> None:
        """Stop the robots of index ``robots`` where they are (``held``), or release them.

        A held robot is neither driven nor integrated: its state stays as it is, step after
        step, until it is released (after a reset, say). With ``restore``, it is first put back
        to its state before the last step (the step that took it out of its envelope).
        """
        idx = np.atleast_1d(robots).astype(int)
        mask = np.zeros(self.n_robots, dtype=bool) if self._held is None else self._held.copy()
        if restore and held and self._y_previous is not None:
            if self.single:
                self._y = list(self._y_previous)
            else:
                y = np.array(self._y)
                y[:, idx] = np.asarray(self._y_previous)[:, idx]
                self._y = y
            self._state_changed()
        mask[idx] = held
        self._held = mask if mask.any() else None

    @property
    def held(self) -> np.ndarray:
        """Which robots are held (a bool array of the fleet's size)."""
        return np.zeros(self.n_robots, dtype=bool) if self._held is None else self._held.copy()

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
        cached = self._plant_frame_at
        if cached is None or cached[0] != self.k:
            frame = caster_frame_velocities(math if self.single else np, self._plant.p, *self._y[2:8])
            cached = self._plant_frame_at = (self.k, frame)
        return cached[1]

    def row(self) -> list:
        """The current instant as one flat list in :class:`Sample` order (after k), per component:
        t, then every array of :data:`twin.sim.fields.TICK_ARRAYS` (:data:`~twin.sim.fields.ROW_SLICES`)."""
        _, u, e, xd, xvd, xad = self._output()
        y = self._y
        f = self._plant_frame()
        w = wheel_rates_from_frame(self._plant.p, f[4], f[5], f[8], f[9])
        return [self.t, *y[:8], *y[8:12], *w, *u, *xd, *xvd, *xad, *e]

    def observe(self) -> Sample:
        """The current instant: state, the torque the controller holds from now, desired values."""
        row = np.array(self.row()) if self.single else np.array(np.broadcast_arrays(*self.row()))
        return _sample(self.k, row[:, None] if self.fleet and self.single else row)

    def step(self, n: int = 1) -> None:
        """Advance n sampling periods, the controller's torque held over each.

        On the compiled backend with no robot held, n > 1 periods are stepped in one call of
        the kernels (:func:`twin.sim.compiled.periods`, the same arithmetic as n single steps)."""
        if n > 1 and self._kernels is not None and self._held is None:
            self._periods(n, record=False)
            return
        for _ in range(n):
            self.advance(self._output().u)

    def record(self, n: int) -> np.ndarray:
        """Step n periods and return the n instants they start from, as rows of :meth:`row`:
        shape (n, ROW_SIZE), or (n, ROW_SIZE, N) for a fleet. On the compiled backend in one
        call of the kernels (when no robot is held); the rows and the state are those of n
        calls of :meth:`row` and :meth:`step`, to the last bit."""
        if not (isinstance(n, int) and n >= 0):
            raise ValueError(f"n must be a non-negative integer, got {n!r}")
        if self._kernels is not None and self._held is None:
            return self._periods(n, record=True)
        rows = []
        for _ in range(n):
            rows.append(self.row())
            self.step()
        return self.rows_array(rows)

    def rows_array(self, rows: list) -> np.ndarray:
        """Rows of :meth:`row` as one array, (n, ROW_SIZE) or (n, ROW_SIZE, N) for a fleet."""
        if not rows:
            return np.empty((0, ROW_SIZE, self.n_robots) if self.fleet else (0, ROW_SIZE))
        data = np.array(rows) if self.single else np.array([np.broadcast_arrays(*r) for r in rows])
        return data[:, :, None] if self.fleet and self.single else data

    def _periods(self, n: int, record: bool) -> np.ndarray:
        """n periods through :func:`twin.sim.compiled.periods` (its parallel twin for large
        fleets); the rows of the instants stepped from if ``record`` (see :meth:`record`)."""
        kernels, N = self._kernels, self.n_robots
        desired = self._desired_span(self.k, n)
        gains = self._gain_columns
        out = np.empty((n if record else 0, self._compiled.RECORD, N))
        y = self._state_array().copy()
        kernel = self._compiled.periods_parallel if self.parallel else self._compiled.periods
        if n:
            kernel(kernels.plant, kernels.plant_constants, kernels.controller, kernels.controller_constants, y,
                   desired, gains[0], gains[1], self.period / self.substeps, self.substeps, self.torque_limit,
                   self._same_geometry, out)
        rows = np.empty((n if record else 0, ROW_SIZE, N))
        if record:
            rows[:, 0] = (self.k + np.arange(n))[:, None] * self.period
            for name, (start, stop) in _RECORDED.items():
                rows[:, ROW_SLICES[name]] = out[:, start:stop]
            rows[:, _DESIRED] = desired
        if n:
            previous = self._y
            self._y = y[:, 0].tolist() if self.single else y
            self._y_previous = previous if n == 1 else None  # the state before the last step, if known
            self.k += n
            self._state_changed()
            self._y_column = y if self.single else None
        return rows if self.fleet else rows[:, :, 0]

    def _desired_span(self, k: int, n: int) -> np.ndarray:
        """Desired values at instants k .. k + n - 1, shape (n, 9, 1) when every robot tracks
        one trajectory, else (n, 9, N): [pose; velocity; acceleration] per instant."""
        spans = []
        for tr, _ in self._groups:
            entry = self._desired_block(tr, k, n)
            spans.append(entry[1][k - entry[0]:k - entry[0] + n].reshape(n, 9))
        if len(spans) == 1:
            return np.ascontiguousarray(spans[0][:, :, None])
        out = np.empty((n, 9, self.n_robots))
        for (_, idx), span in zip(self._groups, spans):
            out[:, :, idx] = span[:, :, None]
        return out

    def advance(self, u: Sequence[Any]) -> None:
        """Integrate one period with torques u held (per component, clamped to the drives'
        limit), bypassing the controller; held robots stay where they are."""
        h = self.period / self.substeps
        kernels = self._kernels
        previous = self._y
        if self._held is not None and self.single:  # the one robot is held: time passes, nothing moves
            self.k += 1
            self._output_at = None
            return
        if kernels is None:
            u = tuple(self._clamp(u)) if self._output_at is None or u is not self._output_at.u else tuple(u)
            xp = math if self.single else np
            plant = self._plant
            first = plant.rates(xp, self._y, u, self._plant_frame())
            self._y = _rk4(lambda y: plant.rates(xp, y, u), self._y, h, self.substeps, self.single, first)
            self._y_column = None
        else:
            control = self._compiled_control
            if control is None or control.k != self.k:
                control = None
            frames = None if control is None else control.frames  # the caster frames at this state
            if control is not None and control.u is u:  # the controller's own output
                torques = control.torques
            elif self.single:
                torques = np.array(u, dtype=float).reshape(4, 1)
            else:
                torques = np.array(np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in u))).reshape(4, -1)
            y = self._state_array().copy()
            reuse = frames is not None
            self._compiled.integrate(kernels.plant, kernels.plant_constants, y, torques, h, self.substeps,
                                     frames if reuse else _NO_FRAMES, reuse, self.torque_limit)
            if self.single:
                self._y, self._y_column = y[:, 0].tolist(), y
            else:
                self._y = y
        if self._held is not None:  # a fleet with some robots held: put them back
            self._y[:, self._held] = np.asarray(previous)[:, self._held]
        self._y_previous = previous
        self.k += 1
        self._output_at = None


_MODEL_NAMES = tuple(MODELS)
_RECORDED = {"q": (0, 5), "xv": (5, 8), "theta": (8, 12), "w": (12, 16), "u": (16, 20), "e": (20, 23)}
"""Where :func:`twin.sim.compiled.periods` records each array of a row, in its (23,) record."""
_DESIRED = slice(ROW_SLICES["xd"].start, ROW_SLICES["xad"].stop)  # xd, xvd, xad: adjacent in a row
_NO_FRAMES = np.empty((10, 1))  # stands for the frames when the compiled integrator computes its own


def _load_compiled() -> Any:
    """:mod:`twin.sim.compiled`, or None when Numba is not installed (the Python backend then steps)."""
    try:
        from twin.sim import compiled
    except ImportError:
        return None
    compiled.ensure_ready()
    return compiled


def _sample(k: int, row: np.ndarray) -> Sample:
    """A Sample from a row of :meth:`Simulation.row` as an array, components first: (ROW_SIZE,) or (ROW_SIZE, N)."""
    parts = {name: np.moveaxis(row[cols], 0, -1) for name, cols in ROW_SLICES.items()}
    return Sample(k, float(row.flat[0]), **parts)
