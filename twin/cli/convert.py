"""``omnitwin convert``: a recording made before, with the Foxglove channels or as a ROS 2 bag."""

from __future__ import annotations

import argparse

from twin.cli import CommandError
from twin.cli._common import RECORD_PROFILES, input_file, output_file


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "convert", help="rewrite a recording with the Foxglove channels, or as a ROS 2 bag",
        description="Read an MCAP recording (serve --record, simulate --record, replay --record, of any version) "
                    "and write it again: --profile foxglove keeps every message and adds /tf, /scene and the plot "
                    "channels; --profile ros2 writes a rosbag2 MCAP (odom, joint_states, /tf, /clock, cmd_vel). A "
                    "headless run recorded before recordings carried an epoch is dated from the file's time.")
    p.add_argument("recording", type=input_file, help="the MCAP file to read")
    p.add_argument("out", type=output_file(".mcap"), help="the MCAP file to write")
    p.add_argument("--profile", choices=RECORD_PROFILES, default="foxglove",
                   help="foxglove (the default) or ros2")
    p.add_argument("--recover", action="store_true", help="read the complete part of a truncated recording")
    p.set_defaults(func=convert)


def convert(args: argparse.Namespace) -> int:
    from twin.io.convert import convert as rewrite
    from twin.io.recording import RecordingError, open_recording
    from twin.io.replay import ReplayError

    try:
        rec = open_recording(args.recording, recover=args.recover)
        count = rewrite(rec, args.out, args.profile)
    except (RecordingError, ReplayError, ValueError) as exc:
        raise CommandError(str(exc)) from None
    except OSError as exc:
        raise CommandError(f"cannot write {args.out}: {exc}") from None
    print(f"omnitwin convert: wrote {count} messages to {args.out} (profile {args.profile})")
    return 0
