"""Commands: what ``omnitwin/<id>/cmd/<verb>`` takes, each verb declared once with its bounds.

Every verb is a :class:`msgspec.Struct` (or, for ``trajectory``, a tagged union of one per
trajectory): its fields, types and ranges are the validation (:func:`decode_command`), the
JSON schema (:mod:`twin.protocol.schemas`) and the documentation. A rule that a type cannot
say (a rate of 0 or at least :data:`MIN_RATE`; at least one field) sits in the Struct's
``__post_init__``, beside the declaration. A payload that breaks a rule raises
:class:`~twin.protocol.wire.ProtocolError` naming the verb, the field and the range.

Values are SI: m, rad, s, N m; frames as in docs/model.md section 1 (world Xw-Yw). The
ranges come from :mod:`twin.model.limits`, :data:`twin.model.params.RANGES` and the
trajectories' own parameter bounds; gains are also checked against the sampling period
where the server applies them (:meth:`twin.model.control.Gains.sampled`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Annotated, Any, ClassVar, Literal, Union

import msgspec
from msgspec import Meta, Struct

from twin.model import trajectory as trajectories
from twin.model.control import KP_MAX, KV_MAX
from twin.model.limits import ANGLE_MAX, SPEED_MAX, TURN_RATE_MAX, WORKSPACE
from twin.model.params import RANGES, RobotParams
from twin.model.velocity import DEADMAN_MAX, DEADMAN_MIN
from twin.protocol.wire import ProtocolError, bounded, decode, encode, integer

__all__ = [
    "CLOCK_VERBS",
    "DEFAULT_FRAME",
    "FRAMES",
    "MAX_RATE",
    "MAX_STEPS",
    "MIN_RATE",
    "VERBS",
    "WIRE_TYPES",
    "Command",
    "Pause",
    "Reset",
    "Resume",
    "SetGains",
    "SetModel",
    "SetParams",
    "SetRate",
    "SetTrajectory",
    "SetVelocity",
    "Step",
    "decode_command",
]

MAX_STEPS = 1_000_000
"""Largest ``n`` of one ``step`` command [periods]."""
MAX_RATE = 1000.0
"""Largest real-time factor of a ``rate`` command."""
MIN_RATE = 0.01
"""Smallest real-time factor other than 0 (as fast as possible): 100 wall seconds per simulated second."""
FRAMES = ("robot", "world")
"""Where a new trajectory starts: from the robot's current pose, or as defined in the world frame."""
DEFAULT_FRAME = "robot"
"""Where a trajectory starts when the command does not say: from where the robot is."""

X = bounded(-WORKSPACE, WORKSPACE, "x [m]")
Y = bounded(-WORKSPACE, WORKSPACE, "y [m]")
Angle = bounded(-ANGLE_MAX, ANGLE_MAX, "angle [rad]")
Speed = bounded(-SPEED_MAX, SPEED_MAX, "speed [m/s]")
TurnRate = bounded(-TURN_RATE_MAX, TURN_RATE_MAX, "turn rate [rad/s]")
Pose = Annotated[tuple[X, Y, Angle, Angle, Angle],
                 Meta(description="pose [x m, y m, phi rad, phi1 rad, phi2 rad]")]
Velocity = Annotated[tuple[Speed, Speed, TurnRate], Meta(description="velocity [x' m/s, y' m/s, phi' rad/s]")]
Kp = bounded(0.0, KP_MAX, "Kp [1/s^2]", above=True)
Kv = bounded(0.0, KV_MAX, "Kv [1/s]", above=True)


class Command(Struct, frozen=True, forbid_unknown_fields=True, omit_defaults=True):
    """A validated command; subclasses set ``verb``."""

    verb: ClassVar[str] = ""

    def to_payload(self) -> dict[str, Any]:
        """The JSON object that decodes back to this command (lists, not tuples)."""
        return msgspec.json.decode(encode(self))


