"""What is live on a Zenoh network of twins: robots, bridges, their servers' info.

Every served robot holds a liveliness token ``omnitwin/<id>/alive`` and every hardware
bridge ``omnitwin/<id>/bridge/alive``; Zenoh drops a token when its session closes or its
process dies, so a liveliness query lists exactly what runs now. :func:`live` asks for the
tokens, :func:`infos` queries ``omnitwin/<id>/info`` for the details, :func:`check_health`
is the container health check (a robot's info queryable answers with a valid reply).

Every function takes an open Zenoh session; :func:`twin.infra.open_session` with
``mode="client"`` sees everything the node it connects to routes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import zenoh

from twin import protocol
from twin.infra import query, tokens

__all__ = ["Listing", "check_health", "infos", "live"]

BRIDGE_ALIVE_ALL = f"{protocol.PREFIX}/*/bridge/alive"


@dataclass
class Listing:
    """Robot ids served and robot ids with a bridge, in natural order (robot2 before robot10);
    ``other`` any other token, sorted."""

    robots: list[str] = field(default_factory=list)
    bridges: list[str] = field(default_factory=list)
    other: list[str] = field(default_factory=list)


def live(session: zenoh.Session, timeout: float = 2.0) -> Listing:
    """The liveliness tokens under ``omnitwin/``: which robots are served, which have a bridge."""
    robots, bridges, other = set(), set(), set()
    for key in tokens(session, f"{protocol.PREFIX}/**", timeout):
        try:
            parsed = protocol.parse_key(key)
        except protocol.ProtocolError:
            parsed = None
        if parsed is not None and parsed.kind == "alive":
            robots.add(parsed.robot)
        elif parsed is not None and parsed.kind == "bridge/alive":
            bridges.add(parsed.robot)
        else:
            other.add(key)
    return Listing(sorted(robots, key=protocol.robot_order), sorted(bridges, key=protocol.robot_order), sorted(other))


def infos(session: zenoh.Session, robots: list[str] | None = None, timeout: float = 2.0) -> dict[str, dict[str, Any]]:
    """``omnitwin/<id>/info`` of the given robots (all with ``None``), by robot id; a robot
    whose reply is not a valid info object is left out."""
    keys = [protocol.INFO_ALL] if robots is None else [protocol.info_key(r) for r in robots]
    out: dict[str, dict[str, Any]] = {}
    for key in keys:
        for answer in query(session, key, timeout=timeout):
            if not answer.ok:
                continue
            try:
                value = protocol.decode_info(answer.payload)
            except protocol.ProtocolError:
                continue
            out[value["robot"]] = value
    return out


def check_health(session: zenoh.Session, robot: str | None = None, bridge: str | None = None,
                 timeout: float = 3.0) -> tuple[bool, str]:
    """Is a twin serving here? With ``robot``, that robot's info queryable must answer; with
    neither, any robot's; with ``bridge``, that robot's bridge token must be held. A robot
    that is stopped (a fault: diverged, or its bridge lost) is unhealthy.
    Returns (healthy, one line saying why)."""
    if bridge is not None:
        listing = live(session, timeout)
        if bridge in listing.bridges:
            return True, f"bridge of {bridge} is live"
        return False, f"no bridge token {protocol.PREFIX}/{bridge}/bridge/alive within {timeout:g} s"
    found = infos(session, None if robot is None else [robot], timeout)
    if robot is not None and robot not in found:
        return False, f"no answer from {protocol.info_key(robot)} within {timeout:g} s"
    if not found:
        return False, f"no robot answered {protocol.INFO_ALL} within {timeout:g} s"
    bad = [r for r, info in found.items() if info.get("schema") != protocol.SCHEMA_VERSION]
    if bad:
        return False, f"{', '.join(bad)}: info has schema {found[bad[0]].get('schema')!r}, " \
                      f"this omnitwin speaks {protocol.SCHEMA_VERSION}"
    faulted = {r: info["fault"] for r, info in found.items() if info.get("fault")}
    if faulted:
        rid, why = next(iter(faulted.items()))
        more = f" (and {len(faulted) - 1} more)" if len(faulted) > 1 else ""
        return False, f"{rid} is stopped: {why}{more}"
    first = found[robot] if robot is not None else next(iter(found.values()))
    return True, (f"{len(found)} robot(s) answer info; {first['robot']}: clock {first.get('clock')}, "
                  f"t = {first.get('t', 0.0):.2f} s, overruns {first.get('overruns')}")
