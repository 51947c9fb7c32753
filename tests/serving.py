"""Helpers for tests that run a real twin server on loopback: free ports, a server with
retries on "address in use"; :func:`tests.waiting.wait_for` is re-exported here."""

from __future__ import annotations

import contextlib
import dataclasses
import socket
import subprocess
import sys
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


def start_process(argv: Callable[[int], list[str]], ready: str = "listening on",
                  attempts: int = 5) -> tuple[subprocess.Popen, int]:
    """``python -m twin *argv(port)`` on a free loopback port, retried while the port is taken.

    Reads its output (stdout piped, stderr merged) up to the line that holds ``ready``, and
    returns the process and the port; lines before it (a log line, say) are passed over.
    AssertionError if it fails to start for another reason.
    """
    for _ in range(attempts):
        port = free_port()
        proc = subprocess.Popen([sys.executable, "-m", "twin", *argv(port)], stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True)
        assert proc.stdout is not None
        seen = ""
        for line in proc.stdout:
            if ready in line:
                return proc, port
            seen += line
            if "already in use" in line:
                break
        proc.kill()
        proc.wait(10)
        rest = seen + proc.stdout.read()
        if "already in use" not in rest:
            raise AssertionError(f"omnitwin {argv(port)[0]} did not start: {rest}")
    raise AssertionError(f"no free port for omnitwin {argv(0)[0]}")
