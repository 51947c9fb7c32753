"""The info message: what ``omnitwin/<id>/info`` replies, the robot's full current configuration.

A live server fills every field; a replay of an older recording may lack the later ones,
which are therefore optional here (their defaults say "not known").
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

import msgspec
from msgspec import Meta, Struct

from twin.protocol.keys import STATE_TOPICS
from twin.protocol.state import CLOCKS, MOTIONS
from twin.protocol.wire import SCHEMA_VERSION, ProtocolError, decode

__all__ = ["MAX_INFO", "Info", "ModelInfo", "decode_info"]

MAX_INFO = 1 << 20
"""Largest info reply accepted [bytes]."""

_Text = Annotated[str, Meta(max_length=256)]


class ModelInfo(Struct, frozen=True, forbid_unknown_fields=True):
    """A dynamic model and its parameters (Table 1 names)."""

    model: Annotated[_Text, Meta(description="a name of twin.model.MODELS")]
    params: Annotated[dict[_Text, float], Meta(description="Table 1 field: value")] = {}


class GainsInfo(Struct, frozen=True, forbid_unknown_fields=True):
    kp: Annotated[list[float], Meta(min_length=3, max_length=3, description="Kp per axis x, y, phi [1/s^2]")]
    kv: Annotated[list[float], Meta(min_length=3, max_length=3, description="Kv per axis x, y, phi [1/s]")]


class InitialInfo(Struct, frozen=True, forbid_unknown_fields=True):
    q0: Annotated[list[float], Meta(min_length=5, max_length=5, description="pose reset goes back to")]
    xv0: Annotated[list[float], Meta(min_length=3, max_length=3, description="velocity reset goes back to")]


class Info(Struct, frozen=True, kw_only=True):
    """omnitwin/<id>/info: the robot's full current configuration."""

    schema: Literal[SCHEMA_VERSION]
    robot: Annotated[_Text, Meta(description="the robot's id")]
    fleet: Annotated[list[_Text], Meta(description="every robot id on this server")]
    period: Annotated[float, Meta(gt=0, description="sampling period T [s]")]
    clock: Literal[CLOCKS]
    k: Annotated[int, Meta(ge=0, description="the current sampling instant")]
    t: Annotated[float, Meta(ge=0, description="the current simulated time [s]")]
    rate: Annotated[float, Meta(ge=0, description="real-time factor (0 = as fast as possible)")] = 1.0
    scenario: _Text = ""
    plant: ModelInfo | None = None
    controller: ModelInfo | None = None
    versions: Annotated[dict[_Text, _Text], Meta(description="omnitwin, schema, eclipse-zenoh, numpy, python")] = {}
    substeps: Annotated[int, Meta(ge=1, description="RK4 steps per period")] = 1
    mode: _Text = "ideal"
    lockstep: bool = False
    overruns: Annotated[int, Meta(ge=0)] = 0
    gains: GainsInfo | None = None
    trajectory: Annotated[dict[_Text, Any],
                          Meta(description="{name, its parameters, frame, t0 [s], origin [x, y, phi]}; in velocity "
                                           "mode {name: velocity, vx, vy, wz, deadman, t0, origin}")] | None = None
    motion: Annotated[Literal[MOTIONS], Meta(description="trajectory: the trajectory command's reference; velocity: "
                                                         "velocity commands (trajectory then says which)")
                      ] = "trajectory"
    initial: InitialInfo | None = None
    keys: Annotated[dict[_Text, _Text], Meta(description="this robot's keys (fleet_state among them when published)")
                    ] = {}
    verbs: list[_Text] = []
    server: Annotated[_Text, Meta(description="the server's name, in omnitwin/@fleet/<server>/state")] = ""
    state_topics: Literal[STATE_TOPICS] = "robot"
    fault: Annotated[_Text, Meta(description="why the robot is stopped ('' when it is not)")] = ""
    hardware: Annotated[dict[_Text, Any], Meta(description="hardware mode: the board, the bridge's keys")] | None = None
    replay: Annotated[dict[_Text, Any], Meta(description="a replay: file, speed, loop, played, passes")] | None = None


def decode_info(raw: bytes | str) -> dict[str, Any]:
    """An info reply, checked against :class:`Info`, as a dict (its fields as sent)."""
    value = decode(raw, dict[str, Any], "info", limit=MAX_INFO)
    try:
        msgspec.convert(value, Info)
    except msgspec.ValidationError as exc:
        raise ProtocolError(f"info: {exc}") from None
    return value
