"""The Zenoh key space of the twin: every key built and parsed here.

``<id>`` is a robot id such as ``robot0`` (:func:`check_robot_id`):

- ``omnitwin/<id>/state``: one state message per robot per tick, published by the server;
- ``omnitwin/<id>/cmd/<verb>``: a queryable per robot taking commands;
- ``omnitwin/<id>/info``: a queryable replying the robot's full current configuration;
- ``omnitwin/<id>/alive``: a liveliness token held while the robot is served;
- ``omnitwin/@fleet/<server>/state``: every robot of one server in one message per tick; the
  ``@fleet`` chunk is verbatim in Zenoh, so ``omnitwin/**/state`` never receives it;
- hardware mode (the interface board, emulated by ``omnitwin bridge``):
  ``omnitwin/<id>/hw/dac`` (controller to bridge), ``omnitwin/<id>/hw/counts`` (bridge to
  controller), ``omnitwin/<id>/plant/torque`` (bridge to server) and the liveliness token
  ``omnitwin/<id>/bridge/alive``;
- ``omnitwin/<id>/estimate``: the online estimate of the robot's parameters and the
  twin-vs-machine residual, once per period, from a server run with ``--estimate``.
"""

from __future__ import annotations

import re
from typing import Any, NamedTuple

from twin.protocol.wire import ProtocolError

__all__ = [
    "ALIVE_ALL",
    "CMD_ALL",
    "ESTIMATE_ALL",
    "FLEET",
    "FLEET_STATE",
    "FLEET_STATE_ALL",
    "INFO_ALL",
    "KINDS",
    "PREFIX",
    "STATE_ALL",
    "STATE_TOPICS",
    "Key",
    "alive_key",
    "bridge_alive_key",
    "check_robot_id",
    "cmd_key",
    "counts_key",
    "dac_key",
    "estimate_key",
    "fleet_state_key",
    "info_key",
    "parse_key",
    "robot_key",
    "robot_order",
    "state_key",
    "torque_key",
    "verb_of",
]

PREFIX = "omnitwin"


_ROBOT_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")

STATE_ALL = f"{PREFIX}/*/state"
"""Every robot's state (a subscriber's key expression)."""
ESTIMATE_ALL = f"{PREFIX}/*/estimate"
"""Every robot's online estimate (``--estimate``)."""
ALIVE_ALL = f"{PREFIX}/*/alive"
"""Every served robot's liveliness token."""
INFO_ALL = f"{PREFIX}/*/info"
"""Every robot's info queryable."""
CMD_ALL = f"{PREFIX}/*/cmd/**"
"""Every robot's every command (a queryable's key expression)."""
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


def robot_order(robot_id: str) -> tuple[Any, ...]:
    """A sort key that puts robot ids in natural order: robot2 before robot10."""
    return tuple(int(part) if part.isdigit() else part for part in re.split(r"(\d+)", robot_id))


KINDS = ("state", "cmd", "info", "alive", "hw/dac", "hw/counts", "plant/torque", "bridge/alive", "estimate")
"""What a robot's key may carry: the chunks after ``omnitwin/<id>/`` (``cmd`` is followed by a verb)."""
FLEET_STATE = "fleet/state"
"""The kind of ``omnitwin/@fleet/<server>/state``."""


class Key(NamedTuple):
    """A parsed key: the robot id (None for a fleet key), its kind (:data:`KINDS` or
    :data:`FLEET_STATE`), the verb of a ``cmd`` key (possibly several chunks), and the server
    name of a fleet key."""

    robot: str | None
    kind: str
    verb: str | None = None
    server: str | None = None


def robot_key(robot_id: str, kind: str, verb: str | None = None) -> str:
    """``omnitwin/<id>/<kind>`` (``.../cmd/<verb>`` for commands; ``verb`` may be ``**``)."""
    if kind not in KINDS:
        raise ProtocolError(f"unknown key kind {kind!r}; known: {', '.join(KINDS)}")
    if (kind == "cmd") != (verb is not None):
        raise ProtocolError("a cmd key needs a verb, and only a cmd key takes one")
    return f"{PREFIX}/{check_robot_id(robot_id)}/{kind}" + (f"/{verb}" if verb is not None else "")


def state_key(robot_id: str) -> str:
    """``omnitwin/<id>/state``."""
    return robot_key(robot_id, "state")


def cmd_key(robot_id: str, verb: str) -> str:
    """``omnitwin/<id>/cmd/<verb>``; ``verb`` may be ``**`` for a queryable serving every verb."""
    return robot_key(robot_id, "cmd", verb)


def info_key(robot_id: str) -> str:
    """``omnitwin/<id>/info``."""
    return robot_key(robot_id, "info")


def alive_key(robot_id: str) -> str:
    """``omnitwin/<id>/alive``."""
    return robot_key(robot_id, "alive")


def dac_key(robot_id: str) -> str:
    """``omnitwin/<id>/hw/dac``."""
    return robot_key(robot_id, "hw/dac")


def estimate_key(robot_id: str) -> str:
    """``omnitwin/<id>/estimate``."""
    return robot_key(robot_id, "estimate")


def counts_key(robot_id: str) -> str:
    """``omnitwin/<id>/hw/counts``."""
    return robot_key(robot_id, "hw/counts")


def torque_key(robot_id: str) -> str:
    """``omnitwin/<id>/plant/torque``."""
    return robot_key(robot_id, "plant/torque")


def bridge_alive_key(robot_id: str) -> str:
    """``omnitwin/<id>/bridge/alive``."""
    return robot_key(robot_id, "bridge/alive")


def fleet_state_key(server: str) -> str:
    """``omnitwin/@fleet/<server>/state``; a server name follows the rules of a robot id."""
    try:
        check_robot_id(server)
    except ProtocolError:
        raise ProtocolError(f"invalid server name {server!r}: use 1-64 letters, digits, '_', '.' or '-', "
                            "starting with a letter or digit") from None
    return f"{PREFIX}/{FLEET}/{server}/state"


def parse_key(key: str) -> Key:
    """The one parser of the key space: any concrete key of the twin as a :class:`Key`;
    :class:`ProtocolError` for a key outside it."""
    parts = str(key).split("/")
    if len(parts) < 3 or parts[0] != PREFIX:
        raise ProtocolError(f"not an {PREFIX} key: {key!r}")
    if parts[1] == FLEET:
        if len(parts) == 4 and parts[3] == "state":
            return Key(None, FLEET_STATE, None, fleet_state_key(parts[2]).split("/")[2])
        raise ProtocolError(f"unknown fleet key {key!r}: expected {PREFIX}/{FLEET}/<server>/state")
    robot, rest = check_robot_id(parts[1]), parts[2:]
    if rest[0] == "cmd" and len(rest) >= 2 and all(rest[1:]):
        return Key(robot, "cmd", "/".join(rest[1:]))
    kind = "/".join(rest)
    if kind in KINDS and kind != "cmd":
        return Key(robot, kind)
    raise ProtocolError(f"unknown key {key!r}: expected {PREFIX}/<id>/ followed by "
                        f"{', '.join(k if k != 'cmd' else 'cmd/<verb>' for k in KINDS)}")


def verb_of(key_expr: str) -> str | None:
    """The verb of a command key or key expression (``omnitwin/*/cmd/pause`` too), or None."""
    prefix, sep, verb = str(key_expr).partition("/cmd/")
    if not sep or not prefix.startswith(f"{PREFIX}/") or prefix.count("/") != 1 or not verb:
        return None
    return verb
