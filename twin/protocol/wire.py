"""Decoding and encoding on the wire: one path for every message, with errors that name the field.

Every message of :mod:`twin.protocol` is a :class:`msgspec.Struct` whose fields carry their
types and bounds (:func:`bounded`); :func:`decode` turns raw JSON into one, or raises
:class:`ProtocolError` with what is wrong, where and the allowed range ("step: n: must be
between 1 and 1000000, got 0"). The rules are msgspec's, applied in C: UTF-8 JSON only, no
``NaN`` or ``Infinity`` (not JSON) and no number that overflows a float (``1e400``), no
unknown fields, the right types and lengths, each number within its bounds. A payload is
measured before it is decoded (:data:`MAX_PAYLOAD` for commands), so an oversized one costs
no parsing.
"""

from __future__ import annotations

import re
from typing import Annotated, Any, TypeVar

import msgspec
from msgspec import Meta

__all__ = [
    "ENCODING",
    "MAX_PAYLOAD",
    "SCHEMA_VERSION",
    "ProtocolError",
    "bounded",
    "decode",
    "decoder",
    "encode",
    "integer",
    "parse_payload",
]

SCHEMA_VERSION = 1
"""Version of every message layout here; bumped on any incompatible change."""
ENCODING = "application/json"
MAX_PAYLOAD = 64 * 1024
"""Largest command payload accepted [bytes]."""

T = TypeVar("T")

_encoder = msgspec.json.Encoder()


class ProtocolError(ValueError):
    """A message that breaks the protocol: the text says which message, which field and why."""


def bounded(low: float, high: float, description: str, *, above: bool = False) -> Any:
    """A float type in [low, high] (low excluded with ``above``), with its description."""
    return Annotated[float, Meta(gt=low, le=high, description=description) if above
                     else Meta(ge=low, le=high, description=description)]


def integer(low: int, high: int, description: str) -> Any:
    """An int type in [low, high], with its description."""
    return Annotated[int, Meta(ge=low, le=high, description=description)]


def encode(value: Any) -> bytes:
    """A message (a Struct, or plain JSON-able values) as JSON bytes."""
    return _encoder.encode(value)


_decoders: dict[Any, msgspec.json.Decoder] = {}


def decoder(type_: Any) -> msgspec.json.Decoder:
    """The (cached) JSON decoder of a message type."""
    dec = _decoders.get(type_)
    if dec is None:
        dec = _decoders[type_] = msgspec.json.Decoder(type_)
    return dec


def _as_bytes(raw: bytes | bytearray | memoryview | str | None) -> bytes:
    if raw is None:
        return b""
    return raw.encode() if isinstance(raw, str) else bytes(raw)


def decode(raw: bytes | bytearray | memoryview | str | None, type_: type[T], what: str, *,
           limit: int | None = MAX_PAYLOAD, empty: bytes | None = None) -> T:
    """``raw`` JSON as a ``type_``; :class:`ProtocolError` starting with ``what`` otherwise.

    ``limit`` bounds the size [bytes] before anything is parsed; ``empty`` is what an empty or
    blank payload stands for (e.g. ``b"{}"`` for a command with no fields), else it is refused.
    """
    if limit is not None and raw is not None and len(raw) > limit:
        raise ProtocolError(f"{what}: payload too large: {len(raw)} bytes, the limit is {limit}")
    data = _as_bytes(raw)
    if not data.strip():
        if empty is None:
            raise ProtocolError(f"{what}: empty payload")
        data = empty
    try:
        return decoder(type_).decode(data)
    except msgspec.ValidationError as exc:
        raise ProtocolError(f"{what}: {explain(exc, data, type_)}") from None
    except msgspec.DecodeError as exc:
        raise ProtocolError(f"{what}: payload is not valid JSON ({_plain(exc)})") from None
    except RecursionError:
        raise ProtocolError(f"{what}: payload is nested too deeply") from None


