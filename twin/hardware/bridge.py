"""The hardware-emulation bridge: the prototype's interface board as a separate process on Zenoh.

On the prototype (Section 5.2) a PC wrote D/A voltages and read encoder pulse counts through an
interface board; it never saw torques or the true state. ``omnitwin bridge --robot ID`` plays
that board between the twin's server and any controller:

- controller side (what the prototype's PC saw): it publishes the counters at every sampling
  instant on ``omnitwin/<id>/hw/counts`` and takes four voltages per period on
  ``omnitwin/<id>/hw/dac``;
- plant side: it reads the twin's state on ``omnitwin/<id>/state`` (wheel angles, steering
  angles, wheel rates) and publishes the drives' wheel torques on ``omnitwin/<id>/plant/torque``;
- a liveliness token ``omnitwin/<id>/bridge/alive`` while it runs.

One period, seq = k: the server publishes state k; the bridge answers with counts k; the
controller answers with dac k; the bridge answers with torque k, which the server holds over
[t_k, t_k + T). When no voltage for period k comes within ``dac_timeout`` the D/A holds its
voltage (no torque: the drives never keep accelerating on a stale command); after
``watchdog`` such periods in a row the watchdog sets the D/A to 0 V and the drives brake the
wheels to rest, until the controller writes again.

:class:`BridgeCore` is the bridge's logic (no I/O) and :class:`Bridge` the process around it.
The two ends other programs use are :mod:`twin.hardware.controller_link` (a controller's side)
and :mod:`twin.hardware.plant_link` (the server's side).
"""

from __future__ import annotations

import queue
import secrets
import sys
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from twin.hardware.board import Board, BoardParams
from twin.infra import DEFAULT_ENDPOINT, Declarations, Identity, QueryError, UnreachableError, open_session, query
from twin.model.params import RobotParams
from twin.protocol import (
    CountsMessage,
    DacMessage,
    ProtocolError,
    State,
    TorqueMessage,
    bridge_alive_key,
    check_robot_id,
    counts_key,
    dac_key,
    decode_info,
    info_key,
    state_key,
    torque_key,
)
from twin.protocol.guard import Ignored, SequenceGuard

__all__ = ["Bridge", "BridgeConfig", "BridgeCore", "BridgeError"]

class BridgeError(RuntimeError):
    """The bridge cannot start: no server answering, bad configuration."""


# -- the bridge's logic ------------------------------------------------------------------------


class BridgeCore:
    """The board between the twin and a controller, one period at a time; no I/O.

    ``on_state`` takes the twin's state at a new instant and returns the counts to publish;
    ``on_dac`` takes the controller's voltages for that instant and returns the torques;
    ``on_timeout`` is called when no voltages came in time and returns the torques of a
    silent period (hold, or the watchdog's brake after ``watchdog`` silent periods).
    """

    def __init__(self, board: BoardParams, robot: RobotParams, period: float, watchdog: int = 5,
                 boot: str | None = None) -> None:
        if not (isinstance(watchdog, int) and watchdog >= 1):
            raise ValueError(f"watchdog must be a positive number of periods, got {watchdog!r}")
        self.params = (board, robot, float(period))
        self.period = float(period)
        self.watchdog = watchdog
        self.boot = boot or secrets.token_hex(4)
        self.resets: int | None = None  # the twin's reset count of the robot
        self.k: int | None = None  # the latest instant seen
        self.pending: int | None = None  # the instant whose voltages are awaited
        self.fired = 0  # times the watchdog fired
        self.stale = 0  # voltage messages for another instant than the pending one
        self.ignored = 0  # states whose instant could not be believed (far from the stream's)
        self.guard = SequenceGuard()
        self._w = np.zeros(4)
        self._power_up()

    def _power_up(self) -> None:
        """A fresh board: counters from the next sample, D/A at 0 V, drives at rest."""
        self.board = Board(*self.params)
        self._v: np.ndarray | None = None  # the last voltages written
        self.status = "ok"  # what the drives did in the last period
        self.silent = 0  # periods in a row without voltages

    def on_state(self, state: State) -> CountsMessage | None:
        """Counts for a new sampling instant; ``None`` for an instant already seen (a paused
        clock), or one the stream's sequence makes impossible (counted in ``ignored``)."""
        jumps = self.guard.jumps
        if not self.guard.accept(state.k):
            self.ignored += 1
            return None
        if self.guard.jumps != jumps:  # the server's clock started again (a restart): so does the board
            self.k = None
            self._power_up()
        if self.k is not None and state.k <= self.k:
            return None
        q = np.array(state.q)
        theta = np.array(state.theta)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(theta))):
            return None  # a diverged twin: nothing to count
        if self.resets is not None and state.resets != self.resets:  # the twin moved the robot: power up again
            self._power_up()
        self.resets = state.resets
        self.k = state.k
        self.pending = state.k
        self._w = np.nan_to_num(np.array(state.w))
        c = self.board.sample(theta, q)
        return CountsMessage(
            state.k, state.t, self.boot, state.resets, tuple(c.wheel.tolist()), tuple(c.steer.tolist()),
            tuple(c.wheel_total.tolist()), tuple(c.steer_total.tolist()), self.status,
            tuple(self.board.last_voltage.tolist()), tuple(self.board.saturated.tolist()),
        )

    def on_dac(self, msg: DacMessage) -> TorqueMessage | None:
        """Torques for the pending instant from the controller's voltages; ``None`` if they are for another."""
        if self.pending is None or msg.seq != self.pending:
            self.stale += 1
            return None
        self._v = np.array(msg.v)
        self.silent = 0
        return self._torque(self.board.output(self._v), "ok")

    def on_timeout(self) -> TorqueMessage | None:
        """Torques for the pending instant when its voltages did not come; ``None`` if nothing is pending."""
        if self.pending is None:
            return None
        self.silent += 1
        if self.silent >= self.watchdog or self.status == "watchdog":
            if self.status != "watchdog":
                self.fired += 1
            self._v = None
            return self._torque(self.board.stop(self._w), "watchdog")
        if self._v is None:  # never commanded since power-up: 0 V, the drives' reference, no torque
            return self._torque(np.zeros(4), "hold")
        return self._torque(self.board.output(self._v), "hold")  # the D/A holds its last voltage

    def _torque(self, u: np.ndarray, status: str) -> TorqueMessage:
        seq, self.pending = self.pending, None
        self.status = status
        return TorqueMessage(seq, self.boot, tuple(np.asarray(u, dtype=float).tolist()), status,
                             tuple(self.board.last_voltage.tolist()), tuple(self.board.saturated.tolist()))


