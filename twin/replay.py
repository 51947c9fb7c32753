"""Play a recording back: its states on their Zenoh keys, into the viewer, at any speed.

:class:`Player` reads the state messages of a recording (:mod:`twin.recording`) tick by tick
and plays them on its own clock: a tick is due ``(log_time - log_time_0) / speed`` after
the start (``speed`` 0 plays as fast as possible), so a served run replays as it happened
and a headless run at the simulator's period. It looks like a twin server from outside:

- on Zenoh (:meth:`Player.serve`), each robot's state is published on
  ``omnitwin/<id>/state`` as recorded, with ``"replay": true`` added; ``omnitwin/<id>/info``
  answers the recorded configuration with a ``replay`` entry; ``omnitwin/<id>/cmd/<verb>``
  takes ``pause``, ``resume``, ``step`` {"n"}, ``rate`` {"factor": speed} and ``reset``
  (back to the start), and refuses the rest with a clear error; ``omnitwin/<id>/alive``
  is held while it plays;
- in process it has the server's ``robot_ids``, ``info``, ``submit`` and ``add_observer``,
  so :class:`twin.viewer.Viewer` shows a replay as it shows a live twin, its observers
  getting a :class:`twin.server.Snapshot` per tick.

The recording is streamed, not loaded: a long run or a large fleet costs one tick of memory.
"""

from __future__ import annotations

import concurrent.futures
import json
import logging
import math
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from twin import protocol
from twin.recording import RecordingError, RecordingReader, key_kind, robot_of
from twin.server import Observers

__all__ = ["Player", "ReplayError", "Tick"]

log = logging.getLogger("twin.replay")

_PER_ROBOT = ("q", "xv", "theta", "w", "u", "xd", "xvd", "xad", "e")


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
        self._keys = {f"omnitwin/{rid}/state": rid for rid in self.robot_ids}
        self._infos = self._initial_infos()
        self._observers = Observers("replay observer")
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._paused = paused
        self._steps = 0  # ticks still to play while paused (a step command)
        self._step_future: concurrent.futures.Future | None = None
        self._rewind = False
        self._stopping = False
        self._done = threading.Event()
        self._thread: threading.Thread | None = None
        self.current: Tick | None = None
        self.played = 0
        self.passes = 0
        self.error: BaseException | None = None
        self._publish: Callable[[Tick], None] | None = None
        self._zenoh: _ZenohFront | None = None

    # -- the recording --------------------------------------------------------------------

    def _initial_infos(self) -> dict[str, dict[str, Any]]:
        """The first recorded info of each robot, or one made from the metadata."""
        meta = self.rec.metadata
        infos: dict[str, dict[str, Any]] = {}
        info_keys = {f"omnitwin/{rid}/info" for rid in self.robot_ids}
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
        fut: concurrent.futures.Future[dict[str, Any]] = concurrent.futures.Future()
        if robot_id not in self._infos:
            fut.set_result(protocol.error_reply(f"unknown robot {robot_id!r}; this replay plays "
                                                f"{', '.join(self.robot_ids)}"))
            return fut
        try:
            cmd = protocol.decode_command(verb, payload)
        except protocol.ProtocolError as exc:
            fut.set_result(protocol.error_reply(str(exc)))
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
            elif isinstance(cmd, protocol.Step):
                if self._step_future is not None:
                    fut.set_result(protocol.error_reply("step: a step is in progress"))
                    return fut
                self._paused = True
                self._steps = cmd.n
                self._step_future = fut
            else:
                fut.set_result(protocol.error_reply(
                    f"{verb}: this is a replay of {self.rec.path.name}; it plays what was recorded and takes only "
                    "pause, resume, step, rate and reset"))
                return fut
            self._wake.set()
            if fut is not self._step_future:
                fut.set_result(protocol.ok_reply(**self._clock_reply()))
        return fut

    def _clock_reply(self) -> dict[str, Any]:
        tick = self.current
        first = tick.states[next(iter(tick.states))] if tick else {}
        return {"clock": self.clock, "rate": self.speed, "k": first.get("k", 0), "t": first.get("t", 0.0),
                "robots": list(self.robot_ids), "replay": True}

    def add_observer(self, fn: Callable[[Any], None]) -> None:
        """Call ``fn(snapshot)`` (a :class:`twin.server.Snapshot`) from the player's thread
        after every tick played; it must return at once."""
        self._observers.add(fn)

    def remove_observer(self, fn: Callable[[Any], None]) -> None:
        self._observers.remove(fn)

    # -- playing --------------------------------------------------------------------------

    @staticmethod
    def _check_speed(speed: float) -> None:
        if not (isinstance(speed, (int, float)) and math.isfinite(speed) and 0 <= speed <= protocol.MAX_RATE):
            raise ValueError(f"speed must be between 0 and {protocol.MAX_RATE:g}, got {speed!r}")

    def serve(self, session: Any) -> Player:
        """Publish on ``session`` (an open Zenoh session): states, info, commands, liveliness.
        Call before :meth:`start`; :meth:`stop` undeclares it all (the session stays open)."""
        self._zenoh = _ZenohFront(self, session)
        self._publish = self._zenoh.publish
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
        if self._publish is not None:
            self._publish(tick)
        if self._observers and len(tick.states) == len(self.robot_ids):
            self._observers.notify(self.snapshot(tick))

    def snapshot(self, tick: Tick) -> Any:
        """A tick as the server's :class:`twin.server.Snapshot` (every robot, in order)."""
        from twin.server import Snapshot
        from twin.sim import Sample

        first = tick.states[self.robot_ids[0]]

        def column(name: str) -> np.ndarray:
            rows = [tick.states[rid].get(name) for rid in self.robot_ids]
            return np.array([[math.nan if v is None else v for v in row] for row in rows], dtype=float)

        k, t = int(first.get("k", tick.seq)), float(first.get("t", 0.0))
        sample = Sample(k, t, *(column(name) for name in _PER_ROBOT))
        return Snapshot(
            seq=tick.seq, k=k, t=t, wall=float(first.get("wall", time.time())), period=self.period,
            robot_ids=tuple(self.robot_ids), sample=sample, running=self.clock == "running", clock=self.clock,
            mode=str(first.get("mode", "ideal")), rate=self.speed, overruns=int(first.get("overruns", 0)),
            skipped=0, late=0.0)


