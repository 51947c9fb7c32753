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

The module has four parts: :class:`BridgeCore` (the bridge's logic, no I/O), :class:`Bridge`
(the process around it), and the two ends other programs use: :class:`BoardClient` (a
controller's side, with :class:`BoardController` running the prototype's program through it)
and :class:`PlantLink` with :class:`Supervisor` (the server's side: torques in, faults flagged).
"""

from __future__ import annotations

import dataclasses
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

from twin import hardware
from twin.hardware import BoardParams, PrototypeController
from twin.params import RobotParams
from twin.protocol import (
    ENCODING,
    CountsMessage,
    DacMessage,
    ProtocolError,
    State,
    TorqueMessage,
    bridge_alive_key,
    check_robot_id,
    counts_key,
    dac_key,
    info_key,
    parse_payload,
    state_key,
    torque_key,
)
from twin.session import SessionError, open_session

__all__ = [
    "BoardClient",
    "BoardController",
    "Bridge",
    "BridgeConfig",
    "BridgeCore",
    "BridgeError",
    "PlantLink",
    "Supervisor",
]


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
        self._w = np.zeros(4)
        self._power_up()

    def _power_up(self) -> None:
        """A fresh board: counters from the next sample, D/A at 0 V, drives at rest."""
        self.board = hardware.Board(*self.params)
        self._v: np.ndarray | None = None  # the last voltages written
        self.status = "ok"  # what the drives did in the last period
        self.silent = 0  # periods in a row without voltages

    def on_state(self, state: State) -> CountsMessage | None:
        """Counts for a new sampling instant; ``None`` for an instant already seen (a paused clock)."""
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
                             tuple(self.board.last_voltage.tolist()))


# -- the bridge process --------------------------------------------------------------------------


@dataclass(frozen=True)
class BridgeConfig:
    """What ``omnitwin bridge`` runs with.

    ``period`` and ``params`` (the plant's Table 1 values, for the wheels' inertia) come from
    the server's ``info`` unless given. ``dac_timeout`` is how long the bridge waits for a
    controller's voltages after publishing counts [wall s] (default 1.2 wall periods), and
    ``lockstep_timeout`` the same when the server runs in lockstep. The bridge's session is a
    Zenoh client of the server it connects to (so controllers connected to the same server
    reach it through the server); with ``listen`` endpoints it is a peer instead.
    """

    robot: str = "robot0"
    connect: tuple[str, ...] = ("tcp/127.0.0.1:7447",)
    listen: tuple[str, ...] = ()
    config_file: Path | None = None
    board: BoardParams = field(default_factory=BoardParams)
    watchdog: int = 5
    dac_timeout: float | None = None
    lockstep_timeout: float = 1.0
    period: float | None = None
    params: RobotParams | None = None
    info_timeout: float = 10.0


def _query_info(session: zenoh.Session, robot: str, timeout: float) -> dict[str, Any]:
    """The server's ``omnitwin/<id>/info``, retried until ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    last = "no reply"
    while time.monotonic() < deadline:
        for reply in session.get(info_key(robot), timeout=min(1.0, max(0.1, deadline - time.monotonic()))):
            if reply.ok is None:
                last = str(reply.err.payload.to_string()) if reply.err is not None else "error"
                continue
            try:
                info = parse_payload(reply.ok.payload.to_bytes())
            except ProtocolError as exc:
                last = str(exc)
                continue
            return info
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
        self.error: Exception | None = None
        self._events: queue.Queue[tuple[str, bytes]] = queue.Queue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._session: zenoh.Session | None = None
        self._declared: list[Any] = []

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
            s = self._session
            self._counts = s.declare_publisher(counts_key(cfg.robot), encoding=ENCODING)
            self._torque = s.declare_publisher(torque_key(cfg.robot), encoding=ENCODING)
            self._declared += [
                self._counts, self._torque,
                s.declare_subscriber(state_key(cfg.robot), lambda sample: self._events.put(
                    ("state", sample.payload.to_bytes()))),
                s.declare_subscriber(dac_key(cfg.robot), lambda sample: self._events.put(
                    ("dac", sample.payload.to_bytes()))),
                s.liveliness().declare_token(bridge_alive_key(cfg.robot)),
            ]
        except BaseException:
            self._close()
            raise
        self._thread = threading.Thread(target=self._loop, name=f"bridge-{cfg.robot}", daemon=True)
        self._thread.start()
        self.log(f"up (boot {self.core.boot}, T = {period * 1e3:g} ms, watchdog {cfg.watchdog} periods)")
        return self

    @staticmethod
    def _open(cfg: BridgeConfig) -> zenoh.Session:
        """The bridge's session, retried until the server's endpoint answers (for ``info_timeout`` s)."""
        mode = "peer" if cfg.listen else "client"
        deadline = time.monotonic() + cfg.info_timeout
        while True:
            try:
                return open_session(cfg.listen or None, cfg.connect or None, cfg.config_file, mode=mode)
            except SessionError as exc:
                if "Unable to connect" not in str(exc):
                    raise
                if time.monotonic() >= deadline:
                    raise BridgeError(f"no server answers on {', '.join(cfg.connect)} within {cfg.info_timeout:g} s; "
                                      "start `omnitwin serve --mode hardware` first, or pass --connect") from None
                time.sleep(0.2)

    def stop(self) -> None:
        """Stop serving, withdraw the token, close the session."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        self._close()

    def _close(self) -> None:
        for entity in reversed(self._declared):
            try:
                entity.undeclare()
            except zenoh.ZError:
                pass
        self._declared.clear()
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
        if self.invalid <= 10 or self.invalid % 1000 == 0:
            self.log(f"ignored a malformed {what} message ({self.invalid} so far): {exc}")


# -- the controller's side ---------------------------------------------------------------------


class _Latest:
    """The newest message of a kind, with a condition to wait on; fed from a Zenoh callback."""

    def __init__(self, decode: Callable[[bytes], Any]) -> None:
        self.decode = decode
        self.cond = threading.Condition()
        self.value: Any = None
        self.invalid = 0

    def feed(self, sample: zenoh.Sample) -> None:
        try:
            value = self.decode(sample.payload.to_bytes())
        except ProtocolError:
            with self.cond:
                self.invalid += 1
            return
        with self.cond:
            self.value = value
            self.cond.notify_all()

    def wait(self, accept: Callable[[Any], bool], deadline: float | None) -> Any:
        """The newest value for which ``accept`` holds, waiting until ``deadline`` (monotonic s)."""
        with self.cond:
            while self.value is None or not accept(self.value):
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return None
                self.cond.wait(remaining)
            return self.value


class BoardClient:
    """A controller's end of the bridge: read the counters, write the D/A.

    ``session`` is an open Zenoh session (the caller closes it). :meth:`next` waits for the
    counts of a new sampling instant; :meth:`write` sends the voltages for it.
    """

    def __init__(self, session: zenoh.Session, robot: str, source: str = "controller") -> None:
        self.robot = check_robot_id(robot)
        self.source = source
        self._counts = _Latest(CountsMessage.from_json)
        self._pub = session.declare_publisher(dac_key(robot), encoding=ENCODING)
        self._sub = session.declare_subscriber(counts_key(robot), self._counts.feed)
        self.last_seq = -1

    def next(self, timeout: float | None = None) -> CountsMessage | None:
        """The counts of an instant after the last one read, or ``None`` after ``timeout`` [s]."""
        deadline = None if timeout is None else time.monotonic() + timeout
        msg = self._counts.wait(lambda m: m.seq > self.last_seq, deadline)
        if msg is not None:
            self.last_seq = msg.seq
        return msg

    def read(self, seq: int, deadline: float | None) -> CountsMessage | None:
        """The counts of instant ``seq`` (or a later one), waiting until ``deadline`` (monotonic s)."""
        msg = self._counts.wait(lambda m: m.seq >= seq, deadline)
        if msg is not None:
            self.last_seq = msg.seq
        return msg

    def write(self, seq: int, v: Any) -> None:
        """Send the voltages v (4,) [V] for the period that starts at instant ``seq``."""
        self._pub.put(DacMessage(int(seq), tuple(float(x) for x in v), self.source).to_json())  # type: ignore[arg-type]

    def reset(self) -> None:
        """Accept counts of any instant again (after the twin's clock went back)."""
        self.last_seq = -1

    def close(self) -> None:
        for entity in (self._sub, self._pub):
            try:
                entity.undeclare()
            except zenoh.ZError:
                pass


class BoardController:
    """The prototype's control program (:class:`twin.hardware.PrototypeController`) on a board.

    Each :meth:`step` takes the counts of one instant, turns the free-running counters into
    pulses (over however many periods passed since the last counts it saw), runs dead
    reckoning, resolved acceleration control and Eq 40, and returns the voltages to write. A
    new ``boot`` of the bridge is a power-up of the board: the D/A is back at 0 V, so the Eq 40
    sum starts again from 0 (dead reckoning carries on: the counters follow the twin's angles).
    A change of ``resets`` (the twin moved the robot) needs :meth:`reset` with the new pose;
    without it the counts of that instant are only taken as the new baseline.
    """

    def __init__(self, program: PrototypeController) -> None:
        self.program = program
        self._last: CountsMessage | None = None

    def reset(self, q0: np.ndarray) -> None:
        """Start again from the known pose q0 (after the twin was reset); the next counts are the baseline."""
        self.program.reset(q0)
        self._last = None

    def step(self, counts: CountsMessage, xd: np.ndarray, xvd: np.ndarray, xad: np.ndarray) -> np.ndarray:
        """Voltages (4,) [V] for the instant of ``counts``, given the desired pose, velocity, acceleration (3,)."""
        last = self._last
        self._last = counts
        if last is None or counts.resets != last.resets:
            if last is not None:
                self.program.restorative.reset()
            P, Ps, periods = np.zeros(4, np.int64), np.zeros(2, np.int64), 1
        else:
            P = np.subtract(counts.wheel_total, last.wheel_total)
            Ps = np.subtract(counts.steer_total, last.steer_total)
            periods = max(1, counts.seq - last.seq)
            if counts.boot != last.boot:
                self.program.restorative.reset()
        return self.program.step(P, Ps, xd, xvd, xad, periods)


# -- the server's side --------------------------------------------------------------------------


class PlantLink:
    """The server's end of the bridge: the torques of each period and the bridge's liveliness.

    ``session`` is an open Zenoh session (the caller closes it).
    """

    def __init__(self, session: zenoh.Session, robot: str) -> None:
        self.robot = check_robot_id(robot)
        self._torque = _Latest(TorqueMessage.from_json)
        self._alive = False
        self._counted = False  # the bridge has published counts since its token appeared
        self._sub = session.declare_subscriber(torque_key(robot), self._torque.feed)
        self._counts_sub = session.declare_subscriber(counts_key(robot), self._on_counts)
        self._token_sub = session.liveliness().declare_subscriber(bridge_alive_key(robot), self._on_token, history=True)

    def _on_token(self, sample: zenoh.Sample) -> None:
        with self._torque.cond:
            self._alive = sample.kind == zenoh.SampleKind.PUT
            if not self._alive:  # the next bridge must show it sees the states before it is waited for
                self._counted = False
            self._torque.cond.notify_all()

    def _on_counts(self, sample: zenoh.Sample) -> None:
        self._counted = True

    @property
    def ready(self) -> bool:
        """Whether a bridge is there and has answered a state (one that has just started has not
        seen one yet, so waiting for it would be in vain)."""
        return self._alive and self._counted

    @property
    def alive(self) -> bool:
        """Whether a bridge holds its liveliness token."""
        return self._alive

    @property
    def invalid(self) -> int:
        """Malformed torque messages received."""
        return self._torque.invalid

    def wait(self, seq: int, deadline: float | None) -> TorqueMessage | None:
        """The torques for instant ``seq``, or ``None`` at ``deadline`` (monotonic s) or when the bridge is gone."""
        cond = self._torque.cond
        with cond:
            while self._alive and (self._torque.value is None or self._torque.value.seq != seq):
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return None
                cond.wait(remaining)
            msg = self._torque.value
            return msg if self._alive and msg is not None and msg.seq == seq else None

    def close(self) -> None:
        for entity in (self._token_sub, self._counts_sub, self._sub):
            try:
                entity.undeclare()
            except zenoh.ZError:
                pass


class Supervisor:
    """What the server applies in hardware mode, period by period, and how it flags the bridge.

    ``update(msg, alive, w)`` takes the bridge's torque message for the period (``None`` if it
    missed the deadline), whether its liveliness token is held, and the true wheel rates w (4,)
    [rad/s]; it returns the torques to hold and sets ``status``:

    - ``none``: no period has passed yet;
    - ``ok`` / ``hold`` / ``watchdog``: the bridge answered in time (its own status);
    - ``late``: it missed this period's deadline: no torque (coast), never a stale one;
    - ``lost``: the token is gone, or ``lost_after`` periods in a row were missed: a fault; the
      drives brake the wheels to rest with the bounded torque of :func:`twin.hardware.brake_torque`.

    ``missed`` counts missed deadlines, ``faults`` the times the bridge was lost.
    """

    def __init__(self, board: BoardParams | None = None, lost_after: int = 5) -> None:
        if not (isinstance(lost_after, int) and lost_after >= 1):
            raise ValueError(f"lost_after must be a positive number of periods, got {lost_after!r}")
        self.board = board or BoardParams()
        self.lost_after = lost_after
        self.status = "none"  # no period yet
        self.missed = 0
        self.faults = 0
        self._in_a_row = 0

    @property
    def fault(self) -> bool:
        return self.status == "lost"

    def update(self, msg: TorqueMessage | None, alive: bool, w: np.ndarray) -> np.ndarray:
        if msg is not None and alive:
            self._in_a_row = 0
            self.status = msg.status
            return np.array(msg.u)
        self.missed += 1
        self._in_a_row += 1
        if not alive or self._in_a_row >= self.lost_after:
            if self.status != "lost":
                self.faults += 1
            self.status = "lost"
            return hardware.brake_torque(np.nan_to_num(w), self.board.brake_gain, self.board.brake_limit)
        if self.status != "lost":
            self.status = "late"
            return np.zeros(4)
        return hardware.brake_torque(np.nan_to_num(w), self.board.brake_gain, self.board.brake_limit)

    def to_dict(self) -> dict[str, Any]:
        return {"status": self.status, "missed": self.missed, "faults": self.faults,
                "lost_after": self.lost_after, "board": dataclasses.asdict(self.board)}


# -- the server's hardware mode -------------------------------------------------------------------


@dataclass(frozen=True)
class HardwareConfig:
    """How a server runs in hardware mode.

    ``board``: what the server's own controller assumes of the board (G', Qw, Qs, the D/A
    range) and the brake it applies when a bridge is lost. ``external_controller``: the
    server runs no controller of its own; something else writes ``hw/dac``.
    ``lost_after``: missed periods in a row before a bridge counts as lost. ``timeout``: wall
    seconds a lockstep period waits for the bridge.
    """

    board: BoardParams = field(default_factory=BoardParams)
    external_controller: bool = False
    lost_after: int = 5
    timeout: float = 1.0

    def __post_init__(self) -> None:
        if not (isinstance(self.lost_after, int) and self.lost_after >= 1):
            raise ValueError(f"lost_after must be a positive number of periods, got {self.lost_after!r}")
        if not (isinstance(self.timeout, (int, float)) and self.timeout > 0):
            raise ValueError(f"timeout must be a positive number of seconds, got {self.timeout!r}")


class HardwareMode:
    """A server's hardware mode: the plant takes its torques from the bridges.

    Per robot: a :class:`PlantLink` and a :class:`Supervisor`; unless the controller is
    external, the server's own controller runs as on the prototype, as a client of the
    bridge's controller side (a :class:`BoardClient` and a :class:`BoardController` with the
    server's gains and controller model), so an external controller can take its place.
    ``session`` is the server's open Zenoh session. Called from the server's loop thread only.
    """

    def __init__(self, session: zenoh.Session, robot_ids: list[str], simulation: Any, config: HardwareConfig,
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
    def _controller(controller: Any, i: int) -> Any:
        """Robot i's share of the server's (fleet) controller: its model and its gains."""
        from twin.control import Gains, ResolvedAccelerationController
        from twin.dynamics import make_model

        model = controller.model
        if not isinstance(model.params, RobotParams):
            model = make_model(model.name, model.params[i])
        kp, kv = np.atleast_2d(controller.gains.kp), np.atleast_2d(controller.gains.kv)
        return ResolvedAccelerationController(model, Gains(kp[min(i, len(kp) - 1)], kv[min(i, len(kv) - 1)]))

    def reset(self, i: int) -> None:
        """Robot i was just put elsewhere: one period without its bridge, then a fresh start."""
        self._skip[i] = True

    def step(self, simulation: Any, wall_period: float) -> None:
        """One period in hardware mode: the controller through the bridge, then the plant."""
        k = simulation.k
        sample = simulation.observe()
        n = len(self.ids)
        if self.lockstep and not all(link.ready for link in self.links):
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
        self.applied = u
        simulation.advance(tuple(u[0].tolist()) if simulation.single else tuple(u.T.copy()))

    def _follow_controller(self, controller: Any) -> None:
        """Pick up new gains or a new controller model (commands applied by the server)."""
        key = self._controller_key
        if key is not None and key[0] is controller.model and key[1] is controller.gains:
            return
        for i, program in enumerate(self.programs):
            program.program.set_controller(self._controller(controller, i))
        self._controller_key = (controller.model, controller.gains)

    def _await_ready(self, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not all(link.ready for link in self.links):
            time.sleep(min(0.005, max(0.0, deadline - time.monotonic())))

    def status(self) -> dict[str, tuple]:
        """Per robot: ``bridge`` status, ``fault``, ``missed`` deadlines (what the state carries)."""
        return {
            "bridge": tuple(s.status for s in self.supervisors),
            "fault": tuple(s.fault for s in self.supervisors),
            "missed": tuple(s.missed for s in self.supervisors),
        }

    def info(self, i: int) -> dict[str, Any]:
        """Robot i's hardware configuration and keys (part of the server's info)."""
        rid = self.ids[i]
        return {
            "board": self.config.board.to_dict(), "external_controller": self.config.external_controller,
            "lockstep": self.lockstep, "lost_after": self.config.lost_after, "timeout": self.config.timeout,
            "bridge_ready": self.links[i].ready,
            "keys": {"dac": dac_key(rid), "counts": counts_key(rid), "torque": torque_key(rid),
                     "bridge_alive": bridge_alive_key(rid)},
        }

    def close(self) -> None:
        for entity in (*self.clients, *self.links):
            entity.close()
