"""The twin's wire protocol: key space, JSON schemas, validated messages. Pure: no I/O.

Everything a Zenoh message carries is parsed and checked here, in one place, so the server,
the client library, the viewer, the recorder and the bridge agree on it.

Key space (``<id>`` is a robot id such as ``robot0``; see :func:`check_robot_id`):

- ``omnitwin/<id>/state``: one :class:`State` per robot per tick of the server's clock,
  JSON (``application/json``), published by the server;
- ``omnitwin/<id>/cmd/<verb>``: a queryable per robot; the query's payload is a JSON object
  (or nothing), decoded into one of the command dataclasses of :data:`VERBS`; the reply is
  ``{"ok": true, ...}`` or ``{"ok": false, "error": "..."}``;
- ``omnitwin/<id>/info``: a queryable replying the robot's full current configuration;
- ``omnitwin/<id>/alive``: a liveliness token held while the robot is served;
- ``omnitwin/@fleet/<server>/state``: every robot of one server in one :class:`FleetState`
  per tick, for large fleets (``--state fleet`` or ``both``); the ``@fleet`` chunk is verbatim
  in Zenoh, so ``omnitwin/**/state`` never receives it;
- hardware mode (the interface board emulated by ``omnitwin bridge``, :mod:`twin.bridge`):
  ``omnitwin/<id>/hw/dac`` (:class:`DacMessage`, controller to bridge),
  ``omnitwin/<id>/hw/counts`` (:class:`CountsMessage`, bridge to controller),
  ``omnitwin/<id>/plant/torque`` (:class:`TorqueMessage`, bridge to server) and the liveliness
  token ``omnitwin/<id>/bridge/alive``; their schemas are :data:`HW_SCHEMAS`.

Limits on a command payload: at most :data:`MAX_PAYLOAD` bytes of UTF-8 JSON, an object at
the top level, finite numbers only (``NaN``, ``Infinity`` and overflowing literals are
refused), no unknown fields, the right types and shapes. A payload that breaks a rule raises
:class:`ProtocolError` with a message naming the verb and the field.

The JSON schemas (:data:`SCHEMAS`) are plain Python dicts; :func:`schemas_markdown` renders
them for ``docs/protocol.md``. Values are SI: m, rad, s, N m; frames as in
:mod:`twin.kinematics` (world Xw-Yw).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import msgspec
import numpy as np

from twin import trajectory as trajectories
from twin.control import GainError, Gains
from twin.dynamics import MODELS
from twin.params import ParameterError, RobotParams

__all__ = [
    "ALIVE_ALL",
    "ENCODING",
    "FLEET_STATE_ALL",
    "FLEET_STATE_SCHEMA",
    "FRAMES",
    "HW_SCHEMAS",
    "HW_STATUSES",
    "INFO_ALL",
    "MAX_PAYLOAD",
    "MAX_RATE",
    "MAX_STEPS",
    "PREFIX",
    "REPLY_SCHEMA",
    "SCHEMAS",
    "SCHEMA_VERSION",
    "STATE_ALL",
    "STATE_ARRAYS",
    "STATE_SCHEMA",
    "STATE_TOPICS",
    "VERBS",
    "Command",
    "CountsMessage",
    "DacMessage",
    "FleetState",
    "Pause",
    "ProtocolError",
    "Reset",
    "Resume",
    "SetGains",
    "SetModel",
    "SetParams",
    "SetRate",
    "SetTrajectory",
    "State",
    "Step",
    "TorqueMessage",
    "alive_key",
    "bridge_alive_key",
    "check_robot_id",
    "cmd_key",
    "counts_key",
    "dac_key",
    "decode_command",
    "decode_reply",
    "encode_fleet_state",
    "encode_reply",
    "encode_states",
    "error_reply",
    "fleet_state_key",
    "hw_schemas_markdown",
    "info_key",
    "ok_reply",
    "parse_key",
    "parse_payload",
    "schemas_markdown",
    "state_key",
    "torque_key",
]

SCHEMA_VERSION = 1
"""Version of every message layout here; bumped on any incompatible change."""

PREFIX = "omnitwin"
ENCODING = "application/json"
MAX_PAYLOAD = 64 * 1024
"""Largest command payload accepted [bytes]."""
MAX_STEPS = 1_000_000
"""Largest ``n`` of one ``step`` command [periods]."""
MAX_RATE = 1000.0
"""Largest real-time factor of a ``rate`` command."""
FRAMES = ("robot", "world")
"""Where a new trajectory starts: from the robot's current pose, or as defined in the world frame."""


class ProtocolError(ValueError):
    """A message that breaks the protocol: the text says which verb, which field and why."""


# -- key space ---------------------------------------------------------------------------

_ROBOT_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")

