"""Believing a stream of messages: sequence numbers that move as a stream's do, and a note of what was not.

A decoded message is well formed (:mod:`twin.protocol.wire`) but may still be impossible: a
state "from the future" (a sequence number far ahead of the stream's), or one far in its
past. :class:`SequenceGuard` tells a consumer which to believe, so that one such message,
however large its number, never wedges it: a jump is held as a candidate and believed only
when the next messages continue it (a server that restarted from 0, say), and the real
stream keeps being believed meanwhile. :class:`Ignored` counts what a consumer set aside
and logs it at most once a second.
"""

from __future__ import annotations

import time
from collections.abc import Callable

__all__ = ["Ignored", "SequenceGuard"]


class SequenceGuard:
    """Whether each sequence number of a stream is believable.

    The first number is believed. After it, a number at most ``ahead`` past the newest
    believed one moves the stream on; one at most ``behind`` before it is believed too (a
    repeat, or a late arrival: what to do with it is the consumer's business). Any other is a
    jump: believed only once ``confirm`` numbers in a row continue it one by one, which a
    restarted stream does within ``confirm`` messages and a stray or forged message does not.
    """

    def __init__(self, ahead: int = 1000, behind: int = 1000, confirm: int = 3) -> None:
        self.ahead, self.behind, self.confirm = ahead, behind, confirm
        self.newest: int | None = None
        self._candidate: tuple[int, int] | None = None  # (its newest number, how many in a row)
        self.jumps = 0  # jumps believed (restarts)

    def accept(self, seq: int) -> bool:
        """Believe ``seq``? (Moves the stream on when it is newer.)"""
        newest = self.newest
        if newest is None or newest - self.behind <= seq <= newest + self.ahead:
            if newest is None or seq > newest:
                self.newest = seq
            self._candidate = None
            return True
        last, count = self._candidate or (None, 0)
        count = count + 1 if last is not None and seq == last + 1 else 1
        if count >= self.confirm:
            self.newest, self._candidate = seq, None
            self.jumps += 1
            return True
        self._candidate = (seq, count)
        return False

    def reset(self) -> None:
        """Forget the stream: the next number is believed, whatever it is."""
        self.newest, self._candidate = None, None


class Ignored:
    """Messages a consumer set aside: counted, and said (``say(text)``, a logger's ``warning``
    for instance) at most once per ``every`` seconds."""

    def __init__(self, say: Callable[[str], None] | None, what: str, every: float = 1.0) -> None:
        self.say, self.what, self.every = say, what, every
        self.count = 0
        self._logged_at = -float("inf")
        self._since = 0

    def note(self, reason: object) -> None:
        """One more set aside, for ``reason``."""
        self.count += 1
        self._since += 1
        now = time.monotonic()
        if self.say is not None and now - self._logged_at >= self.every:
            more = f" (and {self._since - 1} more since the last note)" if self._since > 1 else ""
            self.say(f"ignored {self.what}: {reason}{more}; {self.count} so far")
            self._logged_at, self._since = now, 0
