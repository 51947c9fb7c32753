"""``omnitwin compare``: one scenario on the paper's plant and on the exact plant, side by side."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from twin import dynamics, sim, trajectory
from twin.cli import CommandError
from twin.cli._common import add_gain_options, gains, load_params, run_with_progress, write_output
from twin.compare import compare, scaled_scenario
from twin.control import GainError
from twin.params import ParameterError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare", help="run a scenario on the paper's plant and on the exact plant and compare",
        description="Run a scenario with the same controller on the paper's plant and on the first-principles "
                    "(exact) plant; print how far apart they are and the paper model's acceleration error.")
    p.add_argument("scenario", help="table2, table3, or a trajectory: " + ", ".join(trajectory.TRAJECTORIES))
    p.add_argument("--duration", type=float, help="seconds to simulate (default: the scenario's, divided by --speed)")
    p.add_argument("--speed", type=float, default=1.0, metavar="FACTOR",
                   help="run the trajectory FACTOR times as fast along the same path (default: 1)")
    p.add_argument("--controller", default="paper", choices=sorted(dynamics.MODELS),
                   help="the controller's model (default: paper)")
    p.add_argument("--params", type=Path, metavar="TOML", help="parameters of both plants (default: the scenario's)")
    p.add_argument("--controller-params", type=Path, metavar="TOML",
                   help="controller parameters (default: the scenario's)")
    add_gain_options(p)
    p.add_argument("--substeps", type=int, default=1, help="RK4 steps per sampling period (default: 1)")
    p.add_argument("--out", type=Path, metavar="CSV", help="write the differences at every sampling instant")
    p.add_argument("--plot", type=Path, metavar="PNG", help="write a figure of the comparison")
    p.set_defaults(func=run_compare)


def run_compare(args: argparse.Namespace) -> int:
    if not (math.isfinite(args.speed) and args.speed > 0):
        raise CommandError(f"--speed must be a positive number, got {args.speed}")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration >= 0):
        raise CommandError(f"--duration must be a non-negative number of seconds, got {args.duration}")
    if args.substeps < 1:
        raise CommandError(f"--substeps must be a positive integer, got {args.substeps}")
    try:
        scenario = scaled_scenario(args.scenario, args.speed)
        plant_params, controller_params = load_params(args.params), load_params(args.controller_params)
        kp, kv = gains(args.kp, "kp"), gains(args.kv, "kv")
        sim.build(scenario, controller=args.controller, plant_params=plant_params,
                  controller_params=controller_params, kp=kp, kv=kv, substeps=args.substeps)  # validate first
    except (sim.ScenarioError, trajectory.TrajectoryError, GainError, ParameterError, ValueError) as exc:
        raise CommandError(str(exc)) from None
    result = compare(scenario, args.duration, controller=args.controller, plant_params=plant_params,
                     controller_params=controller_params, kp=kp, kv=kv, substeps=args.substeps,
                     runner=lambda s, d: run_with_progress(s, d, scenario.name))
    print(result.format())
    write_output(args.out, "CSV", result.write_csv)
    if args.plot is not None:
        from twin import plotting

        write_output(args.plot, "figure", plotting.plot_comparison, result,
                     title=f"{scenario.name}: paper plant vs exact plant, controller {args.controller}")
    return 0
