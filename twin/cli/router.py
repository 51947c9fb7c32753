"""``omnitwin router``: a Zenoh router from the Zenoh library the twin already carries.

For machines and images without ``zenohd``: servers, bridges and tools meet through it as they
would through ``zenohd``. It takes ``zenohd``'s own ``-c FILE`` and ``--rest-http-port none``,
so a ``zenohd`` command line (docker/compose.yaml's) runs unchanged; it has no plugins.
"""

from __future__ import annotations

import argparse
import logging

from twin.cli import CommandError
from twin.cli._common import add_log_level, configure_logging, endpoint, input_file, loopback_endpoint, stop_signals
from twin.infra import DEFAULT_ENDPOINT


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "router", help="run a Zenoh router (in place of zenohd) that servers, bridges and tools meet through",
        description="Run a Zenoh router until Ctrl-C or SIGTERM. Without -c it listens on --listen (default: "
                    f"{DEFAULT_ENDPOINT}) with scouting off; with -c it takes a Zenoh JSON5 config, such as the "
                    "one `omnitwin secure config --role router` writes.",
    )
    p.add_argument("-c", "--config", type=input_file, metavar="FILE", help="a Zenoh JSON5 config file")
    p.add_argument("--listen", action="append", type=endpoint, metavar="ENDPOINT",
                   help="endpoint to listen on, repeatable (replaces the config file's)")
    p.add_argument("--connect", action="append", type=endpoint, metavar="ENDPOINT",
                   help="endpoint of another router or peer to link to, repeatable")
    p.add_argument("--rest-http-port", choices=("none",),
                   help="taken for zenohd's command line: none (this router has no REST plugin)")
    add_log_level(p)
    p.set_defaults(func=router)


def router(args: argparse.Namespace) -> int:
    from twin.infra import SessionError, open_session

    configure_logging(args)
    listen = args.listen or ([] if args.config else [DEFAULT_ENDPOINT])
    stop, restore_signals = stop_signals()
    try:
        try:
            session = open_session(listen, args.connect, args.config, mode="router")
        except SessionError as exc:
            raise CommandError(str(exc)) from None
        with session:
            where = ", ".join(listen) or f"the endpoints of {args.config}"
            print(f"omnitwin router: routing on {where} (zid {session.info.zid()})", flush=True)
            exposed = [ep for ep in (args.listen or ()) if not loopback_endpoint(ep)]
            if exposed and args.config is None:
                logging.getLogger(__name__).warning(
                    "listening on %s with no TLS and no access rules: anyone who can reach it may drive every robot "
                    "it routes (for the secure profile: -c with `omnitwin secure config --role router`)",
                    ", ".join(exposed))
            stop.wait()
    finally:
        restore_signals()
    return 0
