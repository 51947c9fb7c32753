"""``omnitwin secure``: the certificates of the secure profile, and the Zenoh config of a role."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from twin.cli import CommandError
from twin.cli._common import (
    absolute_path,
    endpoint,
    existing_folder,
    folder,
    hosts,
    number,
    output_file,
    robot_ids,
    role,
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "secure", help="the secure profile: certificates per role, and the Zenoh config each role joins with",
        description="Who may do what on the twin's Zenoh network (docs/security.md): a certificate authority and "
                    "one certificate per role (server, router, operator, observer, bridge-<id>, controller-<id>), "
                    "TLS with mutual authentication, access rules by certificate common name.")
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    i = actions.add_parser("init", help="create a certificate authority and a certificate per role in DIR",
                           description="Create DIR/ca.pem and, for each role, DIR/<role>.pem and DIR/<role>-key.pem "
                                       "(keys mode 0600). Keep DIR/ca-key.pem offline once the certificates are made.")
    i.add_argument("dir", type=folder, metavar="DIR", help="the folder to write (made if missing)")
    i.add_argument("--robots", type=robot_ids, default=["robot0"], metavar="A,B,...",
                   help="robots that get bridge-<id> and controller-<id> certificates (default: robot0)")
    _certificate_options(i)
    i.add_argument("--force", action="store_true", help="replace an existing CA (every old certificate stops working)")
    i.add_argument("--keep", action="store_true",
                   help="leave a folder that already has a CA as it is, if it holds every role asked for (for "
                        "scripts and containers that run more than once)")
    i.set_defaults(func=init)

    r = actions.add_parser("issue", help="(re)issue the certificates of some roles with DIR's CA (rotation)",
                           description="A new key and certificate for each ROLE, signed by DIR/ca.pem with "
                                       "DIR/ca-key.pem: rotate a role's certificate, or add a robot's bridge-<id> and "
                                       "controller-<id>, without a new CA (the other certificates stay valid).")
    r.add_argument("dir", type=existing_folder, metavar="DIR", help="the certificate folder (omnitwin secure init)")
    r.add_argument("--role", type=role, action="append", required=True, dest="roles", metavar="ROLE",
                   help="a role to issue, repeatable")
    _certificate_options(r)
    r.set_defaults(func=reissue)

    c = actions.add_parser("config", help="print the Zenoh JSON5 config a role joins with",
                           description="Print the Zenoh configuration (JSON5) of ROLE: TLS endpoints, mutual "
                                       "authentication with DIR's certificates and, for the server and a router, the "
                                       "access rules. Any Zenoh program, in any language, joins with it.")
    c.add_argument("dir", type=existing_folder, metavar="DIR", help="the certificate folder (omnitwin secure init)")
    c.add_argument("--role", type=role, required=True, help="server, router, operator, observer, bridge-<id> or "
                                                            "controller-<id>")
    c.add_argument("--mode", choices=("peer", "client", "router"), default=None,
                   help="Zenoh mode (default: router for the router role, peer for the server, client otherwise)")
    c.add_argument("--listen", action="append", default=[], type=endpoint, metavar="ENDPOINT",
                   help="TLS endpoint to listen on, repeatable (default: tls/127.0.0.1:7447 for server and router)")
    c.add_argument("--connect", action="append", default=[], type=endpoint, metavar="ENDPOINT",
                   help="TLS endpoint to connect to, repeatable (default: tls/127.0.0.1:7447 for the other roles)")
    c.add_argument("--robots", type=robot_ids, metavar="A,B,...",
                   help="the robots whose bridges and controllers the rules admit (default: those with a certificate "
                        "in DIR)")
    c.add_argument("--paths-as", type=absolute_path, metavar="DIR",
                   help="write the certificate paths as another machine or a container sees DIR (e.g. /certs)")
    c.add_argument("--out", type=output_file(".json5", ".json"), metavar="FILE", help="write to FILE instead")
    c.set_defaults(func=config)


def _certificate_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--hosts", type=hosts, metavar="H,...",
                        help="names and addresses the server and router are reached by (default: localhost, "
                             "127.0.0.1, ::1; add e.g. twin,router for containers)")
    parser.add_argument("--days", type=number(1, 3650, integer=True), default=365,
                        help="days each role's certificate is valid (default: 365; the CA: ten years)")


def init(args: argparse.Namespace) -> int:
    from twin.infra import SecurityError
    from twin.infra.security import DEFAULT_HOSTS
    from twin.infra.security import init as make

    if args.keep and (Path(args.dir) / "ca.pem").exists():
        return _keep(args)
    try:
        written = make(args.dir, robots=args.robots, hosts=args.hosts or DEFAULT_HOSTS, days=args.days,
                       force=args.force)
    except (SecurityError, OSError) as exc:
        raise CommandError(str(exc)) from None
    roles = sorted({p.stem for p in written if not p.stem.endswith("-key") and p.stem != "ca"})
    print(f"wrote {len(written)} files in {args.dir}: the CA and roles {', '.join(roles)}")
    print(f"keep {Path(args.dir) / 'ca-key.pem'} offline; give each program only its role's certificate and key")
    return 0


def reissue(args: argparse.Namespace) -> int:
    from twin.infra import SecurityError
    from twin.infra.security import DEFAULT_HOSTS, issue

    try:
        written = issue(args.dir, args.roles, hosts=args.hosts or DEFAULT_HOSTS, days=args.days)
    except (SecurityError, OSError) as exc:
        raise CommandError(str(exc)) from None
    print(f"wrote {len(written)} files in {args.dir}: roles {', '.join(args.roles)}; restart the programs that "
          "use them (they read their certificate when they start)")
    return 0


def _keep(args: argparse.Namespace) -> int:
    from twin.infra import SecurityError, load_identity
    from twin.infra.security import FIXED_ROLES

    wanted = [*FIXED_ROLES, *(f"{kind}-{rid}" for rid in args.robots for kind in ("bridge", "controller"))]
    try:
        for name in wanted:
            load_identity(args.dir, name)
    except SecurityError as exc:
        raise CommandError(f"{exc}; --keep leaves {args.dir} as it is (--force makes a new CA)") from None
    print(f"kept {args.dir}: its CA and the certificates of {', '.join(wanted)} are valid")
    return 0


def config(args: argparse.Namespace) -> int:
    from twin.infra import SECURE_ENDPOINT, SecurityError, load_identity
    from twin.infra.security import dumps, zenoh_config

    hub = args.role in ("server", "router")
    mode = args.mode or ("router" if args.role == "router" else "peer" if hub else "client")
    listen = args.listen or ([SECURE_ENDPOINT] if hub and not args.connect else [])
    connect = args.connect or ([] if hub else [SECURE_ENDPOINT])
    try:
        text = dumps(zenoh_config(load_identity(args.dir, args.role), mode, listen, connect, args.paths_as,
                                  args.robots))
    except SecurityError as exc:
        raise CommandError(str(exc)) from None
    if args.out is None:
        sys.stdout.write(text + "\n")
    else:
        try:
            args.out.write_text(text + "\n")
        except OSError as exc:
            raise CommandError(f"cannot write {args.out}: {exc}") from None
        print(f"wrote {args.out}")
    return 0