def parse_payload(raw: bytes | bytearray | memoryview | str | None) -> dict[str, Any]:
    """A payload as a JSON object (nothing or blank is ``{}``), within :data:`MAX_PAYLOAD`."""
    return decode(raw, dict[str, Any], "payload", empty=b"{}")


def _plain(exc: Exception) -> str:
    text = str(exc)
    return text[0].lower() + text[1:] if text[:2].istitle() else text


# -- errors in the project's words ----------------------------------------------------------

_AT = re.compile(r"^(?P<what>.*?)(?: - at `(?P<path>\$[^`]*)`)?$", re.S)
_BOUND = re.compile(r"^Expected `(?P<kind>float|int)` (?P<op>>=|>|<=|<) (?P<value>[-+0-9.e]+)$")
_PATH_PART = re.compile(r"\.(\w+)|\[(\d+)\]")


def explain(exc: msgspec.ValidationError, data: bytes, type_: Any) -> str:
    """A msgspec validation error as "field: what is wrong (the range), got value"."""
    m = _AT.match(str(exc))
    message, path = (m["what"], m["path"]) if m else (str(exc), None)
    field = _field_name(path) if path else ""
    got = _value_at(data, path) if path else _MISSING
    bound = _BOUND.match(message)
    if bound:
        low, high = _range_at(type_, path)
        kind = "an integer" if bound["kind"] == "int" else "a number"
        message = f"must be {kind} {_describe(low, high)}"
    elif message.startswith(("Invalid value", "Invalid enum value")):
        choices = _choices_at(type_, path)
        message = f"must be one of {', '.join(map(str, choices))}" if choices else _rephrase(message)
    elif message.endswith("got `null`") and "`float" in message:
        message = "must be a finite number (NaN and infinity are not numbers in JSON)"
        got = _MISSING
    else:
        if message.startswith("Object contains unknown field"):
            got = _MISSING  # the value at the path is the whole object
        message = _rephrase(message)
    if got is not _MISSING:
        message += f", got {_short(got)}"
    return f"{field}: {message}" if field else message


_MISSING = object()


def _rephrase(message: str) -> str:
    message = re.sub(r"^Object contains unknown field `(\w+)`", r"unknown field '\1'", message)
    message = re.sub(r"^Object missing required field `(\w+)`", r"\1: required", message)
    m = re.match(r"^Expected `(\w+(?: \| \w+)*)`, got `(\w+)`", message)
    if m:
        wanted = [_WORDS.get(t, t) for t in m[1].split(" | ") if t != "null"]
        message = f"must be {' or '.join(wanted) or 'null'}, not {_WORDS.get(m[2], m[2])}" + message[m.end():]
    message = re.sub(r"^Expected `array` of length (\d+)", r"must be a list of \1 values", message)
    message = re.sub(r"^Expected `array` of length >= (\d+)", r"must be a list of at least \1 values", message)
    message = re.sub(r"^Expected `array` of length <= (\d+)", r"must be a list of at most \1 values", message)
    message = re.sub(r"^Expected `str` of length <= (\d+)", r"must be a text of at most \1 characters", message)
    message = re.sub(r"^Expected `str` of length >= (\d+)", r"must be a text of at least \1 characters", message)
    message = message.replace("Number out of range", "must be a finite number that fits in a double")
    message = message.replace("Integer value out of range", "must be an integer that fits in 64 bits")
    message = re.sub(r"^Invalid enum value (.*)", r"not one of the allowed values: \1", message)
    message = re.sub(r"^Invalid value (.*)", r"not one of the allowed values: \1", message)
    return message


_WORDS = {"float": "a number", "int": "an integer", "str": "a text", "bool": "true or false", "array": "a list",
          "object": "an object", "null": "null"}


def _field_name(path: str) -> str:
    """``$.q0[4]`` -> ``q0[4]``; ``$`` -> ``""``."""
    return path[2:] if path.startswith("$.") else path[1:].lstrip(".")


