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

The sdk's server takes any number of clients, and keeps each one's backlog (up to a few MB of
messages for one that never reads; the memory is not given back when it leaves). So it listens
on a private loopback port, and what clients reach is a front of this module's own
(:class:`_Front`): it takes at most ``max_clients`` connections at once, refuses the next ones
with an HTTP 503 that says why, and pipes each one to the sdk's server with flow control (it
reads from the sdk's server only as fast as the client takes the bytes), so a slow client's
backlog stays the sdk's bounded one.
"""

from __future__ import annotations

import asyncio
import logging
import socket
import threading
from typing import Any

import foxglove
from foxglove.websocket import ChannelView, Client, ServerListener

from twin.infra.backlog import Backlog
from twin.io.foxglove import SCENE_TOPIC, TF_TOPIC, TRAILS_TOPIC, FoxgloveEncoder, encode, tracking_topic

__all__ = ["MAX_CLIENTS", "FoxgloveError", "FoxgloveLive"]

log = logging.getLogger(__name__)


class FoxgloveError(RuntimeError):
    """The websocket server could not start (the port is taken, say)."""


MAX_CLIENTS = 8
"""Foxglove clients served at once by default; one more is refused (HTTP 503)."""
_PIPE_BUFFER = 64 * 1024
"""Bytes the front holds for a client, in its own buffer and in each of its two sockets' kernel
buffers (fixed: no autotuning to megabytes), before it stops reading from the sdk's server."""


class _Front:
    """At most ``max_clients`` TCP connections on ``host:port``, each piped to ``127.0.0.1:upstream``
    (see the module docstring). Runs an asyncio loop on a thread of its own."""

    def __init__(self, host: str, port: int, upstream: int, max_clients: int) -> None:
        self.host, self.upstream, self.max_clients = host, upstream, max_clients
        self.active = 0
        self.refused = 0
        self._loop = asyncio.new_event_loop()
        self._tasks: set[asyncio.Task] = set()
        self._server = self._loop.run_until_complete(asyncio.start_server(self._connection, host, port))
        self.port: int = self._server.sockets[0].getsockname()[1]
        self._thread = threading.Thread(target=self._loop.run_forever, name="omnitwin-foxglove-front", daemon=True)
        self._thread.start()

    async def _connection(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        assert task is not None
        self._tasks.add(task)
        try:
            if self.active >= self.max_clients:
                self.refused += 1
                if self.refused in (1, 10, 100, 1000) or self.refused % 10000 == 0:
                    log.warning("Foxglove: %d connection(s) refused so far: %d clients served at most",
                                self.refused, self.max_clients)
                try:  # read the upgrade request first (bounded), so that the client reads the answer
                    await asyncio.wait_for(reader.readuntil(b"\r\n\r\n"), timeout=5)
                except (TimeoutError, asyncio.LimitOverrunError, asyncio.IncompleteReadError):
                    return
                writer.write(b"HTTP/1.1 503 Service Unavailable\r\nConnection: close\r\nContent-Length: 0\r\n"
                             b"X-Reason: " + f"at most {self.max_clients} Foxglove clients".encode() + b"\r\n\r\n")
                await writer.drain()
                return
            self.active += 1
            try:
                up_reader, up_writer = await asyncio.open_connection("127.0.0.1", self.upstream)
            except OSError:
                self.active -= 1
                return
            try:
                for w in (writer, up_writer):
                    w.transport.set_write_buffer_limits(high=_PIPE_BUFFER)
                    sock = w.get_extra_info("socket")
                    sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, _PIPE_BUFFER)
                    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _PIPE_BUFFER)
                await asyncio.gather(self._pipe(reader, up_writer), self._pipe(up_reader, writer))
            finally:
                self.active -= 1
                up_writer.close()
        except (OSError, asyncio.CancelledError):
            pass
        finally:
            writer.close()
            self._tasks.discard(task)

    @staticmethod
    async def _pipe(source: asyncio.StreamReader, sink: asyncio.StreamWriter) -> None:
        """Bytes from ``source`` to ``sink`` as fast as ``sink`` takes them; closes ``sink`` at the end."""
        try:
            while data := await source.read(65536):
                sink.write(data)
                await sink.drain()  # a client that does not read stops this, not the sdk's server
        except (OSError, asyncio.IncompleteReadError):
            pass
        finally:
            sink.close()

    def close(self) -> None:
        """Stop listening, end every connection and the loop's thread."""
        async def shut() -> None:
            self._server.close()
            for task in list(self._tasks):
                task.cancel()
            await asyncio.gather(*self._tasks, return_exceptions=True)

        if self._thread.is_alive():
            asyncio.run_coroutine_threadsafe(shut(), self._loop).result(timeout=5)
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(timeout=5)
        self._loop.close()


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
    channels); ``max_clients`` how many clients are served at once. Use :meth:`start` then
    :meth:`stop` (or ``with``); the twin's observer is added by :meth:`start`.
    """

    def __init__(self, twin: Any, host: str = "127.0.0.1", port: int = 8765, *, queue: int = 64,
                 backlog: int = 256, max_clients: int = MAX_CLIENTS, name: str = "omnitwin") -> None:
        if queue < 1 or backlog < 1 or max_clients < 1:
            raise ValueError(f"queue, backlog and max_clients must be at least 1, got {queue}, {backlog} and "
                             f"{max_clients}")
        self.twin = twin
        self.host, self._port, self.name = host, port, name
        self.backlog, self.max_clients = backlog, max_clients
        self._front: _Front | None = None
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
        return self._front.port if self._front is not None else self._port

    @property
    def refused(self) -> int:
        """Connections refused because ``max_clients`` were being served."""
        return self._front.refused if self._front is not None else 0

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
            self._server = foxglove.start_server(name=self.name, host="127.0.0.1", port=0,
                                                 context=self._context, server_listener=self._listener,
                                                 message_backlog_size=self.backlog)
        except Exception as exc:  # the sdk raises its own error types
            raise FoxgloveError(f"cannot start the Foxglove server: {exc}") from None
        try:
            self._front = _Front(self.host, self._port, self._server.port, self.max_clients)
        except OSError as exc:  # a taken port, an address not of this machine
            self._server.stop()
            self._server = None
            raise FoxgloveError(f"cannot serve Foxglove on {self.host}:{self._port}: {exc.strerror or exc}") from None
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
        if self._front is not None:
            self._front.close()
            self._front = None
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