class _ZenohFront:
    """The replay on Zenoh: state publishers (reliable: a replay is not real time), info and
    command queryables, liveliness tokens."""

    def __init__(self, player: Player, session: Any) -> None:
        import zenoh

        self.player = player
        self.session = session
        self.publishers: dict[str, Any] = {}
        self.entities: list[Any] = []
        try:
            for rid in player.robot_ids:
                self.publishers[rid] = session.declare_publisher(
                    protocol.state_key(rid), encoding=zenoh.Encoding.APPLICATION_JSON,
                    congestion_control=zenoh.CongestionControl.BLOCK)
                self.entities.append(session.declare_queryable(protocol.cmd_key(rid, "**"), self._command(rid)))
                self.entities.append(session.declare_queryable(protocol.info_key(rid), self._info(rid)))
                self.entities.append(session.liveliness().declare_token(protocol.alive_key(rid)))
        except Exception:
            self.close()
            raise

    def publish(self, tick: Tick) -> None:
        for rid, state in tick.states.items():
            publisher = self.publishers.get(rid)
            if publisher is not None:
                publisher.put(json.dumps({**state, "replay": True}).encode())

    def _info(self, rid: str) -> Callable[[Any], None]:
        def on_query(query: Any) -> None:
            with query:
                query.reply(protocol.info_key(rid), protocol.encode_reply(self.player.info(rid)))

        return on_query

    def _command(self, rid: str) -> Callable[[Any], None]:
        def on_query(query: Any) -> None:
            key = str(query.key_expr)
            verb = key.split("/", 3)[3] if key_kind(key) == "command" else key
            raw = query.payload.to_bytes() if query.payload is not None else None
            fut = self.player.submit(rid, verb, raw)
            if fut.done():
                self._reply(query, key, verb, fut)
            else:  # a step: answered when its ticks are played, off the Zenoh callback thread
                threading.Thread(target=self._reply, args=(query, key, verb, fut), daemon=True).start()

        return on_query

    @staticmethod
    def _reply(query: Any, key: str, verb: str, fut: concurrent.futures.Future) -> None:
        try:
            reply = fut.result(timeout=30.0)
        except concurrent.futures.TimeoutError:
            reply = protocol.error_reply(f"{verb}: no answer from the replay within 30 s")
        try:
            with query:
                query.reply(key, protocol.encode_reply(reply))
        except Exception as exc:  # the querier is gone
            log.debug("could not reply on %s: %s", key, exc)

    def close(self) -> None:
        for entity in (*self.entities, *self.publishers.values()):
            try:
                entity.undeclare()
            except Exception:  # already gone with a closed session
                pass
        self.entities, self.publishers = [], {}
