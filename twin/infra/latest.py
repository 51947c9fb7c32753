"""The recent messages of a subscription, by sequence number, with a condition to wait on."""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from typing import Generic, TypeVar

import zenoh

__all__ = ["Recent"]

T = TypeVar("T")


class Recent(Generic[T]):
    """The last ``keep`` decoded messages of a subscription, by their sequence number.

    Feed it from a Zenoh subscriber (:meth:`feed`). ``decode(bytes)`` turns a payload into a
    message, raising ``ValueError`` for one it refuses (counted in ``invalid``); ``seq(m)``
    is the message's sequence number; ``believe(seq)``, if given, says whether that number is
    possible for the stream (else the message is counted in ``ignored`` and dropped). Keeping
    several by number, not only the newest, means a stray message for another instant never
    hides the one a reader waits for.
    """

    def __init__(self, decode: Callable[[bytes], T], seq: Callable[[T], int], keep: int = 16,
                 believe: Callable[[int], bool] | None = None,
                 on_ignored: Callable[[str], None] | None = None) -> None:
        self.decode, self.seq, self.keep, self.believe = decode, seq, keep, believe
        self.on_ignored = on_ignored
        self.cond = threading.Condition()
        self._by_seq: OrderedDict[int, T] = OrderedDict()
        self.invalid = 0
        self.ignored = 0

    def feed(self, sample: zenoh.Sample) -> None:
        try:
            value = self.decode(sample.payload.to_bytes())
        except ValueError as exc:
            with self.cond:
                self.invalid += 1
            if self.on_ignored is not None:
                self.on_ignored(str(exc))
            return
        n = self.seq(value)
        with self.cond:
            if self.believe is not None and not self.believe(n):
                self.ignored += 1
                believed = False
            else:
                self._by_seq[n] = value
                self._by_seq.move_to_end(n)
                while len(self._by_seq) > self.keep:
                    self._by_seq.popitem(last=False)
                self.cond.notify_all()
                believed = True
        if not believed and self.on_ignored is not None:
            self.on_ignored(f"sequence number {n} is far from the stream's")

    def wait(self, ready: Callable[[OrderedDict[int, T]], T | None], deadline: float | None) -> T | None:
        """What ``ready(messages by seq)`` returns once it is not None, waiting until
        ``deadline`` (monotonic s); None then."""
        with self.cond:
            while True:
                found = ready(self._by_seq)
                if found is not None:
                    return found
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return None
                self.cond.wait(remaining)

    def clear(self) -> None:
        with self.cond:
            self._by_seq.clear()
