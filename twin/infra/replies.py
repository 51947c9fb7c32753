"""Answering queries: at once, or later, from one thread, when the answer is a future.

A Zenoh query handler must return quickly, so a queryable whose answer comes later (a
command the loop applies at its next wake-up) hands the query and the answer's future to a
:class:`ReplyPool`. The future's completion queues the reply (a done-callback: nothing
waits on a thread per query), and one thread sends the replies in order. If a future is
still pending at its deadline, the pool *withdraws* it (``future.cancel()``, which succeeds
only if nothing has started applying it), so a late reply never says "refused" about
something applied afterwards: either the work was withdrawn, and the reply says so, or it was
already running, and its real result is sent when it comes.
"""

from __future__ import annotations

import concurrent.futures
import heapq
import itertools
import logging
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

import zenoh

__all__ = ["Pending", "ReplyPool", "reply"]

log = logging.getLogger(__name__)


def reply(query: zenoh.Query, key: str, payload: bytes, *, final: bool = True) -> None:
    """Answer ``query`` on ``key`` (and finalise it, with ``final``); a querier that is gone is
    not an error. A query gets one final answer: reply with ``final=False`` first when there
    are several (a wildcard), or let its handler's end finalise it."""
    try:
        query.reply(key, payload)
    except Exception as exc:  # the querier is gone, or the session closed: nothing to tell
        log.debug("could not reply on %s: %s", key, exc)
    if final:
        query.drop()


Pending = tuple[str, concurrent.futures.Future, bytes]
"""One answer to come: the reply's key, the future of its result, the reply if it is withdrawn."""


class ReplyPool:
    """Reply to queries whose answers are :class:`concurrent.futures.Future` values, from one thread.

    ``encode(result)`` turns a future's result into the reply payload.
    """

    def __init__(self, encode: Callable[[Any], bytes], name: str = "omnitwin-reply") -> None:
        self._encode = encode
        self._done: queue.SimpleQueue[tuple[Any, ...] | None] = queue.SimpleQueue()
        self._deadlines: list[tuple[float, int, concurrent.futures.Future]] = []
        self._lock = threading.Lock()
        self._order = itertools.count()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def answer(self, query: zenoh.Query, answers: list[Pending], timeout: float) -> None:
        """Reply to ``query`` once every future of ``answers`` is resolved (each on its key, then
        the query is finalised); a future that has not started within ``timeout`` seconds is
        withdrawn and its reply is the ``withdrawn`` payload."""
        if all(future.done() for _, future, _ in answers):
            self._send(query, answers)
            return
        left = [len(answers)]
        deadline = time.monotonic() + timeout
        with self._lock:
            for _, future, _ in answers:
                if self._closed:
                    future.cancel()
                else:
                    heapq.heappush(self._deadlines, (deadline, next(self._order), future))

        def done(_: concurrent.futures.Future) -> None:
            with self._lock:
                left[0] -= 1
                last = left[0] == 0
            if last:
                self._done.put((query, answers))

        for _, future, _ in answers:
            future.add_done_callback(done)
        self._done.put(())  # wake the thread: a new deadline

    def _send(self, query: zenoh.Query, answers: list[Pending]) -> None:
        for key, future, withdrawn in answers:
            reply(query, key, withdrawn if future.cancelled() else self._encode(future.result()), final=False)
        query.drop()

    def _run(self) -> None:
        while True:
            expired = []
            with self._lock:
                now = time.monotonic()
                while self._deadlines and (self._deadlines[0][0] <= now or self._deadlines[0][2].done()):
                    expired.append(heapq.heappop(self._deadlines)[2])
                wait = self._deadlines[0][0] - now if self._deadlines else None
            for future in expired:  # outside the lock: cancelling runs the done-callbacks
                future.cancel()  # fails, harmlessly, for a future running or done
            try:
                item = self._done.get(timeout=wait)
            except queue.Empty:
                continue
            if item is None:
                return
            if item:
                self._send(*item)

    def close(self) -> None:
        """Withdraw what is pending, send every reply due, and stop the thread."""
        with self._lock:
            self._closed = True
            pending = [f for _, _, f in self._deadlines]
            self._deadlines.clear()
        for future in pending:
            future.cancel()
        self._done.put(None)
        self._thread.join(5.0)
        while True:  # replies queued after the thread stopped
            try:
                item = self._done.get_nowait()
            except queue.Empty:
                return
            if item:
                self._send(*item)
