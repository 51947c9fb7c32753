"""A twin on Zenoh: its states published every tick, its command and info queryables, its tokens.

:class:`ZenohFront` serves any :class:`twin.service.interface.Twin` (the live server, or a
replay) on an open Zenoh session:

- state out: every tick's snapshot is encoded (:mod:`twin.service.snapshot`) and put on
  ``omnitwin/<id>/state`` for each robot, or on ``omnitwin/@fleet/<name>/state`` for the
  whole fleet (``state_topics``), by a publisher thread of its own. The twin's thread only
  appends the snapshot to a bounded backlog and never waits for the network; when the
  publisher falls behind (a slow network or a stuck subscriber: Zenoh closes a link that
  blocks for 5 s), the backlog drops its oldest ticks and counts them in ``dropped``, the
  only place a state is lost, visibly. With ``lossless`` (a replay, which is not real time)
  the twin's thread waits for room instead. Puts use congestion control BLOCK: Zenoh's DROP
  was tried and rejected, it lost about one state in 10 000 of a 100-robot fleet on a
  loaded machine, without a trace;
- commands in: ``omnitwin/<id>/cmd/<verb>`` goes to ``twin.submit``; the reply is sent when
  the future resolves, by a small pool (:class:`twin.infra.ReplyPool`). A command still
  waiting for the loop after ``command_timeout`` is withdrawn, and the reply says so; it is
  then never applied;
- ``omnitwin/<id>/info`` replies ``twin.info(id)``; ``omnitwin/<id>/alive`` is held while
  the front is open.

The front does not own the session: whoever opened it closes it, after :meth:`ZenohFront.close`.
"""

from __future__ import annotations

import collections
import functools
import math
import threading
import time

import zenoh

from twin import protocol
from twin.infra import Declarations, ReplyPool, reply
from twin.service.interface import Twin
from twin.service.snapshot import Snapshot, encode_fleet_snapshot, encode_snapshot

__all__ = ["ZenohFront"]

MAX_BACKLOG_TICKS = 4096
"""Most ticks the publisher holds, whatever the fleet's size."""


class ZenohFront:
    """``twin`` on ``session`` (see the module docstring). :meth:`open`, then :meth:`close`.

    ``backlog`` is the number of robot states the publisher may hold (divided by the fleet's
    size into ticks, between 2 and :data:`MAX_BACKLOG_TICKS`).
    """

    def __init__(self, twin: Twin, session: zenoh.Session, *, state_topics: str = "robot", name: str = "twin",
                 backlog: int = 65536, command_timeout: float = 5.0, lossless: bool = False) -> None:
        if state_topics not in protocol.STATE_TOPICS:
            raise ValueError(f"state_topics must be one of {', '.join(protocol.STATE_TOPICS)}, got {state_topics!r}")
        self.twin = twin
        self.session = session
        self.state_topics = state_topics
        self.name = name
        self.command_timeout = command_timeout
        self.lossless = lossless
        self.robot_ids = list(twin.robot_ids)
        self._backlog: collections.deque[Snapshot] = collections.deque()
        self._capacity = min(MAX_BACKLOG_TICKS, max(2, backlog // len(self.robot_ids)))
        self._cond = threading.Condition()
        self._closing = False
        self.dropped = 0
        self._declared = Declarations(session)
        self._publishers: list[zenoh.Publisher] = []
        self._fleet_publisher: zenoh.Publisher | None = None
        self._replies = ReplyPool(protocol.encode_reply, name="omnitwin-reply")
        self._thread = threading.Thread(target=self._publish_loop, name="omnitwin-publish", daemon=True)

    def open(self) -> ZenohFront:
        """Declare everything and start publishing the twin's ticks."""
        d = self._declared
        try:
            if self.state_topics != "robot":
                self._fleet_publisher = d.publisher(protocol.fleet_state_key(self.name))
            for rid in self.robot_ids:
                if self.state_topics != "fleet":
                    self._publishers.append(d.publisher(protocol.state_key(rid)))
                d.queryable(protocol.cmd_key(rid, "**"), functools.partial(self._on_command, rid))
                d.queryable(protocol.info_key(rid), functools.partial(self._on_info, rid))
                d.token(protocol.alive_key(rid))
        except BaseException:
            d.close()
            raise
        self._thread.start()
        self.twin.add_observer(self._on_snapshot)
        return self

    def close(self) -> None:
        """Publish what is left (for at most a second), answer pending queries, undeclare it all."""
        self.twin.remove_observer(self._on_snapshot)
        with self._cond:
            self._closing = True
            self._cond.notify_all()
        if self._thread.is_alive():
            self._thread.join(2.0)
        self._replies.close()
        self._declared.close()

    # -- state out ------------------------------------------------------------------------

    def _on_snapshot(self, snapshot: Snapshot) -> None:
        with self._cond:
            if self.lossless:
                while len(self._backlog) >= self._capacity and not self._closing:
                    self._cond.wait()
            elif len(self._backlog) >= self._capacity:
                self._backlog.popleft()
                self.dropped += 1
            self._backlog.append(snapshot)
            self._cond.notify_all()

    def _publish_loop(self) -> None:
        flush_until = math.inf
        while True:
            with self._cond:
                while not self._backlog and not self._closing:
                    self._cond.wait()
                if self._closing:
                    flush_until = min(flush_until, time.monotonic() + 1.0)
                if not self._backlog or time.monotonic() >= flush_until:
                    return
                snap = self._backlog.popleft()
                self._cond.notify_all()
            self._publish(snap)

    def _publish(self, snap: Snapshot) -> None:
        if self._fleet_publisher is not None:
            self._fleet_publisher.put(encode_fleet_snapshot(snap, self.name, self.dropped))
        if self._publishers:
            for publisher, payload in zip(self._publishers, encode_snapshot(snap, self.dropped)):
                publisher.put(payload)

    # -- queries in ---------------------------------------------------------------------------

    def _on_info(self, robot_id: str, query: zenoh.Query) -> None:
        reply(query, protocol.info_key(robot_id), protocol.encode_reply(self.twin.info(robot_id)))

    def _on_command(self, robot_id: str, query: zenoh.Query) -> None:
        key = str(query.key_expr)
        parts = key.split("/")
        verb = "/".join(parts[3:]) if len(parts) >= 4 and parts[2] == "cmd" else key
        reply_key = protocol.cmd_key(robot_id, verb) if verb in protocol.VERBS else key
        raw = query.payload.to_bytes() if query.payload is not None else None
        future = self.twin.submit(robot_id, verb, raw)
        withdrawn = protocol.encode_reply(protocol.error_reply(
            f"{verb}: not applied: the twin did not take it within {self.command_timeout:g} s, so it was withdrawn"))
        self._replies.answer(query, reply_key, future, self.command_timeout, withdrawn)
