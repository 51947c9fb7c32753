"""The real-time twin server: one clock, one command queue, a fleet stepped as one batch.

:class:`TwinServer` steps a :class:`twin.sim.Simulation` of every robot it serves (one
batch, q of shape (N, 5); the simulator runs a fleet of one on its faster float path) on one
clock, publishes every tick over Zenoh, and takes commands from Zenoh queryables and from
in-process callers (the browser GUI) through one path, :meth:`TwinServer.submit`.

Threads and who owns what:

- the **loop thread** owns the simulation and the only clock (``time.monotonic``). Tick j
  is due at ``anchor + j * T / rate`` (absolute deadlines, so no drift); the anchor moves
  only when the clock is paused, resumed or its rate changes. Each tick: drain the command
  queue and apply the commands -> controller + plant step -> :class:`Snapshot` ->
  observers. A tick that ends after the next deadline is an *overrun* (counted, published);
  when the loop falls more than ``max_lag`` seconds behind, it gives up the missed slots
  (counted as *skipped*) instead of racing to catch up. ``rate`` 0 runs as fast as possible.
- **Zenoh callbacks** never touch the simulation: they decode and validate a command
  (:mod:`twin.protocol`), queue it, and a small reply pool waits for the loop's answer
  (with a timeout) and sends it. A rejected command changes nothing.
- the **publisher thread** takes the snapshots the loop hands it through a bounded backlog
  (the loop never waits for it), encodes every robot's state to JSON (5-10 us per robot
  with msgspec, measured; off the loop), or the whole fleet's in one message
  (``state_topics``), and puts it with congestion control BLOCK. So a message is
  lost in one place only, visibly: when the publisher falls behind (a slow network or a
  stuck subscriber: Zenoh closes a link that blocks for 5 s), the backlog drops its oldest
  ticks and counts them in ``dropped``. Zenoh's DROP policy was tried and rejected: it lost
  about one state in 10 000 of a 100-robot fleet on a loaded machine, without a trace.

Pause, resume, step and rate act on the single clock, hence on every robot of the server;
their replies list the robots affected. Trajectory, gains, params and reset act on one robot.

Hardware mode (``mode="hardware"``, issue 6): each robot's plant takes its torques from a
hardware-emulation bridge (``omnitwin bridge``), and the server's own controller runs as on
the prototype, from encoder counts and dead reckoning through the bridge, unless an external
controller takes its place; :class:`twin.bridge.HardwareMode` does that period, called from
the loop in place of the ideal step.
"""

from __future__ import annotations

import collections
import concurrent.futures
import functools
import gc
import logging
import math
import platform
import queue
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from twin import __version__, dynamics, protocol, sim
from twin import trajectory as trajectories
from twin.control import Gains, ResolvedAccelerationController
from twin.params import RobotParams
from twin.session import DEFAULT_ENDPOINT, SessionError, open_session

if TYPE_CHECKING:
    from twin.bridge import HardwareConfig, HardwareMode

__all__ = ["Observers", "ServerConfig", "ServerError", "Snapshot", "TwinServer", "encode_fleet_snapshot",
           "encode_snapshot"]

log = logging.getLogger("twin.server")

RUNNING, PAUSED, STEPPING = "running", "paused", "stepping"
MODES = ("ideal", "hardware")


class ServerError(RuntimeError):
    """The server cannot start (Zenoh endpoint in use, bad Zenoh config) or was misused."""


@dataclass
class ServerConfig:
    """What :class:`TwinServer` serves and how.

    Robots: ``robots`` robots with ids ``robot0``..., or the ids ``robot_ids``; all start at
    the scenario's pose, or on a square grid ``spacing`` metres apart (each robot's
    trajectory moved with it). Models, parameters and gains default to the scenario's.
    Mode: ``mode`` "ideal" (full state feedback) or "hardware" (through a bridge per robot,
    ``hardware`` its settings, :class:`twin.bridge.HardwareConfig`); ``lockstep`` makes each
    period wait for the bridge instead of the wall clock (with ``rate`` 0: deterministic and
    as fast as possible).
    Clock: ``period`` T [s] (default the scenario's, 20 ms), ``substeps`` RK4 steps per
    period, ``rate`` real-time factor (0 = as fast as possible), ``paused`` to start paused,
    ``duration`` to stop after that many simulated seconds, ``max_lag`` [s] of wall time the
    loop may fall behind before it skips slots. Zenoh (``zenoh`` False serves in-process
    only): ``listen`` and ``connect`` endpoints, ``zenoh_config`` a Zenoh JSON5 file;
    ``command_timeout`` [s] a queryable waits for the loop; ``publish_backlog`` robot states
    the publisher may hold before dropping ticks (at most 4096 ticks). State out:
    ``state_topics`` "robot" (``omnitwin/<id>/state``, one message per robot per tick),
    "fleet" (``omnitwin/@fleet/<name>/state``, one message per tick for every robot: for
    fleets too large to publish robot by robot) or "both"; ``name`` names the server there.
    """

    scenario: str = "table3"
    mode: str = "ideal"
    lockstep: bool = False
    hardware: HardwareConfig | None = None
    robots: int = 1
    robot_ids: Sequence[str] | None = None
    spacing: float = 0.0
    plant: str = "paper"
    controller: str = "paper"
    plant_params: RobotParams | None = None
    controller_params: RobotParams | None = None
    kp: Any = None
    kv: Any = None
    period: float | None = None
    substeps: int = 1
    rate: float = 1.0
    paused: bool = False
    duration: float | None = None
    max_lag: float = 0.25
    zenoh: bool = True
    listen: Sequence[str] = (DEFAULT_ENDPOINT,)
    connect: Sequence[str] = ()
    zenoh_config: str | Path | None = None
    command_timeout: float = 5.0
    publish_backlog: int = 65536
    state_topics: str = "robot"
    name: str = "twin"

    def ids(self) -> list[str]:
        """The robot ids served, validated."""
        if self.robot_ids is not None:
            ids = [protocol.check_robot_id(r) for r in self.robot_ids]
        else:
            if not (isinstance(self.robots, int) and self.robots >= 1):
                raise ValueError(f"robots must be a positive integer, got {self.robots!r}")
            ids = [f"robot{i}" for i in range(self.robots)]
        if not ids or len(set(ids)) != len(ids):
            raise ValueError(f"robot ids must be distinct and at least one, got {ids}")
        return ids


