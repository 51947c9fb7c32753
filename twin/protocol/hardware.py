"""Hardware-mode messages: the interface board of the prototype (Section 5.2-5.3), emulated
by ``omnitwin bridge`` (:mod:`twin.hardware.bridge`).

A controller writes D/A voltages and reads encoder pulse counts; the bridge turns voltages
into wheel torques for the server's plant:

- ``omnitwin/<id>/hw/dac``        controller -> bridge: :class:`DacMessage`, four voltages per period
- ``omnitwin/<id>/hw/counts``     bridge -> controller: :class:`CountsMessage`, pulses per period
- ``omnitwin/<id>/plant/torque``  bridge -> server: :class:`TorqueMessage`, the drives' wheel torques
- ``omnitwin/<id>/bridge/alive``  liveliness token held while the bridge runs
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

from twin.protocol.values import (
    _ENCODER,
    SCHEMA_VERSION,
    ProtocolError,
    _array,
    _finite_float,
    _number,
    _object,
    _refuse_constant,
    _vector,
)

__all__ = ["HW_SCHEMAS", "HW_STATUSES", "MAX_HW_PAYLOAD", "CountsMessage", "DacMessage", "TorqueMessage"]


HW_STATUSES = ("ok", "hold", "watchdog")
"""What the drives did in a period: ``ok`` a fresh command, ``hold`` no command this period (the
D/A holds its voltage, no torque), ``watchdog`` the controller silent too long (0 V, braking)."""

MAX_HW_PAYLOAD = 4096
"""Largest hw/dac, hw/counts or plant/torque payload accepted [bytes]."""


def _hw_object(what: str, raw: bytes | bytearray | memoryview | str, fields: Sequence[str],
               optional: Sequence[str] = ()) -> dict[str, Any]:
    """A hw payload as a dict with exactly ``fields`` (plus any of ``optional``)."""
    data = raw.encode() if isinstance(raw, str) else bytes(raw)
    if len(data) > MAX_HW_PAYLOAD:
        raise ProtocolError(f"{what}: payload too large: {len(data)} bytes, the limit is {MAX_HW_PAYLOAD}")
    try:
        d = json.loads(data, parse_constant=_refuse_constant, parse_float=_finite_float)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ProtocolError(f"{what}: not valid JSON: {exc}") from None
    except ProtocolError as exc:
        raise ProtocolError(f"{what}: {exc}") from None
    except RecursionError:
        raise ProtocolError(f"{what}: nested too deeply") from None
    if not isinstance(d, dict):
        raise ProtocolError(f"{what}: must be a JSON object, got {type(d).__name__}")
    missing = [f for f in fields if f not in d]
    if missing:
        raise ProtocolError(f"{what}: missing fields {', '.join(missing)}")
    unknown = [k for k in d if k not in fields and k not in optional]
    if unknown:
        raise ProtocolError(f"{what}: unknown fields {', '.join(map(str, unknown))}")
    if d["schema"] != SCHEMA_VERSION:
        raise ProtocolError(f"{what}: schema version {d['schema']!r}, this side speaks {SCHEMA_VERSION}")
    return d


def _hw_seq(where: str, value: Any) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or value < 0:
        raise ProtocolError(f"{where}: must be a non-negative integer, got {value!r}")
    return value


def _hw_ints(where: str, value: Any, size: int) -> tuple[int, ...]:
    if (not isinstance(value, list) or len(value) != size
            or not all(isinstance(v, int) and not isinstance(v, bool) for v in value)):
        raise ProtocolError(f"{where}: must be a list of {size} integers, got {value!r}")
    return tuple(value)


def _hw_bools(where: str, value: Any, size: int) -> tuple[bool, ...]:
    if not isinstance(value, list) or len(value) != size or not all(isinstance(v, bool) for v in value):
        raise ProtocolError(f"{where}: must be a list of {size} booleans, got {value!r}")
    return tuple(value)


def _hw_text(where: str, value: Any, choices: Sequence[str] | None = None) -> str:
    if not isinstance(value, str) or not 0 < len(value) <= 64:
        raise ProtocolError(f"{where}: must be a string of 1-64 characters, got {value!r}")
    if choices is not None and value not in choices:
        raise ProtocolError(f"{where}: must be one of {', '.join(choices)}, got {value!r}")
    return value


_INT = {"type": "integer"}
_SEQ = {"type": "integer", "minimum": 0, "description": "the sampling instant k of the server's state it answers"}
_SCHEMA_FIELD = {"const": SCHEMA_VERSION}


def _int_array(size: int, description: str) -> dict[str, Any]:
    return {"type": "array", "items": _INT, "minItems": size, "maxItems": size, "description": description}


@dataclass(frozen=True)
class DacMessage:
    """``omnitwin/<id>/hw/dac``: the voltages a controller writes to the D/A for period ``seq``."""

    seq: int
    v: tuple[float, float, float, float]
    source: str = "controller"

    schema: ClassVar[dict[str, Any]] = _object(
        {
            "schema": _SCHEMA_FIELD,
            "seq": _SEQ,
            "v": _array(4, "D/A voltages [V_r1, V_l1, V_r2, V_l2] V; clipped to the board's range"),
            "source": {"type": "string", "maxLength": 64, "description": "who writes (free text, for logs)"},
        },
        required=["schema", "seq", "v"],
        description="omnitwin/<id>/hw/dac: four D/A voltages for the period that starts at instant seq.",
    )

    @classmethod
    def from_json(cls, raw: bytes | bytearray | memoryview | str) -> DacMessage:
        d = _hw_object("hw/dac", raw, ("schema", "seq", "v"), ("source",))
        return cls(_hw_seq("hw/dac: seq", d["seq"]), _vector("hw/dac: v", d["v"], 4),
                   _hw_text("hw/dac: source", d.get("source", "controller")))

    def to_json(self) -> bytes:
        return _ENCODER.encode({"schema": SCHEMA_VERSION, "seq": self.seq, "v": list(self.v), "source": self.source})


@dataclass(frozen=True)
class CountsMessage:
    """``omnitwin/<id>/hw/counts``: what the board's pulse counters read at instant ``seq``.

    ``wheel`` and ``steer`` are the pulses of the last period (P of Eq 42, Ps of Eq 43);
    ``wheel_total`` and ``steer_total`` the free-running counters, functions of the twin's
    wheel angles and relative steering angles, so they stay consistent across a restart of
    the bridge. ``boot`` names this run of the bridge: a new boot means the board powered up
    (D/A at 0 V, drives at rest). ``resets`` is the twin's reset count of the robot: when it
    changes the counters start again from the new pose (the board powers up again too).
    ``voltage`` is the D/A output of the previous period.
    """

    seq: int
    t: float
    boot: str
    resets: int
    wheel: tuple[int, int, int, int]
    steer: tuple[int, int]
    wheel_total: tuple[int, int, int, int]
    steer_total: tuple[int, int]
    status: str
    voltage: tuple[float, float, float, float]
    saturated: tuple[bool, bool, bool, bool]

    schema: ClassVar[dict[str, Any]] = _object(
        {
            "schema": _SCHEMA_FIELD,
            "seq": _SEQ,
            "t": {"type": "number", "description": "simulated time of the instant [s]"},
            "boot": {"type": "string", "description": "this run of the bridge; a new value means a new power-up"},
            "resets": {"type": "integer", "minimum": 0,
                       "description": "the twin's resets of this robot; a change restarts the counters"},
            "wheel": _int_array(4, "pulses during the last period [P_r1, P_l1, P_r2, P_l2] (Eq 42)"),
            "steer": _int_array(2, "steering pulses during the last period [Ps_1, Ps_2] (Eq 43)"),
            "wheel_total": _int_array(4, "free-running wheel counters [pulses]"),
            "steer_total": _int_array(2, "free-running steering counters [pulses]"),
            "status": {"enum": list(HW_STATUSES), "description": "what the drives did in the last period"},
            "voltage": _array(4, "D/A output in the last period [V]"),
            "saturated": {"type": "array", "items": {"type": "boolean"}, "minItems": 4, "maxItems": 4,
                          "description": "which D/A channels were at a rail in the last period"},
        },
        required=["schema", "seq", "t", "boot", "resets", "wheel", "steer", "wheel_total", "steer_total", "status",
                  "voltage", "saturated"],
        description="omnitwin/<id>/hw/counts: the encoder counters at instant seq (published by the bridge).",
    )

    @classmethod
    def from_json(cls, raw: bytes | bytearray | memoryview | str) -> CountsMessage:
        names = ("schema", "seq", "t", "boot", "resets", "wheel", "steer", "wheel_total", "steer_total", "status",
                 "voltage", "saturated")
        d = _hw_object("hw/counts", raw, names)
        return cls(
            _hw_seq("hw/counts: seq", d["seq"]), _number("hw/counts: t", d["t"]),
            _hw_text("hw/counts: boot", d["boot"]), _hw_seq("hw/counts: resets", d["resets"]),
            _hw_ints("hw/counts: wheel", d["wheel"], 4), _hw_ints("hw/counts: steer", d["steer"], 2),
            _hw_ints("hw/counts: wheel_total", d["wheel_total"], 4),
            _hw_ints("hw/counts: steer_total", d["steer_total"], 2),
            _hw_text("hw/counts: status", d["status"], HW_STATUSES),
            _vector("hw/counts: voltage", d["voltage"], 4),
            _hw_bools("hw/counts: saturated", d["saturated"], 4),
        )

    def to_json(self) -> bytes:
        out = {"schema": SCHEMA_VERSION, **dataclasses.asdict(self)}
        return _ENCODER.encode({k: list(v) if isinstance(v, tuple) else v for k, v in out.items()})


@dataclass(frozen=True)
class TorqueMessage:
    """``omnitwin/<id>/plant/torque``: the wheel torques the drives deliver over period ``seq``."""

    seq: int
    boot: str
    u: tuple[float, float, float, float]
    status: str
    voltage: tuple[float, float, float, float]

    schema: ClassVar[dict[str, Any]] = _object(
        {
            "schema": _SCHEMA_FIELD,
            "seq": _SEQ,
            "boot": {"type": "string", "description": "the bridge run that sends it"},
            "u": _array(4, "wheel torques [u_r1, u_l1, u_r2, u_l2] N m, held over the period"),
            "status": {"enum": list(HW_STATUSES), "description": "ok, hold (no command: no torque) or watchdog"},
            "voltage": _array(4, "the D/A output over the period [V]"),
        },
        required=["schema", "seq", "boot", "u", "status", "voltage"],
        description="omnitwin/<id>/plant/torque: the drives' torques for the period that starts at instant seq.",
    )

    @classmethod
    def from_json(cls, raw: bytes | bytearray | memoryview | str) -> TorqueMessage:
        d = _hw_object("plant/torque", raw, ("schema", "seq", "boot", "u", "status", "voltage"))
        return cls(
            _hw_seq("plant/torque: seq", d["seq"]), _hw_text("plant/torque: boot", d["boot"]),
            _vector("plant/torque: u", d["u"], 4),
            _hw_text("plant/torque: status", d["status"], HW_STATUSES),
            _vector("plant/torque: voltage", d["voltage"], 4),
        )

    def to_json(self) -> bytes:
        out = {"schema": SCHEMA_VERSION, **dataclasses.asdict(self)}
        return _ENCODER.encode({k: list(v) if isinstance(v, tuple) else v for k, v in out.items()})


HW_SCHEMAS: dict[str, dict[str, Any]] = {
    "hw/dac": DacMessage.schema,
    "hw/counts": CountsMessage.schema,
    "plant/torque": TorqueMessage.schema,
}
"""The hardware-emulation messages' JSON schemas, by key suffix."""
