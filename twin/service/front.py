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
- commands in: one queryable on ``omnitwin/*/cmd/**`` and one on ``omnitwin/*/info`` (not
  one per robot), each with a bounded ring buffer in Zenoh and a thread of its own that
  takes the queries one at a time. So a flood of queries costs a bounded amount before it
  reaches Python (past :data:`QUERY_BUFFER` waiting queries Zenoh drops the oldest, which
  their queriers see as no reply), and the twin's loop keeps its period. A payload larger
  than :data:`twin.protocol.MAX_PAYLOAD` is refused from its length, without being copied.
  A command goes to ``twin.submit``; the reply is sent when its future resolves
  (:class:`twin.infra.ReplyPool`); one still waiting for the loop after ``command_timeout``
  is withdrawn, and the reply says so: it is then never applied. A query for a robot this
  twin does not serve gets no reply from it (another server may serve it);
- ``omnitwin/<id>/info`` replies ``twin.info(id)``; ``omnitwin/<id>/alive`` is held while
  the front is open.

The front does not own the session: whoever opened it closes it, after :meth:`ZenohFront.close`.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

import zenoh

from twin import protocol
from twin.infra import Declarations, ReplyPool, reply
from twin.infra.backlog import Backlog
from twin.service.interface import Twin
from twin.service.snapshot import Snapshot, encode_fleet_snapshot, encode_snapshot

__all__ = ["MAX_BACKLOG_TICKS", "QUERY_BUFFER", "ZenohFront"]

log = logging.getLogger(__name__)