@dataclass(frozen=True)
class Snapshot:
    """The twin after one tick of the clock, handed to every observer (read-only).

    ``sample`` is the batched :class:`twin.sim.Sample` at instant ``k`` with a leading robot
    axis (q (N, 5), xv (N, 3), theta w u (N, 4), xd xvd xad e (N, 3)), in ``robot_ids``
    order; its ``u`` is the torque held from this instant. ``seq`` counts ticks from 0 (one
    per snapshot, paused ticks included), ``t = k * period`` [s], ``wall`` is ``time.time()``
    [s], ``late`` how late the tick started after its deadline [s]. Per robot: ``resets``
    since start; in hardware mode ``bridge`` (what the bridge did for the period that ended
    here), ``fault`` (the bridge is lost: braking) and ``missed`` deadlines, and the sample's
    ``u`` is the torque the bridge's drives held over that period.
    """

    seq: int
    k: int
    t: float
    wall: float
    period: float
    robot_ids: tuple[str, ...]
    sample: sim.Sample
    running: bool
    clock: str
    mode: str
    rate: float
    overruns: int
    skipped: int
    late: float
    lockstep: bool = False
    resets: tuple[int, ...] = ()
    bridge: tuple[str, ...] = ()
    fault: tuple[bool, ...] = ()
    missed: tuple[int, ...] = ()


def _versions() -> dict[str, str]:
    def dist(name: str) -> str:
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            return "unknown"

    return {"omnitwin": __version__, "schema": str(protocol.SCHEMA_VERSION), "eclipse-zenoh": dist("eclipse-zenoh"),
            "numpy": np.__version__, "python": platform.python_version()}


