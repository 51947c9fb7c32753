"""Opening Zenoh sessions the twin's way: peer mode, explicit endpoints, no scouting.

Every omnitwin process (server, client, bridge, tools) opens its session through
:func:`open_session`, so they find each other the same way: one of them listens on an
explicit ``tcp/HOST:PORT`` endpoint and the others connect to it. Multicast and gossip
scouting are off, so nothing is discovered or joined by accident; no router is needed.

A session must be closed on every exit path: a process that exits with a session open and a
callback declared can hang. Use it as a context manager or call ``close()`` in ``finally``.
"""

from __future__ import annotations

import json
import re
import time
from collections.abc import Sequence
from pathlib import Path

import zenoh

from twin.infra import security
from twin.infra.errors import SessionError, UnreachableError
from twin.infra.security import Identity

__all__ = [
    "DEFAULT_ENDPOINT",
    "EPHEMERAL_ENDPOINT",
    "check_endpoint",
    "make_config",
    "open_session",
    "zenoh_error_text",
]

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
"""Where ``omnitwin serve`` listens, and where clients connect, unless told otherwise."""

EPHEMERAL_ENDPOINT = "tcp/127.0.0.1:0"
"""What a session listens on when told nothing: a free loopback port (Zenoh's own default for
a peer, ``tcp/[::]:0``, would listen on every interface)."""
SECURE_EPHEMERAL_ENDPOINT = "tls/127.0.0.1:0"
"""The same for the secure profile (TLS only)."""


_ENDPOINT = re.compile(r"(?P<proto>[a-z][a-z0-9-]*)/(?P<address>[^#?]+)(?P<rest>[#?].*)?")
_HOST_PORT_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws")


def check_endpoint(endpoint: str) -> str:
    """``endpoint`` if it has the form of a Zenoh endpoint (``PROTOCOL/ADDRESS``, a port of
    0-65535 for tcp, udp, tls, quic and ws); else :class:`SessionError`. Zenoh ignores a
    malformed connect endpoint silently."""
    m = _ENDPOINT.fullmatch(endpoint) if isinstance(endpoint, str) else None
    port = m["address"].rpartition(":")[2] if m else ""
    if m is None or (m["proto"] in _HOST_PORT_PROTOCOLS and not (port.isdigit() and int(port) <= 65535)):
        raise SessionError(f"invalid Zenoh endpoint {endpoint!r}: expected PROTOCOL/HOST:PORT, e.g. {DEFAULT_ENDPOINT}")
    return endpoint


def _endpoints(value: str | Sequence[str] | None) -> list[str]:
    """A list of endpoints, each checked."""
    if value is None:
        return []
    return [check_endpoint(ep) for ep in ([value] if isinstance(value, str) else list(value))]


_RUST_SOURCE = re.compile(r"\s+at \S+\.rs:\d+\.?")


def zenoh_error_text(exc: BaseException) -> str:
    """A Zenoh error's message without the Rust source location it ends with."""
    return _RUST_SOURCE.sub("", str(exc)).strip()


