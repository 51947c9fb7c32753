"""Replies: every command query is answered with ``{"ok": true, ...}`` or ``{"ok": false, "error": ...}``.

A reply carries the command's new values beside ``ok`` (the robot, k, t, the gains...);
``warnings`` lists what was accepted but is worth knowing (poorly damped gains); ``busy``
marks a refusal because the server's command queue was full (try again).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, Any

import msgspec
from msgspec import Meta, Struct

from twin.protocol.wire import ProtocolError, decode, encode

__all__ = ["MAX_REPLY", "Reply", "busy_reply", "decode_reply", "encode_reply", "error_reply", "ok_reply"]

MAX_REPLY = 1 << 20
"""Largest reply a client accepts [bytes]."""


class Reply(Struct, frozen=True):
    """The fields every reply has; a reply holds more (the command's new values), kept as they are."""

    ok: Annotated[bool, Meta(description="true: applied; false: refused, nothing changed")]
    error: Annotated[str, Meta(max_length=4096, description="why it was refused (ok false)")] | None = None
    warnings: Annotated[list[Annotated[str, Meta(max_length=4096)]], Meta(max_length=64,
                        description="accepted, but worth knowing")] | None = None
    busy: Annotated[bool, Meta(description="refused because the command queue was full: try again")] = False

    def __post_init__(self) -> None:
        if not self.ok and self.error is None:
            raise ValueError("a refused reply (ok false) must say why in 'error'")


def ok_reply(**fields: Any) -> dict[str, Any]:
    """``{"ok": true, **fields}``."""
    return {"ok": True, **fields}


def error_reply(message: str) -> dict[str, Any]:
    """``{"ok": false, "error": message}``."""
    return {"ok": False, "error": str(message)}


def busy_reply(message: str) -> dict[str, Any]:
    """``{"ok": false, "error": message, "busy": true}``: refused at once, the queue is full."""
    return {"ok": False, "error": str(message), "busy": True}


def encode_reply(reply: Mapping[str, Any]) -> bytes:
    """A reply as JSON bytes."""
    return encode(reply)


def decode_reply(raw: bytes | str) -> dict[str, Any]:
    """A reply from JSON, as a dict: an object with a boolean ``ok`` (and an ``error`` if false)."""
    value = decode(raw, dict[str, Any], "reply", limit=MAX_REPLY)
    try:
        msgspec.convert(value, Reply)
    except msgspec.ValidationError as exc:
        raise ProtocolError(f"reply: {exc}") from None
    return value
