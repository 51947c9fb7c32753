"""State messages: one robot at one tick (``omnitwin/<id>/state``), or every robot of a server
(``omnitwin/@fleet/<server>/state``); the per-robot arrays are those of the tick table
(:data:`twin.sim.fields.TICK_ARRAYS`)."""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import msgspec
import numpy as np

from twin.protocol.keys import STATE_TOPICS  # noqa: F401  (documented with the state)
from twin.protocol.values import _ENCODER, SCHEMA_VERSION, ProtocolError, _is_number, _object
from twin.sim.fields import TICK_ARRAYS

__all__ = ["FLEET_STATE_SCHEMA", "STATE_ARRAYS", "STATE_SCHEMA", "FleetState", "State", "encode_fleet_state",
           "encode_states"]


STATE_ARRAYS: dict[str, tuple[int, str]] = {name: (spec.size, spec.description) for name, spec in TICK_ARRAYS.items()}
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
    then take their ideal-mode values; ``replay=True`` marks states a replay publishes.
    """
    head, per_robot, lists = _state_fields(len(robot_ids), arrays, per_robot, scalars)
    encode = _ENCODER.encode
    return [encode({**head, "robot": rid, **{name: v[i] for name, v in per_robot.items()},
                    **{name: col[i] for name, col in lists.items()}})
            for i, rid in enumerate(robot_ids)]


def _state_fields(n: int, arrays: Mapping[str, np.ndarray], per_robot: Mapping[str, Sequence[Any]] | None,
                  scalars: dict[str, Any]) -> tuple[dict[str, Any], dict[str, list], dict[str, list]]:
    """(head, per_robot, arrays) of :func:`encode_states`' arguments, checked, as JSON-ready lists."""
    replay = bool(scalars.pop("replay", False))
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
    return {"schema": SCHEMA_VERSION, **scalars, **({"replay": True} if replay else {})}, per_robot, lists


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
