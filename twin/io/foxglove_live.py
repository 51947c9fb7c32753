"""A running twin's Foxglove channels, live, on Foxglove's websocket protocol.

:class:`FoxgloveLive` is an observer of a twin (a :class:`twin.service.TwinServer` or a
:class:`twin.io.replay.Player`) serving the channels of :mod:`twin.io.foxglove` (``/tf``,
``/scene``, ``/trails``, ``/<id>/tracking``) with foxglove-sdk's websocket server, so the Foxglove app
connects to ``ws://HOST:PORT`` (subprotocol ``foxglove.sdk.v1``) and shows the robot move.

The twin's loop only appends its snapshot to a bounded queue (:class:`twin.infra.backlog.Backlog`)
and returns; a thread of that queue's own encodes and hands the messages to the sdk's server,
which keeps a bounded backlog per client and drops a slow client's oldest messages, so neither
a slow client nor a slow encoder can hold the loop up. ``dropped`` counts snapshots the encoder
had no time for (the queue was full). A client subscribing to ``/scene`` gets the meshes at
the next tick.
"""

from __future__ import annotations

import logging
from typing import Any

import foxglove
from foxglove.websocket import ChannelView, Client, ServerListener

from twin.infra.backlog import Backlog
from twin.io.foxglove import SCENE_TOPIC, TF_TOPIC, TRAILS_TOPIC, FoxgloveEncoder, encode, tracking_topic

__all__ = ["FoxgloveError", "FoxgloveLive"]

log = logging.getLogger(__name__)


class FoxgloveError(RuntimeError):
    """The websocket server could not start (the port is taken, say)."""


class _Listener(ServerListener):
    """The sdk's server listener: a client subscribing to ``/scene`` gets the meshes again."""

    def __init__(self, encoder: FoxgloveEncoder) -> None:
        self._encoder = encoder
        self.subscriptions = 0

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self.subscriptions += 1
        if channel.topic == SCENE_TOPIC:
            self._encoder.resend_meshes()


class FoxgloveLive:
    """Serve ``twin``'s Foxglove channels on ``ws://host:port`` (see the module docstring).

    ``host`` defaults to loopback; ``port`` 0 takes a free one (see :attr:`port`). ``queue``
    is how many snapshots may wait for the encoder; ``backlog`` how many messages the sdk's
    server keeps per client before it drops that client's oldest (256: some 50 ticks of the four
    channels; the sdk takes any number of clients, each with such a backlog). Use :meth:`start` then
    :meth:`stop` (or ``with``); the twin's observer is added by :meth:`start`.
    """

    def __init__(self, twin: Any, host: str = "127.0.0.1", port: int = 8765, *, queue: int = 64,
                 backlog: int = 256, name: str = "omnitwin") -> None:
        if queue < 1 or backlog < 1:
            raise ValueError(f"queue and backlog must be at least 1, got {queue} and {backlog}")
        self.twin = twin
        self.host, self._port, self.name = host, port, name
        self.backlog = backlog
        self.encoder = FoxgloveEncoder.for_infos([twin.info(rid) for rid in twin.robot_ids])
        self._listener = _Listener(self.encoder)
        self._backlog: Backlog[Any] = Backlog(queue, self._consume, "omnitwin-foxglove")
        self._observing = False
        self._server: Any = None
        self._channels: dict[str, foxglove.Channel] = {}
        self._context = foxglove.Context()
        self.sent = 0
        self.error: BaseException | None = None

    @property
    def dropped(self) -> int:
        """Snapshots the encoder had no time for (the oldest waiting, dropped for a new one)."""
        return self._backlog.dropped

    @property
    def port(self) -> int:
        """The port the server listens on (the one taken, for port 0)."""
        return self._server.port if self._server is not None else self._port

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def _channel(self, topic: str, message: Any) -> foxglove.Channel:
        channel = self._channels.get(topic)
        if channel is None:
            enc = encode(message)
            schema = foxglove.Schema(name=enc.schema_name, encoding=enc.schema_encoding, data=enc.schema)
            channel = foxglove.Channel(topic, schema=schema, message_encoding=enc.message_encoding,
                                       context=self._context)
            self._channels[topic] = channel
        return channel

    def start(self) -> FoxgloveLive:
        """Start the websocket server and the encoder's thread, and observe the twin."""
        try:
            self._server = foxglove.start_server(name=self.name, host=self.host, port=self._port,
                                                 context=self._context, server_listener=self._listener,
                                                 message_backlog_size=self.backlog)
        except Exception as exc:  # the sdk raises its own error types (a taken port: an OSError's text)
            raise FoxgloveError(f"cannot serve Foxglove on {self.host}:{self._port}: {exc}") from None
        latest = getattr(self.twin, "latest", lambda: None)()
        if latest is not None:  # advertise every channel at once, before the first tick
            self._publish(latest)
        else:
            for topic, message in self._prototypes():
                self._channel(topic, message)
        self._backlog.start()
        self.twin.add_observer(self.observe)
        self._observing = True
        return self

    def _prototypes(self) -> list[tuple[str, Any]]:
        """A message of each channel's type, to advertise the channels before the first tick."""
        from foxglove.messages import FrameTransforms, SceneUpdate

        return [(TF_TOPIC, FrameTransforms()), (SCENE_TOPIC, SceneUpdate()), (TRAILS_TOPIC, SceneUpdate())] + [
            (tracking_topic(rid), {}) for rid in self.encoder.robot_ids]

    def observe(self, snapshot: Any) -> None:
        """The twin's observer: queue the snapshot (the oldest waiting one is dropped if full)."""
        self._backlog.push(snapshot)

    def _consume(self, snapshot: Any) -> None:
        try:
            self._publish(snapshot)
        except Exception as exc:  # keep the twin alive; report once
            if self.error is None:
                log.error("the Foxglove server's encoder failed: %s", exc)
            self.error = exc

    def _publish(self, snapshot: Any) -> None:
        log_time = round(snapshot.wall * 1e9)
        for topic, message in self.encoder.tick(log_time, snapshot.sample, snapshot.seq):
            self._channel(topic, message).log(encode(message).data, log_time=log_time)
        self.sent += 1

    def stop(self, timeout: float = 5.0) -> None:
        """Stop observing, the encoder and the server. Idempotent."""
        remove = getattr(self.twin, "remove_observer", None)
        if remove is not None and self._observing:
            try:
                remove(self.observe)
            except (KeyError, ValueError):
                pass
        self._observing = False
        self._backlog.close(timeout=timeout)
        if self._server is not None:
            self._server.stop()
            self._server = None
        for channel in self._channels.values():
            channel.close()
        self._channels.clear()

    def __enter__(self) -> FoxgloveLive:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