class Pause(Command, frozen=True):
    """Stop the server's clock (the whole fleet): ``t`` holds, the state keeps being published."""

    verb: ClassVar[str] = "pause"


class Resume(Command, frozen=True):
    """Run the server's clock again (the whole fleet)."""

    verb: ClassVar[str] = "resume"


class Step(Command, frozen=True):
    """Advance the clock by exactly ``n`` periods, then pause (the whole fleet); replies when done."""

    verb: ClassVar[str] = "step"
    n: integer(1, MAX_STEPS, "periods") = 1


class Reset(Command, frozen=True):
    """Put one robot at pose ``q0`` and velocity ``xv0``, wheels at zero; a field left out
    means the robot's initial value. Time and the trajectory do not change."""

    verb: ClassVar[str] = "reset"
    q0: Pose | None = None
    xv0: Velocity | None = None


def _gain(name: str, value: float | list[float] | None) -> tuple[float, float, float] | None:
    if value is None or isinstance(value, tuple):
        return value
    if isinstance(value, float):
        return (value, value, value)
    if len(value) != 3:
        raise ValueError(f"{name}: must be one value or a list of three (x, y, phi), got {len(value)}")
    return (value[0], value[1], value[2])


class SetGains(Command, frozen=True):
    """New controller gains for one robot (Eq 34), one value for every axis or three (x, y,
    phi); a gain left out keeps its value. In effect from the next step. The server refuses
    gains that make the sampled closed loop unstable at its period, and warns of poorly damped ones."""

    verb: ClassVar[str] = "gains"
    kp: Kp | list[Kp] | None = None
    kv: Kv | list[Kv] | None = None

    def __post_init__(self) -> None:
        if self.kp is None and self.kv is None:
            raise ValueError("give kp, kv or both")
        msgspec.structs.force_setattr(self, "kp", _gain("kp", self.kp))
        msgspec.structs.force_setattr(self, "kv", _gain("kv", self.kv))

    def to_payload(self) -> dict[str, Any]:
        return {k: list(v) for k, v in (("kp", self.kp), ("kv", self.kv)) if v is not None}


ParamsPatch = msgspec.defstruct(
    "ParamsPatch",
    [(name, Annotated[float, Meta(ge=lo, le=hi, description=RobotParams.describe(name))] | None, None)
     for name, (lo, hi) in RANGES.items()],
    frozen=True, forbid_unknown_fields=True, omit_defaults=True,
)
ParamsPatch.__doc__ = "Some of Table 1's parameters, each within its range (twin.model.params.RANGES)."


class SetParams(Command, frozen=True):
    """New model parameters (Table 1 names) for one robot's plant and/or controller model;
    fields left out keep their values."""

    verb: ClassVar[str] = "params"
    plant: ParamsPatch | None = None
    controller: ParamsPatch | None = None

    def __post_init__(self) -> None:
        if self.plant is None and self.controller is None:
            raise ValueError("give plant, controller or both")
        for side in ("plant", "controller"):
            patch = getattr(self, side)
            if patch is not None and not self.changes(side):
                raise ValueError(f"{side}: give at least one parameter")

    def changes(self, side: str) -> dict[str, float]:
        """The parameters given for ``side`` ("plant" or "controller"), by name."""
        patch = getattr(self, side)
        return {} if patch is None else {k: v for k, v in msgspec.structs.asdict(patch).items() if v is not None}


class SetRate(Command, frozen=True):
    """The real-time factor of the server's clock (the whole fleet): simulated seconds per wall
    second, 0 (as fast as possible) or between :data:`MIN_RATE` and :data:`MAX_RATE`."""

    verb: ClassVar[str] = "rate"
    factor: Annotated[float, Meta(ge=0.0, le=MAX_RATE, description="simulated s per wall s; 0 = as fast as possible",
                                  extra_json_schema={"anyOf": [{"const": 0}, {"minimum": MIN_RATE}]})]

    def __post_init__(self) -> None:
        if 0.0 < self.factor < MIN_RATE:
            raise ValueError(f"factor: must be 0 (as fast as possible) or between {MIN_RATE:g} and {MAX_RATE:g}, "
                             f"got {self.factor!r}")