class _Fleet:
    """The simulation of every robot and each robot's settings; touched only by the loop.

    The simulation is always built as a fleet (q0 of shape (N, 5)), so its outputs carry the
    robot axis; :class:`twin.sim.Simulation` runs a fleet of one on its faster float path.
    """

    def __init__(self, config: ServerConfig, ids: list[str]) -> None:
        sc = sim.scenario(config.scenario)
        self.scenario = sc
        self.ids = ids
        n = len(ids)
        period = sc.period if config.period is None else config.period
        if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
            raise ValueError(f"period must be a positive number of seconds, got {period!r}")
        gains = Gains(sc.kp if config.kp is None else config.kp, sc.kv if config.kv is None else config.kv)
        if gains.kp.ndim != 1 or gains.kv.ndim != 1:
            raise ValueError("kp and kv must be one value or three (x, y, phi)")
        self.kp = np.tile(gains.kp, (n, 1))
        self.kv = np.tile(gains.kv, (n, 1))
        self.plant_params = [config.plant_params or sc.plant_params] * n
        self.controller_params = [config.controller_params or sc.controller_params] * n
        self.plant_name, self.controller_name = config.plant, config.controller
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
        controller = ResolvedAccelerationController(
            self._model(config.controller, self.controller_params), Gains(self.kp, self.kv))
        self.sim = sim.Simulation(
            self._model(config.plant, self.plant_params), controller, trajs, self.q0, self.xv0,
            period=period, substeps=config.substeps,
        )
        self._changes = 0
        self._cache: tuple[tuple[int, int], sim.Sample] | None = None

    @property
    def period(self) -> float:
        return self.sim.period

    @staticmethod
    def _model(name: str, params: list[RobotParams]) -> dynamics.Model:
        """One model for the fleet: shared parameters when every robot has the same (faster)."""
        return dynamics.make_model(name, params[0] if len(set(params)) == 1 else params)

    def sample(self) -> sim.Sample:
        """The current instant, read-only, robot axis first; computed once per step or change."""
        key = (self.sim.k, self._changes)
        if self._cache is None or self._cache[0] != key:
            raw = self.sim.observe()
            for a in raw[2:]:
                a.setflags(write=False)
            self._cache = (key, raw)
        return self._cache[1]

    # -- per-robot commands: each validates everything before it changes anything ------------

    def reset(self, i: int, cmd: protocol.Reset) -> dict[str, Any]:
        q0 = self.q0[i] if cmd.q0 is None else np.array(cmd.q0)
        xv0 = self.xv0[i] if cmd.xv0 is None else np.array(cmd.xv0)
        self.sim.reset(q0, xv0, robots=[i])
        self._changes += 1
        return {"q": q0.tolist(), "xv": xv0.tolist()}

    def set_trajectory(self, i: int, cmd: protocol.SetTrajectory) -> dict[str, Any]:
        base = cmd.trajectory
        if cmd.frame == "robot":
            origin = tuple(float(v) for v in self.sample().q[i, :3])
        else:
            origin = tuple(float(v) for v in base.start_pose())
        t0 = self.sim.t
        self.sim.set_trajectory(trajectories.Anchored(base, t0, origin), robots=[i])
        self._changes += 1
        self.trajectory_info[i] = {**cmd.to_payload(), "t0": t0, "origin": list(origin)}
        return {"trajectory": self.trajectory_info[i]}

    def set_gains(self, i: int, cmd: protocol.SetGains) -> dict[str, Any]:
        kp, kv = self.kp.copy(), self.kv.copy()
        if cmd.kp is not None:
            kp[i] = cmd.kp
        if cmd.kv is not None:
            kv[i] = cmd.kv
        self.sim.set_gains(Gains(kp, kv))
        self.kp, self.kv = kp, kv
        self._changes += 1
        return {"gains": self.gains(i)}

    def set_params(self, i: int, cmd: protocol.SetParams) -> dict[str, Any]:
        plant_params, controller_params = list(self.plant_params), list(self.controller_params)
        plant = controller = None
        if cmd.plant is not None:
            plant_params[i] = plant_params[i].replace(**cmd.plant)
            plant = self._model(self.plant_name, plant_params)
        if cmd.controller is not None:
            controller_params[i] = controller_params[i].replace(**cmd.controller)
            controller = self._model(self.controller_name, controller_params)
        if plant is not None:
            self.sim.plant = plant
        if controller is not None:
            self.sim.controller.model = controller
        self.sim.invalidate()
        self.plant_params, self.controller_params = plant_params, controller_params
        self._changes += 1
        return {"plant": plant_params[i].to_dict(), "controller": controller_params[i].to_dict()}

    def set_model(self, i: int, cmd: protocol.SetModel) -> dict[str, Any]:
        """Another dynamic model for the plant and/or controller of every robot (one batch)."""
        plant = None if cmd.plant is None else self._model(cmd.plant, self.plant_params)
        controller = None if cmd.controller is None else self._model(cmd.controller, self.controller_params)
        if plant is not None:
            self.sim.plant, self.plant_name = plant, cmd.plant
        if controller is not None:
            self.sim.controller.model, self.controller_name = controller, cmd.controller
        self.sim.invalidate()
        self._changes += 1
        return {"plant": self.plant_name, "controller": self.controller_name, "robots": list(self.ids)}

    def gains(self, i: int) -> dict[str, list[float]]:
        return {"kp": self.kp[i].tolist(), "kv": self.kv[i].tolist()}

    def robot_info(self, i: int) -> dict[str, Any]:
        """The static part of :meth:`TwinServer.info` for robot i."""
        rid = self.ids[i]
        return {
            "plant": {"model": self.plant_name, "params": self.plant_params[i].to_dict()},
            "controller": {"model": self.controller_name, "params": self.controller_params[i].to_dict()},
            "gains": self.gains(i),
            "trajectory": dict(self.trajectory_info[i]),
            "initial": {"q0": self.q0[i].tolist(), "xv0": self.xv0[i].tolist()},
            "keys": {"state": protocol.state_key(rid), "cmd": protocol.cmd_key(rid, "<verb>"),
                     "info": protocol.info_key(rid), "alive": protocol.alive_key(rid)},
        }


class _Ring:
    """The last ``capacity`` floats, in a NumPy array: a deque of 100 000 floats would cost every
    full garbage collection 100 000 visits (several ms, a late tick), an array none."""

    def __init__(self, capacity: int) -> None:
        self._data = np.empty(capacity)
        self._count = 0

    def append(self, value: float) -> None:
        self._data[self._count % len(self._data)] = value
        self._count += 1

    def values(self) -> np.ndarray:
        """The values kept (in no particular order), a copy."""
        return self._data[:min(self._count, len(self._data))].copy()


Observer = Callable[[Snapshot], None]
CommandObserver = Callable[[str, str, Any, dict[str, Any]], None]


def encode_snapshot(snap: Snapshot, dropped: int = 0) -> list[bytes]:
    """Every robot's state message at ``snap``, as published on ``omnitwin/<id>/state``
    (``dropped``: ticks the publisher has dropped so far)."""
    return protocol.encode_states(snap.robot_ids, **_state_fields(snap, dropped))


