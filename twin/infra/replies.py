"""Answering queries: at once, or from a small pool of threads when the answer is a future.

A Zenoh query callback must return quickly, so a queryable whose answer comes later (a
command the loop applies at its next step) hands the query and the answer's future to a
:class:`ReplyPool`. A worker waits for the future for at most ``timeout`` seconds; if it is
still pending then, the worker *withdraws* it (``future.cancel()``, which succeeds only if
nothing has started applying it), so a late reply never says "refused" about something
that was applied afterwards: either the work was withdrawn (and the reply says so) or it was
already running (and the worker waits for its real result).
"""

from __future__ import annotations

import concurrent.futures
import logging
from collections.abc import Callable
from typing import Any

import zenoh

__all__ = ["ReplyPool", "reply"]

log = logging.getLogger(__name__)


def reply(query: zenoh.Query, key: str, payload: bytes) -> None:
    """Answer ``query`` on ``key`` and finalise it; a querier that is gone is not an error."""
    try:
        with query:
            query.reply(key, payload)
    except Exception as exc:  # the querier is gone, or the session closed: nothing to tell
        log.debug("could not reply on %s: %s", key, exc)


class ReplyPool:
    """Reply to queries whose answer is a :class:`concurrent.futures.Future`.

    ``encode(result)`` turns a future's result into the reply payload.
    """

    def __init__(self, encode: Callable[[Any], bytes], workers: int = 4, name: str = "omnitwin-reply") -> None:
        self._encode = encode
        self._pool = concurrent.futures.ThreadPoolExecutor(max_workers=workers, thread_name_prefix=name)

    def answer(self, query: zenoh.Query, key: str, future: concurrent.futures.Future, timeout: float,
               withdrawn: bytes) -> None:
        """Reply to ``query`` with the future's result: now if it is done, else from a worker
        that waits ``timeout`` seconds, then withdraws it and replies ``withdrawn``."""
        if future.done() and not future.cancelled():
            reply(query, key, self._result(future))
            return
        try:
            self._pool.submit(self._wait_and_reply, query, key, future, timeout, withdrawn)
        except RuntimeError:  # shut down: the component is stopping; withdraw what was asked
            self._wait_and_reply(query, key, future, 0.0, withdrawn)

    def _result(self, future: concurrent.futures.Future) -> bytes:
        return self._encode(future.result())

    def _wait_and_reply(self, query: zenoh.Query, key: str, future: concurrent.futures.Future, timeout: float,
                        withdrawn: bytes) -> None:
        try:
            future.result(timeout)
        except concurrent.futures.TimeoutError:
            if future.cancel():  # nothing started it: it will never be applied
                reply(query, key, withdrawn)
                return
        except concurrent.futures.CancelledError:
            reply(query, key, withdrawn)
            return
        reply(query, key, self._result(future))  # done, or running: its real result

    def close(self) -> None:
        """Let the workers finish the replies they are waiting for, then stop them."""
        self._pool.shutdown(wait=True, cancel_futures=False)
