"""``omnitwin serve``: the twin as a real-time service on Zenoh (see :mod:`twin.service.server`)."""

from __future__ import annotations

import argparse
import logging
import time
from typing import Any

from twin import protocol
from twin.cli import CommandError, tune_for_real_time
from twin.cli._common import (
    LISTEN_ENV,
    SCENARIO_HELP,
    add_foxglove_options,
    add_gain_options,
    add_log_level,
    add_model_options,
    add_record_profile,
    add_secure_options,
    check_viewer_address,
    configure_logging,
    count,
    endpoint,
    env_listen,
    gains,
    input_file,
    load_machine,
    load_params,
    loopback_endpoint,
    non_negative,
    number,
    origin,
    output_file,
    port,
    positive,
    robot_id,
    robot_ids,
    scenario_name,
    start_foxglove,
    stop_signals,
    viewer_token,
    warn_if_unlinked,
)
from twin.hardware.board import BoardParams
from twin.infra import DEFAULT_ENDPOINT, SECURE_ENDPOINT, SecurityError
from twin.model.velocity import DEADMAN, DEADMAN_MAX, DEADMAN_MIN
from twin.ros import RosConfig
from twin.service import HardwareConfig, ServerConfig
from twin.service.config import ROBOTS_MAX

log = logging.getLogger(__name__)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "serve", help="run the twin in real time, publishing state and taking commands over Zenoh",
        description="Step plant and controller at the sampling period, publish omnitwin/<id>/state every period "
                    "and answer commands on omnitwin/<id>/cmd/<verb> (see docs/protocol.md). Stop with Ctrl-C.",
    )
    z = p.add_argument_group("Zenoh")
    z.add_argument("--listen", action="append", type=endpoint, metavar="ENDPOINT",
                   help=f"endpoint to listen on, repeatable (default: {DEFAULT_ENDPOINT}, {SECURE_ENDPOINT} with "
                        "--secure)")
    z.add_argument("--connect", action="append", default=[], type=endpoint, metavar="ENDPOINT",
                   help="endpoint of a peer or router to connect to, repeatable")
    z.add_argument("--zenoh-config", type=input_file, metavar="FILE",
                   help="a Zenoh JSON5 config file (its endpoints apply unless --listen/--connect are given)")
    z.add_argument("--state", default="robot", choices=protocol.STATE_TOPICS,
                   help="state out: robot (omnitwin/<id>/state, one message per robot per period; the default), "
                        "fleet (omnitwin/@fleet/<name>/state, every robot in one message: for large fleets) or both")
    z.add_argument("--fleet-encoding", default="json", choices=protocol.FLEET_ENCODINGS,
                   help="the fleet message's encoding: json (the default) or binary (compact: the arrays as "
                        "float64, docs/protocol.md); both decode with TwinClient.subscribe_fleet")
    z.add_argument("--name", default="twin", type=robot_id,
                   help="this server's name in omnitwin/@fleet/<name>/state (default: twin)")
    add_secure_options(z, None)
    r = p.add_argument_group("ROS 2 (docs/ros2.md)")
    r.add_argument("--ros", action="store_true",
                   help="serve each robot as ROS 2 node /<id>/omnitwin on rmw_zenoh's wire format: odom, joint_states, "
                        "robot_description, /tf; cmd_vel drives it")
    r.add_argument("--ros-domain", type=number(0, 232, integer=True), default=0, metavar="N",
                   help="the ROS domain id (ROS_DOMAIN_ID; default: 0)")
    r.add_argument("--ros-clock", action="store_true",
                   help="publish /clock (the simulated time) and stamp every ROS message with it (for use_sim_time)")
    t = p.add_argument_group("twin")
    t.add_argument("--robots", type=number(1, ROBOTS_MAX, integer=True), default=1, metavar="N",
                   help=f"robots served, ids robot0... (default: 1, at most {ROBOTS_MAX})")
    t.add_argument("--robot-ids", type=robot_ids, metavar="A,B,...",
                   help="serve these robot ids instead (comma-separated; disjoint ids shard a fleet over servers)")
    t.add_argument("--spacing", type=non_negative, default=0.0, metavar="M",
                   help="place the fleet on a square grid this many metres apart (default: 0, all at one pose)")
    t.add_argument("--scenario", default="table3", type=scenario_name,
                   help=SCENARIO_HELP + " (default: table3)")
    add_model_options(t, adaptive=True)
    t.add_argument("--machine", type=input_file, metavar="TOML",
                   help="the plant's payload and friction (a [machine] table, docs/learning.md; the controller does "
                        "not know them)")
    add_gain_options(t)
    c = p.add_argument_group("clock")
    c.add_argument("--rate", type=non_negative, metavar="R",
                   help="real-time factor, simulated s per wall s; 0 = as fast as possible (default: 1, 0 with "
                        "--lockstep)")
    c.add_argument("--period", type=positive, metavar="T", help="sampling period in seconds (default: the scenario's)")
    c.add_argument("--paused", action="store_true", help="start with the clock paused")
    c.add_argument("--duration", type=non_negative, metavar="S", help="stop after this many simulated seconds")
    c.add_argument("--deadman", type=number(DEADMAN_MIN, DEADMAN_MAX), default=DEADMAN, metavar="S",
                   help="velocity mode: simulated seconds without a velocity command (or cmd_vel) before the robot "
                        f"is brought smoothly to rest, {DEADMAN_MIN:g} to {DEADMAN_MAX:g} (default: {DEADMAN:g})")
    h = p.add_argument_group("hardware mode (the interface board, emulated by `omnitwin bridge`)")
    h.add_argument("--mode", default="ideal", choices=("ideal", "hardware"),
                   help="ideal: full state feedback; hardware: the plant's torques come from a bridge per robot and "
                        "the controller runs from encoder counts through it (default: ideal)")
    h.add_argument("--lockstep", action="store_true",
                   help="each period waits for the bridge instead of the wall clock: deterministic, as fast as "
                        "possible")
    h.add_argument("--external-controller", action="store_true",
                   help="run no controller in the server: an external one writes omnitwin/<id>/hw/dac")
    h.add_argument("--board", type=input_file, metavar="TOML",
                   help="board parameters the server's controller assumes (default: the prototype's)")
    h.add_argument("--bridge-lost-after", type=count, default=5, metavar="N",
                   help="missed periods in a row before a bridge counts as lost and the wheels are braked "
                        "(default: 5)")
    h.add_argument("--bridge-timeout", type=positive, default=1.0, metavar="S",
                   help="wall seconds a lockstep period waits for the bridge (default: 1)")
    h.add_argument("--wait-for-bridges", action="store_true",
                   help="hold the clock until every robot's bridge is ready, so that no robot starts its "
                        "trajectory behind (without it the clock runs and a robot with no bridge is braked)")
    v = p.add_argument_group("viewer")
    v.add_argument("--no-viewer", action="store_true", help="run headless, without the browser viewer")
    v.add_argument("--viewer-host", default="127.0.0.1", help="viewer address (default: 127.0.0.1)")
    v.add_argument("--viewer-port", type=port, default=8080, help="viewer port (default: 8080)")
    access = v.add_mutually_exclusive_group()
    access.add_argument("--viewer-read-only", action="store_true",
                        help="show the scene and plots with no controls (the default with --secure and no token)")
    access.add_argument("--viewer-token", type=viewer_token, metavar="TOKEN",
                        help="a browser unlocks the controls for its own session by entering TOKEN in the panel")
    access.add_argument("--viewer-token-file", type=input_file, metavar="FILE",
                   help="the same, the token read from the first line of FILE (kept out of the process list)")
    v.add_argument("--viewer-origin", action="append", default=[], type=origin, metavar="ORIGIN",
                   help="also accept browsers from this page origin (scheme://host:port), repeatable; by default "
                        "only the viewer's own")
    p.add_argument("--record", type=output_file(".mcap"), metavar="MCAP",
                   help="record every tick's states and every command with its reply to this MCAP file")
    add_record_profile(p)
    add_foxglove_options(p)
    p.add_argument("--estimate", action="store_true",
                   help="estimate each robot's parameters online (RLS, docs/learning.md) and publish the estimate and "
                        "the twin-vs-machine residual on omnitwin/<id>/estimate (recorded with --record)")
    add_log_level(p)
    p.set_defaults(func=serve)


