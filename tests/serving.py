"""Helpers for tests that run a real twin server on loopback: free ports, a server with
retries on "address in use"; :func:`tests.waiting.wait_for` is re-exported here."""

from __future__ import annotations

import contextlib
import dataclasses
import os
import socket
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator
from typing import Any

from tests.waiting import wait_for
from twin.service.config import ServerConfig
from twin.service.server import ServerError, TwinServer

__all__ = ["endpoint", "free_port", "running_server", "start_process", "wait_for"]


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def endpoint(port: int, protocol: str = "tcp") -> str:
    return f"{protocol}/127.0.0.1:{port}"


@contextlib.contextmanager
def running_server(config: ServerConfig | None = None, attempts: int = 5, **changes: Any) -> Iterator[TwinServer]:
    """A started :class:`TwinServer` listening on a free loopback port (retried if taken): TLS
    for a server of the secure profile, TCP otherwise."""
    base = dataclasses.replace(config or ServerConfig(), **changes)
    for attempt in range(attempts):
        cfg = dataclasses.replace(base, listen=[endpoint(free_port(), "tls" if base.secure is not None else "tcp")])
        server = TwinServer(cfg)
        try:
            server.start()
        except ServerError as exc:
            if "address already in use" in str(exc) and attempt < attempts - 1:
                continue
            raise
        try:
            yield server
        finally:
            server.stop()
        return


def _drain(proc: subprocess.Popen, lines: list[str]) -> None:
    """Keep reading ``proc``'s output on a thread of its own into ``proc.lines`` (which starts
    as ``lines``, those read so far): a pipe nobody reads fills up, and a process blocked on
    writing to it would neither run on nor stop. ``proc.drained`` is set once the output has
    ended (the process closed it, or the test closed the pipe): wait for it before reading the
    last lines of a process that exited."""
    proc.lines = lines  # type: ignore[attr-defined]
    proc.drained = threading.Event()  # type: ignore[attr-defined]

    def read() -> None:
        try:
            for line in proc.stdout:  # type: ignore[union-attr]
                proc.lines.append(line)  # type: ignore[attr-defined]
        except (ValueError, OSError):  # the test closed the pipe
            pass
        finally:
            proc.drained.set()  # type: ignore[attr-defined]

    threading.Thread(target=read, name="drain", daemon=True).start()


def start_process(argv: Callable[[int], list[str]], ready: str = "listening on",
                  attempts: int = 5, env: Callable[[int], dict[str, str]] | None = None,
                  ) -> tuple[subprocess.Popen, int]:
    """``python -m twin *argv(port)`` on a free loopback port, retried while the port is taken
    (with ``env(port)`` added to the environment, if given).

    Reads its output (stdout piped, stderr merged) up to the line that holds ``ready``, and
    returns the process and the port; ``proc.lines`` holds the output, those lines included,
    and what follows as it comes.
    AssertionError if it fails to start for another reason.
    """
    for _ in range(attempts):
        port = free_port()
        proc = subprocess.Popen([sys.executable, "-m", "twin", *argv(port)], stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True,
                                env=None if env is None else {**os.environ, **env(port)})
        assert proc.stdout is not None
        seen: list[str] = []
        for line in proc.stdout:
            seen.append(line)
            if ready in line:
                _drain(proc, seen)
                return proc, port
            if "already in use" in line:
                break
        proc.kill()
        proc.wait(10)
        rest = "".join(seen) + proc.stdout.read()
        if "already in use" not in rest:
            raise AssertionError(f"omnitwin {argv(port)[0]} did not start: {rest}")
    raise AssertionError(f"no free port for omnitwin {argv(0)[0]}")
