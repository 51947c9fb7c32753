"""``omnitwin bridge``: the prototype's interface board, emulated between the twin and a controller."""

from __future__ import annotations

import argparse

from twin.cli import CommandError
from twin.cli._common import (
    add_log_level,
    add_secure_options,
    configure_logging,
    count,
    default_connect,
    endpoint,
    input_file,
    load_params,
    load_secure,
    positive,
    robot_id,
    stop_signals,
)
from twin.model.params import ParameterError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bridge", help="emulate the prototype's interface board (D/A voltages in, encoder counts out)",
        description="Run the hardware-emulation bridge for one robot of a running `omnitwin serve`: it publishes "
                    "encoder counts on omnitwin/<id>/hw/counts, takes D/A voltages on omnitwin/<id>/hw/dac and "
                    "sends the drives' torques to the server on omnitwin/<id>/plant/torque.",
    )
    p.add_argument("--robot", default="robot0", type=robot_id, help="robot id (default: robot0)")
    p.add_argument("--connect", action="append", type=endpoint, metavar="ENDPOINT",
                   help="Zenoh endpoint to connect to, repeatable (default: tcp/127.0.0.1:7447)")
    p.add_argument("--listen", action="append", type=endpoint, metavar="ENDPOINT",
                   help="Zenoh endpoint to listen on, repeatable")
    p.add_argument("--zenoh-config", type=input_file, metavar="JSON5",
                   help="a Zenoh config file (endpoints above override)")
    p.add_argument("--board", type=input_file, metavar="TOML", help="board parameters (default: the prototype's)")
    p.add_argument("--watchdog", type=count, default=5, metavar="N",
                   help="periods without voltages before the D/A goes to 0 V and the drives brake (default: 5)")
    p.add_argument("--dac-timeout", type=positive, metavar="S",
                   help="wall seconds to wait for a controller's voltages (default: 1.2 wall periods)")
    p.add_argument("--lockstep-timeout", type=positive, default=1.0, metavar="S",
                   help="the same when the server runs in lockstep (default: 1)")
    p.add_argument("--period", type=positive, metavar="S", help="sampling period (default: the server's)")
    p.add_argument("--params", type=input_file, metavar="TOML", help="plant parameters (default: the server's)")
    p.add_argument("--info-timeout", type=positive, default=10.0, metavar="S",
                   help="how long to wait for the server at start (default: 10)")
    add_secure_options(p, "bridge-ROBOT")
    add_log_level(p)
    p.set_defaults(func=bridge)


def bridge(args: argparse.Namespace) -> int:
    from twin.hardware.board import BoardParams
    from twin.hardware.bridge import Bridge, BridgeConfig, BridgeError
    from twin.infra import SessionError
    from twin.protocol import ProtocolError

    configure_logging(args)
    try:
        board = BoardParams() if args.board is None else BoardParams.from_toml(args.board)
    except (OSError, ValueError) as exc:
        raise CommandError(str(exc)) from None
    try:
        config = BridgeConfig(
            robot=args.robot, connect=tuple(args.connect or (() if args.listen else default_connect(args))),
            listen=tuple(args.listen or ()), config_file=args.zenoh_config, board=board, watchdog=args.watchdog,
            dac_timeout=args.dac_timeout, lockstep_timeout=args.lockstep_timeout, period=args.period,
            params=load_params(args.params), info_timeout=args.info_timeout,
            secure=load_secure(args, f"bridge-{args.robot}"),
        )
        bridge_ = Bridge(config)
    except (ProtocolError, ParameterError) as exc:
        raise CommandError(str(exc)) from None
    done, restore_signals = stop_signals()
    try:
        with bridge_:
            while not done.wait(0.5) and bridge_.running:
                pass
            if bridge_.error is not None:
                return 1
    except (BridgeError, SessionError) as exc:
        raise CommandError(str(exc)) from None
    finally:
        restore_signals()
    return 0
