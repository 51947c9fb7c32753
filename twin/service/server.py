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
  (:mod:`twin.protocol`), queue it, and a small reply pool waits for the loop's answer and
  sends it (:mod:`twin.service.front`). A rejected command changes nothing; one the loop has
  not started within ``command_timeout`` is withdrawn and never applied.
- the **publisher thread** (:class:`twin.service.front.ZenohFront`) takes the snapshots the
  loop hands it through a bounded backlog (the loop never waits for it), encodes every
  robot's state to JSON (5-10 us per robot with msgspec, measured; off the loop), or the
  whole fleet's in one message (``state_topics``), and puts it; a tick is lost in one place
  only, visibly, counted in ``dropped``.

Pause, resume, step and rate act on the single clock, hence on every robot of the server;
their replies list the robots affected. Trajectory, velocity, gains, params and reset act on
one robot. A velocity command puts its robot in velocity mode (:mod:`twin.model.velocity`:
the reference shaped from the commanded body velocity, brought to rest when no velocity
command came for the deadman); a trajectory command puts it back.

Hardware mode (``mode="hardware"``): each robot's plant takes its torques from a
hardware-emulation bridge (``omnitwin bridge``), and the server's own controller runs as on
the prototype, from encoder counts and dead reckoning through the bridge, unless an external
controller takes its place; :class:`twin.service.hardware_mode.HardwareMode` does that
period, called from the loop in place of the ideal step.
"""


from __future__ import annotations

import concurrent.futures
import functools
import logging
import math
import platform
import queue
import threading
import time
from collections.abc import Mapping
from importlib import metadata
from typing import Any

import numpy as np
import zenoh

from twin import __version__, protocol
from twin.infra import SessionError, open_session
from twin.model.control import GainError
from twin.service.config import ServerConfig
from twin.service.fleet import Fleet, RefusedError
from twin.service.front import ZenohFront
from twin.service.hardware_mode import HardwareConfig, HardwareMode
from twin.service.interface import CommandObserver, Observer, Observers, take_command
from twin.service.snapshot import Snapshot

__all__ = ["ServerError", "TwinServer"]

log = logging.getLogger(__name__)

RUNNING, PAUSED, STEPPING = "running", "paused", "stepping"
APPLY_BUDGET = 0.2
"""The share of a period the loop spends applying commands between two ticks, at most (wall
time, the robot info they change included); the rest wait in the queue (which, full, refuses
at once as busy), so that a flood never costs the loop its period. At least one command is
applied each period, whatever it costs."""


class ServerError(RuntimeError):
    """The server cannot start (Zenoh endpoint in use, bad Zenoh config) or was misused."""


def _versions() -> dict[str, str]:
    def dist(name: str) -> str:
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            return "unknown"

    return {"omnitwin": __version__, "schema": str(protocol.SCHEMA_VERSION), "eclipse-zenoh": dist("eclipse-zenoh"),
            "numpy": np.__version__, "python": platform.python_version()}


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


class TwinServer:
    """The twin as a service: see the module docstring. Use as a context manager, or call
    :meth:`start` and :meth:`stop`.

    Construction builds the simulation (and raises ``ValueError`` for a bad configuration);
    :meth:`start` opens the Zenoh session (``ServerError`` if the endpoint is in use) and
    starts the loop. The first tick publishes the initial instant without stepping.
    """

    def __init__(self, config: ServerConfig | None = None) -> None:
        self.config = config or ServerConfig()
        duration = self.config.duration
        self.robot_ids: list[str] = self.config.ids()
        self._index = {rid: i for i, rid in enumerate(self.robot_ids)}
        self._fleet = Fleet(self.config, self.robot_ids, self.config.envelope)
        self.period: float = self._fleet.period
        self.mode = self.config.mode
        self._hardware: HardwareMode | None = None
        self._resets = [0] * len(self.robot_ids)
        self._versions = _versions()
        self._info = [self._fleet.robot_info(i) for i in range(len(self.robot_ids))]
        self._end_k = None if duration is None else round(duration / self.period)
        hardware = self.config.hardware
        # hardware mode, waiting for the bridges: paused until every robot's bridge is ready
        self._awaiting_bridges = (self.mode == "hardware" and hardware is not None and hardware.wait_for_bridges
                                  and not self.config.paused)
        self._clock = PAUSED if self.config.paused or self._awaiting_bridges else RUNNING
        self._rate = float(self.config.rate)
        self._step_target: int | None = None
        self._step_future: concurrent.futures.Future | None = None
        self._seq = 0
        self._overruns = 0
        self._skipped = 0
        self._reanchor = False
        self._finished = False
        self._commands: queue.Queue = queue.Queue(maxsize=self.config.command_queue)
        self._submit_lock = threading.Lock()
        self._wake = threading.Event()
        self._done = threading.Event()
        self._stopping = False
        self._started = False
        self._observers = Observers("observer")
        self._command_observers = Observers("command observer")
        self._latest: Snapshot | None = None
        self._last_publish = -math.inf  # monotonic time of the last snapshot handed out
        self._applied_since_tick = 0  # commands applied since the last tick
        self._applying_since_tick = 0.0  # wall seconds spent applying them
        self._extra_due: float | None = None  # when a snapshot of commands' effects is to be handed out
        self._lateness = _Ring(100_000)
        self._work = _Ring(100_000)
        self._thread: threading.Thread | None = None
        self._session: zenoh.Session | None = None
        self._front: ZenohFront | None = None
        self._ros: Any = None  # a twin.ros.node.RosNode with config.ros
        self._dropped = 0
        self.error: BaseException | None = None

    # -- lifecycle ---------------------------------------------------------------------------

    def start(self) -> TwinServer:
        """Open the Zenoh session (if configured) and start the loop thread."""
        if self._started:
            raise ServerError("this server was already started")
        self._started = True
        if self.config.zenoh:
            cfg = self.config
            try:
                self._session = open_session(cfg.listen, cfg.connect, cfg.zenoh_config,
                                             max_message_size=cfg.max_message_size, identity=cfg.secure,
                                             served=self.robot_ids)
            except SessionError as exc:
                self._done.set()
                raise ServerError(str(exc)) from None
            try:
                self._front = ZenohFront(self, self._session, state_topics=cfg.state_topics, name=cfg.name,
                                         fleet_encoding=cfg.fleet_encoding,
                                         backlog=cfg.publish_backlog, command_timeout=cfg.command_timeout).open()
                if self.mode == "hardware":
                    self._hardware = HardwareMode(self._session, self.robot_ids, self._fleet.sim,
                                                  cfg.hardware or HardwareConfig(), cfg.lockstep)
                if cfg.ros is not None:
                    from twin.ros.node import RosNode  # rosbags and the URDF: only when asked

                    self._ros = RosNode(self, self._session, cfg.ros).open()
            except BaseException:
                self._close_zenoh()
                self._done.set()
                raise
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
        self._close_zenoh()
        self._done.set()

    def _close_zenoh(self) -> None:
        if self._ros is not None:
            self._ros.close()
            self._ros = None
        if self._hardware is not None:
            self._hardware.close()
            self._hardware = None
        if self._front is not None:
            self._front.close()
            self._dropped = self._front.dropped
            self._front = None
        if self._session is not None:
            self._session.close()
            self._session = None

    def __enter__(self) -> TwinServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the loop has ended (``duration`` reached, an error, or :meth:`stop`)."""
        return self._done.wait(timeout)

    @property
    def session(self) -> zenoh.Session | None:
        """The server's open Zenoh session (None before :meth:`start`, after :meth:`stop`, or
        without Zenoh), e.g. to record the bridge's traffic beside the states."""
        return self._session

    @property
    def ros(self) -> Any:
        """The :class:`twin.ros.node.RosNode` serving ROS 2 (``config.ros``), else None."""
        return self._ros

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
        reply = (protocol.error_reply(f"{verb}: not applied: withdrawn before the loop took it")
                 if fut.cancelled() else fut.result())
        try:
            fn(robot_id, verb, payload, reply)
        except Exception:
            log.exception("command observer %r raised", fn)

    def _submit(self, robot_id: str, verb: str, payload: Mapping[str, Any] | bytes | None = None
                ) -> concurrent.futures.Future[dict[str, Any]]:
        """Validate and queue (see :meth:`submit`)."""
        index = self._index.get(robot_id) if isinstance(robot_id, str) else None
        cmd, fut = take_command(index is not None, lambda: f"this server serves {self._describe_ids()}", robot_id, verb,
                                payload)
        if cmd is None:
            return fut
        assert index is not None
        with self._submit_lock:
            if self._stopping:
                fut.set_result(protocol.error_reply("server stopped"))
                return fut
            try:
                self._commands.put_nowait((index, cmd, fut))
            except queue.Full:
                fut.set_result(protocol.busy_reply(
                    f"{verb}: busy: {self.config.command_queue} commands are waiting for the loop; try again"))
                return fut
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
            **({"hardware": {**self._hardware.info(i), "waiting_for_bridges": self._awaiting_bridges}}
               if self._hardware is not None else {}), "keys": keys,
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
            on_time = self._wait_until(deadline) if period > 0 else True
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

    def _wait_until(self, deadline: float) -> bool:
        """Wait for ``deadline``, serving commands as they arrive (within one wake-up, whatever
        the rate); False if the clock changed meanwhile (the caller ticks and re-anchors) or
        the server is stopping. A clock change ticks at once, but never sooner than a period
        after the last snapshot, so a flood of clock commands costs at most one tick a period."""
        while True:
            now = time.monotonic()
            if self._reanchor:
                deadline = min(deadline, max(now, self._last_publish + self.period))
            if self._extra_due is not None and now >= self._extra_due:
                self._publish_extra()
            wake_at = deadline if self._extra_due is None else min(deadline, self._extra_due)
            if now >= wake_at:
                if now >= deadline:
                    return not self._reanchor
                continue
            if self._wake.wait(wake_at - now):
                self._wake.clear()
                if self._stopping:
                    return False
                self._serve_commands(deadline)

    def _serve_commands(self, deadline: float) -> None:
        """Apply what is queued now, between ticks; if that changed the twin and the next tick
        is more than a period away, hand out its effects before it (at most one snapshot a
        period, however many commands came)."""
        if self._drain_commands() and not self._reanchor and self._extra_due is None:
            due = max(time.monotonic(), self._last_publish + self.period)
            if due < deadline:
                self._extra_due = due

    def _publish_extra(self) -> None:
        """Hand out a snapshot of the current instant without stepping (commands' effects)."""
        self._extra_due = None
        snapshot = self._snapshot(0.0)
        self._latest = snapshot
        self._notify(snapshot)

    def _tick(self, late: float) -> None:
        """One tick: drain commands -> controller + plant step -> snapshot -> observers."""
        self._applied_since_tick, self._applying_since_tick = 0, 0.0
        self._drain_commands()
        if self._awaiting_bridges and self._hardware is not None and self._hardware.ready:
            self._awaiting_bridges = False
            self._set_clock(RUNNING)
            log.info("every robot's bridge is ready: the clock runs")
        if self._clock != PAUSED and self._seq > 0:
            self._step()
            self._after_step()
        self._extra_due = None  # this tick shows everything applied so far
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
        for i in self._fleet.check():  # robots that left the envelope: held where they were
            log.warning("robot %s stopped: %s", self.robot_ids[i], self._fleet.faults[i])
            self._info[i] = self._fleet.robot_info(i)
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
        faults = self._fleet.faults
        bridge_faults = hardware.pop("fault", (False,) * len(faults))
        reasons = tuple(reason or ("bridge lost: the wheels are braked to rest" if lost else "")
                        for reason, lost in zip(faults, bridge_faults))
        snap = Snapshot(
            seq=self._seq, k=sample.k, t=sample.t, wall=time.time(), period=self.period,
            robot_ids=tuple(self.robot_ids), sample=sample, running=self._clock != PAUSED, clock=self._clock,
            mode=self.mode, rate=self._rate, overruns=self._overruns, skipped=self._skipped, late=late,
            lockstep=self.config.lockstep, resets=tuple(self._resets), fault=tuple(bool(r) for r in reasons),
            fault_reason=reasons, motion=tuple(self._fleet.motion),
            deadman=tuple(self._fleet.deadman_out(sample.t).tolist()), **hardware,
        )
        self._seq += 1
        self._last_publish = time.monotonic()
        return snap

    def _notify(self, snapshot: Snapshot) -> None:
        self._observers.notify(snapshot)

    # -- commands, applied by the loop at a step boundary -----------------------------------

    def _drain_commands(self) -> bool:
        """Apply the queued commands, for up to :data:`APPLY_BUDGET` of a period since the last
        tick (the rest wait for the next); True if any was applied."""
        applied = 0
        budget = APPLY_BUDGET * (self._wall_period() or self.period)
        start = time.monotonic()
        while self._applied_since_tick == 0 or self._applying_since_tick + (time.monotonic() - start) < budget:
            try:
                index, cmd, fut = self._commands.get_nowait()
            except queue.Empty:
                break
            if not fut.set_running_or_notify_cancel():
                continue  # withdrawn at its deadline: never applied
            applied += 1
            self._applied_since_tick += 1
            try:
                reply = self._apply(index, cmd, fut)
            except (GainError, RefusedError) as exc:  # e.g. gains the sampled loop cannot take: nothing changed
                reply = protocol.error_reply(f"{cmd.verb}: {exc}")
            except Exception as exc:  # a bug, not bad input (that was refused in submit)
                log.exception("applying %s to %s failed", cmd.verb, self.robot_ids[index])
                reply = protocol.error_reply(f"{cmd.verb}: internal error: {exc}")
            # info is current before the reply goes out: a client that reads it right after sees the change
            if isinstance(cmd, protocol.SetModel):
                self._info = [self._fleet.robot_info(i) for i in range(len(self.robot_ids))]
            elif isinstance(cmd, protocol.SetVelocity):  # 50-100 Hz per robot: refresh only what it changed
                self._info[index]["trajectory"] = dict(self._fleet.trajectory_info[index])
                self._info[index]["motion"] = self._fleet.motion[index]
            elif cmd.verb not in protocol.CLOCK_VERBS:
                self._info[index] = self._fleet.robot_info(index)
            if reply is not None:
                fut.set_result(reply)
        self._applying_since_tick += time.monotonic() - start
        if not self._commands.empty() and self._applying_since_tick < budget:
            self._wake.set()  # more to do at the next wake-up
        return applied > 0

    def _apply(self, index: int, cmd: protocol.Command, fut: concurrent.futures.Future) -> dict[str, Any] | None:
        """Apply one command; the reply, or None when it comes later (a step)."""
        if isinstance(cmd, (protocol.Pause, protocol.Resume, protocol.Step)):
            self._awaiting_bridges = False  # the clock is the user's from now on
        if isinstance(cmd, protocol.Pause):
            self._set_clock(PAUSED)
        elif isinstance(cmd, protocol.Resume):
            self._set_clock(RUNNING)
        elif isinstance(cmd, protocol.SetRate):
            if cmd.factor != self._rate:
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
                     protocol.SetVelocity: self._fleet.set_velocity, protocol.SetGains: self._fleet.set_gains,
                     protocol.SetParams: self._fleet.set_params, protocol.SetModel: self._fleet.set_model}[type(cmd)]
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
        if clock != self._clock:
            self._reanchor = True
        self._clock = clock
        if leaving_step:
            done = target is not None and self._fleet.sim.k >= target
            extra = {} if done else {"note": f"interrupted ({clock}) before k = {target}"}
            self._finish_step(protocol.ok_reply(**self._clock_reply(), completed=done, **extra))

    def _finish_step(self, reply: dict[str, Any]) -> None:
        fut, self._step_future, self._step_target = self._step_future, None, None
        if fut is not None and not fut.done():
            fut.set_result(reply)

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
