"""``omnitwin assets``: write the robot's meshes as GLB files and its URDF."""

from __future__ import annotations

import argparse
from pathlib import Path

from twin.cli import CommandError
from twin.cli._common import folder, input_file, load_params
from twin.model.params import RobotParams


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("assets", help="write the platform and caster meshes (GLB) and the URDF",
                       description="Build the platform, caster and wheel meshes and the URDF from the robot's "
                                   "parameters (Table 1 unless --params): one GLB file per part and omnitwin.urdf.")
    p.add_argument("--out", type=folder, default=Path("assets"), help="output folder (default: assets)")
    p.add_argument("--params", type=input_file, metavar="TOML", help="robot parameters (default: Table 1)")
    p.set_defaults(func=write_assets)


def write_assets(args: argparse.Namespace) -> int:
    from twin import assets  # trimesh and scipy: a second to import, for this command only

    params = load_params(args.params) or RobotParams()
    try:
        paths = [*assets.write(args.out, params), assets.write_urdf(args.out, params)]
    except OSError as exc:
        raise CommandError(f"cannot write to {args.out}: {exc}") from None
    for path in paths:
        print(f"{path}  {path.stat().st_size / 1024:.1f} KiB")
    return 0
