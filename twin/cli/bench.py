"""``omnitwin bench``: how fast the twin is on this machine."""

from __future__ import annotations

import argparse
import math


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="measure the model, the fleet, accuracy and Zenoh on this machine",
                       description="Print medians measured on this machine; nothing is asserted.")
    p.add_argument("--quick", action="store_true", help="fewer repeats and no 10000-robot fleet")
    from twin.bench import SECTIONS

    p.add_argument("--only", choices=SECTIONS, nargs="+", default=list(SECTIONS), help="sections to run")
    p.set_defaults(func=bench)


def _report(name: str, value: float, unit: str) -> None:
    if math.isnan(value):
        print(name, flush=True)
    else:
        print(f"{name:<78} {value:>12.4g} {unit}", flush=True)


def bench(args: argparse.Namespace) -> int:
    from twin import bench as benchmarks

    print(f"machine: {benchmarks.machine()}", flush=True)
    benchmarks.run(_report, quick=args.quick, sections=tuple(args.only))
    return 0
