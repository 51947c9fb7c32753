"""What a twin is from outside, whichever runs it: the live server or a replay of a recording.

:class:`Twin` is the interface that :class:`twin.service.TwinServer` and
:class:`twin.io.replay.Player` both implement, and that everything around a twin is written
against: the Zenoh front (:mod:`twin.service.front`), the viewer (:mod:`twin.viewer`), the
recorder. :class:`Observers` is how a twin calls back after every tick.
"""

from __future__ import annotations

import concurrent.futures
import logging
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any, Protocol

from twin import protocol
from twin.service.snapshot import Snapshot

__all__ = ["CommandObserver", "Observer", "Observers", "Twin", "take_command"]

log = logging.getLogger(__name__)

Observer = Callable[[Snapshot], None]
"""Called with each tick's :class:`Snapshot`, from the twin's own thread; it must return at once."""
CommandObserver = Callable[[str, str, Any, dict[str, Any]], None]
"""Called with (robot id, verb, payload, reply) when a command is answered."""


class Twin(Protocol):
    """A running twin: its robots, their configuration, one command path, a tick callback."""

    @property
    def robot_ids(self) -> Sequence[str]:
        """The robots served, in the order of every snapshot's arrays."""
        ...

    @property
    def period(self) -> float:
        """The sampling period T [s]."""
        ...

    def info(self, robot_id: str) -> dict[str, Any]:
        """The robot's full current configuration (what ``omnitwin/<id>/info`` replies);
        ``KeyError`` for a robot it does not serve."""
        ...

    def submit(self, robot_id: str, verb: str, payload: Mapping[str, Any] | bytes | None = None
               ) -> concurrent.futures.Future[dict[str, Any]]:
        """A command for a robot; the future's result is the reply dict. A future that has not
        started may be cancelled (withdrawn): the command is then never applied."""
        ...

    def add_observer(self, fn: Observer) -> None:
        """Call ``fn(snapshot)`` after every tick."""
        ...

    def remove_observer(self, fn: Observer) -> None:
        """Stop calling ``fn``; no error if it is not an observer."""
        ...


class Observers:
    """Callbacks called from one thread (the loop's), added and removed from any other.

    The list is copy-on-write, so adding or removing never waits for a round of calls; a
    callback that raises is logged and removed, and never stops the caller.
    """

    def __init__(self, what: str) -> None:
        self._what = what
        self._fns: tuple[Callable[..., None], ...] = ()
        self._lock = threading.Lock()

    def add(self, fn: Callable[..., None]) -> None:
        with self._lock:
            self._fns = (*self._fns, fn)

    def remove(self, fn: Callable[..., None]) -> None:
        """Stop calling ``fn`` (compared with ==, so a bound method passed again matches)."""
        with self._lock:
            self._fns = tuple(o for o in self._fns if o != fn)

    def __iter__(self) -> Iterator[Callable[..., None]]:
        return iter(self._fns)

    def __bool__(self) -> bool:
        return bool(self._fns)

    def notify(self, *args: Any) -> None:
        for fn in self._fns:
            try:
                fn(*args)
            except Exception:
                log.exception("%s %r raised; it is removed", self._what, fn)
                self.remove(fn)


def take_command(known: bool, served: Callable[[], str], robot_id: object, verb: str,
                 payload: Mapping[str, Any] | bytes | None
                 ) -> tuple[protocol.Command | None, concurrent.futures.Future[dict[str, Any]]]:
    """The first step of every twin's ``submit``: a future for the reply, and the command decoded
    and checked (:func:`twin.protocol.decode_command`), or None when the future already holds the
    refusal (``known`` False: a robot this twin does not serve, ``served()`` saying which it does)."""
    fut: concurrent.futures.Future[dict[str, Any]] = concurrent.futures.Future()
    if not known:
        fut.set_result(protocol.error_reply(f"unknown robot {robot_id!r}; {served()}"))
        return None, fut
    try:
        return protocol.decode_command(verb, payload), fut
    except protocol.ProtocolError as exc:
        fut.set_result(protocol.error_reply(str(exc)))
        return None, fut