# -- the bridge process --------------------------------------------------------------------------


@dataclass(frozen=True)
class BridgeConfig:
    """What ``omnitwin bridge`` runs with.

    ``period`` and ``params`` (the plant's Table 1 values, for the wheels' inertia) come from
    the server's ``info`` unless given. ``dac_timeout`` is how long the bridge waits for a
    controller's voltages after publishing counts [wall s] (default 1.2 wall periods), and
    ``lockstep_timeout`` the same when the server runs in lockstep. The bridge's session is a
    Zenoh client of the server it connects to (so controllers connected to the same server
    reach it through the server); with ``listen`` endpoints it is a peer instead. ``secure``:
    the identity it joins the secure profile with (role ``bridge-<robot>``, see
    :mod:`twin.infra.security`).
    """

    robot: str = "robot0"
    connect: tuple[str, ...] = (DEFAULT_ENDPOINT,)
    listen: tuple[str, ...] = ()
    config_file: Path | None = None
    board: BoardParams = field(default_factory=BoardParams)
    watchdog: int = 5
    dac_timeout: float | None = None
    lockstep_timeout: float = 1.0
    period: float | None = None
    params: RobotParams | None = None
    info_timeout: float = 10.0
    secure: Identity | None = None


def _query_info(session: zenoh.Session, robot: str, timeout: float) -> dict[str, Any]:
    """The server's ``omnitwin/<id>/info``, asked again until ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    last = "no reply"
    while time.monotonic() < deadline:
        try:
            answers = query(session, info_key(robot), timeout=min(1.0, max(0.1, deadline - time.monotonic())))
        except QueryError as exc:
            raise BridgeError(str(exc)) from None
        for answer in answers:
            if not answer.ok:
                last = answer.error or "error"
                continue
            try:
                return decode_info(answer.payload)
            except ProtocolError as exc:
                last = str(exc)
        time.sleep(0.1)
    raise BridgeError(f"no server answers {info_key(robot)} within {timeout:g} s ({last}); "
                      "start `omnitwin serve` first, or give --period and --params")

class Bridge:
    """``omnitwin bridge``: :class:`BridgeCore` on Zenoh. ``start()``, then ``stop()`` (or ``with``).

    Zenoh callbacks only queue the raw messages; one thread decodes them and runs the core, so
    messages are handled in the order they came.
    """

    def __init__(self, config: BridgeConfig, log: Callable[[str], None] | None = None) -> None:
        check_robot_id(config.robot)
        self.config = config
        self.log = log or (lambda text: print(f"omnitwin bridge {config.robot}: {text}", file=sys.stderr, flush=True))
        self.core: BridgeCore | None = None
        self.invalid = 0  # malformed messages received
        self._ignored = Ignored(self.log, "a malformed message")
        self.error: Exception | None = None
        self._events: queue.Queue[tuple[str, bytes]] = queue.Queue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._session: zenoh.Session | None = None
        self._declared: Declarations | None = None

    def start(self) -> Bridge:
        """Open the session, learn the period and the plant from the server, start serving."""
        cfg = self.config
        # A client session reaches every controller the server's peer session routes for; a peer
        # would see only the peers it links to directly (scouting is off).
        self._session = self._open(cfg)
        try:
            period, params = cfg.period, cfg.params
            if period is None or params is None:
                info = _query_info(self._session, cfg.robot, cfg.info_timeout)
                period = float(info["period"]) if period is None else period
                params = RobotParams.from_dict(info["plant"]["params"]) if params is None else params
            self.core = BridgeCore(cfg.board, params, period, cfg.watchdog)
            d = self._declared = Declarations(self._session)
            self._counts = d.publisher(counts_key(cfg.robot), block=False)
            self._torque = d.publisher(torque_key(cfg.robot), block=False)
            d.subscriber(state_key(cfg.robot), lambda sample: self._events.put(("state", sample.payload.to_bytes())))
            d.subscriber(dac_key(cfg.robot), lambda sample: self._events.put(("dac", sample.payload.to_bytes())))
            d.token(bridge_alive_key(cfg.robot))
        except BaseException:
            self._close()
            raise
        self._thread = threading.Thread(target=self._loop, name=f"bridge-{cfg.robot}", daemon=True)
        self._thread.start()
        self.log(f"up (boot {self.core.boot}, T = {period * 1e3:g} ms, watchdog {cfg.watchdog} periods)")
        return self

    @staticmethod
    def _open(cfg: BridgeConfig) -> zenoh.Session:
        """The bridge's session, tried again until the server's endpoint answers (for ``info_timeout`` s)."""
        try:
            return open_session(cfg.listen or None, cfg.connect or None, cfg.config_file,
                                mode="peer" if cfg.listen else "client", wait=cfg.info_timeout, identity=cfg.secure)
        except UnreachableError as exc:
            if cfg.secure is not None:
                raise BridgeError(f"no server answers within {cfg.info_timeout:g} s: {exc}") from None
            raise BridgeError(f"no server answers on {', '.join(cfg.connect)} within {cfg.info_timeout:g} s; "
                              "start `omnitwin serve --mode hardware` first, or pass --connect") from None

    def stop(self) -> None:
        """Stop serving, withdraw the token, close the session."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        self._close()

    def _close(self) -> None:
        if self._declared is not None:
            self._declared.close()
            self._declared = None
        if self._session is not None:
            self._session.close()
            self._session = None

    def __enter__(self) -> Bridge:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _timeout(self, state: State) -> float | None:
        """How long to wait for the voltages of ``state``'s instant; ``None`` (no limit) while paused."""
        if not state.running:
            return None
        if state.lockstep:
            return self.config.lockstep_timeout
        if self.config.dac_timeout is not None:
            return self.config.dac_timeout
        # The server's own controller answers counts k at its next tick, a wall period later, and the
        # server waits for the torque until half a period into that tick: a hold must come before.
        return 1.2 * state.period / state.rate if state.rate > 0 else 1.2 * state.period

    @property
    def running(self) -> bool:
        """True while the bridge's thread serves (False after :meth:`stop` or a failure, see ``error``)."""
        return self._thread is not None and self._thread.is_alive()

    def _loop(self) -> None:
        try:
            self._serve()
        except Exception as exc:  # a bug: say so, and let the process end rather than hold a dead token
            self.error = exc
            self.log(f"stopped by an internal error: {exc!r}\n{traceback.format_exc()}")

    def _serve(self) -> None:
        core = self.core
        assert core is not None
        deadline = None
        last_counts: bytes | None = None
        while not self._stop.is_set():
            wait = 0.2 if deadline is None else max(0.0, deadline - time.monotonic())
            try:
                kind, raw = self._events.get(timeout=wait)
            except queue.Empty:
                kind, raw = "", b""
            if deadline is not None and time.monotonic() >= deadline:
                self._send(core.on_timeout())
                deadline = None
            if kind == "state":
                try:
                    state = State.from_json(raw)
                except ProtocolError as exc:
                    self._invalid("state", exc)
                    continue
                if core.pending is not None and state.k > core.pending:  # the voltages never came
                    self._send(core.on_timeout())
                elif state.k == core.pending and not state.running:  # paused: wait, and tell late joiners
                    deadline = None
                    if last_counts is not None:
                        self._counts.put(last_counts)
                counts = core.on_state(state)
                if counts is not None:
                    last_counts = counts.to_json()
                    self._counts.put(last_counts)
                    timeout = self._timeout(state)
                    deadline = None if timeout is None else time.monotonic() + timeout
            elif kind == "dac":
                try:
                    msg = DacMessage.from_json(raw)
                except ProtocolError as exc:
                    self._invalid("hw/dac", exc)
                    continue
                torque = core.on_dac(msg)
                if torque is not None:
                    self._send(torque)
                    deadline = None

    def _send(self, torque: TorqueMessage | None) -> None:
        if torque is None:
            return
        core = self.core
        assert core is not None
        if torque.status == "watchdog" and core.silent == core.watchdog:
            self.log(f"watchdog: no voltages for {core.watchdog} periods; D/A at 0 V, drives braking")
        self._torque.put(torque.to_json())

    def _invalid(self, what: str, exc: Exception) -> None:
        self.invalid += 1
        self._ignored.note(f"{what}: {exc}")