STATE_ALL = f"{PREFIX}/*/state"
"""Every robot's state (a subscriber's key expression)."""
ALIVE_ALL = f"{PREFIX}/*/alive"
"""Every served robot's liveliness token."""
INFO_ALL = f"{PREFIX}/*/info"
"""Every robot's info queryable."""
FLEET = "@fleet"
"""The key chunk of fleet-level messages; verbatim in Zenoh (wildcards do not match it)."""
FLEET_STATE_ALL = f"{PREFIX}/{FLEET}/*/state"
"""Every server's fleet state."""
STATE_TOPICS = ("robot", "fleet", "both")
"""What a server publishes every tick: one message per robot, one per fleet, or both."""


def check_robot_id(robot_id: str) -> str:
    """``robot_id`` if it is a valid id (letters, digits, ``_ . -``; 1-64 characters, no ``/``)."""
    if not isinstance(robot_id, str) or not _ROBOT_ID.fullmatch(robot_id):
        raise ProtocolError(
            f"invalid robot id {robot_id!r}: use 1-64 letters, digits, '_', '.' or '-', starting with a letter or digit"
        )
    return robot_id


def state_key(robot_id: str) -> str:
    """``omnitwin/<id>/state``."""
    return f"{PREFIX}/{check_robot_id(robot_id)}/state"


def cmd_key(robot_id: str, verb: str) -> str:
    """``omnitwin/<id>/cmd/<verb>``; ``verb`` may be ``**`` for a queryable serving every verb."""
    return f"{PREFIX}/{check_robot_id(robot_id)}/cmd/{verb}"


def info_key(robot_id: str) -> str:
    """``omnitwin/<id>/info``."""
    return f"{PREFIX}/{check_robot_id(robot_id)}/info"


def alive_key(robot_id: str) -> str:
    """``omnitwin/<id>/alive``."""
    return f"{PREFIX}/{check_robot_id(robot_id)}/alive"


def fleet_state_key(server: str) -> str:
    """``omnitwin/@fleet/<server>/state``; a server name follows the rules of a robot id."""
    try:
        check_robot_id(server)
    except ProtocolError:
        raise ProtocolError(f"invalid server name {server!r}: use 1-64 letters, digits, '_', '.' or '-', "
                            "starting with a letter or digit") from None
    return f"{PREFIX}/{FLEET}/{server}/state"


def parse_key(key: str) -> tuple[str, str, str | None]:
    """Split a concrete key into (robot id, kind, verb): kind is state, cmd, info or alive;
    verb is the rest of a ``cmd`` key (possibly several chunks), else None."""
    parts = str(key).split("/")
    if len(parts) < 3 or parts[0] != PREFIX:
        raise ProtocolError(f"not an {PREFIX} key: {key!r}")
    robot, kind = check_robot_id(parts[1]), parts[2]
    if kind == "cmd" and len(parts) >= 4:
        return robot, kind, "/".join(parts[3:])
    if kind in ("state", "info", "alive") and len(parts) == 3:
        return robot, kind, None
    raise ProtocolError(f"unknown key {key!r}: expected {PREFIX}/<id>/state, /cmd/<verb>, /info or /alive")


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


@dataclass(frozen=True)
class Command:
    """A validated command. Subclasses set ``verb`` and ``schema`` and parse a payload."""

    verb: ClassVar[str] = ""
    schema: ClassVar[dict[str, Any]] = {}
    fields_allowed: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def from_payload(cls, payload: Mapping[str, Any]) -> Command:
        _fields(cls.verb, payload, cls.fields_allowed)
        return cls()

    def to_payload(self) -> dict[str, Any]:
        """The JSON object that decodes back to this command."""
        return {}


@dataclass(frozen=True)
class Pause(Command):
    """Stop the server's clock (the whole fleet): ``t`` holds, the state keeps being published."""

    verb: ClassVar[str] = "pause"
    schema: ClassVar[dict[str, Any]] = _object({}, description="Pause the shared clock (every robot).")


@dataclass(frozen=True)
class Resume(Command):
    """Run the server's clock again (the whole fleet)."""

    verb: ClassVar[str] = "resume"
    schema: ClassVar[dict[str, Any]] = _object({}, description="Resume the shared clock (every robot).")


@dataclass(frozen=True)
class Step(Command):
    """Advance the clock by exactly ``n`` periods, then pause (the whole fleet)."""

    verb: ClassVar[str] = "step"
    fields_allowed: ClassVar[tuple[str, ...]] = ("n",)
    schema: ClassVar[dict[str, Any]] = _object(
        {"n": {"type": "integer", "minimum": 1, "maximum": MAX_STEPS, "default": 1, "description": "periods"}},
        description="Advance the shared clock by n periods at the current rate, then pause; replies when done.",
    )
    n: int = 1

    @classmethod
    def from_payload(cls, payload: Mapping[str, Any]) -> Step:
        _fields(cls.verb, payload, cls.fields_allowed)
        n = payload.get("n", 1)
        if not isinstance(n, int) or isinstance(n, bool):
            raise ProtocolError(f"step: n: must be an integer number of periods, got {n!r}")
        if not 1 <= n <= MAX_STEPS:
            raise ProtocolError(f"step: n: must be between 1 and {MAX_STEPS}, got {n}")
        return cls(n)

    def to_payload(self) -> dict[str, Any]:
        return {"n": self.n}


