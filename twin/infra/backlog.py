"""A bounded hand-over from a thread that must not wait (the twin's loop) to a thread of its own
that does the slow part (encoding and putting on the network).

:meth:`Backlog.push` appends an item and returns at once; when the consumer falls behind, the
oldest items are dropped and counted in ``dropped`` (with ``lossless`` the producer waits for
room instead, for a replay, which is not real time). An exception from the consumer is logged
and the next item is taken: one bad item never stops the flow.
"""

from __future__ import annotations

import collections
import logging
import math
import threading
import time
from collections.abc import Callable
from typing import Generic, TypeVar

__all__ = ["Backlog"]

log = logging.getLogger(__name__)

T = TypeVar("T")


class Backlog(Generic[T]):
    """At most ``capacity`` items waiting for ``consume``, called on a thread named ``name``."""

    def __init__(self, capacity: int, consume: Callable[[T], None], name: str, lossless: bool = False) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be at least 1, got {capacity}")
        self.capacity, self.consume, self.lossless = capacity, consume, lossless
        self.dropped = 0
        self._items: collections.deque[T] = collections.deque()
        self._cond = threading.Condition()
        self._closing = False
        self._flush_for = 0.0
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> Backlog[T]:
        self._thread.start()
        return self

    def push(self, item: T) -> None:
        with self._cond:
            if self.lossless:
                while len(self._items) >= self.capacity and not self._closing:
                    self._cond.wait()
            elif len(self._items) >= self.capacity:
                self._items.popleft()
                self.dropped += 1
            self._items.append(item)
            self._cond.notify_all()

    def close(self, flush: float = 0.0, timeout: float = 2.0) -> None:
        """Consume what is left for at most ``flush`` seconds, then stop the thread (waiting at
        most ``timeout`` seconds for it)."""
        with self._cond:
            self._closing, self._flush_for = True, flush
            self._cond.notify_all()
        if self._thread.is_alive():
            self._thread.join(timeout)

    def _run(self) -> None:
        flush_until = math.inf
        while True:
            with self._cond:
                while not self._items and not self._closing:
                    self._cond.wait()
                if self._closing:
                    flush_until = min(flush_until, time.monotonic() + self._flush_for)
                if not self._items or time.monotonic() >= flush_until:
                    return
                item = self._items.popleft()
                self._cond.notify_all()
            try:
                self.consume(item)
            except Exception:
                log.exception("%s: an item could not be handled", self._thread.name)
