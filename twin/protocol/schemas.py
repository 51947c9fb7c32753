"""Every message's JSON schema, generated from its one declaration, and their Markdown for docs/protocol.md.

:data:`SCHEMAS` maps a key suffix to the schema ``msgspec.json.schema`` makes of the message
type: what a client in any language can validate against, and what recordings carry.
``docs/protocol.md`` embeds :func:`schemas_markdown` and :func:`hw_schemas_markdown`; a test
fails when they drift.
"""

from __future__ import annotations

import json
from typing import Any

import msgspec

from twin.protocol.commands import WIRE_TYPES
from twin.protocol.estimate import EstimateMessage
from twin.protocol.hardware import CountsMessage, DacMessage, TorqueMessage
from twin.protocol.info import Info
from twin.protocol.records import CommandRecord
from twin.protocol.replies import Reply
from twin.protocol.state import FleetStateMessage, State

__all__ = [
    "COMMAND_RECORD_SCHEMA",
    "FLEET_STATE_SCHEMA",
    "HW_SCHEMAS",
    "INFO_SCHEMA",
    "REPLY_SCHEMA",
    "SCHEMAS",
    "STATE_SCHEMA",
    "command_record_schema",
    "hw_schemas_markdown",
    "schema_of",
    "schemas_markdown",
]


def schema_of(type_: Any, description: str | None = None) -> dict[str, Any]:
    """The JSON schema (draft 2020-12) of a message type, self-contained (its ``$defs`` inside)."""
    schema = msgspec.json.schema(type_)
    ref = schema.pop("$ref", None)
    defs = schema.pop("$defs", {})
    if ref is not None:  # the message itself at the top, as a reader of the schema expects it
        top = ref.rsplit("/", 1)[1]
        if not any(f'"#/$defs/{top}"' in json.dumps(d) for name, d in defs.items() if name != top):
            schema = {**defs.pop(top), **schema}
        else:
            schema = {"$ref": ref, **schema}
    schema = {"$schema": "https://json-schema.org/draft/2020-12/schema", **schema, **({"$defs": defs} if defs else {})}
    if description:
        schema["description"] = description
    return schema


SCHEMAS: dict[str, dict[str, Any]] = {
    "state": schema_of(State, "omnitwin/<id>/state: one robot at one tick."),
    "fleet/state": schema_of(FleetStateMessage, "omnitwin/@fleet/<server>/state: every robot of one server at one "
                                                "tick; the lists are in the order of robots."),
    "info": schema_of(Info, "omnitwin/<id>/info: the robot's full current configuration."),
    "estimate": schema_of(EstimateMessage, "omnitwin/<id>/estimate: the online estimate of the robot's parameters "
                                           "and the twin-vs-machine residual, once per period (serve --estimate)."),
    "reply": schema_of(Reply, "The reply to every command: ok true with the new values, or ok false with an error."),
    **{f"cmd/{verb}": schema_of(type_, f"omnitwin/<id>/cmd/{verb}: {' '.join((type_.__doc__ or '').split())}")
       for verb, type_ in WIRE_TYPES.items()},
}
"""Every JSON schema by key suffix: state, fleet/state, info, estimate, reply and cmd/<verb>."""

HW_SCHEMAS: dict[str, dict[str, Any]] = {
    "hw/dac": schema_of(DacMessage),
    "hw/counts": schema_of(CountsMessage),
    "plant/torque": schema_of(TorqueMessage),
}
"""The hardware-emulation messages' JSON schemas, by key suffix."""

COMMAND_RECORD_SCHEMA: dict[str, Any] = schema_of(CommandRecord)
"""A recorded command with its reply (a recording's ``omnitwin/<id>/cmd/<verb>`` channels)."""

def command_record_schema(verb: str) -> dict[str, Any]:
    """The schema of a recording's ``omnitwin/<id>/cmd/<verb>`` channel: a :class:`CommandRecord`.
    Its request is the payload as it came: any JSON, or ``{"unparsed": text}`` for what was
    not JSON; when the reply says ``ok``, it is that verb's payload (or nothing, ``null``)."""
    record = json.loads(json.dumps(COMMAND_RECORD_SCHEMA))
    defs = record.pop("$defs", {})
    request = SCHEMAS.get(f"cmd/{verb}", {"description": "a verb the twin does not know"})
    request = {k: v for k, v in json.loads(json.dumps(request)).items() if k != "$schema"}
    defs.update(request.pop("$defs", {}))
    record["title"] = f"omnitwin command {verb}"
    record["if"] = {"properties": {"reply": {"properties": {"ok": {"const": True}}}}}
    record["then"] = {"properties": {"request": {"anyOf": [request, {"type": "null"}]}}}
    return {**record, **({"$defs": defs} if defs else {})}


STATE_SCHEMA = SCHEMAS["state"]
FLEET_STATE_SCHEMA = SCHEMAS["fleet/state"]
INFO_SCHEMA = SCHEMAS["info"]
REPLY_SCHEMA = SCHEMAS["reply"]


def _markdown(schemas: dict[str, dict[str, Any]]) -> str:
    return "\n".join(f"### `{name}`\n\n```json\n{json.dumps(schema, indent=2)}\n```\n"
                     for name, schema in schemas.items())


def schemas_markdown() -> str:
    """Every schema as a Markdown section with a JSON block (what docs/protocol.md holds)."""
    return _markdown(SCHEMAS)


def hw_schemas_markdown() -> str:
    """The hardware-emulation schemas as Markdown sections (docs/protocol.md, hardware mode)."""
    return _markdown(HW_SCHEMAS)
