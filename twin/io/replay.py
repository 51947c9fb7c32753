"""Play a recording back: its states on their Zenoh keys, into the viewer, at any speed.

:class:`Player` reads the state messages of a recording (:mod:`twin.io.recording`) tick by tick
and plays them on its own clock: a tick is due ``(log_time - log_time_0) / speed`` after
the start (``speed`` 0 plays as fast as possible), so a served run replays as it happened
and a headless run at the simulator's period. It looks like a twin server from outside:

- it is a :class:`twin.service.Twin`, as the server is: ``robot_ids``, ``info``, ``submit``
  and observers getting a :class:`twin.service.Snapshot` per tick, so
  :class:`twin.viewer.Viewer` shows a replay as it shows a live twin;
- on Zenoh (:meth:`Player.serve`) the same front as the server's
  (:class:`twin.service.front.ZenohFront`) publishes each robot's state on
  ``omnitwin/<id>/state``: the recorded values, with the replay's own clock (``running``,
  ``clock``, ``rate``: its speed), ``"replay": true``, and its own ``dropped`` count (none:
  a replay waits for its publisher); ``omnitwin/<id>/info`` answers the recorded
  configuration with a ``replay`` entry; ``omnitwin/<id>/cmd/<verb>`` takes ``pause``,
  ``resume``, ``step`` {"n"}, ``rate`` {"factor": speed} and ``reset`` (back to the start),
  and refuses the rest with a clear error; ``omnitwin/<id>/alive`` is held while it plays.

A tick is played when the recording holds every replayed robot's state for it (the end of a
truncated recording may not).

The recording is streamed, not loaded: a long run or a large fleet costs one tick of memory.
"""

from __future__ import annotations

import concurrent.futures
import logging
import math
import threading
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import zenoh

from twin import protocol
from twin.io.recording import RecordingError, RecordingReader, robot_of
from twin.service.front import ZenohFront
from twin.service.interface import Observer, Observers, take_command
from twin.service.snapshot import Snapshot, snapshot_from_states

__all__ = ["Player", "ReplayError", "Tick"]

log = logging.getLogger(__name__)


class ReplayError(RuntimeError):
    """A recording that cannot be replayed (no states, unknown robots)."""


@dataclass(frozen=True)
class Tick:
    """One recorded tick: its log time [ns], sequence number and each robot's state dict."""

    log_time: int
    seq: int
    states: dict[str, dict[str, Any]]


