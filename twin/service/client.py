"""A client of the twin server over Zenoh: state in, commands out, with timeouts and clear errors.

>>> with TwinClient(connect="tcp/127.0.0.1:7447", robot="robot0") as twin:   # doctest: +SKIP
...     twin.gains(kp=[4, 4, 4], kv=[4, 4, 4])
...     for state in twin.subscribe():        # an iterator of twin.protocol.State
...         print(state.t, state.e)

Every command method sends one query to ``omnitwin/<robot>/cmd/<verb>`` and returns the
server's reply dict when it says ``{"ok": true}``; a ``{"ok": false}`` reply, no reply, or a
timeout raises :class:`TwinClientError` with the server's message. :meth:`TwinClient.request`
returns the reply whatever it says. The client is a Zenoh peer that connects to the
server's endpoint (see :mod:`twin.infra.session`); it closes its session on every exit path when
used as a context manager.
"""

from __future__ import annotations

import collections
import json
import logging
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import zenoh

from twin import protocol
from twin.infra import (
    DEFAULT_ENDPOINT,
    SECURE_ENDPOINT,
    Declarations,
    QueryError,
    SessionError,
    UnreachableError,
    load_identity,
    open_session,
    query,
    tokens,
)
from twin.model.params import RobotParams
from twin.protocol import DEFAULT_FRAME, EstimateMessage, FleetState, State
from twin.protocol.guard import Ignored, SequenceGuard

__all__ = ["StateStream", "Subscription", "TwinClient", "TwinClientError"]

log = logging.getLogger(__name__)

MAX_STREAMS = 4096
"""Most robots (or servers) one subscription follows the tick numbers of."""


class TwinClientError(RuntimeError):
    """A command the server refused (its error text), no server, or no reply in time."""


class Subscription:
    """A live state subscription; :meth:`close` ends it (the client closes it too)."""

    def __init__(self) -> None:
        self._declared: Declarations | None = None
        self.bad_messages = 0

    def close(self) -> None:
        if self._declared is not None:
            self._declared.close()


class StateStream(Subscription):
    """States as they arrive, buffered (the oldest dropped beyond ``maxlen``); iterate over it
    or call :meth:`get`. :meth:`close` ends it at once: what is buffered is dropped, a
    :meth:`get` waiting or to come raises, and iteration stops."""

    def __init__(self, maxlen: int) -> None:
        super().__init__()
        self._buffer: collections.deque[State] = collections.deque(maxlen=maxlen)
        self._cond = threading.Condition()
        self._closed = False
        self.dropped = 0

    def _push(self, state: State) -> None:
        with self._cond:
            if self._closed:  # a state in flight as the stream was closed
                return
            if len(self._buffer) == self._buffer.maxlen:
                self.dropped += 1
            self._buffer.append(state)
            self._cond.notify()

    def get(self, timeout: float | None = None) -> State:
        """The next state; :class:`TwinClientError` if none comes within ``timeout`` seconds."""
        with self._cond:
            if not self._cond.wait_for(lambda: self._buffer or self._closed, timeout):
                raise TwinClientError(f"no state received within {timeout:g} s")
            if self._closed:
                raise TwinClientError("the state stream is closed")
            return self._buffer.popleft()

    def drain(self) -> list[State]:
        """Every state buffered now, without waiting."""
        with self._cond:
            out = list(self._buffer)
            self._buffer.clear()
            return out

    def __iter__(self) -> Iterator[State]:
        while True:
            try:
                yield self.get()
            except TwinClientError:
                return

    def close(self) -> None:
        super().close()
        with self._cond:
            self._closed = True
            self._buffer.clear()
            self._cond.notify_all()


