"""``omnitwin simulate`` and ``omnitwin reproduce``: headless runs, CSVs and figures."""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from twin import sim
from twin.cli import CommandError
from twin.cli._common import (
    SCENARIO_HELP,
    add_gain_options,
    add_machine_options,
    add_model_options,
    add_record_profile,
    figure_file,
    folder,
    gains,
    load_machine,
    load_params,
    non_negative,
    output_file,
    run_with_progress,
    scenario_name,
    write_output,
)
from twin.model.control import GainError
from twin.model.params import ParameterError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="run a scenario headless and summarise it",
                       description="Run a scenario headless (the paper's table2 or table3, or a trajectory from "
                                   "rest) and print its largest and final tracking errors and torques.")
    p.add_argument("scenario", type=scenario_name, help=SCENARIO_HELP)
    p.add_argument("--duration", type=non_negative, help="seconds to simulate (default: the scenario's)")
    add_gain_options(p)
    add_model_options(p, adaptive=True)
    add_machine_options(p)
    p.add_argument("--out", type=output_file(".csv"), metavar="CSV", help="write every sampling instant to this CSV")
    p.add_argument("--plot", type=figure_file, metavar="PNG", help="write a figure of the run")
    p.add_argument("--record", type=output_file(".mcap"), metavar="MCAP",
                   help="write every sampling instant as an MCAP recording (log times from the run's wall start)")
    add_record_profile(p)
    p.set_defaults(func=simulate)

    r = sub.add_parser("reproduce", help="reproduce the paper's Section 6 runs as CSVs and figures",
                       description="Run the paper's Section 6 scenarios (table2: the simulation of 6.1, table3: the "
                                   "experiment of 6.2) and write each as a CSV, its motion and error figures "
                                   "(Figs 10-13) and a viser recording for `omnitwin web`.")
    r.add_argument("--out", type=folder, default=Path("out/reproduce"), help="output folder (default: out/reproduce)")
    r.add_argument("--web-runs", type=folder, default=Path("web/runs"), metavar="DIR",
                   help="where the runs are exported as viser recordings for `omnitwin web` (default: web/runs)")
    r.add_argument("--no-web", action="store_true", help="skip the viser recordings")
    add_model_options(r)
    r.set_defaults(func=reproduce)


def _build(args: argparse.Namespace, name: str) -> tuple[sim.Simulation, sim.Scenario]:
    try:
        scenario = sim.scenario(name)
        simulation = sim.build(
            scenario, plant=args.plant, controller="exact" if args.controller == "adaptive" else args.controller,
            plant_params=load_params(args.params), controller_params=load_params(args.controller_params),
            kp=gains(getattr(args, "kp", None), "kp"), kv=gains(getattr(args, "kv", None), "kv"),
            substeps=args.substeps,
        )
    except (sim.ScenarioError, GainError, ParameterError, ValueError) as exc:
        raise CommandError(str(exc)) from None
    return simulation, scenario


def _machine(args: argparse.Namespace, simulation: sim.Simulation, scenario: sim.Scenario
             ) -> tuple[sim.Simulation, list[tuple[float, Callable[[sim.Simulation], None]]]]:
    """The plant with --machine, the adaptive controller, and the --machine-change events."""
    from twin.model.machine import MachineModel

    plant_params = load_params(args.params) or scenario.plant_params
    machine = load_machine(getattr(args, "machine", None))
    if machine is not None:
        simulation.set_plant(MachineModel(plant_params, machine, casters=args.plant))
    if args.controller == "adaptive":
        from twin.learn.adaptive import adaptive

        simulation = adaptive(simulation, load_params(args.controller_params) or scenario.controller_params)
    events = []
    for at, path in getattr(args, "machine_change", None) or ():
        later = MachineModel(plant_params, load_machine(path), casters=args.plant)
        events.append((at, lambda s, plant=later: s.set_plant(plant)))
    return simulation, events