@dataclass(frozen=True)
class Reset(Command):
    """Put one robot at pose ``q0`` [x, y, phi, phi1, phi2] and velocity ``xv0`` [x', y', phi'],
    wheels at zero; ``None`` means the robot's initial value. Time does not change."""

    verb: ClassVar[str] = "reset"
    fields_allowed: ClassVar[tuple[str, ...]] = ("q0", "xv0")
    schema: ClassVar[dict[str, Any]] = _object(
        {
            "q0": _array(5, "pose [x m, y m, phi rad, phi1 rad, phi2 rad]; default: the robot's initial pose"),
            "xv0": _array(3, "velocity [x' m/s, y' m/s, phi' rad/s]; default: the robot's initial velocity"),
        },
        description="Move one robot; the clock and its trajectory are unchanged.",
    )
    q0: tuple[float, ...] | None = None
    xv0: tuple[float, ...] | None = None

    @classmethod
    def from_payload(cls, payload: Mapping[str, Any]) -> Reset:
        _fields(cls.verb, payload, cls.fields_allowed)
        q0 = payload.get("q0")
        xv0 = payload.get("xv0")
        return cls(
            None if q0 is None else _vector("reset: q0", q0, 5),
            None if xv0 is None else _vector("reset: xv0", xv0, 3),
        )

    def to_payload(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        if self.q0 is not None:
            out["q0"] = list(self.q0)
        if self.xv0 is not None:
            out["xv0"] = list(self.xv0)
        return out


def _trajectory_schema() -> dict[str, Any]:
    variants = []
    for name in trajectories.TRAJECTORIES:
        props: dict[str, Any] = {"name": {"const": name}}
        for pname, meta in trajectories.parameters(name).items():
            default = meta["default"]
            help_text = meta.get("help", "")
            if meta.get("unit"):
                help_text += f" [{meta['unit']}]"
            if "choices" in meta:
                prop: dict[str, Any] = {"type": "string", "enum": list(meta["choices"])}
            elif isinstance(default, tuple):
                prop = {"type": "array", "items": _array(3, "[x m, y m, phi rad]"), "minItems": 2}
                default = [list(p) for p in default]
            else:
                prop = dict(_NUMBER)
                for bound in ("minimum", "exclusiveMinimum"):
                    if bound in meta:
                        prop[bound] = meta[bound]
            prop["default"] = default
            prop["description"] = help_text
            props[pname] = prop
        props["frame"] = {"enum": list(FRAMES), "default": "robot"}
        variants.append(_object(props, required=["name"]))
    return {
        "type": "object",
        "description": (
            "Track a new trajectory from now on. frame 'robot' (default): its start pose is moved to the robot's "
            "current pose; 'world': as defined in the world frame. Either way its time starts now."
        ),
        "oneOf": variants,
    }


@dataclass(frozen=True)
class SetTrajectory(Command):
    """Track ``trajectory`` from now on; ``frame`` ``robot`` starts it from the robot's current
    pose (:class:`twin.trajectory.Anchored`), ``world`` as defined in the world frame."""

    verb: ClassVar[str] = "trajectory"
    schema: ClassVar[dict[str, Any]] = _trajectory_schema()
    trajectory: trajectories.Trajectory = dataclasses.field(default_factory=trajectories.Table3)
    frame: str = "robot"

    @classmethod
    def from_payload(cls, payload: Mapping[str, Any]) -> SetTrajectory:
        _require_object(cls.verb, payload)  # the fields are the trajectory's: make() checks them
        params = dict(payload)
        name = params.pop("name", None)
        frame = params.pop("frame", "robot")
        if name is None:
            raise ProtocolError(f"trajectory: name: required; one of {', '.join(trajectories.TRAJECTORIES)}")
        if frame not in FRAMES:
            raise ProtocolError(f"trajectory: frame: must be one of {', '.join(FRAMES)}, got {frame!r}")
        try:
            traj = trajectories.make(name, **params)
        except trajectories.TrajectoryError as exc:
            raise ProtocolError(f"trajectory: {exc}") from None
        return cls(traj, frame)

    def to_payload(self) -> dict[str, Any]:
        d = self.trajectory.to_dict()
        if "points" in d:
            d["points"] = [list(p) for p in d["points"]]
        return {**d, "frame": self.frame}


def _gain_schema(description: str) -> dict[str, Any]:
    return {"oneOf": [{"type": "number", "exclusiveMinimum": 0}, {**_array(3, "x, y, phi"), "items":
            {"type": "number", "exclusiveMinimum": 0}}], "description": description}


@dataclass(frozen=True)
class SetGains(Command):
    """New controller gains for one robot: Kp [1/s^2] and Kv [1/s] per axis (x, y, phi);
    a gain left out keeps its value. In effect from the next step."""

    verb: ClassVar[str] = "gains"
    fields_allowed: ClassVar[tuple[str, ...]] = ("kp", "kv")
    schema: ClassVar[dict[str, Any]] = _object(
        {"kp": _gain_schema("Kp [1/s^2]: one value for every axis or three"),
         "kv": _gain_schema("Kv [1/s]: one value for every axis or three")},
        description="Set one robot's gains (Eq 34); at least one of kp, kv.",
        minProperties=1,
    )
    kp: tuple[float, float, float] | None = None
    kv: tuple[float, float, float] | None = None

    @classmethod
    def from_payload(cls, payload: Mapping[str, Any]) -> SetGains:
        _fields(cls.verb, payload, cls.fields_allowed)
        if not payload:
            raise ProtocolError("gains: give kp, kv or both")
        out: dict[str, tuple[float, float, float]] = {}
        for name in cls.fields_allowed:
            if name not in payload:
                continue
            value = payload[name]
            vec = (_number(f"gains: {name}", value),) * 3 if _is_number(value) else _vector(f"gains: {name}", value, 3)
            try:
                Gains(**{name: vec})  # the controller's own checks: finite and positive
            except GainError as exc:
                raise ProtocolError(f"gains: {exc}") from None
            out[name] = vec  # type: ignore[assignment]
        return cls(**out)

    def to_payload(self) -> dict[str, Any]:
        return {k: list(v) for k, v in (("kp", self.kp), ("kv", self.kv)) if v is not None}


def _params_schema(description: str) -> dict[str, Any]:
    props = {n: {"type": "number", "exclusiveMinimum": 0, "description": RobotParams.describe(n)}
             for n in RobotParams.names()}
    return _object(props, description=description, minProperties=1)


@dataclass(frozen=True)
class SetParams(Command):
    """New model parameters (Table 1 names) for one robot's plant and/or controller model;
    fields left out keep their values."""

    verb: ClassVar[str] = "params"
    fields_allowed: ClassVar[tuple[str, ...]] = ("plant", "controller")
    schema: ClassVar[dict[str, Any]] = _object(
        {"plant": _params_schema("the plant's parameters that change"),
         "controller": _params_schema("the controller model's parameters that change")},
        description="Rebuild one robot's plant and/or controller model with some parameters changed.",
        minProperties=1,
    )
    plant: Mapping[str, float] | None = None
    controller: Mapping[str, float] | None = None

    @classmethod
    def from_payload(cls, payload: Mapping[str, Any]) -> SetParams:
        _fields(cls.verb, payload, cls.fields_allowed)
        if not payload:
            raise ProtocolError("params: give plant, controller or both")
        out: dict[str, dict[str, float]] = {}
        for side in cls.fields_allowed:
            if side not in payload:
                continue
            values = payload[side]
            if not isinstance(values, Mapping) or not values:
                raise ProtocolError(f"params: {side}: must be an object of parameter values, got {values!r}")
            try:
                RobotParams.from_dict(values)  # the model's own checks: known names, finite, positive
            except ParameterError as exc:
                raise ProtocolError(f"params: {side}.{exc}") from None
            out[side] = {k: float(v) for k, v in values.items()}
        return cls(**out)

    def to_payload(self) -> dict[str, Any]:
        return {k: dict(v) for k, v in (("plant", self.plant), ("controller", self.controller)) if v is not None}


@dataclass(frozen=True)
class SetRate(Command):
    """The real-time factor of the server's clock (the whole fleet): simulated seconds per wall
    second; 0 runs as fast as possible."""

    verb: ClassVar[str] = "rate"
    fields_allowed: ClassVar[tuple[str, ...]] = ("factor",)
    schema: ClassVar[dict[str, Any]] = _object(
        {"factor": {"type": "number", "minimum": 0, "maximum": MAX_RATE,
                    "description": "simulated s per wall s; 0 = as fast as possible"}},
        required=["factor"], description="Set the shared clock's real-time factor (every robot).",
    )
    factor: float = 1.0

    @classmethod
    def from_payload(cls, payload: Mapping[str, Any]) -> SetRate:
        _fields(cls.verb, payload, cls.fields_allowed)
        if "factor" not in payload:
            raise ProtocolError("rate: factor: required (simulated seconds per wall second; 0 = as fast as possible)")
        factor = _number("rate: factor", payload["factor"])
        if not 0.0 <= factor <= MAX_RATE:
            raise ProtocolError(f"rate: factor: must be between 0 and {MAX_RATE:g}, got {factor:g}")
        return cls(factor)

    def to_payload(self) -> dict[str, Any]:
        return {"factor": self.factor}


@dataclass(frozen=True)
class SetModel(Command):
    """Another dynamic model (a name of :data:`twin.dynamics.MODELS`) for the plant and/or the
    controller, parameters kept. The fleet is stepped as one batch, so it acts on every robot."""

    verb: ClassVar[str] = "model"
    fields_allowed: ClassVar[tuple[str, ...]] = ("plant", "controller")
    schema: ClassVar[dict[str, Any]] = _object(
        {side: {"enum": sorted(MODELS), "description": f"the {side}'s dynamic model"} for side in fields_allowed},
        description="Rebuild the plant and/or controller of every robot with another dynamic model.",
        minProperties=1,
    )
    plant: str | None = None
    controller: str | None = None

    @classmethod
    def from_payload(cls, payload: Mapping[str, Any]) -> SetModel:
        _fields(cls.verb, payload, cls.fields_allowed)
        if not payload:
            raise ProtocolError("model: give plant, controller or both")
        for side, name in payload.items():
            if not isinstance(name, str) or name not in MODELS:
                raise ProtocolError(f"model: {side}: unknown model {name!r}; known: {', '.join(sorted(MODELS))}")
        return cls(**payload)

    def to_payload(self) -> dict[str, Any]:
        return {k: v for k, v in (("plant", self.plant), ("controller", self.controller)) if v is not None}


VERBS: dict[str, type[Command]] = {
    cls.verb: cls for cls in (Pause, Resume, Step, Reset, SetTrajectory, SetGains, SetParams, SetRate, SetModel)
}
"""Every command verb and its dataclass."""

CLOCK_VERBS = frozenset({"pause", "resume", "step", "rate"})
"""Verbs acting on the server's single clock, hence on every robot it serves."""


def decode_command(verb: str, payload: Mapping[str, Any] | bytes | str | None) -> Command:
    """Validate a command: ``payload`` is a dict (from a GUI) or raw bytes (from Zenoh)."""
    if verb not in VERBS:
        raise ProtocolError(f"unknown verb {verb!r}; known: {', '.join(VERBS)}")
    if payload is None or isinstance(payload, (bytes, bytearray, memoryview, str)):
        try:
            payload = parse_payload(payload)
        except ProtocolError as exc:
            raise ProtocolError(f"{verb}: {exc}") from None
    return VERBS[verb].from_payload(payload)


# -- replies -----------------------------------------------------------------------------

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


# -- state -------------------------------------------------------------------------------

STATE_ARRAYS: dict[str, tuple[int, str]] = {
    "q": (5, "pose [x m, y m, phi rad, phi1 rad, phi2 rad] (world frame; phi_i absolute caster postures)"),
    "xv": (3, "platform velocity [x' m/s, y' m/s, phi' rad/s] (world frame)"),
    "theta": (4, "wheel angles [r1, l1, r2, l2] rad, integrated from t = 0 or the last reset"),
    "w": (4, "wheel rates [r1, l1, r2, l2] rad/s"),
    "u": (4, "wheel torques [u_r1, u_l1, u_r2, u_l2] N m held from this instant (zero-order hold); in hardware "
             "mode the torques the bridge's drives held over the period that ended at this instant"),
    "xd": (3, "desired pose [x m, y m, phi rad]"),
    "xvd": (3, "desired velocity [m/s, m/s, rad/s]"),
    "xad": (3, "desired acceleration [m/s^2, m/s^2, rad/s^2]"),
    "e": (3, "tracking error xd - (x, y, phi) [m, m, rad] (Eq 33)"),
}
"""Per-robot arrays of a state message: name -> (length, description)."""

_STATE_SCALARS: dict[str, tuple[dict[str, Any], str]] = {
    "schema": ({"const": SCHEMA_VERSION}, "schema version"),
    "robot": ({"type": "string"}, "robot id"),
    "seq": ({"type": "integer", "minimum": 0}, "tick number of the server's clock, +1 per message"),
    "k": ({"type": "integer", "minimum": 0}, "sampling instant: t = k T"),
    "t": ({"type": "number"}, "simulated time [s]"),
    "wall": ({"type": "number"}, "wall-clock time of the tick [s since the Unix epoch]"),
    "period": ({"type": "number", "exclusiveMinimum": 0}, "sampling period T [s]"),
    "running": ({"type": "boolean"}, "true while the clock advances"),
    "clock": ({"enum": ["running", "paused", "stepping"]}, "the clock's state"),
    "mode": ({"type": "string"}, "feedback mode: 'ideal' (full state feedback) or 'hardware' (through the bridge)"),
    "rate": ({"type": "number", "minimum": 0}, "real-time factor (0 = as fast as possible)"),
    "overruns": ({"type": "integer", "minimum": 0}, "ticks that ended after the next deadline, since start"),
    "late": ({"type": "number"}, "how late this tick started after its deadline [s]"),
    "dropped": ({"type": "integer", "minimum": 0}, "ticks the publisher dropped because it fell behind, since start"),
    "lockstep": ({"type": "boolean"}, "hardware mode: each period waits for the bridge instead of the wall clock"),
    "resets": ({"type": "integer", "minimum": 0}, "resets of this robot since start (its wheel angles restart at 0)"),
    "bridge": ({"enum": ["none", "ok", "hold", "watchdog", "late", "lost"]},
               "hardware mode: what the bridge did for the period that ended here ('none' in ideal mode and before "
               "the first period): ok, hold "
               "(no voltages: no torque), watchdog (controller silent: braking), late (missed the deadline: no "
               "torque), lost (bridge gone: the server brakes the wheels)"),
    "fault": ({"type": "boolean"}, "hardware mode: the bridge is lost and the wheels are being braked to rest"),
    "missed": ({"type": "integer", "minimum": 0}, "hardware mode: periods the bridge missed its deadline, since start"),
}

_STATE_DEFAULTS: dict[str, Any] = {"lockstep": False, "resets": 0, "bridge": "none", "fault": False, "missed": 0}
"""Values of the hardware-mode fields in ideal mode (and in recordings made before they existed)."""
_FLEET_PER_ROBOT = ("resets", "bridge", "fault", "missed")
"""State fields that differ between robots; a fleet message holds one list of them per field."""

STATE_SCHEMA: dict[str, Any] = _object(
    {
        **{name: {**spec, "description": text} for name, (spec, text) in _STATE_SCALARS.items()},
        **{name: {"type": "array", "items": {"type": ["number", "null"]}, "minItems": n, "maxItems": n,
                  "description": text} for name, (n, text) in STATE_ARRAYS.items()},
        "replay": {"type": "boolean", "description": "true when omnitwin replay publishes a recorded state "
                                                     "(a live server leaves it out)"},
    },
    required=[*_STATE_SCALARS, *STATE_ARRAYS],
    description="omnitwin/<id>/state: one robot at one tick. A non-finite number (a diverged run) is sent as null.",
)

FLEET_STATE_SCHEMA: dict[str, Any] = _object(
    {
        **{name: {**spec, "description": text} for name, (spec, text) in _STATE_SCALARS.items()
           if name not in ("robot", *_FLEET_PER_ROBOT)},
        "server": {"type": "string", "description": "the server's name (--name)"},
        "robots": {"type": "array", "items": {"type": "string"}, "description": "robot ids, in the order of the lists"},
        **{name: {"type": "array", "items": spec, "description": f"per robot: {text}"}
           for name, (spec, text) in _STATE_SCALARS.items() if name in _FLEET_PER_ROBOT},
        **{name: {"type": "array", "items": {"type": "array", "items": {"type": ["number", "null"]}, "minItems": n,
                                             "maxItems": n},
                  "description": f"per robot: {text}"} for name, (n, text) in STATE_ARRAYS.items()},
    },
    required=[*(name for name in _STATE_SCALARS if name != "robot"), "server", "robots", *STATE_ARRAYS],
    description="omnitwin/@fleet/<server>/state: every robot of one server at one tick; the lists are in the order "
                "of robots. A non-finite number is sent as null.",
)

_ENCODER = msgspec.json.Encoder()


@dataclass(frozen=True)
class State:
    """One robot's state message (``omnitwin/<id>/state``); fields as in :data:`STATE_SCHEMA`."""

    schema: int
    robot: str
    seq: int
    k: int
    t: float
    wall: float
    period: float
    running: bool
    clock: str
    mode: str
    rate: float
    overruns: int
    late: float
    dropped: int
    q: tuple[float, ...]
    xv: tuple[float, ...]
    theta: tuple[float, ...]
    w: tuple[float, ...]
    u: tuple[float, ...]
    xd: tuple[float, ...]
    xvd: tuple[float, ...]
    xad: tuple[float, ...]
    e: tuple[float, ...]
    lockstep: bool = False
    resets: int = 0
    bridge: str = "none"
    fault: bool = False
    missed: int = 0

    @classmethod
    def from_json(cls, raw: bytes | str) -> State:
        """Decode and check a state message (``null`` numbers become NaN)."""
        try:
            d = json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ProtocolError(f"state is not valid JSON: {exc}") from None
        if not isinstance(d, dict):
            raise ProtocolError("state must be a JSON object")
        missing = [f.name for f in dataclasses.fields(cls) if f.name not in d and f.name not in _STATE_DEFAULTS]
        if missing:
            raise ProtocolError(f"state: missing fields {', '.join(missing)}")
        if d["schema"] != SCHEMA_VERSION:
            raise ProtocolError(f"state: schema version {d['schema']!r}, this client speaks {SCHEMA_VERSION}")
        values: dict[str, Any] = {}
        for name, (n, _) in STATE_ARRAYS.items():
            arr = d[name]
            if not isinstance(arr, list) or len(arr) != n or not all(v is None or _is_number(v) for v in arr):
                raise ProtocolError(f"state: {name}: must be a list of {n} numbers, got {arr!r}")
            values[name] = tuple(math.nan if v is None else float(v) for v in arr)
        for name in _STATE_SCALARS:
            values[name] = d.get(name, _STATE_DEFAULTS.get(name))
        return cls(**values)

    def to_json(self) -> bytes:
        """The message as JSON bytes."""
        return _ENCODER.encode(dataclasses.asdict(self))


def encode_states(robot_ids: Sequence[str], arrays: Mapping[str, np.ndarray],
                  per_robot: Mapping[str, Sequence[Any]] | None = None, **scalars: Any) -> list[bytes]:
    """The state messages of a fleet at one tick, one JSON document per robot.

    ``arrays`` maps every name of :data:`STATE_ARRAYS` to an array of shape (N, length) (or
    (length,), shared by every robot); ``scalars`` gives every other field of
    :data:`STATE_SCHEMA` except ``schema`` and ``robot``, one value for every robot, and
    ``per_robot`` those that differ between robots, one value per robot. The hardware-mode
    fields (``lockstep``, ``resets``, ``bridge``, ``fault``, ``missed``) may be left out: they
    then take their ideal-mode values.
    """
    head, per_robot, lists = _state_fields(len(robot_ids), arrays, per_robot, scalars)
    encode = _ENCODER.encode
    return [encode({**head, "robot": rid, **{name: v[i] for name, v in per_robot.items()},
                    **{name: col[i] for name, col in lists.items()}})
            for i, rid in enumerate(robot_ids)]


def _state_fields(n: int, arrays: Mapping[str, np.ndarray], per_robot: Mapping[str, Sequence[Any]] | None,
                  scalars: dict[str, Any]) -> tuple[dict[str, Any], dict[str, list], dict[str, list]]:
    """(head, per_robot, arrays) of :func:`encode_states`' arguments, checked, as JSON-ready lists."""
    lists = {}
    for name, (size, _) in STATE_ARRAYS.items():
        lists[name] = np.broadcast_to(np.asarray(arrays[name], dtype=float), (n, size)).tolist()
    per_robot = {name: np.asarray(values).tolist() for name, values in (per_robot or {}).items()}
    scalars = {**{k: v for k, v in _STATE_DEFAULTS.items() if k not in per_robot}, **scalars}
    expected = set(_STATE_SCALARS) - {"schema", "robot"}
    if set(scalars) | set(per_robot) != expected or set(scalars) & set(per_robot):
        raise ValueError(f"encode_states: scalars must be exactly {sorted(expected)}, each given once in scalars or "
                         f"per_robot; got {sorted(scalars)} and {sorted(per_robot)}")
    for name, values in per_robot.items():
        if len(values) != n:
            raise ValueError(f"encode_states: per_robot[{name!r}] needs {n} values, got {len(values)}")
    return {"schema": SCHEMA_VERSION, **scalars}, per_robot, lists


def encode_fleet_state(server: str, robot_ids: Sequence[str], arrays: Mapping[str, np.ndarray],
                       per_robot: Mapping[str, Sequence[Any]] | None = None, **scalars: Any) -> bytes:
    """The fleet message of one tick (``omnitwin/@fleet/<server>/state``): the arguments of
    :func:`encode_states`, every robot in one JSON document, arrays of shape (N, length)."""
    head, per_robot, lists = _state_fields(len(robot_ids), arrays, per_robot, scalars)
    for name in _FLEET_PER_ROBOT:  # always one value per robot here
        if name in head:
            per_robot[name] = [head.pop(name)] * len(robot_ids)
    return _ENCODER.encode({**head, "server": server, "robots": list(robot_ids), **per_robot, **lists})




@dataclasses.dataclass(frozen=True)
class FleetState:
    """Every robot of one server at one tick (``omnitwin/@fleet/<server>/state``).

    The tick's fields as in :class:`State`; ``robots`` the ids, in the order of every array:
    ``q`` (N, 5), ``xv`` (N, 3), ``theta`` ``w`` ``u`` (N, 4), ``xd`` ``xvd`` ``xad`` ``e``
    (N, 3), and per robot ``resets``, ``bridge``, ``fault``, ``missed`` (N,).
    """

    schema: int
    server: str
    robots: tuple[str, ...]
    seq: int
    k: int
    t: float
    wall: float
    period: float
    running: bool
    clock: str
    mode: str
    rate: float
    overruns: int
    late: float
    dropped: int
    lockstep: bool
    q: np.ndarray
    xv: np.ndarray
    theta: np.ndarray
    w: np.ndarray
    u: np.ndarray
    xd: np.ndarray
    xvd: np.ndarray
    xad: np.ndarray
    e: np.ndarray
    resets: tuple[int, ...]
    bridge: tuple[str, ...]
    fault: tuple[bool, ...]
    missed: tuple[int, ...]

    @classmethod
    def from_json(cls, raw: bytes | str) -> FleetState:
        """Decode and check a fleet message (``null`` numbers become NaN)."""
        try:
            d = _FLEET_DECODER.decode(raw)
        except msgspec.ValidationError as exc:
            raise ProtocolError(f"fleet state: {exc}") from None
        except msgspec.DecodeError as exc:
            raise ProtocolError(f"fleet state is not valid JSON: {exc}") from None
        if d.schema != SCHEMA_VERSION:
            raise ProtocolError(f"fleet state: schema version {d.schema!r}, this client speaks {SCHEMA_VERSION}")
        n = len(d.robots)
        values: dict[str, Any] = {f.name: getattr(d, f.name) for f in dataclasses.fields(cls)}
        values["robots"] = tuple(d.robots)
        for name, (size, _) in STATE_ARRAYS.items():
            try:
                values[name] = np.array(getattr(d, name), dtype=float).reshape(n, size)  # null -> NaN
            except ValueError:
                raise ProtocolError(f"fleet state: {name}: must be {n} lists of {size} numbers") from None
        for name in _FLEET_PER_ROBOT:
            if len(values[name]) != n:
                raise ProtocolError(f"fleet state: {name}: must be a list of {n} values")
            values[name] = tuple(values[name])
        return cls(**values)

    def state(self, robot: str) -> State:
        """One robot's :class:`State`, as ``omnitwin/<robot>/state`` carries it."""
        try:
            i = self.robots.index(robot)
        except ValueError:
            raise ProtocolError(f"robot {robot!r} is not in this fleet (server {self.server!r})") from None
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(State)
                  if f.name not in STATE_ARRAYS and f.name not in _FLEET_PER_ROBOT and f.name != "robot"}
        return State(**fields, robot=robot, **{name: tuple(getattr(self, name)[i].tolist()) for name in STATE_ARRAYS},
                     **{name: getattr(self, name)[i] for name in _FLEET_PER_ROBOT})