def encode_fleet_snapshot(snap: Snapshot, server: str, dropped: int = 0) -> bytes:
    """The fleet message at ``snap``, as published on ``omnitwin/@fleet/<server>/state``."""
    return protocol.encode_fleet_state(server, snap.robot_ids, **_state_fields(snap, dropped))


def _state_fields(snap: Snapshot, dropped: int) -> dict[str, Any]:
    s = snap.sample
    per_robot: dict[str, Any] = {"resets": snap.resets or (0,) * len(snap.robot_ids)}
    if snap.bridge:
        per_robot.update(bridge=snap.bridge, fault=snap.fault, missed=snap.missed)
    return dict(
        arrays={"q": s.q, "xv": s.xv, "theta": s.theta, "w": s.w, "u": s.u, "xd": s.xd, "xvd": s.xvd, "xad": s.xad,
                "e": s.e},
        seq=snap.seq, k=snap.k, t=snap.t, wall=snap.wall, period=snap.period, running=snap.running,
        clock=snap.clock, mode=snap.mode, rate=snap.rate, overruns=snap.overruns, late=snap.late,
        dropped=dropped, per_robot=per_robot, lockstep=snap.lockstep,
    )


class Observers:
    """Callbacks called from one thread (the loop's), added and removed from any other.

    The list is copy-on-write, so adding or removing never waits for a round of calls; a
    callback that raises is logged and removed, and never stops the caller.
    """

    def __init__(self, what: str) -> None:
        self._what = what
        self._fns: tuple[Callable[..., None], ...] = ()
        self._lock = threading.Lock()

    def add(self, fn: Callable[..., None]) -> None:
        with self._lock:
            self._fns = (*self._fns, fn)

    def remove(self, fn: Callable[..., None]) -> None:
        """Stop calling ``fn`` (compared with ==, so a bound method passed again matches)."""
        with self._lock:
            self._fns = tuple(o for o in self._fns if o != fn)

    def __iter__(self) -> Iterator[Callable[..., None]]:
        return iter(self._fns)

    def __bool__(self) -> bool:
        return bool(self._fns)

    def notify(self, *args: Any) -> None:
        for fn in self._fns:
            try:
                fn(*args)
            except Exception:
                log.exception("%s %r raised; it is removed", self._what, fn)
                self.remove(fn)


