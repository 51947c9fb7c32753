"""State messages: one robot at one tick (``omnitwin/<id>/state``), or every robot of a server
(``omnitwin/@fleet/<server>/state``).

Both are built from one table of fields: the tick's scalars (:data:`SCALARS`, here) and its
per-robot arrays (:data:`twin.sim.fields.TICK_ARRAYS`). :class:`State` and the fleet
message's wire type are :class:`msgspec.Struct` types generated from that table, so their
validation and JSON schemas cannot drift from each other or from the simulator. Every
number is finite and bounded: a state that is not (a forged one, a diverged twin) is
refused, never believed.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Annotated, Any, Literal

import msgspec
import numpy as np
from msgspec import Meta

from twin.model.limits import PERIOD_MAX, PERIOD_MIN
from twin.protocol.commands import MAX_RATE
from twin.protocol.keys import STATE_TOPICS
from twin.protocol.wire import SCHEMA_VERSION, ProtocolError, decode, encode
from twin.sim.fields import TICK_ARRAYS

__all__ = [
    "BRIDGE_STATUSES",
    "CLOCKS",
    "FLEET_PER_ROBOT",
    "MAX_FLEET_STATE",
    "MAX_STATE",
    "MOTIONS",
    "SCALARS",
    "STATE_ARRAYS",
    "STATE_TOPICS",
    "VALUE_MAX",
    "FleetState",
    "FleetStateMessage",
    "State",
    "encode_fleet_state",
    "encode_states",
    "fleet_state_fields",
]

MAX_STATE = 64 * 1024
"""Largest state message accepted [bytes] (one robot's is about 1.5 kB)."""
MAX_FLEET_STATE = 256 << 20
"""Largest fleet message accepted [bytes] (10 000 robots' is about 12 MB)."""
VALUE_MAX = 1e12
"""Largest |value| of any number in a state: far beyond any envelope, so only a forged or
broken message comes near it."""
COUNT_MAX = 2**53
"""Largest tick or sampling-instant count (exact in a double)."""
CLOCKS = ("running", "paused", "stepping")
BRIDGE_STATUSES = ("none", "ok", "hold", "watchdog", "late", "lost")
MOTIONS = ("trajectory", "velocity")
"""Where a robot's reference comes from: a trajectory command, or velocity commands."""

STATE_ARRAYS: dict[str, tuple[int, str]] = {name: (spec.size, spec.description) for name, spec in TICK_ARRAYS.items()}
"""Per-robot arrays of a state message: name -> (length, description)."""

_Count = Annotated[int, Meta(ge=0, le=COUNT_MAX)]
_Value = Annotated[float, Meta(ge=-VALUE_MAX, le=VALUE_MAX)]
_Id = Annotated[str, Meta(min_length=1, max_length=64)]

_REQUIRED = msgspec.NODEFAULT


@dataclass(frozen=True)
class _Scalar:
    type: Any
    description: str
    default: Any = _REQUIRED
    per_robot: bool = False  # differs between robots: a list in the fleet message


SCALARS: dict[str, _Scalar] = {
    "schema": _Scalar(Literal[SCHEMA_VERSION], "schema version"),
    "seq": _Scalar(_Count, "tick number of the server's clock, +1 per message"),
    "k": _Scalar(_Count, "sampling instant: t = k T"),
    "t": _Scalar(Annotated[float, Meta(ge=0.0, le=VALUE_MAX)], "simulated time [s]"),
    "wall": _Scalar(Annotated[float, Meta(ge=0.0, le=VALUE_MAX)],
                    "wall-clock time of the tick [s since the Unix epoch]"),
    "period": _Scalar(Annotated[float, Meta(ge=PERIOD_MIN, le=PERIOD_MAX)], "sampling period T [s]"),
    "running": _Scalar(bool, "true while the clock advances"),
    "clock": _Scalar(Literal[CLOCKS], "the clock's state"),
    "mode": _Scalar(Literal["ideal", "hardware"],
                    "feedback mode: 'ideal' (full state feedback) or 'hardware' (through the bridge)"),
    "rate": _Scalar(Annotated[float, Meta(ge=0.0, le=MAX_RATE)], "real-time factor (0 = as fast as possible)"),
    "overruns": _Scalar(_Count, "ticks that ended after the next deadline, since start"),
    "late": _Scalar(_Value, "how late this tick started after its deadline [s]"),
    "dropped": _Scalar(_Count, "ticks the publisher dropped because it fell behind, since start"),
    "lockstep": _Scalar(bool, "hardware mode: each period waits for the bridge instead of the wall clock", False),
    "resets": _Scalar(_Count, "resets of this robot since start (its wheel angles restart at 0)", 0, True),
    "bridge": _Scalar(Literal[BRIDGE_STATUSES],
                      "hardware mode: what the bridge did for the period that ended here ('none' in ideal mode and "
                      "before the first period): ok, hold (no voltages: no torque), watchdog (controller silent: "
                      "braking), late (missed the deadline: no torque), lost (bridge gone: the server brakes the "
                      "wheels)",
                      "none", True),
    "fault": _Scalar(bool, "the robot is stopped: it left the envelope (diverged) or its bridge is lost; a reset "
                           "recovers it", False, True),
    "fault_reason": _Scalar(Annotated[str, Meta(max_length=256)], "why the robot is faulted ('' when it is not)", "",
                            True),
    "missed": _Scalar(_Count, "hardware mode: periods the bridge missed its deadline, since start", 0, True),
    "saturated": _Scalar(bool, "hardware mode: a D/A channel was at its rail over the period that ended here, so "
                               "part of the controller's torque was not delivered (Eq 40's running sum has reached "
                               "the board's range)", False, True),
    "motion": _Scalar(Literal[MOTIONS],
                      "what the robot's reference comes from: 'trajectory' (the trajectory command's) or 'velocity' "
                      "(velocity commands, shaped; docs/protocol.md 'Velocity mode')", "trajectory", True),
    "deadman": _Scalar(bool, "velocity mode: no velocity command for the deadman time, so the robot is being brought "
                             "to rest (or is at rest); false in trajectory mode", False, True),
}
"""The tick's scalar fields, in order, with their types, meanings and (for the optional ones)
the values they take when left out (ideal mode, or recordings made before they existed)."""
FLEET_PER_ROBOT = tuple(name for name, spec in SCALARS.items() if spec.per_robot)
"""Scalars that differ between robots; a fleet message holds one list of each."""
_DEFAULTS = {name: spec.default for name, spec in SCALARS.items() if spec.default is not _REQUIRED}


def _array(size: int, description: str) -> Any:
    return Annotated[tuple[(_Value,) * size], Meta(description=description)]  # type: ignore[misc]


def _field(name: str, type_: Any, description: str, default: Any = _REQUIRED) -> tuple:
    annotated = Annotated[type_, Meta(description=description)]
    return (name, annotated) if default is _REQUIRED else (name, annotated, default)


class _StateMethods(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    @classmethod
    def from_json(cls, raw: bytes | bytearray | memoryview | str) -> State:
        """Decode and check a state message; :class:`ProtocolError` naming the field if it breaks a rule."""
        return decode(raw, State, "state", limit=MAX_STATE)

    def to_json(self) -> bytes:
        """The message as JSON bytes."""
        return encode(self)


State = msgspec.defstruct(
    "State",
    [
        *(_field(name, spec.type, spec.description) for name, spec in SCALARS.items() if spec.default is _REQUIRED),
        _field("robot", _Id, "robot id"),
        *((name, _array(*STATE_ARRAYS[name])) for name in STATE_ARRAYS),
        *(_field(name, spec.type, spec.description, spec.default) for name, spec in SCALARS.items()
          if spec.default is not _REQUIRED),
        _field("replay", bool, "true when omnitwin replay publishes a recorded state (a live server leaves it out)",
               False),
    ],
    bases=(_StateMethods,),
)
State.__doc__ = ("One robot at one tick (omnitwin/<id>/state): the tick's scalars, the robot id and every array of "
                 "the tick table (tuples of finite numbers).")
State.__module__ = __name__


FleetStateMessage = msgspec.defstruct(
    "FleetStateMessage",
    [
        *(_field(name, spec.type, spec.description) for name, spec in SCALARS.items()
          if spec.default is _REQUIRED and not spec.per_robot),
        _field("server", _Id, "the server's name (--name)"),
        _field("robots", list[_Id], "robot ids, in the order of the lists"),
        *(_field(name, list[spec.type], f"per robot: {spec.description}") for name, spec in SCALARS.items()
          if spec.per_robot),
        *(_field(name, list[_array(size, text)], f"per robot: {text}") for name, (size, text) in STATE_ARRAYS.items()),
        *(_field(name, spec.type, spec.description, spec.default) for name, spec in SCALARS.items()
          if spec.default is not _REQUIRED and not spec.per_robot),
    ],
    frozen=True, forbid_unknown_fields=True, kw_only=True,
)
FleetStateMessage.__doc__ = ("omnitwin/@fleet/<server>/state: every robot of one server at one tick; the lists are in "
                             "the order of robots.")
FleetStateMessage.__module__ = __name__


@dataclass(frozen=True)
class FleetState:
    """Every robot of one server at one tick (``omnitwin/@fleet/<server>/state``), as arrays.

    The tick's scalars as in :class:`State`; ``robots`` the ids, in the order of every array:
    ``q`` (N, 5), ``xv`` (N, 3), ``theta`` ``w`` ``u`` (N, 4), ``xd`` ``xvd`` ``xad`` ``e``
    (N, 3), and per robot ``resets``, ``bridge``, ``fault``, ``fault_reason``, ``missed``,
    ``motion``, ``deadman`` (N,).
    ``message`` is the decoded wire message (:class:`FleetStateMessage`, or the binary
    encoding's :class:`twin.protocol.fleet_binary.FleetHeader`, which has no arrays).
    """

    message: Any
    arrays: dict[str, np.ndarray]

    @classmethod
    def from_json(cls, raw: bytes | bytearray | memoryview | str) -> FleetState:
        """Decode and check a fleet message."""
        msg = decode(raw, FleetStateMessage, "fleet state", limit=MAX_FLEET_STATE)
        n = len(msg.robots)
        for name in (*FLEET_PER_ROBOT, *STATE_ARRAYS):
            if len(getattr(msg, name)) != n:
                raise ProtocolError(f"fleet state: {name}: must hold one entry per robot ({n}), "
                                    f"got {len(getattr(msg, name))}")
        arrays = {name: np.array(getattr(msg, name), dtype=float).reshape(n, size)
                  for name, (size, _) in STATE_ARRAYS.items()}
        return cls(msg, arrays)

    def __getattr__(self, name: str) -> Any:
        if name in STATE_ARRAYS:
            return self.arrays[name]
        if name in FLEET_PER_ROBOT or name == "robots":
            return tuple(getattr(self.message, name))
        return getattr(self.message, name)

    def state(self, robot: str) -> State:
        """One robot's :class:`State`, as ``omnitwin/<robot>/state`` carries it."""
        try:
            i = self.message.robots.index(robot)
        except ValueError:
            raise ProtocolError(f"robot {robot!r} is not in this fleet (server {self.message.server!r})") from None
        msg = self.message
        common = {name: getattr(msg, name) for name in SCALARS if name not in FLEET_PER_ROBOT}
        return State(**common, robot=robot, **{name: getattr(msg, name)[i] for name in FLEET_PER_ROBOT},
                     **{name: tuple(self.arrays[name][i].tolist()) for name in STATE_ARRAYS})


# -- encoding: plain lists, fast (5-10 us per robot with msgspec) ------------------------------------


def encode_states(robot_ids: Sequence[str], arrays: Mapping[str, np.ndarray],
                  per_robot: Mapping[str, Sequence[Any]] | None = None, **scalars: Any) -> list[bytes]:
    """The state messages of a fleet at one tick, one JSON document per robot.

    ``arrays`` maps every name of :data:`STATE_ARRAYS` to an array of shape (N, length) (or
    (length,), shared by every robot); ``scalars`` gives every field of :data:`SCALARS` but
    ``schema``, one value for every robot, and ``per_robot`` those that differ between robots,
    one value per robot. The optional fields (``lockstep``, ``resets``, ``bridge``, ``fault``,
    ``fault_reason``, ``missed``, ``motion``, ``deadman``) may be left out: they then take their defaults;
    ``replay=True`` marks states a replay publishes.
    """
    head, per_robot, lists = _state_fields(len(robot_ids), arrays, per_robot, scalars)
    return [encode({**head, "robot": rid, **{name: v[i] for name, v in per_robot.items()},
                    **{name: col[i] for name, col in lists.items()}})
            for i, rid in enumerate(robot_ids)]


def _state_fields(n: int, arrays: Mapping[str, np.ndarray], per_robot: Mapping[str, Sequence[Any]] | None,
                  scalars: dict[str, Any]) -> tuple[dict[str, Any], dict[str, list], dict[str, list]]:
    """(head, per_robot, arrays) of :func:`encode_states`' arguments, checked, as JSON-ready lists."""
    head, per_robot_lists = _head(n, per_robot, scalars)
    lists = {}
    for name, (size, _) in STATE_ARRAYS.items():
        lists[name] = np.broadcast_to(np.asarray(arrays[name], dtype=float), (n, size)).tolist()
    return head, per_robot_lists, lists


def _head(n: int, per_robot: Mapping[str, Sequence[Any]] | None,
          scalars: dict[str, Any]) -> tuple[dict[str, Any], dict[str, list]]:
    """(head, per_robot) of :func:`encode_states`' arguments, checked, as JSON-ready values."""
    replay = bool(scalars.pop("replay", False))
    per_robot = {name: np.asarray(values).tolist() for name, values in (per_robot or {}).items()}
    scalars = {**{k: v for k, v in _DEFAULTS.items() if k not in per_robot}, **scalars}
    expected = set(SCALARS) - {"schema"}
    if set(scalars) | set(per_robot) != expected or set(scalars) & set(per_robot):
        raise ValueError(f"encode_states: scalars must be exactly {sorted(expected)}, each given once in scalars or "
                         f"per_robot; got {sorted(scalars)} and {sorted(per_robot)}")
    for name, values in per_robot.items():
        if len(values) != n:
            raise ValueError(f"encode_states: per_robot[{name!r}] needs {n} values, got {len(values)}")
    return {"schema": SCHEMA_VERSION, **scalars, **({"replay": True} if replay else {})}, per_robot


def fleet_state_fields(server: str, robot_ids: Sequence[str], per_robot: Mapping[str, Sequence[Any]] | None,
                       scalars: dict[str, Any]) -> dict[str, Any]:
    """The fleet message's fields but its arrays, checked, JSON-ready: the tick's scalars,
    ``server``, ``robots`` and every per-robot scalar as a list (one shared value repeated)."""
    n = len(robot_ids)
    head, per_robot_lists = _head(n, per_robot, dict(scalars))
    for name in FLEET_PER_ROBOT:  # always one value per robot here
        if name in head:
            per_robot_lists[name] = [head.pop(name)] * n
    return {**head, "server": server, "robots": list(robot_ids), **per_robot_lists}


def encode_fleet_state(server: str, robot_ids: Sequence[str], arrays: Mapping[str, np.ndarray],
                       per_robot: Mapping[str, Sequence[Any]] | None = None, **scalars: Any) -> bytes:
    """The fleet message of one tick (``omnitwin/@fleet/<server>/state``): the arguments of
    :func:`encode_states`, every robot in one JSON document, arrays of shape (N, length)."""
    n = len(robot_ids)
    lists = {name: np.broadcast_to(np.asarray(arrays[name], dtype=float), (n, size)).tolist()
             for name, (size, _) in STATE_ARRAYS.items()}
    return encode({**fleet_state_fields(server, robot_ids, per_robot, scalars), **lists})