def make_config(
    listen: str | Sequence[str] | None = None,
    connect: str | Sequence[str] | None = None,
    config_file: str | Path | None = None,
    mode: str = "peer",
    max_message_size: int | None = None,
    open_timeout: float | None = None,
    *,
    identity: Identity | None = None,
    served: Sequence[str] | None = None,
) -> zenoh.Config:
    """A ``mode`` (peer, client or router) config listening on ``listen`` and connecting to ``connect``.

    With ``identity`` (the secure profile, :mod:`twin.infra.security`), every endpoint must be
    TLS, links use the role's certificate with mutual authentication, and a server's (or a
    router's) session applies the access rules for the robots it ``served``.

    ``max_message_size`` [bytes] caps what the session takes in: Zenoh drops a larger message
    while reassembling it, before it costs more memory than that. ``open_timeout`` [s] bounds
    the handshake with each endpoint (Zenoh's default is 10 s: a frozen peer that accepts the
    TCP connection and never answers holds the opening for that long).

    ``config_file`` (JSON5, Zenoh's own format) is read first; ``listen`` and ``connect``, when
    given, replace its endpoints. Without a file, scouting is off and a peer told no ``listen``
    endpoint listens on :data:`EPHEMERAL_ENDPOINT` (loopback only). A client
    session reaches everything the node it connects to routes (a router, or a server's peer
    session), where a peer sees only the peers it is linked to directly: tools that look
    at a whole network through a router (``omnitwin ls``, ``omnitwin health``) use client mode.
    """
    if mode not in ("peer", "client", "router"):
        raise SessionError(f"Zenoh mode must be 'peer', 'client' or 'router', got {mode!r}")
    if config_file is not None:
        path = Path(config_file)
        if not path.is_file():
            raise SessionError(f"Zenoh config file not found: {path}")
        try:
            conf = zenoh.Config.from_file(str(path))
        except zenoh.ZError as exc:
            raise SessionError(f"{path}: not a valid Zenoh config: {zenoh_error_text(exc)}") from None
    else:
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps(mode))
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("scouting/gossip/enabled", "false")
        if mode == "peer" and not _endpoints(listen):
            listen = [SECURE_EPHEMERAL_ENDPOINT if identity is not None else EPHEMERAL_ENDPOINT]
    if identity is not None:
        for ep in (*_endpoints(listen), *_endpoints(connect)):
            if not ep.startswith("tls/"):
                raise SessionError(f"{ep}: the secure profile links over TLS only (tls/HOST:PORT)")
        conf.insert_json5("transport/link/tls", json.dumps(security.tls_settings(identity)))
        if identity.role in ("server", "router"):
            rules = security.access_control(security.served_roles(identity.directory, served))
            conf.insert_json5("access_control", json.dumps(rules))
    if max_message_size is not None:
        conf.insert_json5("transport/link/rx/max_message_size", json.dumps(int(max_message_size)))
    if open_timeout is not None:
        conf.insert_json5("transport/unicast/open_timeout", json.dumps(max(1, round(open_timeout * 1000))))
    for key, value in (("listen/endpoints", listen), ("connect/endpoints", connect)):
        endpoints = _endpoints(value)
        if endpoints:
            try:
                conf.insert_json5(key, json.dumps(endpoints))
            except zenoh.ZError as exc:
                what = key.split("/")[0]
                raise SessionError(f"invalid {what} endpoint in {endpoints}: {zenoh_error_text(exc)}") from None
    return conf


def open_session(
    listen: str | Sequence[str] | None = None,
    connect: str | Sequence[str] | None = None,
    config_file: str | Path | None = None,
    mode: str = "peer",
    wait: float = 0.0,
    max_message_size: int | None = None,
    open_timeout: float | None = None,
    *,
    identity: Identity | None = None,
    served: Sequence[str] | None = None,
) -> zenoh.Session:
    """Open a session (see :func:`make_config`); a clear :class:`SessionError` if it cannot.

    A Zenoh client cannot open until the node it connects to answers; with ``wait`` > 0 it
    tries again until ``wait`` seconds have passed (a peer opens at once and links later).
    """
    conf = make_config(listen, connect, config_file, mode, max_message_size, open_timeout, identity=identity,
                       served=served)
    deadline = time.monotonic() + wait
    while True:
        try:
            return zenoh.open(conf)
        except zenoh.ZError as exc:
            text = zenoh_error_text(exc)
            if "Address already in use" in text:
                where = ", ".join(_endpoints(listen)) or "the configured endpoint"
                raise SessionError(
                    f"cannot listen on {where}: address already in use "
                    "(another omnitwin serve? pick another port with --listen tcp/127.0.0.1:PORT)"
                ) from None
            if "Unable to connect" in text:
                if time.monotonic() < deadline:
                    time.sleep(0.1)
                    continue
                where = ", ".join(_endpoints(connect)) or "the configured endpoints"
                if identity is not None:
                    raise UnreachableError(f"nothing answers at {where} that takes {identity.certificate} (a TLS "
                                           f"server with a certificate signed by {identity.ca})") from None
                raise UnreachableError(f"nothing answers at {where}") from None
            raise SessionError(f"cannot open a Zenoh session: {text}") from None