class Player:
    """Replay ``rec`` (see the module docstring).

    ``robots`` limits the replay to some recorded robot ids; ``speed`` is the playback factor
    (1 as recorded, 0 as fast as possible); ``loop`` starts over at the end; ``paused`` starts
    paused at the first tick.
    """

    def __init__(self, rec: RecordingReader, *, robots: list[str] | None = None, speed: float = 1.0,
                 loop: bool = False, paused: bool = False) -> None:
        recorded = rec.robots
        if not recorded:
            raise ReplayError(f"{rec.path} holds no state messages: nothing to replay")
        unknown = [r for r in robots or [] if r not in recorded]
        if unknown:
            raise ReplayError(f"{rec.path} has no robot {', '.join(unknown)}; it holds {', '.join(recorded)}")
        self._check_speed(speed)
        self.rec = rec
        self.robot_ids: list[str] = list(robots or recorded)
        self.loop = loop
        self.speed = float(speed)
        self.period = float(rec.metadata.get("period", 0.02))
        self._keys = {protocol.state_key(rid): rid for rid in self.robot_ids}
        self._infos = self._initial_infos()
        self._observers = Observers("replay observer")
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._paused = paused
        self._steps = 0  # ticks still to play while paused (a step command)
        self._step_future: concurrent.futures.Future | None = None
        self._rewind = False
        self._start_at: dict[str, Any] | None = None  # k and t of the first state (see _start)
        self._stopping = False
        self._done = threading.Event()
        self._thread: threading.Thread | None = None
        self.current: Tick | None = None
        self.played = 0
        self.passes = 0
        self.error: BaseException | None = None
        self._zenoh: ZenohFront | None = None

    # -- the recording --------------------------------------------------------------------

    def _initial_infos(self) -> dict[str, dict[str, Any]]:
        """The first recorded info of each robot, or one made from the metadata."""
        meta = self.rec.metadata
        infos: dict[str, dict[str, Any]] = {}
        info_keys = {protocol.info_key(rid) for rid in self.robot_ids}
        if any(k in self.rec.keys for k in info_keys):
            for record in self.rec.records(keys=info_keys):
                infos.setdefault(record.robot, record.data)  # type: ignore[arg-type]
                if len(infos) == len(self.robot_ids):
                    break
        for rid in self.robot_ids:
            if rid not in infos:
                infos[rid] = {"schema": protocol.SCHEMA_VERSION, "robot": rid, "fleet": list(self.robot_ids),
                              "scenario": meta.get("scenario", ""), "period": self.period,
                              "plant": {"model": meta.get("plant", "paper"), "params": {}},
                              "controller": {"model": meta.get("controller", "paper"), "params": {}}}
        return infos

    def ticks(self) -> Iterator[Tick]:
        """The recorded ticks in order: consecutive states with one sequence number."""
        current: Tick | None = None
        for record in self.rec.records(kinds=["state", "info"]):
            if record.kind == "info":
                rid = robot_of(record.key)
                if rid in self._infos:
                    self._infos[rid] = record.data
                continue
            rid = self._keys.get(record.key)
            if rid is None:
                continue
            if not isinstance(record.data, dict):
                raise RecordingError(f"{self.rec.path}: a state on {record.key} is not a JSON object")
            seq = record.data.get("seq", record.sequence)
            if current is not None and (seq != current.seq or rid in current.states):
                yield current
                current = None
            if current is None:
                current = Tick(record.log_time, seq, {})
            current.states[rid] = record.data
        if current is not None:
            yield current

    # -- the server's face ----------------------------------------------------------------

    def info(self, robot_id: str) -> dict[str, Any]:
        """The recorded configuration of ``robot_id`` (latest at the current tick), with a
        ``replay`` entry: file, speed, clock, position."""
        if robot_id not in self._infos:
            raise KeyError(f"unknown robot {robot_id!r}; this replay plays {', '.join(self.robot_ids)}")
        tick = self.current
        state = tick.states.get(robot_id, {}) if tick else {}
        return {**self._infos[robot_id], "clock": self.clock, "rate": self.speed,
                "k": state.get("k", 0), "t": state.get("t", 0.0),
                "replay": {"file": str(self.rec.path), "speed": self.speed, "loop": self.loop,
                           "played": self.played, "passes": self.passes}}

    @property
    def clock(self) -> str:
        return "paused" if self._paused and not self._steps else "running"

    def submit(self, robot_id: str, verb: str, payload: Mapping[str, Any] | bytes | None = None
               ) -> concurrent.futures.Future[dict[str, Any]]:
        """A command, as the server takes it: pause, resume, step, rate (the speed) and reset
        (back to the start) act on the replay; anything else is refused."""
        cmd, fut = take_command(robot_id in self._infos, lambda: f"this replay plays {', '.join(self.robot_ids)}",
                                robot_id, verb, payload)
        if cmd is None:
            return fut
        with self._lock:
            if isinstance(cmd, protocol.Pause):
                self._paused = True
            elif isinstance(cmd, protocol.Resume):
                self._paused = False
                self._steps = 0
            elif isinstance(cmd, protocol.SetRate):
                self.speed = float(cmd.factor)
            elif isinstance(cmd, protocol.Reset):
                if cmd.q0 is not None or cmd.xv0 is not None:
                    fut.set_result(protocol.error_reply("reset: a replay goes back to its start; it takes no q0/xv0"))
                    return fut
                self._rewind = True
                self._wake.set()
                fut.set_result(protocol.ok_reply(**{**self._clock_reply(), **self._start()}))  # where it goes back to
                return fut
            elif isinstance(cmd, protocol.Step):
                if self._step_future is not None:
                    fut.set_result(protocol.error_reply("step: a step is in progress"))
                    return fut
                self._paused = True
                self._steps = cmd.n
                self._step_future = fut
                fut.set_running_or_notify_cancel()  # taken: it cannot be withdrawn any more
            else:
                fut.set_result(protocol.error_reply(
                    f"{verb}: this is a replay of {self.rec.path.name}; it plays what was recorded and takes only "
                    "pause, resume, step, rate and reset"))
                return fut
            self._wake.set()
            if fut is not self._step_future:
                fut.set_result(protocol.ok_reply(**self._clock_reply()))
        return fut

    def _start(self) -> dict[str, Any]:
        """``k`` and ``t`` of the recording's first state: where a reset goes back to."""
        if self._start_at is None:
            first = next((r.data for r in self.rec.records(kinds=["state"])
                          if r.key in self._keys and isinstance(r.data, dict)), {})
            self._start_at = {"k": first.get("k", 0), "t": first.get("t", 0.0)}
        return self._start_at

    def _clock_reply(self) -> dict[str, Any]:
        tick = self.current
        first = tick.states[next(iter(tick.states))] if tick else {}
        return {"clock": self.clock, "rate": self.speed, "k": first.get("k", 0), "t": first.get("t", 0.0),
                "robots": list(self.robot_ids), "replay": True}

    def add_observer(self, fn: Observer) -> None:
        """Call ``fn(snapshot)`` (a :class:`twin.service.Snapshot`) from the player's thread
        after every tick played; it must return at once."""
        self._observers.add(fn)

    def remove_observer(self, fn: Observer) -> None:
        self._observers.remove(fn)

    # -- playing --------------------------------------------------------------------------

    @staticmethod
    def _check_speed(speed: float) -> None:
        if not (isinstance(speed, (int, float)) and math.isfinite(speed) and 0 <= speed <= protocol.MAX_RATE):
            raise ValueError(f"speed must be between 0 and {protocol.MAX_RATE:g}, got {speed!r}")

    def serve(self, session: zenoh.Session) -> Player:
        """Publish on ``session`` (an open Zenoh session): states, info, commands, liveliness.
        Call before :meth:`start`; :meth:`stop` undeclares it all (the session stays open)."""
        self._zenoh = ZenohFront(self, session, lossless=True, command_timeout=30.0).open()
        return self

    def start(self) -> Player:
        """Start playing on the player's own thread."""
        self._thread = threading.Thread(target=self._run, name="omnitwin-replay", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout: float = 5.0) -> None:
        """Stop playing and undeclare the Zenoh side. Idempotent."""
        self._stopping = True
        self._wake.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)
        if self._zenoh is not None:
            self._zenoh.close()
            self._zenoh = None
        self._done.set()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the replay ends (its last tick played without ``loop``, or :meth:`stop`)."""
        return self._done.wait(timeout)

    def __enter__(self) -> Player:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run(self) -> None:
        try:
            while not self._stopping:
                self._play_once()
                self.passes += 1
                if not (self.loop or self._rewind):
                    break
                self._rewind = False
        except RecordingError as exc:  # a damaged file, not a bug: kept in ``error`` for the caller to say
            self.error = exc
            log.debug("the replay stopped: %s", exc)
        except BaseException as exc:
            self.error = exc
            log.exception("the replay failed")
        finally:
            with self._lock:
                fut, self._step_future = self._step_future, None
            if fut is not None and not fut.done():
                fut.set_result(protocol.error_reply("step: the replay ended before the step completed"))
            self._done.set()

    def _play_once(self) -> None:
        anchor: tuple[float, int] | None = None  # (wall time, log time) of the last re-anchoring
        speed = self.speed
        for tick in self.ticks():
            while True:  # wait for this tick's turn: paused, or its time not yet come
                if self._stopping or self._rewind:
                    return
                with self._lock:
                    paused, steps = self._paused, self._steps
                if paused and not steps:
                    anchor = None
                    self._wake.wait(0.1)
                    self._wake.clear()
                    continue
                if steps or self.speed == 0:
                    break
                if anchor is None or speed != self.speed:
                    speed = self.speed
                    anchor = (time.monotonic(), tick.log_time)
                due = anchor[0] + (tick.log_time - anchor[1]) * 1e-9 / speed
                remaining = due - time.monotonic()
                if remaining <= 0:
                    break
                self._wake.wait(min(remaining, 0.1))
                self._wake.clear()
            self._play(tick)
            with self._lock:
                if self._steps:
                    self._steps -= 1
                    if not self._steps and self._step_future is not None:
                        fut, self._step_future = self._step_future, None
                        fut.set_result(protocol.ok_reply(**self._clock_reply(), completed=True))

    def _play(self, tick: Tick) -> None:
        self.current = tick
        self.played += 1
        if self._observers and len(tick.states) == len(self.robot_ids):
            self._observers.notify(self.snapshot(tick))

    def snapshot(self, tick: Tick) -> Snapshot:
        """A tick as the server's :class:`twin.service.Snapshot` (every robot, in order)."""
        return snapshot_from_states(self.robot_ids, tick.states, seq=tick.seq, period=self.period,
                                    running=self.clock == "running", clock=self.clock, rate=self.speed)
