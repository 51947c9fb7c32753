"""``omnitwin ls`` and ``omnitwin health``: what is live on the Zenoh network, and is it well."""

from __future__ import annotations

import argparse
import json

from twin.cli import CommandError
from twin.cli._common import add_secure_options, default_connect, endpoint, input_file, load_secure, positive, robot_id
from twin.infra import DEFAULT_ENDPOINT


def _network_options(p: argparse.ArgumentParser, timeout: float) -> None:
    p.add_argument("--connect", action="append", type=endpoint, metavar="ENDPOINT",
                   help=f"Zenoh endpoint to connect to (default: {DEFAULT_ENDPOINT}): a router or one server; "
                        "repeat it to link to several servers directly")
    p.add_argument("--zenoh-config", type=input_file, metavar="JSON5", help="a Zenoh config file (its mode is kept)")
    p.add_argument("--timeout", type=positive, default=timeout,
                   help=f"seconds to wait for answers (default: {timeout:g})")
    add_secure_options(p, "observer")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("ls", help="list the live robots and bridges on the Zenoh network",
                       description="List every robot served and every hardware bridge running on the Zenoh network, "
                                   "from their liveliness tokens, with each robot's clock and scenario.")
    _network_options(p, 2.0)
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=ls)

    h = sub.add_parser("health", help="exit 0 if a twin answers its info queryable (container health check)",
                       description="Exit 0 if a twin's info queryable answers (any robot, or --robot ID; or the bridge "
                                   "of --bridge ID holds its liveliness token), 1 if not.")
    _network_options(h, 3.0)
    h.add_argument("--robot", type=robot_id, metavar="ID", help="this robot must answer (default: any)")
    h.add_argument("--bridge", type=robot_id, metavar="ID", help="check the bridge of robot ID instead")
    h.set_defaults(func=health)


def _open(args: argparse.Namespace):
    from twin.infra import SessionError, open_session

    identity = load_secure(args, "observer")
    try:
        if args.zenoh_config is not None:
            return open_session(connect=args.connect, config_file=args.zenoh_config, open_timeout=args.timeout,
                                identity=identity)
        connect = default_connect(args)
        # one endpoint (a router, or one server): a client sees all that node routes; several
        # (servers with no router between them): a peer linked to each sees them all
        return open_session(connect=connect, mode="client" if len(connect) == 1 else "peer",
                            open_timeout=args.timeout, identity=identity)
    except SessionError as exc:
        return exc


def _server_label(fleet: list[str]) -> str:
    return fleet[0] if len(fleet) == 1 else f"{fleet[0]}..{fleet[-1]} ({len(fleet)})"


def ls(args: argparse.Namespace) -> int:
    from twin.service import discovery

    session = _open(args)
    if isinstance(session, Exception):
        raise CommandError(f"{session} (is a server or router running there?)")
    with session:
        listing = discovery.live(session, args.timeout)
        info = discovery.infos(session, listing.robots, args.timeout) if listing.robots else {}
    rows = []
    for rid in listing.robots:
        i = info.get(rid, {})
        rows.append({"robot": rid, "bridge": rid in listing.bridges, "server": _server_label(i.get("fleet", [rid])),
                     "clock": i.get("clock"), "t": i.get("t"), "mode": "replay" if i.get("replay") else i.get("mode"),
                     "scenario": i.get("scenario"), "fault": i.get("fault", "")})
    orphans = [b for b in listing.bridges if b not in listing.robots]
    if args.json:
        print(json.dumps({"robots": rows, "bridges": listing.bridges, "bridges_without_robot": orphans}, indent=1))
        return 0
    if not rows and not orphans:
        print("no robots or bridges live")
        return 0
    header = f"{'ROBOT':16} {'SERVER':24} {'CLOCK':9} {'T [s]':>10} {'MODE':9} {'SCENARIO':10} {'BRIDGE':6} FAULT"
    print(header)
    for r in rows:
        t = "" if r["t"] is None else f"{r['t']:.2f}"
        print(f"{r['robot']:16} {r['server']:24} {r['clock'] or '?':9} {t:>10} {r['mode'] or '?':9} "
              f"{r['scenario'] or '?':10} {'yes' if r['bridge'] else '-':6} {r['fault'] or '-'}")
    for b in orphans:
        print(f"{b:16} {'(no server)':24} {'':9} {'':>10} {'':9} {'':10} yes")
    return 0


def health(args: argparse.Namespace) -> int:
    from twin.service import discovery

    session = _open(args)
    if isinstance(session, Exception):
        print(f"unhealthy: {session}")
        return 1
    with session:
        ok, why = discovery.check_health(session, robot=args.robot, bridge=args.bridge, timeout=args.timeout)
    print(("healthy: " if ok else "unhealthy: ") + why)
    return 0 if ok else 1