def _config(args: argparse.Namespace) -> ServerConfig:
    """The server's config from the options; its own checks say what is wrong (a CommandError)."""
    rate = (0.0 if args.lockstep else 1.0) if args.rate is None else args.rate
    env = env_listen()
    listen = args.listen or ([] if args.zenoh_config else env)  # None: the config's default (TLS if secure)
    if env is not None and listen != env:
        log.warning("%s is %s but the twin listens on %s: a health check that follows %s (the container's) "
                    "will fail; set the endpoint there instead", LISTEN_ENV, ",".join(env),
                    ",".join(listen) if listen else f"the endpoints of {args.zenoh_config}", LISTEN_ENV)
    try:
        hardware = None
        if args.mode == "hardware" or args.external_controller or args.board is not None or args.wait_for_bridges:
            board = BoardParams() if args.board is None else BoardParams.from_toml(args.board)
            hardware = HardwareConfig(board, args.external_controller, args.bridge_lost_after, args.bridge_timeout,
                                      args.wait_for_bridges)
        return ServerConfig(
            scenario=args.scenario, robots=args.robots, robot_ids=args.robot_ids, spacing=args.spacing,
            plant=args.plant, controller=args.controller, plant_params=load_params(args.params),
            controller_params=load_params(args.controller_params), machine=load_machine(args.machine),
            kp=gains(args.kp, "kp"), kv=gains(args.kv, "kv"), period=args.period, substeps=args.substeps, rate=rate,
            paused=args.paused, duration=args.duration,
            listen=listen, connect=args.connect, zenoh_config=args.zenoh_config, state_topics=args.state,
            fleet_encoding=args.fleet_encoding, name=args.name, mode=args.mode, lockstep=args.lockstep,
            hardware=hardware, secure=args.secure, ros=RosConfig(args.ros_domain, args.ros_clock) if args.ros else None,
            deadman=args.deadman,
        )
    except (OSError, ValueError, SecurityError) as exc:
        raise CommandError(str(exc)) from None