def _num(value: float) -> str:
    return str(value) if isinstance(value, int) else f"{value:g}"


def _describe(low: tuple[float, bool] | None, high: tuple[float, bool] | None) -> str:
    if low and high:
        left = "more than" if low[1] else "between"
        if low[1] or high[1]:
            return f"in {'(' if low[1] else '['}{_num(low[0])}, {_num(high[0])}{')' if high[1] else ']'}"
        return f"{left} {_num(low[0])} and {_num(high[0])}"
    if low:
        return f"{'more than' if low[1] else 'at least'} {_num(low[0])}"
    if high:
        return f"{'less than' if high[1] else 'at most'} {_num(high[0])}"
    return "in range"


def _value_at(data: bytes, path: str) -> Any:
    try:
        value = msgspec.json.decode(data)
        for key, index in _PATH_PART.findall(path):
            value = value[key] if key else value[int(index)]
        return value
    except Exception:  # the value itself does not decode (an overflowing number)
        return _MISSING


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _range_at(type_: Any, path: str | None) -> tuple[tuple[float, bool] | None, tuple[float, bool] | None]:
    """The bounds of the number at ``path`` in ``type_``: ((low, exclusive), (high, exclusive))."""
    from msgspec import inspect

    node: Any = inspect.type_info(type_)
    for key, index in _PATH_PART.findall(path or ""):
        node = _step(node, key, int(index) if index else None)
        if node is None:
            return None, None
    node = _number(node)
    if node is None:
        return None, None
    low = (node.gt, True) if node.gt is not None else ((node.ge, False) if node.ge is not None else None)
    high = (node.lt, True) if node.lt is not None else ((node.le, False) if node.le is not None else None)
    return low, high


def _unwrap(node: Any) -> Any:
    from msgspec import inspect

    while isinstance(node, inspect.Metadata):
        node = node.type
    return node


def _number(node: Any) -> Any:
    from msgspec import inspect

    node = _unwrap(node)
    if isinstance(node, (inspect.FloatType, inspect.IntType)):
        return node
    if isinstance(node, inspect.UnionType):
        for t in map(_unwrap, node.types):
            if isinstance(t, (inspect.FloatType, inspect.IntType)):
                return t
    return None


def _choices_at(type_: Any, path: str | None) -> list[Any]:
    """The values allowed at ``path``: a literal's, or the tags of a tagged union at its tag field."""
    from msgspec import inspect

    node: Any = inspect.type_info(type_)
    parts = _PATH_PART.findall(path or "")
    for i, (key, index) in enumerate(parts):
        here = _unwrap(node)
        if i == len(parts) - 1 and key and isinstance(here, inspect.UnionType):
            tags = [t.tag for t in map(_unwrap, here.types) if isinstance(t, inspect.StructType) and t.tag_field == key]
            if tags:
                return tags
        node = _step(node, key, int(index) if index else None)
        if node is None:
            return []
    node = _unwrap(node)
    if isinstance(node, inspect.UnionType):
        node = next((t for t in map(_unwrap, node.types) if isinstance(t, inspect.LiteralType)), None)
    return list(node.values) if isinstance(node, inspect.LiteralType) else []


def _step(node: Any, key: str, index: int | None) -> Any:
    from msgspec import inspect

    node = _unwrap(node)
    if isinstance(node, inspect.UnionType):
        for t in node.types:
            found = _step(t, key, index)
            if found is not None:
                return found
        return None
    if key and isinstance(node, inspect.StructType):
        for f in node.fields:
            if f.encode_name == key:
                return f.type
        return None
    if key and isinstance(node, inspect.DictType):
        return node.value_type
    if index is not None and isinstance(node, inspect.TupleType):
        return node.item_types[index] if index < len(node.item_types) else None
    if index is not None and isinstance(node, (inspect.ListType, inspect.VarTupleType)):
        return node.item_type
    return None

