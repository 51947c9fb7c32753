"""``omnitwin adapt``: nominal, matched and adaptive control of one machine, side by side."""

from __future__ import annotations

import argparse

from twin import sim
from twin.cli import CommandError
from twin.cli._common import (
    SCENARIO_HELP,
    add_gain_options,
    add_machine_options,
    gains,
    input_file,
    load_machine,
    load_params,
    non_negative,
    scenario_name,
)
from twin.model.control import GainError
from twin.model.params import ParameterError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("adapt", help="nominal, matched and adaptive control of a machine with a payload, compared",
                       description="Run a scenario on a machine that is not the model (--machine: a payload, "
                                   "friction; --machine-change: a payload picked up) three times: the controller on "
                                   "Table 1's values (nominal), on the machine's true values (matched), and adaptive "
                                   "(the exact model on the parameters estimated online). Prints each one's max and "
                                   "final position errors and when the estimates came within 2 % of the truth.")
    p.add_argument("scenario", type=scenario_name, help=SCENARIO_HELP)
    p.add_argument("--duration", type=non_negative, help="seconds to simulate (default: the scenario's)")
    p.add_argument("--model", default="exact", choices=("exact", "paper"),
                   help="the casters' terms of the plant and of every controller's model (default: exact)")
    p.add_argument("--params", type=input_file, metavar="TOML", help="the plant's Table 1 part (default: Table 1)")
    p.add_argument("--controller-params", type=input_file, metavar="TOML",
                   help="what the nominal controller believes and the adaptive one starts from (default: Table 1)")
    add_machine_options(p)
    add_gain_options(p)
    p.set_defaults(func=adapt)


def adapt(args: argparse.Namespace) -> int:
    from twin.learn.report import adaptation
    from twin.model.machine import Machine

    try:
        scenario = sim.scenario(args.scenario)
        plant_params = load_params(args.params) or scenario.plant_params
        controller_params = load_params(args.controller_params) or scenario.controller_params
        kp, kv = gains(args.kp, "kp"), gains(args.kv, "kv")

        def simulation() -> sim.Simulation:
            return sim.build(scenario, plant=args.model, controller=args.model, plant_params=plant_params,
                             controller_params=controller_params, kp=kp, kv=kv, backend="python")

        simulation()  # validate the gains first
        machine = load_machine(args.machine) or Machine()
        changes = [(at, load_machine(path)) for at, path in args.machine_change or ()]
        duration = scenario.duration if args.duration is None else args.duration
        result = adaptation(args.scenario, simulation, plant_params, machine, controller_params, duration,
                            args.model, changes)
    except (sim.ScenarioError, GainError, ParameterError, ValueError) as exc:
        raise CommandError(str(exc)) from None
    print(result.format())
    return 0
