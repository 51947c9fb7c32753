"""The one polling helper of the tests: wait for a condition, never for a length of time.

A wait returns as soon as its condition holds, so its timeout only bounds a failure: the
defaults are generous for a loaded 2-core machine (a browser on SwiftShader, two servers and
a bridge sharing the cores), and cost nothing when things work.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, TypeVar

T = TypeVar("T")

DEFAULT_TIMEOUT = 30.0
"""Seconds a wait allows by default: far beyond what any condition takes on an idle machine."""


def wait_for(predicate: Callable[[], T], timeout: float = DEFAULT_TIMEOUT, *, interval: float = 0.02,
             what: str | Callable[[], str] = "condition") -> T:
    """Call ``predicate`` every ``interval`` seconds until it returns something truthy; return that.

    AssertionError naming ``what`` and ``timeout`` if it is still falsy after ``timeout``
    seconds (checked once more at the deadline). ``what`` may be a callable, evaluated only on
    failure, to describe the last state seen (``lambda: f"Kv y = {value()}"``). Exceptions from
    ``predicate`` propagate.
    """
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() >= deadline:
            text = what() if callable(what) else what
            raise AssertionError(f"timed out after {timeout:g} s waiting for {text}")
        time.sleep(min(interval, max(0.0, deadline - time.monotonic())))


def wait_until_seen(get: Callable[[], Any], condition: Callable[[Any], Any], timeout: float = DEFAULT_TIMEOUT, *,
                    what: str = "an item") -> Any:
    """The first item ``get()`` returns (a blocking read: ``stream.get(timeout=...)``) for which
    ``condition(item)`` holds; AssertionError after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while True:
        item = get()
        if condition(item):
            return item
        if time.monotonic() >= deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what} (last: {repr(item)[:300]})")