def format_summary(name: str, run: sim.Run, plant: str, controller: str) -> str:
    s = run.summary()
    rows = [
        f"{name}: {run.t[-1]:.2f} s at T = {run.period * 1e3:g} ms, plant {plant}, controller {controller}",
        f"{'':14}{'x [m]':>14}{'y [m]':>14}{'phi [rad]':>14}",
        f"{'max |e|':14}" + "".join(f"{v:14.6g}" for v in s["max_abs_error"]),
        f"{'final e':14}" + "".join(f"{v:14.6g}" for v in s["final_error"]),
        f"{'':14}{'u_r1':>14}{'u_l1':>14}{'u_r2':>14}{'u_l2':>14}",
        f"{'max |u| [N m]':14}" + "".join(f"{v:14.6g}" for v in s["max_abs_torque"]),
    ]
    return "\n".join(rows)


def estimate_table(estimator, truth) -> str:
    """The adaptive controller's final estimate: nominal, estimate, standard error (and the
    plant's true value when the plant is a machine model)."""
    from twin.learn.regressor import PARAMETER_UNITS, PARAMETERS

    head = f"{'estimate':10}{'unit':>11}{'nominal':>13}{'estimate':>13}{'std error':>12}"
    rows = [head + (f"{'plant':>13}" if truth is not None else "")]
    for i in estimator.free:
        name = PARAMETERS[i]
        row = (f"{name:10}{PARAMETER_UNITS[name]:>11}{estimator.nominal[i]:13.6g}{estimator.theta[i]:13.6g}"
               f"{estimator.std[i]:12.3g}")
        rows.append(row + (f"{truth[i]:13.6g}" if truth is not None else ""))
    return "\n".join(rows)


def simulate(args: argparse.Namespace) -> int:
    from twin import plotting
    from twin.io import runs

    simulation, scenario = _build(args, args.scenario)
    simulation, events = _machine(args, simulation, scenario)
    for warning in simulation.controller.gains.sampled(simulation.period):
        print(f"omnitwin simulate: warning: {warning}", file=sys.stderr)
    duration = scenario.duration if args.duration is None else args.duration
    started = time.time_ns()
    run = run_with_progress(simulation, duration, args.scenario, events)
    run.scenario = args.scenario
    print(format_summary(args.scenario, run, args.plant, args.controller))
    estimators = getattr(simulation, "estimators", None)
    if estimators:
        print(estimate_table(estimators[0], getattr(simulation.plant, "theta", None)))
    write_output(args.out, "CSV", run.write_csv)
    write_output(args.plot, "figure", plotting.plot_motion, run, simulation.plant.params, title=scenario.description)
    write_output(args.record, "recording", runs.write_run, run,
                 metadata={"plant": args.plant, "controller": args.controller}, params=[simulation.plant.params],
                 epoch_ns=started, profile=args.record_profile)
    if run.fault:
        print(f"omnitwin simulate: error: {args.scenario} {run.fault}", file=sys.stderr)
        return 1
    return 0


def reproduce(args: argparse.Namespace) -> int:
    from twin import plotting

    out: Path = args.out
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CommandError(f"cannot create {out}: {exc}") from None
    args.kp = args.kv = None
    figures = {"table2": ("fig10_table2_motion.png", "fig11_table2_errors.png"),
               "table3": ("fig12_table3_motion.png", "fig13_table3_errors.png")}
    for name, (motion, errors) in figures.items():
        simulation, scenario = _build(args, name)
        run = run_with_progress(simulation, scenario.duration, name)
        run.scenario = name
        print(format_summary(name, run, args.plant, args.controller))
        params = simulation.plant.params
        write_output(out / f"{name}.csv", "CSV", run.write_csv)
        write_output(out / motion, "figure", plotting.plot_motion, run, params, title=scenario.description)
        reference = None
        if name == "table2":
            reference = {"Eq 36: -(pi/60) t exp(-t)": -(math.pi / 60) * run.t * np.exp(-run.t)}
        write_output(out / errors, "figure", plotting.plot_errors, run, title=scenario.description, reference=reference)
        if not args.no_web:
            from twin.io.export import export_run

            write_output(args.web_runs / f"{name}.viser", "viser recording", export_run, run, params,
                         title=scenario.description)
        if name == "table3":
            write_output(out / "fig14_table3_topviews.png", "figure", plotting.plot_topviews, run, params,
                   times=(0.5, 15, 30, 45, 59.5), title="casters around 0, 15, 30, 45 and 60 s")
    return 0
