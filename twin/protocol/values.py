"""JSON values on the wire: the protocol's error, and checks of numbers, vectors and objects.

Every message of :mod:`twin.protocol` is checked with these: finite numbers only (``NaN``,
``Infinity`` and overflowing literals are refused), exact sizes, no unknown fields. A value
that breaks a rule raises :class:`ProtocolError` with a message naming the field.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

import msgspec

__all__ = ["ENCODING", "MAX_PAYLOAD", "SCHEMA_VERSION", "ProtocolError", "parse_payload"]

SCHEMA_VERSION = 1
"""Version of every message layout here; bumped on any incompatible change."""
ENCODING = "application/json"
MAX_PAYLOAD = 64 * 1024
"""Largest command payload accepted [bytes]."""

_ENCODER = msgspec.json.Encoder()


class ProtocolError(ValueError):
    """A message that breaks the protocol: the text says which verb, which field and why."""


# -- payloads ----------------------------------------------------------------------------


def _refuse_constant(name: str) -> Any:
    raise ProtocolError(f"numbers must be finite; {name} is not allowed")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ProtocolError(f"numbers must be finite; {text} overflows")
    return value


def parse_payload(raw: bytes | bytearray | memoryview | str | None) -> dict[str, Any]:
    """A command payload as a dict: nothing (or empty) is ``{}``; else UTF-8 JSON, an object,
    at most :data:`MAX_PAYLOAD` bytes, finite numbers only."""
    if raw is None:
        return {}
    data = raw.encode() if isinstance(raw, str) else bytes(raw)
    if len(data) > MAX_PAYLOAD:
        raise ProtocolError(f"payload too large: {len(data)} bytes, the limit is {MAX_PAYLOAD}")
    if not data.strip():
        return {}
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ProtocolError(f"payload is not UTF-8: {exc}") from None
    try:
        value = json.loads(text, parse_constant=_refuse_constant, parse_float=_finite_float)
    except json.JSONDecodeError as exc:
        raise ProtocolError(f"payload is not valid JSON: {exc}") from None
    except RecursionError:
        raise ProtocolError("payload is nested too deeply") from None
    if not isinstance(value, dict):
        raise ProtocolError(f"payload must be a JSON object, got {type(value).__name__}")
    return value


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _number(where: str, value: Any) -> float:
    """A finite JSON number (bools and strings refused)."""
    if not _is_number(value):
        raise ProtocolError(f"{where}: must be a number, got {value!r}")
    try:
        out = float(value)
    except OverflowError:
        raise ProtocolError(f"{where}: must be finite, got {value!r}") from None
    if not math.isfinite(out):
        raise ProtocolError(f"{where}: must be finite, got {value!r}")
    return out


def _vector(where: str, value: Any, size: int) -> tuple[float, ...]:
    """A list of exactly ``size`` finite numbers."""
    if not isinstance(value, (list, tuple)) or len(value) != size:
        raise ProtocolError(f"{where}: must be a list of {size} numbers, got {value!r}")
    return tuple(_number(f"{where}[{i}]", v) for i, v in enumerate(value))


def _require_object(verb: str, payload: Any) -> None:
    if not isinstance(payload, Mapping):
        raise ProtocolError(f"{verb}: payload must be a JSON object, got {type(payload).__name__}")


def _fields(verb: str, payload: Mapping[str, Any], allowed: Sequence[str]) -> None:
    """Refuse a payload that is not an object or has a field outside ``allowed``."""
    _require_object(verb, payload)
    for key in payload:
        if key not in allowed:
            known = ", ".join(allowed) if allowed else "none"
            raise ProtocolError(f"{verb}: unknown field {key!r} (allowed: {known})")


# -- commands ----------------------------------------------------------------------------


def _object(properties: dict[str, Any], required: Sequence[str] = (), **extra: Any) -> dict[str, Any]:
    out: dict[str, Any] = {"type": "object", "properties": properties, "additionalProperties": False}
    if required:
        out["required"] = list(required)
    out.update(extra)
    return out


_NUMBER = {"type": "number"}


def _array(size: int, description: str) -> dict[str, Any]:
    return {"type": "array", "items": _NUMBER, "minItems": size, "maxItems": size, "description": description}
