"""``omnitwin export``: a run as a viser scene recording for the static web viewer."""

from __future__ import annotations

import argparse
from pathlib import Path

from twin import sim
from twin.cli import CommandError
from twin.cli._common import (
    SCENARIO_HELP,
    add_gain_options,
    add_model_options,
    gains,
    load_params,
    non_negative,
    output_file,
    positive,
    scenario_or_recording,
    staged_progress,
)
from twin.model.control import GainError
from twin.model.params import ParameterError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export", help="write a run as a viser scene recording (.viser) for web/",
        description="Run a scenario headless (or read an MCAP recording) and write a viser scene recording "
                    "that viser's static client plays in the browser; web/runs/index.json is updated.")
    p.add_argument("scenario", type=scenario_or_recording, help=SCENARIO_HELP + "; or a recording RUN.mcap")
    p.add_argument("--out", type=output_file(".viser"), metavar="VISER",
                   help="output file (default: web/runs/SCENARIO.viser)")
    p.add_argument("--duration", type=non_negative, help="seconds to simulate (default: the scenario's)")
    p.add_argument("--fps", type=positive, default=25.0, help="animation frames per simulated second (default: 25)")
    p.add_argument("--recover", action="store_true", help="read the complete part of a truncated recording")
    add_gain_options(p)
    add_model_options(p)
    p.set_defaults(func=export)


def export(args: argparse.Namespace) -> int:
    from twin.io import export as web_export
    from twin.io import recording, runs
    from twin.model.params import RobotParams

    source = args.scenario
    out: Path = args.out or Path("web/runs") / f"{Path(source).stem}.viser"
    try:
        with staged_progress(Path(source).stem) as progress:
            if isinstance(source, Path):
                rec = recording.open_recording(source, recover=args.recover)
                run = runs.run_from_recording(rec)
                params = load_params(args.params) or RobotParams()
                path = web_export.export_run(run, params, out, fps=args.fps, title=f"recording {source.name}",
                                             progress=progress)
            else:
                path = web_export.export_scenario(
                    source, out, duration=args.duration, fps=args.fps, plant=args.plant,
                    controller=args.controller, plant_params=load_params(args.params),
                    controller_params=load_params(args.controller_params), kp=gains(args.kp, "kp"),
                    kv=gains(args.kv, "kv"), substeps=args.substeps, progress=progress)
    except recording.RecordingError as exc:
        raise CommandError(str(exc)) from None
    except (sim.ScenarioError, GainError, ParameterError, ValueError) as exc:
        raise CommandError(str(exc)) from None
    except OSError as exc:
        raise CommandError(f"cannot write {out}: {exc}") from None
    print(f"wrote {path} ({path.stat().st_size / 1e3:.0f} kB); {_how_to_open(path)}")
    return 0


def _how_to_open(path: Path) -> str:
    """How to see an exported run: ``omnitwin web`` serves a folder whose ``runs/`` holds it."""
    site = path.resolve().parent.parent
    if path.resolve().parent.name == "runs" and (site / "index.html").is_file():
        where = "" if site == Path("web").resolve() else f" --dir {site}"
        return f"open it with: omnitwin web{where}"
    return "to open it in the browser, export it into web/runs/ (the default --out) and run: omnitwin web"
