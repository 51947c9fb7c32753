"""What a twin server serves and how: :class:`ServerConfig`, frozen and validated once."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from twin import protocol
from twin.infra import DEFAULT_ENDPOINT, SECURE_ENDPOINT, Identity, SessionError, load_identity, make_config
from twin.model.control import Gains
from twin.model.limits import Envelope, check_period
from twin.model.machine import Machine
from twin.model.models import MODELS
from twin.model.params import RobotParams
from twin.model.velocity import DEADMAN, check_deadman
from twin.ros.config import RosConfig
from twin.service.hardware_mode import HardwareConfig
from twin.sim import scenario as find_scenario
from twin.sim.simulation import SUBSTEPS_MAX

__all__ = ["MODES", "ROBOTS_MAX", "ServerConfig"]

MODES = ("ideal", "hardware")
"""Feedback modes: full state feedback, or through the emulated interface board."""
ROBOTS_MAX = 20_000
"""Most robots one server serves: past the largest fleet the bench serves in real time (4800
here); its start grows faster than the fleet (12 s for 10 000 robots on a 2-core machine,
unfinished after 10 minutes for 100 000)."""


def _positive(name: str, value: Any, *, allow_zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or not (
            value >= 0 if allow_zero else value > 0):
        raise ValueError(f"{name} must be a {'non-negative' if allow_zero else 'positive'} number, got {value!r}")
    return float(value)


def _count(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return value


def _gain(name: str, value: Any) -> tuple[float, float, float] | None:
    """None, or one gain for every axis or three (x, y, phi), checked as the controller checks them."""
    if value is None:
        return None
    vector = getattr(Gains(**{name: value}), name)
    if vector.shape != (3,):
        raise ValueError(f"{name} must be one value or three (x, y, phi), got {value!r}")
    return tuple(float(v) for v in vector)  # type: ignore[return-value]


@dataclass(frozen=True)
class ServerConfig:
    """What :class:`twin.service.TwinServer` serves and how. Frozen; every field is checked
    when it is made (``ValueError`` naming the field), and ``dataclasses.replace`` checks again.

    Robots: ``robots`` robots with ids ``robot0``..., or the ids ``robot_ids``; all start at
    the scenario's pose, or on a square grid ``spacing`` metres apart (each robot's
    trajectory moved with it). Models (names of :data:`twin.model.MODELS`), parameters and
    gains (one value or three) default to the scenario's; ``machine`` (a
    :class:`twin.model.machine.Machine`: a payload, friction) makes every robot's plant a
    machine model of the plant's casters with it (docs/learning.md section 1; the controller
    does not know it); ``controller`` "adaptive" runs the exact model on each robot's online
    estimate (docs/learning.md section 7).
    Mode: ``mode`` "ideal" (full state feedback) or "hardware" (through a bridge per robot,
    ``hardware`` its settings, :class:`twin.service.hardware_mode.HardwareConfig`);
    ``lockstep`` makes each period wait for the bridge instead of the wall clock (with
    ``rate`` 0: deterministic and as fast as possible).
    Clock: ``period`` T [s] (default the scenario's, 20 ms), ``substeps`` RK4 steps per
    period, ``rate`` real-time factor (0 = as fast as possible), ``paused`` to start paused,
    ``duration`` to stop after that many simulated seconds, ``max_lag`` [s] of wall time the
    loop may fall behind before it skips slots. Zenoh (``zenoh`` False serves in-process
    only): ``listen`` and ``connect`` endpoints, ``zenoh_config`` a Zenoh JSON5 file;
    ``command_timeout`` [s] a command waits for the loop before it is withdrawn;
    ``deadman`` [s of simulated time] how long a robot in velocity mode keeps its commanded
    velocity without a new velocity command before it is brought smoothly to rest
    (:mod:`twin.model.velocity`; a command may give its own); ``envelope`` where a robot may
    be before it counts as diverged and is stopped
    (:class:`twin.model.limits.Envelope`); ``command_queue`` commands that may wait for the
    loop (past it a command is refused at once as busy); ``secure`` a certificate folder of
    the secure profile (:mod:`twin.infra.security`: TLS only, by default on
    :data:`twin.infra.SECURE_ENDPOINT`, each peer's role decides what it may do), or its
    checked :class:`twin.infra.Identity`; ``max_message_size`` [bytes] the
    largest message the server's Zenoh session takes in (Zenoh drops a larger one before it
    is assembled);
    ``publish_backlog`` robot states the publisher may hold before dropping ticks (at most
    4096 ticks). State out: ``state_topics`` "robot" (``omnitwin/<id>/state``, one message
    per robot per tick), "fleet" (``omnitwin/@fleet/<name>/state``, one message per tick for
    every robot: for fleets too large to publish robot by robot) or "both"; ``name`` names the
    server there; ``fleet_encoding`` is that message's encoding, "json" or "binary"
    (:mod:`twin.protocol.fleet_binary`). ``ros``: also serve every robot as a ROS 2 node on
    rmw_zenoh's wire format (:class:`twin.ros.RosConfig`; not with ``secure``, whose rules
    cover the twin's own keys only).
    """

    scenario: str = "table3"
    mode: str = "ideal"
    lockstep: bool = False
    hardware: HardwareConfig | None = None
    robots: int = 1
    robot_ids: Sequence[str] | None = None
    spacing: float = 0.0
    plant: str = "paper"
    controller: str = "paper"
    plant_params: RobotParams | None = None
    controller_params: RobotParams | None = None
    machine: Machine | None = None
    kp: Any = None
    kv: Any = None
    period: float | None = None
    substeps: int = 1
    rate: float = 1.0
    paused: bool = False
    duration: float | None = None
    max_lag: float = 0.25
    zenoh: bool = True
    listen: Sequence[str] | None = None
    connect: Sequence[str] = ()
    zenoh_config: str | Path | None = None
    secure: str | Path | Identity | None = None
    command_timeout: float = 5.0
    command_queue: int = 1024
    deadman: float = DEADMAN
    envelope: Envelope = field(default_factory=Envelope)
    max_message_size: int = 4 << 20
    publish_backlog: int = 65536
    state_topics: str = "robot"
    name: str = "twin"
    fleet_encoding: str = "json"
    ros: RosConfig | None = None

    def __post_init__(self) -> None:
        def put(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        find_scenario(self.scenario)  # ScenarioError (a ValueError) if unknown
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        if self.mode != "hardware" and (self.lockstep or self.hardware is not None):
            raise ValueError("lockstep and hardware settings need mode 'hardware'")
        if self.mode == "hardware" and not self.zenoh:
            raise ValueError("hardware mode talks to its bridges over Zenoh: it needs zenoh=True")
        if self.robot_ids is not None:
            if isinstance(self.robot_ids, str):
                raise ValueError(f"robot_ids must be a sequence of ids, got the string {self.robot_ids!r}")
            ids = tuple(protocol.check_robot_id(r) for r in self.robot_ids)
            if not ids or len(set(ids)) != len(ids):
                raise ValueError(f"robot ids must be distinct and at least one, got {list(ids)}")
            if len(ids) > ROBOTS_MAX:
                raise ValueError(f"robot_ids: at most {ROBOTS_MAX} robots, got {len(ids)}")
            put("robot_ids", ids)
        else:
            if _count("robots", self.robots) > ROBOTS_MAX:
                raise ValueError(f"robots must be at most {ROBOTS_MAX}, got {self.robots}")
        _positive("spacing", self.spacing, allow_zero=True)
        for side in ("plant", "controller"):
            known = sorted(MODELS) + (["adaptive"] if side == "controller" else [])
            if getattr(self, side) not in known:
                raise ValueError(f"{side} must be one of {', '.join(known)}, got {getattr(self, side)!r}")
            params = getattr(self, f"{side}_params")
            if params is not None and not isinstance(params, RobotParams):
                raise ValueError(f"{side}_params must be RobotParams, got {type(params).__name__}")
        if self.machine is not None and not isinstance(self.machine, Machine):
            raise ValueError(f"machine must be a Machine, got {type(self.machine).__name__}")
        put("kp", _gain("kp", self.kp))
        put("kv", _gain("kv", self.kv))
        if _count("substeps", self.substeps) > SUBSTEPS_MAX:
            raise ValueError(f"substeps must be at most {SUBSTEPS_MAX}, got {self.substeps}")
        rate = _positive("rate", self.rate, allow_zero=True)
        if rate > protocol.MAX_RATE:
            raise ValueError(f"rate must be between 0 and {protocol.MAX_RATE:g}, got {self.rate!r}")
        if self.duration is not None:
            _positive("duration", self.duration, allow_zero=True)
        _positive("max_lag", self.max_lag)
        _positive("command_timeout", self.command_timeout)
        _count("command_queue", self.command_queue)
        put("deadman", check_deadman(self.deadman))
        _count("max_message_size", self.max_message_size)
        if self.max_message_size < 2 * protocol.MAX_PAYLOAD:
            raise ValueError(f"max_message_size must be at least {2 * protocol.MAX_PAYLOAD} bytes, "
                             f"got {self.max_message_size}")
        if self.period is not None:
            check_period(self.period)
        _count("publish_backlog", self.publish_backlog)
        if self.state_topics not in protocol.STATE_TOPICS:
            raise ValueError(f"state_topics must be one of {', '.join(protocol.STATE_TOPICS)}, "
                             f"got {self.state_topics!r}")
        if self.fleet_encoding not in protocol.FLEET_ENCODINGS:
            raise ValueError(f"fleet_encoding must be one of {', '.join(protocol.FLEET_ENCODINGS)}, "
                             f"got {self.fleet_encoding!r}")
        protocol.fleet_state_key(self.name)  # a valid name, or ProtocolError (a ValueError)
        if self.ros is not None and not isinstance(self.ros, RosConfig):
            raise ValueError(f"ros: a twin.ros.RosConfig or None, got {self.ros!r}")
        if self.ros is not None and self.secure is not None:
            raise ValueError("ros: the secure profile's access rules cover the twin's own keys only, not ROS 2's; "
                             "serve ROS 2 without --secure")
        if self.secure is not None and not isinstance(self.secure, Identity):
            put("secure", load_identity(self.secure, "server"))  # SecurityError (a RuntimeError) naming the file
        if self.secure is not None and self.secure.role != "server":
            raise ValueError(f"a server joins as role 'server', not {self.secure.role!r}")
        if self.listen is None:
            put("listen", (SECURE_ENDPOINT if self.secure is not None else DEFAULT_ENDPOINT,))
        for name in ("listen", "connect"):
            value = getattr(self, name)
            put(name, (value,) if isinstance(value, str) else tuple(value))
        if self.zenoh_config is not None:
            put("zenoh_config", Path(self.zenoh_config))
            if not self.zenoh_config.is_file():
                raise ValueError(f"Zenoh config file not found: {self.zenoh_config}")
        if self.zenoh:
            try:
                make_config(self.listen, self.connect, self.zenoh_config, identity=self.secure,
                            served=self.ids())  # endpoints well formed (TLS ones when secure)
            except SessionError as exc:
                raise ValueError(str(exc)) from None

    def ids(self) -> list[str]:
        """The robot ids served."""
        return list(self.robot_ids) if self.robot_ids is not None else [f"robot{i}" for i in range(self.robots)]
