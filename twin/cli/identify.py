"""``omnitwin identify``: the robot's dynamic parameters from a recording, by least squares."""

from __future__ import annotations

import argparse
import sys

from twin.cli import CommandError
from twin.cli._common import input_file, output_file, robot_id


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("identify", help="estimate the robot's dynamic parameters from a recording",
                       description="Estimate the machine's dynamic parameters (the platform's mass, first moments and "
                                   "inertia, the casters' inertial terms, friction) from a recording, by least squares "
                                   "on the equations of motion written linear in them (docs/learning.md). Prints "
                                   "nominal, estimate and standard error of each; refuses what the run's excitation "
                                   "cannot determine.")
    p.add_argument("recording", type=input_file, metavar="RUN.mcap",
                   help="a recording (omnitwin simulate --record, omnitwin serve --record)")
    p.add_argument("--model", default="exact", choices=("exact", "paper"),
                   help="the casters' terms: exact, or the paper's Eqs 10-19 (default: exact)")
    p.add_argument("--from", dest="source", default="state", choices=("state", "counts"),
                   help="state: the recorded state and torques; counts: only the encoder counts and D/A voltages the "
                        "prototype's PC had (a hardware-mode recording) (default: state)")
    p.add_argument("--robot", type=robot_id, metavar="ID", help="the robot (default: the recording's only one)")
    p.add_argument("--nominal", type=input_file, metavar="TOML",
                   help="the nominal parameters (default: the controller's, from the recording's info; else Table 1)")
    p.add_argument("--no-friction", action="store_true", help="do not estimate friction (fix it at zero)")
    p.add_argument("--out", type=output_file(".toml"), metavar="TOML",
                   help="write the estimate as a params TOML (for --params or --controller-params)")
    p.set_defaults(func=identify)


def identify(args: argparse.Namespace) -> int:
    from twin.io.learning import nominal_params, robot_of_recording, series
    from twin.io.recording import RecordingError, open_recording
    from twin.learn.batch import identify as estimate
    from twin.model.params import ParameterError, RobotParams

    try:
        rec = open_recording(args.recording)
        robot = robot_of_recording(rec, args.robot)
        params = RobotParams.from_toml(args.nominal) if args.nominal else nominal_params(rec, robot)
        data = series(rec, robot, args.source, params)
        result = estimate(data, params, args.model, friction=not args.no_friction)
    except (RecordingError, ParameterError, ValueError, OSError) as exc:
        raise CommandError(str(exc)) from None
    print(f"omnitwin identify: {args.recording}, {robot}: {result.summary()}")
    print(result.table())
    _, notes = result.robot_params()
    for note in notes:
        print(f"note: {note}")
    if args.out is not None:
        try:
            result.to_toml(args.out)
        except OSError as exc:
            raise CommandError(f"cannot write {args.out}: {exc}") from None
        print(f"omnitwin identify: wrote {args.out}", file=sys.stderr)
    return 0
