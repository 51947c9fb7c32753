"""Commands: what ``omnitwin/<id>/cmd/<verb>`` takes, each verb a validated dataclass.

A query's payload is a JSON object (or nothing), decoded by :func:`decode_command` into one
of the dataclasses of :data:`VERBS`; a payload that breaks a rule raises
:class:`~twin.protocol.values.ProtocolError` naming the verb and the field. Values are SI: m,
rad, s, N m; frames as in docs/model.md section 1 (world Xw-Yw).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from twin.model import trajectory as trajectories
from twin.model.control import GainError, Gains
from twin.model.models import MODELS
from twin.model.params import ParameterError, RobotParams
from twin.protocol.values import (
    _NUMBER,
    ProtocolError,
    _array,
    _fields,
    _is_number,
    _number,
    _object,
    _require_object,
    _vector,
    parse_payload,
)

__all__ = [
    "CLOCK_VERBS",
    "FRAMES",
    "MAX_RATE",
    "MAX_STEPS",
    "VERBS",
    "Command",
    "Pause",
    "Reset",
    "Resume",
    "SetGains",
    "SetModel",
    "SetParams",
    "SetRate",
    "SetTrajectory",
    "Step",
    "decode_command",
]


MAX_STEPS = 1_000_000
"""Largest ``n`` of one ``step`` command [periods]."""
MAX_RATE = 1000.0
"""Largest real-time factor of a ``rate`` command."""
FRAMES = ("robot", "world")
"""Where a new trajectory starts: from the robot's current pose, or as defined in the world frame."""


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
    pose (:class:`twin.model.trajectory.Anchored`), ``world`` as defined in the world frame."""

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
    """Another dynamic model (a name of :data:`twin.model.MODELS`) for the plant and/or the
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
