"""``omnitwin compare``: one scenario on the paper's plant and on the exact plant, side by side."""

from __future__ import annotations

import argparse

from twin import sim
from twin.cli import CommandError
from twin.cli._common import (
    SCENARIO_HELP,
    add_gain_options,
    count,
    figure_file,
    gains,
    input_file,
    load_params,
    non_negative,
    output_file,
    positive,
    run_with_progress,
    scenario_name,
    write_output,
)
from twin.model import trajectory
from twin.model.control import GainError
from twin.model.models import MODELS
from twin.model.params import ParameterError
from twin.sim.compare import compare, scaled_scenario


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare", help="run a scenario on the paper's plant and on the exact plant and compare",
        description="Run a scenario with the same controller on the paper's plant and on the first-principles "
                    "(exact) plant; print how far apart they are and the paper model's acceleration error.")
    p.add_argument("scenario", type=scenario_name, help=SCENARIO_HELP)
    p.add_argument("--duration", type=non_negative,
                   help="seconds to simulate (default: the scenario's, divided by --speed)")
    p.add_argument("--speed", type=positive, default=1.0, metavar="FACTOR",
                   help="run the trajectory FACTOR times as fast along the same path (default: 1)")
    p.add_argument("--controller", default="paper", choices=sorted(MODELS),
                   help="the controller's model (default: paper)")
    p.add_argument("--params", type=input_file, metavar="TOML",
                   help="parameters of both plants (default: the scenario's)")
    p.add_argument("--controller-params", type=input_file, metavar="TOML",
                   help="controller parameters (default: the scenario's)")
    add_gain_options(p)
    p.add_argument("--substeps", type=count, default=1, help="RK4 steps per sampling period (default: 1)")
    p.add_argument("--out", type=output_file(".csv"), metavar="CSV",
                   help="write the differences at every sampling instant")
    p.add_argument("--plot", type=figure_file, metavar="PNG", help="write a figure of the comparison")
    p.set_defaults(func=run_compare)


def run_compare(args: argparse.Namespace) -> int:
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
