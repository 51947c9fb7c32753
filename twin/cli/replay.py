"""``omnitwin replay``: play a recording back onto Zenoh and into the viewer."""

from __future__ import annotations

import argparse
import contextlib
import os
import select
import sys
import threading
from collections.abc import Iterator
from typing import Any

from twin.cli import CommandError, tune_for_real_time
from twin.cli._common import (
    add_foxglove_options,
    add_log_level,
    add_record_profile,
    add_secure_options,
    check_viewer_address,
    configure_logging,
    endpoint,
    input_file,
    load_secure,
    non_negative,
    output_file,
    port,
    robot_ids,
    start_foxglove,
    stop_signals,
    warn_if_unlinked,
)
from twin.infra import DEFAULT_ENDPOINT, SECURE_ENDPOINT

KEYS = "space: pause/resume, + / -: speed x2 / /2, s: step, r: restart, q: quit"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "replay", help="play an MCAP recording back onto Zenoh and into the viewer",
        description="Publish a recording's states on their keys (omnitwin/<id>/state, with \"replay\": true) at the "
                    "recorded pace times --speed; omnitwin/<id>/cmd/pause, resume, step, rate and reset control it, "
                    f"and so do keys in a terminal ({KEYS}).")
    p.add_argument("recording", type=input_file, help="the MCAP file (omnitwin serve --record or simulate --record)")
    p.add_argument("--speed", type=non_negative, default=1.0,
                   help="playback factor; 0 = as fast as possible (default: 1)")
    p.add_argument("--loop", action="store_true", help="start over at the end")
    p.add_argument("--paused", action="store_true", help="start paused at the first tick")
    p.add_argument("--robots", type=robot_ids, metavar="A,B", help="replay only these recorded robots")
    p.add_argument("--recover", action="store_true", help="play the complete part of a truncated recording")
    p.add_argument("--record", type=output_file(".mcap"), metavar="MCAP",
                   help="record what is played (wall-clock log times) to this MCAP file")
    add_record_profile(p)
    z = p.add_argument_group("Zenoh")
    z.add_argument("--listen", action="append", type=endpoint, metavar="ENDPOINT",
                   help=f"endpoint to listen on, repeatable (default: {DEFAULT_ENDPOINT})")
    z.add_argument("--connect", action="append", default=[], type=endpoint, metavar="ENDPOINT",
                   help="endpoint of a peer or router to connect to, repeatable")
    z.add_argument("--zenoh-config", type=input_file, metavar="FILE", help="a Zenoh JSON5 config file")
    z.add_argument("--no-zenoh", action="store_true", help="do not publish on Zenoh (viewer only)")
    v = p.add_argument_group("viewer")
    v.add_argument("--no-viewer", action="store_true", help="no browser viewer")
    v.add_argument("--viewer-host", default="127.0.0.1", help="viewer address (default: 127.0.0.1)")
    v.add_argument("--viewer-port", type=port, default=8080, help="viewer port (default: 8080)")
    add_foxglove_options(p)
    add_secure_options(p, "server")
    add_log_level(p)
    p.set_defaults(func=replay)


@contextlib.contextmanager
def _keyboard(player: Any, stop: threading.Event) -> Iterator[None]:
    """Single-key control of the player while stdin is a terminal."""
    if not (sys.stdin.isatty() and os.name == "posix"):
        yield
        return
    import termios
    import tty

    fd = sys.stdin.fileno()
    saved = termios.tcgetattr(fd)
    robot = player.robot_ids[0]

    def read() -> None:
        while not stop.is_set():
            if not select.select([fd], [], [], 0.2)[0]:
                continue
            key = os.read(fd, 1).decode(errors="ignore")
            if key in ("q", "\x03"):
                stop.set()
            elif key in (" ", "p"):
                player.submit(robot, "resume" if player.clock == "paused" else "pause")
            elif key in ("+", "="):
                player.submit(robot, "rate", {"factor": min(player.speed * 2 or 1.0, 1000.0)})
            elif key == "-":
                player.submit(robot, "rate", {"factor": player.speed / 2})
            elif key == "s":
                player.submit(robot, "step", {"n": 1})
            elif key == "r":
                player.submit(robot, "reset")

    tty.setcbreak(fd)
    thread = threading.Thread(target=read, name="omnitwin-replay-keys", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join(1.0)
        termios.tcsetattr(fd, termios.TCSADRAIN, saved)


def replay(args: argparse.Namespace) -> int:
    from twin.infra import SessionError, open_session
    from twin.io.recording import RecordingError, open_recording
    from twin.io.replay import Player, ReplayError

    configure_logging(args)
    check_viewer_address(args)
    identity = load_secure(args, "server")
    try:
        rec = open_recording(args.recording, recover=args.recover)
        player = Player(rec, robots=args.robots, speed=args.speed, loop=args.loop, paused=args.paused)
    except (RecordingError, ReplayError, ValueError) as exc:
        raise CommandError(str(exc)) from None

    session = None
    if not args.no_zenoh:
        listen = args.listen or ([] if args.zenoh_config else [SECURE_ENDPOINT if identity else DEFAULT_ENDPOINT])
        try:
            session = open_session(listen, args.connect, args.zenoh_config, identity=identity,
                                   served=player.robot_ids)
        except SessionError as exc:
            raise CommandError(str(exc)) from None
    recorder = None
    if args.record is not None:
        from twin.io.recorder import record_server

        try:
            recorder = record_server(player, args.record, {"source": "replay", "replayed": rec.path.name},
                                     profile=args.record_profile)
        except OSError as exc:
            if session is not None:
                session.close()
            raise CommandError(f"cannot write recording {args.record}: {exc}") from None
    stop, restore_signals = stop_signals()
    viewer = live = None
    try:
        if session is not None:
            player.serve(session)
            warn_if_unlinked(session, args.connect, "replay")
        live = start_foxglove(player, args, "replay")
        if not args.no_viewer:
            from twin.viewer import Viewer, ViewerConfig, ViewerError

            try:
                viewer = Viewer(player, ViewerConfig(host=args.viewer_host, port=args.viewer_port,
                                                     label="omnitwin replay")).start()
            except ViewerError as exc:
                raise CommandError(str(exc)) from None
        ids = player.robot_ids
        where = "not on Zenoh" if session is None else f"on {', '.join(listen) or args.zenoh_config}"
        print(f"omnitwin replay: {rec.path.name}, {rec.message_count} messages, robots {', '.join(ids)}; "
              f"speed {args.speed:g}; publishing {where}" + (f"; viewer on {viewer.url}" if viewer else ""),
              flush=True)
        with _keyboard(player, stop):
            if sys.stdin.isatty():
                print(f"omnitwin replay: {KEYS}", flush=True)
            player.start()
            tune_for_real_time()
            while not stop.is_set() and not player.wait(0.1):
                pass
        if player.error is not None:
            raise CommandError(f"the replay failed: {player.error}")
        print(f"omnitwin replay: played {player.played} ticks", flush=True)
        return 0
    finally:
        player.stop()
        if live is not None:
            live.stop()
        if recorder is not None:
            recorder.close()
            print(f"omnitwin replay: recorded {recorder.writer.count} messages to {args.record}", flush=True)
        if viewer is not None:
            viewer.stop()
        if session is not None:
            session.close()
        restore_signals()
