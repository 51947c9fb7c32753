"""Replies: what every command query is answered with, ``{"ok": true, ...}`` or ``{"ok": false, "error": ...}``."""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

from twin.protocol.values import _ENCODER, ProtocolError

__all__ = ["REPLY_SCHEMA", "decode_reply", "encode_reply", "error_reply", "ok_reply"]


REPLY_SCHEMA: dict[str, Any] = {
    "type": "object",
    "description": "The reply to every command: ok true with the new values, or ok false with an error.",
    "oneOf": [
        {"properties": {"ok": {"const": True}}, "required": ["ok"]},
        {"properties": {"ok": {"const": False}, "error": {"type": "string"}}, "required": ["ok", "error"]},
    ],
}


def ok_reply(**fields: Any) -> dict[str, Any]:
    """``{"ok": true, **fields}``."""
    return {"ok": True, **fields}


def error_reply(message: str) -> dict[str, Any]:
    """``{"ok": false, "error": message}``."""
    return {"ok": False, "error": str(message)}


def encode_reply(reply: Mapping[str, Any]) -> bytes:
    """A reply as JSON bytes."""
    return _ENCODER.encode(reply)


def decode_reply(raw: bytes | str) -> dict[str, Any]:
    """A reply from JSON; it must be an object with a boolean ``ok`` (and an ``error`` if false)."""
    try:
        value = json.loads(raw)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ProtocolError(f"reply is not valid JSON: {exc}") from None
    if not isinstance(value, dict) or not isinstance(value.get("ok"), bool):
        raise ProtocolError(f"reply must be an object with a boolean 'ok', got {value!r}")
    if not value["ok"] and not isinstance(value.get("error"), str):
        raise ProtocolError(f"a failed reply must carry an 'error' string, got {value!r}")
    return value