class TwinClient:
    """A Zenoh client of one robot of a twin server.

    Parameters
    ----------
    connect : the server's endpoint(s), e.g. ``tcp/127.0.0.1:7447``.
    robot : the robot id the commands go to (``robot0`` by default).
    listen : endpoints this client also listens on (rarely needed; makes it a peer).
    config_file : a Zenoh JSON5 config file instead of the defaults.
    mode : Zenoh ``"client"`` or ``"peer"``. By default a client that only connects is a Zenoh
        client: it then reaches every robot that the node it connects to routes, a server or
        a router in front of several servers; a peer would see only the peers it links to.
    timeout : seconds a command waits for its reply, and :meth:`wait_for_robot` for the server.
    wait : wait at construction until the robot's liveliness token is seen (so the first
        command finds its queryable); :class:`TwinClientError` if it is not within ``timeout``.
    secure : a certificate folder of the secure profile (:mod:`twin.infra.security`): the
        client links over TLS with ``role``'s certificate (``connect`` then defaults to
        :data:`twin.infra.SECURE_ENDPOINT`); a missing, expired or foreign certificate is a
        :class:`TwinClientError` naming the file.
    role : the role to join as with ``secure``: ``operator`` (commands) by default, or
        ``observer`` (states and info only), or any role of the folder.
    """

    def __init__(
        self,
        connect: str | Sequence[str] = DEFAULT_ENDPOINT,
        robot: str = "robot0",
        *,
        listen: str | Sequence[str] | None = None,
        config_file: str | Path | None = None,
        mode: str | None = None,
        timeout: float = 5.0,
        wait: bool = True,
        secure: str | Path | None = None,
        role: str = "operator",
    ) -> None:
        self.robot = protocol.check_robot_id(robot)
        if secure is not None and connect == DEFAULT_ENDPOINT:
            connect = SECURE_ENDPOINT
        self.connect = [connect] if isinstance(connect, str) else list(connect)
        self.timeout = float(timeout)
        self._subscriptions: list[Subscription] = []
        try:
            self.identity = None if secure is None else load_identity(secure, role)
            self.session = self._open(listen, config_file, mode or ("peer" if listen else "client"), wait)
        except SessionError as exc:  # SecurityError among them: a certificate that cannot be used
            raise TwinClientError(str(exc)) from None
        try:
            if wait:
                self.wait_for_robot(self.timeout)
        except BaseException:
            self.close()
            raise

    # -- lifecycle ---------------------------------------------------------------------------

    def close(self) -> None:
        """End every subscription and close the session. Idempotent."""
        for sub in self._subscriptions:
            sub.close()
        self._subscriptions.clear()
        if not self.session.is_closed():
            self.session.close()

    def __enter__(self) -> TwinClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- discovery -----------------------------------------------------------------------------

    def robots(self, timeout: float = 2.0) -> list[str]:
        """Every robot id whose liveliness token is visible, sorted."""
        return sorted({protocol.parse_key(key)[0] for key in tokens(self.session, protocol.ALIVE_ALL, timeout)})

    def wait_for_robot(self, timeout: float | None = None) -> None:
        """Block until this client's robot is served; :class:`TwinClientError` after ``timeout``."""
        timeout = self.timeout if timeout is None else timeout
        deadline = time.monotonic() + timeout
        key = protocol.alive_key(self.robot)
        while True:
            if tokens(self.session, key, timeout=min(1.0, max(timeout, 0.05))):
                return
            if time.monotonic() >= deadline:
                raise TwinClientError(
                    f"no twin serves robot {self.robot!r} at {', '.join(self.connect)} (waited {timeout:g} s for "
                    f"{key}); is `omnitwin serve` running there?")
            time.sleep(0.05)

    def _open(self, listen: Any, config_file: Any, mode: str, wait: bool) -> zenoh.Session:
        """Open the session; a Zenoh client, which needs its peer up, tries again until the timeout."""
        try:
            return open_session(listen=listen, connect=self.connect, config_file=config_file, mode=mode,
                                wait=self.timeout if wait else 0.0, identity=self.identity)
        except UnreachableError as exc:
            if self.identity is not None:
                raise TwinClientError(f"no twin serves robot {self.robot!r}: {exc}") from None
            raise TwinClientError(f"no twin serves robot {self.robot!r}: nothing answers at "
                                  f"{', '.join(self.connect)} (is `omnitwin serve` running?)") from None

    # -- state ------------------------------------------------------------------------------

    def subscribe(self, callback: Callable[[State], None] | None = None, robot: str | None = None,
                  maxlen: int = 10_000) -> Subscription | StateStream:
        """Subscribe to ``omnitwin/<robot>/state`` (``robot`` ``"*"`` for every robot).

        With ``callback``, it is called with each decoded :class:`~twin.protocol.State` from a
        Zenoh thread (return quickly); without, the states are buffered in the returned
        :class:`StateStream`. Messages that do not decode, or whose tick number is far from
        their stream's (one per robot: :class:`twin.protocol.guard.SequenceGuard`), are counted in
        ``bad_messages`` and dropped.
        """
        rid = self.robot if robot is None else robot
        key = protocol.STATE_ALL if rid == "*" else protocol.state_key(rid)
        return self._subscribe(key, State.from_json, callback, maxlen, lambda s: s.robot)

    def subscribe_fleet(self, callback: Callable[[FleetState], None] | None = None, server: str = "*",
                        maxlen: int = 1000) -> Subscription | StateStream:
        """Subscribe to ``omnitwin/@fleet/<server>/state`` (``server`` ``"*"`` for every server
        publishing one): every robot of a server in one :class:`~twin.protocol.FleetState` per
        tick, from a server run with ``--state fleet`` or ``both``, in either encoding
        (``--fleet-encoding``: :func:`twin.protocol.decode_fleet_state`). Otherwise as :meth:`subscribe`."""
        key = protocol.FLEET_STATE_ALL if server == "*" else protocol.fleet_state_key(server)
        return self._subscribe(key, protocol.decode_fleet_state, callback, maxlen, lambda f: f.server)

    def subscribe_estimate(self, callback: Callable[[EstimateMessage], None] | None = None, robot: str | None = None,
                           maxlen: int = 1000) -> Subscription | StateStream:
        """Subscribe to ``omnitwin/<robot>/estimate``: the online estimate and the
        twin-vs-machine residual (:class:`~twin.protocol.EstimateMessage`), from a server run
        with ``--estimate``. Otherwise as :meth:`subscribe`."""
        key = protocol.estimate_key(self.robot if robot is None else robot)
        return self._subscribe(key, EstimateMessage.from_json, callback, maxlen, lambda _: key)

    def adopt_estimate(self, timeout: float | None = None) -> tuple[dict[str, Any], list[str]]:
        """Give the robot's controller the estimated parameters: wait for the next estimate,
        turn it into Table 1's parameters (:func:`twin.learn.batch.robot_params`, from the
        controller's current ones) and send them as a ``params`` command. Returns the reply
        and notes on what Table 1 cannot hold (the payload's c.g. offset, friction);
        :class:`TwinClientError` if no estimate comes within ``timeout``."""
        from twin.learn.batch import params_from_estimate

        timeout = self.timeout if timeout is None else timeout
        stream = self.subscribe_estimate(maxlen=1)
        try:
            msg = stream.get(timeout)
        except TwinClientError:
            raise TwinClientError(f"no estimate of {self.robot!r} within {timeout:g} s (is the server run with "
                                  "--estimate?)") from None
        finally:
            stream.close()
        current = RobotParams.from_dict(self.info()["controller"]["params"])
        changes, notes = params_from_estimate(msg.names, msg.theta, current)
        if not changes:
            return {"ok": True, "controller": current.to_dict()}, notes
        return self.params(controller=changes), notes

    def _subscribe(self, key: str, decode: Callable[[bytes], Any], callback: Callable[[Any], None] | None,
                   maxlen: int, stream_of: Callable[[Any], str]) -> Subscription | StateStream:
        stream = StateStream(maxlen) if callback is None else None
        target = stream._push if stream is not None else callback
        holder: list[Subscription] = []
        guards: dict[str, SequenceGuard] = {}
        ignored = Ignored(log.warning, f"states on {key}")

        def on_sample(sample: Any) -> None:
            try:
                state = decode(sample.payload.to_bytes())
            except protocol.ProtocolError as exc:
                holder[0].bad_messages += 1
                ignored.note(exc)
                return
            name = stream_of(state)
            guard = guards.get(name)
            if guard is None:
                if len(guards) >= MAX_STREAMS:  # a flood of made-up names: start over rather than grow
                    guards.clear()
                guard = guards[name] = SequenceGuard()
            if not guard.accept(state.seq):
                holder[0].bad_messages += 1
                ignored.note(f"{name}: tick {state.seq} is far from the stream's ({guard.newest})")
                return
            target(state)  # type: ignore[misc]

        sub: Subscription = stream if stream is not None else Subscription()
        holder.append(sub)
        sub._declared = Declarations(self.session)
        sub._declared.subscriber(key, on_sample)
        self._subscriptions.append(sub)
        return sub

    # -- commands ---------------------------------------------------------------------------

    def request(self, verb: str, payload: Mapping[str, Any] | bytes | str | None = None,
                timeout: float | None = None) -> dict[str, Any]:
        """Send a command and return the reply dict as it is (``ok`` true or false).

        ``payload`` is a dict (sent as JSON) or raw bytes / text sent unchanged (to test the
        server's validation). :class:`TwinClientError` if no server replies in time.
        """
        timeout = self.timeout if timeout is None else timeout
        key = protocol.cmd_key(self.robot, verb)
        if isinstance(payload, Mapping):
            data: bytes | None = json.dumps(payload, allow_nan=True).encode()
        elif isinstance(payload, str):
            data = payload.encode()
        else:
            data = payload
        return self._query(key, data, timeout)

    def call(self, verb: str, payload: Mapping[str, Any] | bytes | str | None = None,
             timeout: float | None = None) -> dict[str, Any]:
        """Send a command; the reply when ok, else :class:`TwinClientError` with its error."""
        reply = self.request(verb, payload, timeout)
        if not reply["ok"]:
            raise TwinClientError(f"{self.robot}: {reply['error']}")
        return reply

    def _query(self, key: str, data: bytes | None, timeout: float) -> dict[str, Any]:
        answers = self._ask(key, data, timeout)
        for answer in answers:
            if answer.ok:
                try:
                    return protocol.decode_reply(answer.payload)
                except protocol.ProtocolError as exc:
                    raise TwinClientError(f"{key}: {exc}") from None
        if answers:
            raise TwinClientError(f"no reply on {key} within {timeout:g} s ({answers[0].error})")
        if self.identity is not None and self.identity.role not in ("operator", "server") and "/cmd/" in key:
            raise TwinClientError(f"no twin answers on {key}: the secure profile's rules may not let role "
                                  f"{self.identity.role!r} send this (commands need 'operator'), or no server serves "
                                  f"{self.robot!r}")
        raise TwinClientError(f"no twin answers on {key}; is `omnitwin serve` running and serving {self.robot!r}?")

    def _ask(self, key: str, data: bytes | None, timeout: float) -> list[Any]:
        try:
            return query(self.session, key, data, timeout)
        except QueryError as exc:
            raise TwinClientError(str(exc)) from None

    def info(self, timeout: float | None = None) -> dict[str, Any]:
        """The robot's full current configuration (``omnitwin/<robot>/info``)."""
        timeout = self.timeout if timeout is None else timeout
        key = protocol.info_key(self.robot)
        for answer in self._ask(key, None, timeout):
            if answer.ok:
                try:
                    return protocol.decode_info(answer.payload)
                except protocol.ProtocolError as exc:
                    raise TwinClientError(f"{key}: {exc}") from None
        raise TwinClientError(f"no info on {key} within {timeout:g} s; is `omnitwin serve` serving {self.robot!r}?")

    def pause(self) -> dict[str, Any]:
        """Pause the server's clock (every robot it serves)."""
        return self.call("pause")

    def resume(self) -> dict[str, Any]:
        """Resume the server's clock (every robot it serves)."""
        return self.call("resume")

    def step(self, n: int = 1, timeout: float | None = None) -> dict[str, Any]:
        """Advance the server's clock n periods, then pause; returns when they are done.

        The default timeout allows for n periods at the server's current rate.
        """
        if timeout is None:
            info = self.info()
            rate = info["rate"]
            timeout = self.timeout + (n * info["period"] / rate if rate > 0 else 0.001 * n)
        return self.call("step", {"n": n}, timeout)

    def reset(self, q0: Sequence[float] | None = None, xv0: Sequence[float] | None = None) -> dict[str, Any]:
        """Put the robot at pose q0 [5] and velocity xv0 [3] (defaults: its initial ones)."""
        payload = {k: list(v) for k, v in (("q0", q0), ("xv0", xv0)) if v is not None}
        return self.call("reset", payload)

    def trajectory(self, name: str, frame: str = DEFAULT_FRAME, **params: Any) -> dict[str, Any]:
        """Track trajectory ``name`` (see :mod:`twin.model.trajectory`) from now on, from the robot's
        pose (``frame="robot"``) or as defined in the world frame (``frame="world"``)."""
        return self.call("trajectory", {"name": name, "frame": frame, **params})

    def velocity(self, vx: float = 0.0, vy: float = 0.0, wz: float = 0.0, deadman: float | None = None
                 ) -> dict[str, Any]:
        """Drive at body-frame velocity ``vx``, ``vy`` [m/s] (X forward, Y left) and turn rate ``wz``
        [rad/s] (velocity mode); with no further velocity command for ``deadman`` seconds
        (default the server's) the robot is brought smoothly to rest."""
        payload = {"vx": float(vx), "vy": float(vy), "wz": float(wz)}
        if deadman is not None:
            payload["deadman"] = float(deadman)
        return self.call("velocity", payload)

    def gains(self, kp: float | Sequence[float] | None = None, kv: float | Sequence[float] | None = None
              ) -> dict[str, Any]:
        """Set Kp [1/s^2] and/or Kv [1/s]: one value or three (x, y, phi)."""
        payload = {k: (v if isinstance(v, (int, float)) else list(v)) for k, v in (("kp", kp), ("kv", kv))
                   if v is not None}
        return self.call("gains", payload)

    def params(self, plant: Mapping[str, float] | None = None, controller: Mapping[str, float] | None = None
               ) -> dict[str, Any]:
        """Change some of Table 1's parameters of the plant and/or the controller's model."""
        payload = {k: dict(v) for k, v in (("plant", plant), ("controller", controller)) if v is not None}
        return self.call("params", payload)

    def rate(self, factor: float) -> dict[str, Any]:
        """Set the server's real-time factor (0 = as fast as possible)."""
        return self.call("rate", {"factor": factor})
