"""``omnitwin adopt``: give a robot's controller the parameters a server estimates online."""

from __future__ import annotations

import argparse

from twin.cli import CommandError
from twin.cli._common import add_secure_options, default_connect, endpoint, load_secure, positive, robot_id


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("adopt", help="give a robot's controller the online estimate of its parameters",
                       description="Wait for the next online estimate of a robot (a server run with `omnitwin serve "
                                   "--estimate` publishes it on omnitwin/<id>/estimate), turn it into Table 1's "
                                   "parameters and send them to the robot's controller (a params command). Prints "
                                   "what was changed and what Table 1 cannot hold.")
    p.add_argument("--robot", type=robot_id, default="robot0", metavar="ID", help="the robot (default: robot0)")
    p.add_argument("--connect", action="append", type=endpoint, metavar="ENDPOINT",
                   help="the server's Zenoh endpoint, repeatable (default: where OMNITWIN_LISTEN says, else "
                        "tcp/127.0.0.1:7447, or tls/127.0.0.1:7447 with --secure)")
    p.add_argument("--timeout", type=positive, default=5.0, help="seconds to wait for the server and an estimate")
    add_secure_options(p, "operator")
    p.set_defaults(func=adopt)


def adopt(args: argparse.Namespace) -> int:
    from twin.service import TwinClient, TwinClientError

    load_secure(args, "operator")  # its files checked now: one line naming the one that cannot be used
    try:
        with TwinClient(default_connect(args), args.robot, timeout=args.timeout, secure=args.secure,
                        role=args.role or "operator") as client:
            reply, notes = client.adopt_estimate(args.timeout)
    except TwinClientError as exc:
        raise CommandError(str(exc)) from None
    if not reply.get("ok", False):
        raise CommandError(f"the server refused the parameters: {reply.get('error', reply)}")
    print(f"omnitwin adopt: {args.robot}'s controller now has " + ", ".join(
        f"{k} = {v:.6g}" for k, v in sorted(reply.get("controller", {}).items())))
    for note in notes:
        print(f"note: {note}")
    return 0