def _start_viewer(server: Any, args: argparse.Namespace, estimates: Any = None) -> Any:
    """The browser viewer on ``server`` (:class:`twin.viewer.Viewer`), or None when headless.

    Without ``--no-viewer`` the viewer is started if the ``twin.viewer`` package can be
    imported; if it cannot, the server runs headless and says so.
    """
    if args.no_viewer:
        return None
    try:
        from twin.viewer import Viewer, ViewerConfig, ViewerError
    except ImportError as exc:
        log.warning("the viewer is not available (%s); running headless", exc)
        return None
    try:
        viewer = Viewer(server, _viewer_config(args, ViewerConfig), estimates).start()
    except ViewerError as exc:
        raise CommandError(str(exc)) from None
    print(f"omnitwin serve: viewer on {viewer.url}", flush=True)
    return viewer


def _viewer_token(args: argparse.Namespace) -> str | None:
    if args.viewer_token_file is None:
        return args.viewer_token
    try:
        lines = args.viewer_token_file.read_text().splitlines()
        return viewer_token(lines[0].strip() if lines else "")
    except (OSError, argparse.ArgumentTypeError) as exc:
        raise CommandError(f"--viewer-token-file {args.viewer_token_file}: {exc}") from None


def _viewer_config(args: argparse.Namespace, config: Any) -> Any:
    """The viewer's config: with ``--secure`` the viewer is read-only unless a token unlocks it."""
    token = _viewer_token(args)
    return config(host=args.viewer_host, port=args.viewer_port, token=token, origins=tuple(args.viewer_origin),
                  read_only=args.viewer_read_only or (args.secure is not None and token is None))