# The fleet message's types, checked by msgspec in C (a 1000-robot message in a few ms): the
# fields of FleetState, with lists where it holds arrays and tuples.
_WIRE_TYPES: dict[str, Any] = {
    "int": int, "float": float, "str": str, "bool": bool, "robots": list[str], "resets": list[int],
    "bridge": list[str], "fault": list[bool], "missed": list[int],
    **{name: list[list[float | None]] for name in STATE_ARRAYS},
}
_FLEET_DECODER = msgspec.json.Decoder(msgspec.defstruct(
    "FleetWire", [(f.name, _WIRE_TYPES.get(f.name) or _WIRE_TYPES[f.type]) for f in dataclasses.fields(FleetState)]))


# -- schemas for the documentation ------------------------------------------------------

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


# -- hardware emulation: the bridge's key space ------------------------------------------------
#
# The interface board of the prototype (paper Section 5.2-5.3), emulated by ``omnitwin bridge``
# (twin.bridge): a controller writes D/A voltages and reads encoder pulse counts, the bridge
# turns voltages into wheel torques for the server's plant.
#
# - omnitwin/<id>/hw/dac        controller -> bridge: DacMessage, four voltages per period
# - omnitwin/<id>/hw/counts     bridge -> controller: CountsMessage, pulses per period
# - omnitwin/<id>/plant/torque  bridge -> server: TorqueMessage, the drives' wheel torques
# - omnitwin/<id>/bridge/alive  liveliness token held while the bridge runs

