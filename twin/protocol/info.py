"""The info message: what ``omnitwin/<id>/info`` replies, the robot's full current configuration."""

from __future__ import annotations

from typing import Any

from twin.protocol.keys import STATE_TOPICS
from twin.protocol.values import SCHEMA_VERSION, ProtocolError, parse_payload

__all__ = ["INFO_SCHEMA", "decode_info"]


INFO_SCHEMA: dict[str, Any] = {
    "type": "object",
    "description": "omnitwin/<id>/info: the robot's full current configuration.",
    "required": ["schema", "robot", "fleet", "versions", "period", "substeps", "rate", "clock", "mode", "k", "t",
                 "overruns", "scenario", "plant", "controller", "gains", "trajectory", "initial", "keys", "verbs"],
    "properties": {
        "schema": {"const": SCHEMA_VERSION},
        "robot": {"type": "string"},
        "fleet": {"type": "array", "items": {"type": "string"}, "description": "every robot id on this server"},
        "versions": {"type": "object", "description": "omnitwin, eclipse-zenoh, numpy, python"},
        "period": {"type": "number", "description": "sampling period T [s]"},
        "substeps": {"type": "integer", "description": "RK4 steps per period"},
        "rate": {"type": "number"},
        "clock": {"enum": ["running", "paused", "stepping"]},
        "mode": {"type": "string"},
        "k": {"type": "integer"},
        "t": {"type": "number"},
        "overruns": {"type": "integer"},
        "scenario": {"type": "string"},
        "plant": {"type": "object", "description": "{model: name, params: {Table 1 field: value}}"},
        "controller": {"type": "object", "description": "{model: name, params: {Table 1 field: value}}"},
        "gains": {"type": "object", "description": "{kp: [3], kv: [3]}"},
        "trajectory": {"type": "object", "description": "{name, its parameters, frame, t0 [s], origin [x, y, phi]}"},
        "initial": {"type": "object", "description": "{q0: [5], xv0: [3]}: what reset goes back to"},
        "keys": {"type": "object", "description": "this robot's keys (fleet_state among them when published)"},
        "verbs": {"type": "array", "items": {"type": "string"}},
        "server": {"type": "string", "description": "the server's name, in omnitwin/@fleet/<server>/state"},
        "state_topics": {"enum": list(STATE_TOPICS), "description": "what state the server publishes"},
    },
}


def decode_info(raw: bytes | str) -> dict[str, Any]:
    """An info reply as a dict; it must be a JSON object naming its robot."""
    value = parse_payload(raw)
    if not isinstance(value.get("robot"), str):
        raise ProtocolError(f"info: robot: must be a robot id, got {value.get('robot')!r}")
    return value