class TwinServer:
    """The twin as a service: see the module docstring. Use as a context manager, or call
    :meth:`start` and :meth:`stop`.

    Construction builds the simulation (and raises ``ValueError`` for a bad configuration);
    :meth:`start` opens the Zenoh session (``ServerError`` if the endpoint is in use) and
    starts the loop. The first tick publishes the initial instant without stepping.
    """

    def __init__(self, config: ServerConfig | None = None) -> None:
        self.config = config or ServerConfig()
        if not (isinstance(self.config.rate, (int, float)) and 0 <= self.config.rate <= protocol.MAX_RATE):
            raise ValueError(f"rate must be between 0 and {protocol.MAX_RATE:g}, got {self.config.rate!r}")
        duration = self.config.duration
        if duration is not None and not (math.isfinite(duration) and duration >= 0):
            raise ValueError(f"duration must be a non-negative number of seconds, got {duration!r}")
        self.robot_ids: list[str] = self.config.ids()
        self._index = {rid: i for i, rid in enumerate(self.robot_ids)}
        self._fleet = _Fleet(self.config, self.robot_ids)
        self.period: float = self._fleet.period
        if self.config.mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {self.config.mode!r}")
        if self.config.mode == "hardware" and not self.config.zenoh:
            raise ValueError("hardware mode talks to its bridges over Zenoh: it needs zenoh=True")
        if self.config.state_topics not in protocol.STATE_TOPICS:
            raise ValueError(f"state_topics must be one of {', '.join(protocol.STATE_TOPICS)}, "
                             f"got {self.config.state_topics!r}")
        protocol.fleet_state_key(self.config.name)  # a valid name, or ProtocolError (a ValueError)
        self.mode = self.config.mode
        self._hardware: HardwareMode | None = None
        self._resets = [0] * len(self.robot_ids)
        self._versions = _versions()
        self._info = [self._fleet.robot_info(i) for i in range(len(self.robot_ids))]
        self._end_k = None if duration is None else round(duration / self.period)
        self._clock = PAUSED if self.config.paused else RUNNING
        self._rate = float(self.config.rate)
        self._step_target: int | None = None
        self._step_future: concurrent.futures.Future | None = None
        self._seq = 0
        self._overruns = 0
        self._skipped = 0
        self._reanchor = False
        self._finished = False
        self._commands: queue.SimpleQueue = queue.SimpleQueue()
        self._submit_lock = threading.Lock()
        self._wake = threading.Event()
        self._done = threading.Event()
        self._stopping = False
        self._started = False
        self._observers = Observers("observer")
        self._command_observers = Observers("command observer")
        self._latest: Snapshot | None = None
        self._lateness = _Ring(100_000)
        self._work = _Ring(100_000)
        self._thread: threading.Thread | None = None
        self._front: _ZenohFront | None = None
        self._dropped = 0
        self.error: BaseException | None = None

    # -- lifecycle ---------------------------------------------------------------------------

    def start(self) -> TwinServer:
        """Open the Zenoh session (if configured) and start the loop thread."""
        if self._started:
            raise ServerError("this server was already started")
        self._started = True
        if self.config.zenoh:
            self._front = _ZenohFront(self)
            try:
                self._front.open()
            except SessionError as exc:
                self._front = None
                self._done.set()
                raise ServerError(str(exc)) from None
            if self.mode == "hardware":
                from twin.bridge import HardwareConfig, HardwareMode

                self._hardware = HardwareMode(self._front.session, self.robot_ids, self._fleet.sim,
                                              self.config.hardware or HardwareConfig(), self.config.lockstep)
        # Exempt what is alive now (modules, compiled code, this setup) from the garbage collector:
        # a full collection walks every tracked object, with Numba loaded some 140 000 (about 40 ms
        # here), and a large fleet's allocations trigger one about once a second: a late tick each.
        gc.collect()
        gc.freeze()
        self._thread = threading.Thread(target=self._run, name="twin-loop", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the loop, answer every pending command, close the Zenoh session. Idempotent."""
        with self._submit_lock:
            self._stopping = True
        self._wake.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)
            if self._thread.is_alive():
                log.error("the loop thread did not stop within %.1f s", timeout)
        self._fail_pending("server stopped")
        if self._hardware is not None:
            self._hardware.close()
            self._hardware = None
        if self._front is not None:
            self._front.close()
            self._dropped = self._front.dropped
            self._front = None
        self._done.set()

    def __enter__(self) -> TwinServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the loop has ended (``duration`` reached, an error, or :meth:`stop`)."""
        return self._done.wait(timeout)

    @property
    def session(self) -> Any:
        """The server's open Zenoh session (None before :meth:`start`, after :meth:`stop`, or
        without Zenoh), e.g. to record the bridge's traffic beside the states."""
        return None if self._front is None else self._front.session

    @property
    def running(self) -> bool:
        """True while the loop thread runs."""
        return self._thread is not None and self._thread.is_alive()

    # -- the public command path ------------------------------------------------------------

    def submit(self, robot_id: str, verb: str, payload: Mapping[str, Any] | bytes | None = None
               ) -> concurrent.futures.Future[dict[str, Any]]:
        """Queue a command for robot ``robot_id``; the future's result is the reply dict.

        ``payload`` is a dict (from a GUI) or raw JSON bytes (from Zenoh). Validation happens
        here, at once: a bad command resolves to ``{"ok": false, "error": ...}`` and is never
        queued. A valid one is applied by the loop at the next step boundary; ``step``
        resolves when its n periods are done. Done-callbacks run in the loop thread and must
        return at once.
        """
        fut = self._submit(robot_id, verb, payload)
        for fn in self._command_observers:
            fut.add_done_callback(functools.partial(self._command_done, fn, robot_id, verb, payload))
        return fut

    def add_command_observer(self, fn: CommandObserver) -> None:
        """Call ``fn(robot_id, verb, payload, reply)`` when a command submitted from now on is
        answered (refused ones too), from the thread that answers it; it must return at once."""
        self._command_observers.add(fn)

    @staticmethod
    def _command_done(fn: CommandObserver, robot_id: str, verb: str, payload: Any,
                      fut: concurrent.futures.Future) -> None:
        try:
            fn(robot_id, verb, payload, fut.result())
        except Exception:
            log.exception("command observer %r raised", fn)

    def _submit(self, robot_id: str, verb: str, payload: Mapping[str, Any] | bytes | None = None
                ) -> concurrent.futures.Future[dict[str, Any]]:
        """Validate and queue (see :meth:`submit`)."""
        fut: concurrent.futures.Future[dict[str, Any]] = concurrent.futures.Future()
        index = self._index.get(robot_id) if isinstance(robot_id, str) else None
        if index is None:
            fut.set_result(protocol.error_reply(f"unknown robot {robot_id!r}; this server serves "
                                                f"{self._describe_ids()}"))
            return fut
        try:
            cmd = protocol.decode_command(verb, payload)
        except protocol.ProtocolError as exc:
            fut.set_result(protocol.error_reply(str(exc)))
            return fut
        with self._submit_lock:
            if self._stopping:
                fut.set_result(protocol.error_reply("server stopped"))
                return fut
            self._commands.put((index, cmd, fut))
        self._wake.set()
        return fut

    def info(self, robot_id: str) -> dict[str, Any]:
        """Robot ``robot_id``'s full current configuration (what ``omnitwin/<id>/info`` replies)."""
        i = self._index.get(robot_id)
        if i is None:
            raise KeyError(f"unknown robot {robot_id!r}; this server serves {self._describe_ids()}")
        latest = self._latest
        topics = self.config.state_topics
        keys = {name: key for name, key in self._info[i]["keys"].items() if name != "state" or topics != "fleet"}
        if topics != "robot":
            keys["fleet_state"] = protocol.fleet_state_key(self.config.name)
        return {
            "schema": protocol.SCHEMA_VERSION, "robot": robot_id, "fleet": list(self.robot_ids),
            "server": self.config.name, "state_topics": topics,
            "versions": dict(self._versions), "scenario": self.config.scenario,
            "period": self.period, "substeps": self._fleet.sim.substeps, "rate": self._rate,
            "clock": self._clock, "mode": self.mode, "lockstep": self.config.lockstep,
            "k": 0 if latest is None else latest.k, "t": 0.0 if latest is None else latest.t,
            "overruns": self._overruns, "verbs": list(protocol.VERBS), **self._info[i],
            **({"hardware": self._hardware.info(i)} if self._hardware is not None else {}), "keys": keys,
        }

    def add_observer(self, fn: Observer) -> None:
        """Call ``fn(snapshot)`` from the loop thread after every tick. It must return at once
        (store the snapshot, wake its own thread); one that raises is logged and removed."""
        self._observers.add(fn)

    def remove_observer(self, fn: Observer) -> None:
        """Stop calling ``fn``; no error if it is not an observer."""
        self._observers.remove(fn)

    def latest(self) -> Snapshot | None:
        """The last snapshot (None before the first tick)."""
        return self._latest

    def stats(self) -> dict[str, float]:
        """Timing of the loop so far: lateness of tick starts and work per tick [s] (p50, p99,
        max over the last 100 000 running ticks at a real-time rate), overruns, skipped slots,
        ticks the publisher dropped."""
        late, work = self._lateness.values(), self._work.values()

        def pct(a: np.ndarray, q: float) -> float:
            return float(np.percentile(a, q)) if a.size else math.nan

        return {
            "ticks": float(self._seq), "overruns": float(self._overruns), "skipped": float(self._skipped),
            "dropped": float(self._front.dropped if self._front else self._dropped),
            "late_p50": pct(late, 50), "late_p99": pct(late, 99), "late_max": pct(late, 100),
            "work_p50": pct(work, 50), "work_p99": pct(work, 99), "work_max": pct(work, 100),
        }

    def _describe_ids(self) -> str:
        ids = self.robot_ids
        return ", ".join(ids) if len(ids) <= 6 else f"{ids[0]} ... {ids[-1]} ({len(ids)} robots)"

    # -- the loop ------------------------------------------------------------------------------

    def _run(self) -> None:
        try:
            self._schedule()
        except BaseException as exc:
            self.error = exc
            log.exception("the server loop failed; stopping")
        finally:
            if self._stopping:
                self._fail_pending("server stopped")
            elif self._finished:
                self._fail_pending(f"server stopped at the end of its duration (t = {self._fleet.sim.t:g} s)")
            else:
                self._fail_pending("server loop failed")
            self._done.set()

    def _wall_period(self) -> float:
        """Wall seconds per tick; 0 when running as fast as possible. Paused ticks keep T."""
        if self._rate > 0:
            return self.period / self._rate
        return self.period if self._clock == PAUSED else 0.0

    def _schedule(self) -> None:
        anchor, j = time.monotonic(), 0
        while not self._stopping:
            period = self._wall_period()
            deadline = anchor + j * period
            on_time = self._sleep_until(deadline) if period > 0 else True
            if self._stopping:
                break
            started = time.monotonic()
            late = started - deadline if period > 0 and on_time else 0.0
            clock_before = self._clock
            self._tick(late)
            ended = time.monotonic()
            if clock_before != PAUSED and period > 0:
                self._lateness.append(late)
                self._work.append(ended - started)
            if self._finished:
                break
            if self._reanchor or not on_time:
                anchor, j, self._reanchor = started, 1, False
                continue
            j += 1
            behind = ended - (anchor + j * period)
            if period > 0 and clock_before != PAUSED and behind > 0:
                self._overruns += 1
                if behind > self.config.max_lag:
                    self._skipped += int(behind / period)
                    anchor, j = ended, 0

    def _sleep_until(self, deadline: float) -> bool:
        """Sleep to ``deadline``; False if woken early (stop, or a command while paused)."""
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return True
            if self._wake.wait(remaining):
                self._wake.clear()
                if self._stopping or (self._clock == PAUSED and not self._commands.empty()):
                    return False

    def _tick(self, late: float) -> None:
        """One tick: drain commands -> controller + plant step -> snapshot -> observers."""
        self._drain_commands()
        if self._clock != PAUSED and self._seq > 0:
            self._step()
            self._after_step()
        snapshot = self._snapshot(late)
        self._latest = snapshot
        self._notify(snapshot)

    def _step(self) -> None:
        """One period: full state feedback (ideal mode), or through the bridges (hardware mode)."""
        if self._hardware is None:
            self._fleet.sim.step()
        else:
            self._hardware.step(self._fleet.sim, self._wall_period())

    def _after_step(self) -> None:
        k = self._fleet.sim.k
        if self._clock == STEPPING and self._step_target is not None and k >= self._step_target:
            self._set_clock(PAUSED)
        if self._end_k is not None and k >= self._end_k:
            self._finished = True

    def _snapshot(self, late: float) -> Snapshot:
        sample = self._fleet.sample()
        hardware: dict[str, Any] = {}
        if self._hardware is not None:
            applied = self._hardware.applied.copy()
            applied.setflags(write=False)
            sample = sample._replace(u=applied)
            hardware = self._hardware.status()
        snap = Snapshot(
            seq=self._seq, k=sample.k, t=sample.t, wall=time.time(), period=self.period,
            robot_ids=tuple(self.robot_ids), sample=sample, running=self._clock != PAUSED, clock=self._clock,
            mode=self.mode, rate=self._rate, overruns=self._overruns, skipped=self._skipped, late=late,
            lockstep=self.config.lockstep, resets=tuple(self._resets), **hardware,
        )
        self._seq += 1
        return snap

    def _notify(self, snapshot: Snapshot) -> None:
        self._observers.notify(snapshot)

    # -- commands, applied by the loop at a step boundary -----------------------------------

    def _drain_commands(self) -> None:
        while True:
            try:
                index, cmd, fut = self._commands.get_nowait()
            except queue.Empty:
                return
            if not fut.set_running_or_notify_cancel():
                continue
            try:
                reply = self._apply(index, cmd, fut)
            except Exception as exc:  # a bug, not bad input (that was refused in submit)
                log.exception("applying %s to %s failed", cmd.verb, self.robot_ids[index])
                reply = protocol.error_reply(f"{cmd.verb}: internal error: {exc}")
            if reply is not None:
                fut.set_result(reply)
            if isinstance(cmd, protocol.SetModel):  # every robot's models changed
                self._info = [self._fleet.robot_info(i) for i in range(len(self.robot_ids))]
            elif cmd.verb not in protocol.CLOCK_VERBS:
                self._info[index] = self._fleet.robot_info(index)

    def _apply(self, index: int, cmd: protocol.Command, fut: concurrent.futures.Future) -> dict[str, Any] | None:
        """Apply one command; the reply, or None when it comes later (a step)."""
        if isinstance(cmd, protocol.Pause):
            self._set_clock(PAUSED)
        elif isinstance(cmd, protocol.Resume):
            self._set_clock(RUNNING)
        elif isinstance(cmd, protocol.SetRate):
            self._rate = cmd.factor
            self._reanchor = True
        elif isinstance(cmd, protocol.Step):
            if self._clock == STEPPING:
                return protocol.error_reply(
                    f"step: a step to k = {self._step_target} is in progress; wait for its reply or pause first")
            self._set_clock(STEPPING)
            self._step_target = self._fleet.sim.k + cmd.n
            self._step_future = fut
            return None
        else:
            robot = self.robot_ids[index]
            apply = {protocol.Reset: self._fleet.reset, protocol.SetTrajectory: self._fleet.set_trajectory,
                     protocol.SetGains: self._fleet.set_gains, protocol.SetParams: self._fleet.set_params,
                     protocol.SetModel: self._fleet.set_model}[type(cmd)]
            fields = apply(index, cmd)  # type: ignore[operator]
            if isinstance(cmd, protocol.Reset):
                self._resets[index] += 1
                if self._hardware is not None:
                    self._hardware.reset(index)
            return protocol.ok_reply(robot=robot, k=self._fleet.sim.k, t=self._fleet.sim.t, **fields)
        return protocol.ok_reply(**self._clock_reply())

    def _clock_reply(self) -> dict[str, Any]:
        return {"clock": self._clock, "rate": self._rate, "k": self._fleet.sim.k, "t": self._fleet.sim.t,
                "robots": list(self.robot_ids)}

    def _set_clock(self, clock: str) -> None:
        """Change the clock's state; leaving ``stepping`` answers the pending step."""
        leaving_step = self._clock == STEPPING and clock != STEPPING
        target = self._step_target
        self._clock = clock
        self._reanchor = True
        if leaving_step:
            done = target is not None and self._fleet.sim.k >= target
            extra = {} if done else {"note": f"interrupted ({clock}) before k = {target}"}
            self._finish_step(protocol.ok_reply(**self._clock_reply(), completed=done, **extra))

    def _finish_step(self, reply: dict[str, Any]) -> None:
        fut, self._step_future, self._step_target = self._step_future, None, None
        if fut is not None and not fut.done():
            fut.set_result(reply)

    def _is_pending_step(self, fut: concurrent.futures.Future) -> bool:
        return fut is self._step_future

    def _fail_pending(self, message: str) -> None:
        """Answer every command still queued or pending (after the loop has stopped)."""
        with self._submit_lock:
            self._stopping = True
        if self._thread is not None and self._thread.is_alive() and self._thread is not threading.current_thread():
            return  # the loop still owns them
        self._finish_step(protocol.error_reply(f"step: {message} before the step completed"))
        while True:
            try:
                _, cmd, fut = self._commands.get_nowait()
            except queue.Empty:
                break
            if not fut.done():
                fut.set_result(protocol.error_reply(f"{cmd.verb}: {message}"))


class _ZenohFront:
    """The server's Zenoh side: state publishers, command and info queryables, liveliness."""

    def __init__(self, server: TwinServer) -> None:
        self.server = server
        self.config = server.config
        n = len(server.robot_ids)
        self._backlog: collections.deque[Snapshot] = collections.deque(
            maxlen=min(4096, max(2, self.config.publish_backlog // n)))
        self._fleet_publisher: Any = None
        self._ready = threading.Event()
        self._closing = False
        self.dropped = 0
        self.session: Any = None
        self._entities: list[Any] = []
        self._publishers: list[Any] = []
        self._replies = concurrent.futures.ThreadPoolExecutor(max_workers=4, thread_name_prefix="twin-reply")
        self._thread = threading.Thread(target=self._publish_loop, name="twin-publish", daemon=True)

    def open(self) -> None:
        import zenoh

        self.session = open_session(self.config.listen, self.config.connect, self.config.zenoh_config)
        topics = self.config.state_topics

        def publisher(key: str) -> Any:
            return self.session.declare_publisher(key, encoding=zenoh.Encoding.APPLICATION_JSON,
                                                  congestion_control=zenoh.CongestionControl.BLOCK)

        try:
            if topics != "robot":
                self._fleet_publisher = publisher(protocol.fleet_state_key(self.config.name))
            for rid in self.server.robot_ids:
                if topics != "fleet":
                    self._publishers.append(publisher(protocol.state_key(rid)))
                self._entities.append(self.session.declare_queryable(
                    protocol.cmd_key(rid, "**"), functools.partial(self._on_command, rid)))
                self._entities.append(self.session.declare_queryable(
                    protocol.info_key(rid), functools.partial(self._on_info, rid)))
                self._entities.append(self.session.liveliness().declare_token(protocol.alive_key(rid)))
        except Exception:
            self.session.close()
            raise
        self._thread.start()
        self.server.add_observer(self._on_snapshot)

    def close(self) -> None:
        """Publish what is left (for at most a second), answer pending queries, close the session."""
        self.server.remove_observer(self._on_snapshot)
        self._closing = True
        self._ready.set()
        if self._thread.is_alive():
            self._thread.join(2.0)
        self._replies.shutdown(wait=True, cancel_futures=False)
        for entity in (*self._entities, *self._publishers, *filter(None, [self._fleet_publisher])):
            try:
                entity.undeclare()
            except Exception:  # already gone with a closed session
                pass
        self.session.close()

    # -- state out ------------------------------------------------------------------------

    def _on_snapshot(self, snapshot: Snapshot) -> None:
        if len(self._backlog) == self._backlog.maxlen:
            self.dropped += 1
        self._backlog.append(snapshot)
        self._ready.set()

    def _publish_loop(self) -> None:
        flush_until = math.inf
        while True:
            self._ready.wait()
            self._ready.clear()
            if self._closing:
                flush_until = min(flush_until, time.monotonic() + 1.0)
            while self._backlog and time.monotonic() < flush_until:
                self._publish(self._backlog.popleft())
            if self._closing:
                return

    def _publish(self, snap: Snapshot) -> None:
        if self._fleet_publisher is not None:
            self._fleet_publisher.put(encode_fleet_snapshot(snap, self.config.name, self.dropped))
        if self._publishers:
            for publisher, payload in zip(self._publishers, encode_snapshot(snap, self.dropped)):
                publisher.put(payload)

    # -- commands in --------------------------------------------------------------------------

    def _on_info(self, robot_id: str, query: Any) -> None:
        with query:
            query.reply(protocol.info_key(robot_id), protocol.encode_reply(self.server.info(robot_id)))

    def _on_command(self, robot_id: str, query: Any) -> None:
        key = str(query.key_expr)
        parts = key.split("/")
        verb = "/".join(parts[3:]) if len(parts) >= 4 and parts[2] == "cmd" else key
        reply_key = protocol.cmd_key(robot_id, verb) if verb in protocol.VERBS else key
        raw = query.payload.to_bytes() if query.payload is not None else None
        fut = self.server.submit(robot_id, verb, raw)
        if fut.done():
            self._reply(query, reply_key, fut.result())
        else:
            try:
                self._replies.submit(self._reply_when_done, query, reply_key, verb, fut)
            except RuntimeError:  # the pool is shut down: the server is stopping
                self._reply(query, reply_key, protocol.error_reply("server stopped"))

    def _reply_when_done(self, query: Any, key: str, verb: str, fut: concurrent.futures.Future) -> None:
        timeout = self.config.command_timeout
        while True:
            try:
                reply = fut.result(timeout)
                break
            except concurrent.futures.TimeoutError:
                if not self.server._is_pending_step(fut):  # a step in progress is waited for
                    reply = protocol.error_reply(f"{verb}: no answer from the server loop within {timeout:g} s")
                    break
        self._reply(query, key, reply)

    @staticmethod
    def _reply(query: Any, key: str, reply: dict[str, Any]) -> None:
        try:
            with query:
                query.reply(key, protocol.encode_reply(reply))
        except Exception as exc:  # the querier is gone: nothing to tell
            log.debug("could not reply on %s: %s", key, exc)