HW_STATUSES = ("ok", "hold", "watchdog")
"""What the drives did in a period: ``ok`` a fresh command, ``hold`` no command this period (the
D/A holds its voltage, no torque), ``watchdog`` the controller silent too long (0 V, braking)."""

MAX_HW_PAYLOAD = 4096
"""Largest hw/dac, hw/counts or plant/torque payload accepted [bytes]."""


def dac_key(robot_id: str) -> str:
    """``omnitwin/<id>/hw/dac``."""
    return f"{PREFIX}/{check_robot_id(robot_id)}/hw/dac"


def counts_key(robot_id: str) -> str:
    """``omnitwin/<id>/hw/counts``."""
    return f"{PREFIX}/{check_robot_id(robot_id)}/hw/counts"


def torque_key(robot_id: str) -> str:
    """``omnitwin/<id>/plant/torque``."""
    return f"{PREFIX}/{check_robot_id(robot_id)}/plant/torque"


def bridge_alive_key(robot_id: str) -> str:
    """``omnitwin/<id>/bridge/alive``."""
    return f"{PREFIX}/{check_robot_id(robot_id)}/bridge/alive"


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


def hw_schemas_markdown() -> str:
    """The hardware-emulation schemas as Markdown sections (docs/protocol.md, hardware mode)."""
    return "\n".join(f"### `{name}`\n\n```json\n{json.dumps(schema, indent=2)}\n```\n"
                     for name, schema in HW_SCHEMAS.items())
