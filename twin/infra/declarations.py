"""Zenoh entities declared together and withdrawn together.

A server, a replay, a bridge or a client declares publishers, subscribers, queryables and
liveliness tokens on one session; :class:`Declarations` keeps them and undeclares them all in
one call (the reverse order of declaration), whatever state the session is in. Undeclaring
before the session closes matters: a process that exits with a callback subscriber or a
queryable still declared can hang in Zenoh's shutdown.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import zenoh

__all__ = ["Declarations"]

log = logging.getLogger(__name__)


class Declarations:
    """What one component declared on ``session``; :meth:`close` undeclares it all. Idempotent."""

    def __init__(self, session: zenoh.Session) -> None:
        self.session = session
        self._entities: list[Any] = []

    def add(self, entity: Any) -> Any:
        """Keep ``entity`` (anything with ``undeclare()``) to undeclare it with the rest; returns it."""
        self._entities.append(entity)
        return entity

    def publisher(self, key: str, *, encoding: zenoh.Encoding = zenoh.Encoding.APPLICATION_JSON,
                  block: bool = True) -> zenoh.Publisher:
        """A publisher on ``key``; ``block`` is congestion control BLOCK (a put waits rather than
        drops when the network is behind), else DROP."""
        congestion = zenoh.CongestionControl.BLOCK if block else zenoh.CongestionControl.DROP
        return self.add(self.session.declare_publisher(key, encoding=encoding, congestion_control=congestion))

    def subscriber(self, key: str, callback: Callable[[zenoh.Sample], Any]) -> zenoh.Subscriber:
        return self.add(self.session.declare_subscriber(key, callback))

    def queryable(self, key: str, callback: Callable[[zenoh.Query], Any]) -> zenoh.Queryable:
        return self.add(self.session.declare_queryable(key, callback))

    def token(self, key: str) -> zenoh.LivelinessToken:
        """A liveliness token on ``key``, held until :meth:`close` (or the session's end)."""
        return self.add(self.session.liveliness().declare_token(key))

    def liveliness_subscriber(self, key: str, callback: Callable[[zenoh.Sample], Any],
                              history: bool = True) -> zenoh.Subscriber:
        """Liveliness changes of tokens on ``key`` (with ``history``: those already held too)."""
        return self.add(self.session.liveliness().declare_subscriber(key, callback, history=history))

    def close(self) -> None:
        """Undeclare everything, newest first; an entity already gone with its session is skipped."""
        while self._entities:
            entity = self._entities.pop()
            try:
                entity.undeclare()
            except Exception as exc:  # the session is closed already, or the entity undeclared
                log.debug("undeclare %r: %s", entity, exc)

    def __enter__(self) -> Declarations:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