MAX_BACKLOG_TICKS = 4096
"""Most ticks the publisher holds, whatever the fleet's size."""
QUERY_BUFFER = 1024
"""Most queries of one kind (commands, info) waiting in Zenoh for the front's thread."""
QUERY_RATE = 2000.0
"""Most queries of one kind the front's thread takes per second (in bursts of up to
:data:`QUERY_BURST`); past it the thread waits, and Zenoh's buffer drops the oldest waiting
queries, in Rust: a flood costs the interpreter, hence the twin's loop, a bounded share."""
QUERY_BURST = 200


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
        self._backlog = Backlog(min(MAX_BACKLOG_TICKS, max(2, backlog // len(self.robot_ids))), self._publish,
                                "omnitwin-publish", lossless)
        self._declared = Declarations(session)
        self._publishers: list[zenoh.Publisher] = []
        self._fleet_publisher: zenoh.Publisher | None = None
        self._replies = ReplyPool(protocol.encode_reply, name="omnitwin-reply")
        self._served = set(self.robot_ids)
        self._query_threads: list[threading.Thread] = []

    def open(self) -> ZenohFront:
        """Declare everything and start publishing the twin's ticks."""
        d = self._declared
        try:
            if self.state_topics != "robot":
                self._fleet_publisher = d.publisher(protocol.fleet_state_key(self.name))
            for rid in self.robot_ids:
                if self.state_topics != "fleet":
                    self._publishers.append(d.publisher(protocol.state_key(rid)))
                d.token(protocol.alive_key(rid))
            for key, handle in ((protocol.CMD_ALL, self._on_command), (protocol.INFO_ALL, self._on_info)):
                queryable = d.add(self.session.declare_queryable(key, zenoh.handlers.RingChannel(QUERY_BUFFER)))
                self._query_threads.append(threading.Thread(target=self._serve_queries, args=(queryable, handle),
                                                            name=f"omnitwin-{key.rsplit('/', 1)[-1]}", daemon=True))
        except BaseException:
            d.close()
            raise
        for thread in self._query_threads:
            thread.start()
        self._backlog.start()
        self.twin.add_observer(self._backlog.push)
        return self

    def close(self) -> None:
        """Publish what is left (for at most a second), answer pending queries, undeclare it all."""
        self.twin.remove_observer(self._backlog.push)
        self._backlog.close(flush=1.0)
        self._declared.close()  # ends the query threads: their channels close
        for thread in self._query_threads:
            thread.join(2.0)
        self._replies.close()

    # -- state out ------------------------------------------------------------------------

    @property
    def dropped(self) -> int:
        """Ticks dropped because the publisher fell behind, since the front opened."""
        return self._backlog.dropped

    def _publish(self, snap: Snapshot) -> None:
        if self._fleet_publisher is not None:
            self._fleet_publisher.put(encode_fleet_snapshot(snap, self.name, self.dropped))
        if self._publishers:
            for publisher, payload in zip(self._publishers, encode_snapshot(snap, self.dropped)):
                publisher.put(payload)

    # -- queries in ---------------------------------------------------------------------------

    def _serve_queries(self, queryable: zenoh.Queryable, handle: Callable[[zenoh.Query], bool]) -> None:
        """Take queries from ``queryable``'s ring buffer until it is undeclared, at most
        :data:`QUERY_RATE` a second."""
        tokens, refilled = QUERY_BURST, time.monotonic()
        while True:
            try:
                query = queryable.handler.recv()
            except zenoh.ZError:  # undeclared: the channel is closed
                return
            now = time.monotonic()
            tokens = min(QUERY_BURST, tokens + (now - refilled) * QUERY_RATE)
            refilled = now
            if tokens < 1.0:  # over the rate: wait for a token (the ring drops what overflows meanwhile)
                time.sleep((1.0 - tokens) / QUERY_RATE)
                tokens, refilled = 1.0, time.monotonic()
            tokens -= 1.0
            handed_over = False
            try:
                handed_over = handle(query)
            except Exception:  # a bug: log it, drop the query, keep serving
                log.exception("handling a query on %s failed", query.key_expr)
            finally:
                if not handed_over:
                    query.drop()  # finalised: the querier stops waiting for more replies

    def _robots(self, key_expr: zenoh.KeyExpr, kind: str) -> list[str]:
        """The served robots a query's key expression is for (one, or several for a wildcard)."""
        key = str(key_expr)
        if "*" not in key and "$" not in key:
            try:
                parsed = protocol.parse_key(key)
            except protocol.ProtocolError:
                return []
            return [parsed.robot] if parsed.robot in self._served and parsed.kind == kind else []
        return [rid for rid in self.robot_ids if key_expr.intersects(
            zenoh.KeyExpr(protocol.info_key(rid) if kind == "info" else protocol.cmd_key(rid, "**")))]

    def _on_info(self, query: zenoh.Query) -> bool:
        for rid in self._robots(query.key_expr, "info"):
            reply(query, protocol.info_key(rid), protocol.encode_reply(self.twin.info(rid)), final=False)
        return False

    def _on_command(self, query: zenoh.Query) -> bool:
        key = str(query.key_expr)
        robots = self._robots(query.key_expr, "cmd")
        if not robots:
            return False
        verb = protocol.verb_of(key) or key
        payload = query.payload
        size = 0 if payload is None else len(payload)
        if size > protocol.MAX_PAYLOAD:  # refused from its length: never copied, never parsed
            refusal = protocol.encode_reply(protocol.error_reply(
                f"{verb}: payload too large: {size} bytes, the limit is {protocol.MAX_PAYLOAD}"))
            for rid in robots:
                reply(query, protocol.cmd_key(rid, verb) if verb in protocol.VERBS else key, refusal, final=False)
            return False
        raw = payload.to_bytes() if payload is not None else None
        withdrawn = protocol.encode_reply(protocol.error_reply(
            f"{verb}: not applied: the twin did not take it within {self.command_timeout:g} s, so it was withdrawn"))
        answers = [(protocol.cmd_key(rid, verb) if verb in protocol.VERBS else key, self.twin.submit(rid, verb, raw),
                    withdrawn) for rid in robots]
        self._replies.answer(query, answers, self.command_timeout)
        return True