def _warn_if_open(server: Any) -> None:
    """Once at start: a server reachable from other machines without the secure profile."""
    if server.config.secure is not None:
        return
    exposed = [ep for ep in server.config.listen if not loopback_endpoint(ep)]
    if exposed:
        log.warning("listening on %s without --secure: anyone who can reach it may drive the robot "
                    "(docs/security.md)", ", ".join(exposed))


def hints(server: Any, args: argparse.Namespace) -> None:
    """What a user needs to hear once it is up: a bridge to start, a peer that does not answer."""
    if args.mode == "hardware":
        ids = server.robot_ids
        robots = ids[0] if len(ids) == 1 else "ID (one per robot: " + ", ".join(ids[:3]) + (", ..." if len(ids) > 3
                                                                                          else "") + ")"
        listen = server.config.listen[0] if server.config.listen else None
        clock = ("the clock waits for every robot's bridge" if args.wait_for_bridges and not args.paused else
                 "a robot's wheels are braked until its bridge is up")
        print(f"omnitwin serve: hardware mode: {clock}; start `omnitwin bridge --robot {robots}`"
              + (f" --connect {listen}" if listen not in (None, DEFAULT_ENDPOINT, SECURE_ENDPOINT) else "")
              + (f" --secure {args.secure}" if args.secure is not None else ""), flush=True)
    warn_if_unlinked(server.session, args.connect, "serve")


def serve(args: argparse.Namespace) -> int:
    configure_logging(args)
    from twin.service import ServerError, TwinServer

    config = _config(args)
    check_viewer_address(args)
    try:
        server = TwinServer(config)
    except ValueError as exc:
        raise CommandError(str(exc)) from None

    recorder = None
    if args.record is not None:
        from twin.io.recorder import record_server

        try:
            recorder = record_server(server, args.record, profile=args.record_profile)
        except OSError as exc:
            raise CommandError(f"cannot write recording {args.record}: {exc}") from None
    stop, restore_signals = stop_signals()
    viewer = live = None
    estimation = None
    started = None
    try:
        try:
            server.start()
        except ServerError as exc:
            raise CommandError(str(exc)) from None
        started = time.monotonic()
        if recorder is not None and server.session is not None:
            recorder.listen(server.session, server.robot_ids)
        if args.estimate:
            from twin.service.estimation import OnlineEstimation

            estimation = OnlineEstimation(server, listeners=[recorder.message] if recorder is not None else ()).start()
        ids = server.robot_ids
        where = ", ".join(server.config.listen) or f"the endpoints of {args.zenoh_config}"
        robots = ids[0] if len(ids) == 1 else f"{ids[0]} ... {ids[-1]} ({len(ids)} robots)"
        print(f"omnitwin serve: listening on {where}; serving {robots}; scenario {args.scenario}, "
              f"T = {server.period * 1e3:g} ms, rate {config.rate:g}", flush=True)
        state = {"robot": "omnitwin/<id>/state", "fleet": protocol.fleet_state_key(args.name),
                 "both": f"omnitwin/<id>/state and {protocol.fleet_state_key(args.name)}"}[args.state]
        print(f"omnitwin serve: state on {state}, commands on omnitwin/<id>/cmd/<verb>, "
              "info on omnitwin/<id>/info", flush=True)
        hints(server, args)
        _warn_if_open(server)
        viewer = _start_viewer(server, args, None if estimation is None else estimation.latest)
        live = start_foxglove(server, args, "serve")
        tune_for_real_time()
        while not stop.is_set() and not server.wait(0.1):
            pass
        if server.error is not None:
            log.error("the server loop failed: %s", server.error)
            return 1
        return 0
    finally:
        t0 = time.monotonic()
        if live is not None:
            live.stop()
        if viewer is not None:
            viewer.stop()
        if estimation is not None:
            estimation.close()
        server.stop()
        if recorder is not None:
            recorder.close()
            print(f"omnitwin serve: recorded {recorder.writer.count} messages to {args.record}"
                  + (f" (recording failed: {recorder.error})" if recorder.error else ""), flush=True)
        restore_signals()
        if started is not None:
            log.info("stopped in %.2f s at t = %.2f s", time.monotonic() - t0,
                     server.latest().t if server.latest() is not None else 0.0)