class SetVelocity(Command, frozen=True):
    """Drive one robot at a platform velocity in its own frame (docs/model.md section 1: X
    forward, towards steering axis 1; Y to the left): ``vx``, ``vy`` [m/s], ``wz`` = phi'
    [rad/s], the platform speed hypot(vx, vy) at most the speed limit. Puts the robot in
    velocity mode from where it is; the velocity is reached smoothly (acceleration and jerk
    limited per axis, :mod:`twin.model.velocity`). With no further velocity command for
    ``deadman`` seconds of simulated time (default the server's, ``serve --deadman``) the robot
    is brought smoothly to rest. A trajectory command puts it back in trajectory mode."""

    verb: ClassVar[str] = "velocity"
    vx: Speed = 0.0
    vy: Speed = 0.0
    wz: TurnRate = 0.0
    deadman: Annotated[float, Meta(ge=DEADMAN_MIN, le=DEADMAN_MAX,
                                   description="seconds without a velocity command before the robot is brought to "
                                               "rest [s]; default the server's")] | None = None

    def __post_init__(self) -> None:
        speed = math.hypot(self.vx, self.vy)
        if speed > SPEED_MAX:
            raise ValueError(f"vx, vy: the platform speed hypot(vx, vy) must be at most {SPEED_MAX:g} m/s, "
                             f"got {speed:.6g}")


ModelName = Literal["exact", "paper"]


class SetModel(Command, frozen=True):
    """Another dynamic model (a name of :data:`twin.model.MODELS`) for the plant and/or the
    controller, parameters kept. The fleet is stepped as one batch, so it acts on every robot."""

    verb: ClassVar[str] = "model"
    plant: ModelName | None = None
    controller: ModelName | None = None

    def __post_init__(self) -> None:
        if self.plant is None and self.controller is None:
            raise ValueError("give plant, controller or both")


# -- trajectories: one wire type per trajectory, from its own parameters --------------------------


def _parameter_type(name: str, meta: Mapping[str, Any]) -> Any:
    description = meta.get("help", "") + (f" [{meta['unit']}]" if meta.get("unit") else "")
    if "choices" in meta:
        return Annotated[Literal[tuple(meta["choices"])], Meta(description=description)]  # type: ignore[misc]
    if name == "points":
        point = tuple[X, Y, Angle]
        return Annotated[list[point], Meta(min_length=2, max_length=trajectories.POINTS_MAX, description=description)]
    bounds = {"gt": meta.get("exclusiveMinimum"), "ge": meta.get("minimum"), "le": meta.get("maximum")}
    return Annotated[float, Meta(description=description, **{k: v for k, v in bounds.items() if v is not None})]


def _default(value: Any) -> Any:
    if isinstance(value, tuple):  # the points of a waypoints trajectory
        points = [list(p) for p in value]
        return msgspec.field(default_factory=lambda: [list(p) for p in points])
    return value


def _trajectory_struct(name: str) -> type[Struct]:
    params = trajectories.parameters(name)
    fields = [(p, _parameter_type(p, meta), _default(meta["default"])) for p, meta in params.items()]
    frame = Annotated[Literal[FRAMES], Meta(description="robot: start from the robot's pose; world: as defined "
                                                        "in the world frame")]
    fields.append(("frame", frame, DEFAULT_FRAME))
    cls = msgspec.defstruct(f"{name.capitalize()}Trajectory", fields, tag_field="name", tag=name, frozen=True,
                            forbid_unknown_fields=True, kw_only=True)
    cls.__doc__ = f"Track the {name} trajectory from now on."
    return cls


