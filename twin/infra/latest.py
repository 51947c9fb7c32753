"""The newest message of a kind from a subscription, with a condition to wait on."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Generic, TypeVar

import zenoh

__all__ = ["Latest"]

T = TypeVar("T")


class Latest(Generic[T]):
    """The newest decoded message; feed it from a Zenoh subscriber (:meth:`feed`).

    ``decode(bytes)`` turns a payload into a message, raising ``ValueError`` for one it
    refuses (counted in ``invalid``). ``accept(old, new)``, if given, decides whether a new
    message replaces the one held (for example, only newer sequence numbers).
    """

    def __init__(self, decode: Callable[[bytes], T]) -> None:
        self.decode = decode
        self.cond = threading.Condition()
        self.value: T | None = None
        self.invalid = 0

    def feed(self, sample: zenoh.Sample) -> None:
        try:
            value = self.decode(sample.payload.to_bytes())
        except ValueError:
            with self.cond:
                self.invalid += 1
            return
        with self.cond:
            self.value = value
            self.cond.notify_all()

    def wait(self, accept: Callable[[T], bool], deadline: float | None) -> T | None:
        """The newest value for which ``accept`` holds, waiting until ``deadline`` (monotonic s)."""
        with self.cond:
            while self.value is None or not accept(self.value):
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return None
                self.cond.wait(remaining)
            return self.value
