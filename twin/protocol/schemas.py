"""Every message's JSON schema, by key suffix, and their Markdown for docs/protocol.md."""

from __future__ import annotations

import json
from typing import Any

from twin.protocol.commands import VERBS
from twin.protocol.hardware import HW_SCHEMAS
from twin.protocol.info import INFO_SCHEMA
from twin.protocol.replies import REPLY_SCHEMA
from twin.protocol.state import FLEET_STATE_SCHEMA, STATE_SCHEMA

__all__ = ["SCHEMAS", "hw_schemas_markdown", "schemas_markdown"]


SCHEMAS: dict[str, dict[str, Any]] = {
    "state": STATE_SCHEMA,
    "fleet/state": FLEET_STATE_SCHEMA,
    "info": INFO_SCHEMA,
    "reply": REPLY_SCHEMA,
    **{f"cmd/{verb}": cls.schema for verb, cls in VERBS.items()},
}
"""Every JSON schema by key suffix: state, fleet/state, info, reply and cmd/<verb>."""


def schemas_markdown() -> str:
    """Every schema as a Markdown section with a JSON block (what docs/protocol.md holds)."""
    parts = []
    for name, schema in SCHEMAS.items():
        parts.append(f"### `{name}`\n\n```json\n{json.dumps(schema, indent=2)}\n```\n")
    return "\n".join(parts)


def hw_schemas_markdown() -> str:
    """The hardware-emulation schemas as Markdown sections (docs/protocol.md, hardware mode)."""
    return "\n".join(f"### `{name}`\n\n```json\n{json.dumps(schema, indent=2)}\n```\n"
                     for name, schema in HW_SCHEMAS.items())