TRAJECTORY_MESSAGES: tuple[type[Struct], ...] = tuple(_trajectory_struct(n) for n in trajectories.TRAJECTORIES)
TrajectoryMessage = Union[TRAJECTORY_MESSAGES]  # noqa: UP007  (a runtime union of generated types)


@dataclasses.dataclass(frozen=True)
class SetTrajectory:
    """Track ``trajectory`` from now on; ``frame`` ``robot`` starts it from the robot's current
    pose (:class:`twin.model.trajectory.Anchored`), ``world`` as defined in the world frame.
    On the wire: ``{"name": ..., its parameters, "frame": ...}`` (:data:`TrajectoryMessage`)."""

    trajectory: trajectories.Trajectory = dataclasses.field(default_factory=trajectories.Table3)
    frame: str = DEFAULT_FRAME
    verb: ClassVar[str] = "trajectory"

    def to_payload(self) -> dict[str, Any]:
        d = self.trajectory.to_dict()
        if "points" in d:
            d["points"] = [list(p) for p in d["points"]]
        return {**d, "frame": self.frame}


def _trajectory_command(message: Struct) -> SetTrajectory:
    params = {k: v for k, v in msgspec.structs.asdict(message).items() if k != "frame"}
    if "points" in params:
        params["points"] = tuple(tuple(p) for p in params["points"])
    name = type(message).__struct_config__.tag
    try:
        traj = trajectories.make(name, **params).check_motion()
    except trajectories.TrajectoryError as exc:
        raise ProtocolError(f"trajectory: {exc}") from None
    return SetTrajectory(traj, message.frame)


VERBS: dict[str, type] = {
    cls.verb: cls for cls in (Pause, Resume, Step, Reset, SetTrajectory, SetVelocity, SetGains, SetParams, SetRate,
                               SetModel)
}
"""Every command verb and its command type."""
WIRE_TYPES: dict[str, Any] = {verb: (TrajectoryMessage if cls is SetTrajectory else cls) for verb, cls in VERBS.items()}
"""Every verb's payload type on the wire (what its JSON schema is made from)."""

CLOCK_VERBS = frozenset({"pause", "resume", "step", "rate"})
"""Verbs acting on the server's single clock, hence on every robot it serves."""


def _refuse_non_finite(verb: str, value: Any, where: str = "") -> None:
    """NaN or infinity in a payload given as a dict (JSON has neither, and the encoder would
    silently write them as null)."""
    if isinstance(value, float) and not math.isfinite(value):
        raise ProtocolError(f"{verb}: {where or 'payload'}: must be a finite number, got {value!r}")
    if isinstance(value, Mapping):
        for key, item in value.items():
            _refuse_non_finite(verb, item, f"{where}.{key}" if where else str(key))
    elif isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            _refuse_non_finite(verb, item, f"{where}[{i}]")


def decode_command(verb: str, payload: Mapping[str, Any] | bytes | bytearray | memoryview | str | None
                   ) -> Command | SetTrajectory:
    """Validate a command: ``payload`` is a dict (from a GUI) or raw JSON bytes (from Zenoh);
    nothing, or an empty payload, is ``{}``."""
    if verb not in VERBS:
        raise ProtocolError(f"unknown verb {verb!r}; known: {', '.join(VERBS)}")
    if isinstance(payload, Mapping):
        _refuse_non_finite(verb, payload)
        try:
            payload = encode(payload)
        except (TypeError, OverflowError, msgspec.EncodeError) as exc:
            raise ProtocolError(f"{verb}: payload is not JSON-able: {exc}") from None
    elif payload is not None and not isinstance(payload, (bytes, bytearray, memoryview, str)):
        raise ProtocolError(f"{verb}: payload must be a JSON object, got {type(payload).__name__}")
    message = decode(payload, WIRE_TYPES[verb], verb, empty=b"{}")
    return _trajectory_command(message) if verb == "trajectory" else message
