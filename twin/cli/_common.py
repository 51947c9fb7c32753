"""Argument helpers shared by the commands: option groups, and converters for argparse's ``type=``.

A converter turns the text of an option into its value or raises
``argparse.ArgumentTypeError``, so a bad value is reported by argparse before any work
starts, naming the option. What a value means beyond its form (a gain for the controller, a
rate for the clock) is checked once, by the library's own configs.
"""

from __future__ import annotations

import argparse
import contextlib
import math
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from tqdm import tqdm

from twin.cli import CommandError
from twin.model.models import MODELS
from twin.model.params import RobotParams

__all__ = [
    "add_gain_options",
    "add_model_options",
    "check_viewer_address",
    "count",
    "gains",
    "load_params",
    "non_negative",
    "number",
    "port",
    "positive",
    "progress",
    "run_with_progress",
    "write_output",
]


def number(low: float | None = None, high: float | None = None, *, above: bool = False,
           integer: bool = False) -> Callable[[str], float]:
    """A converter to a finite number (an integer with ``integer``) of at least ``low`` (more
    than ``low`` with ``above``) and at most ``high``."""
    def convert(text: str) -> float:
        try:
            value: float = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not {'an integer' if integer else 'a number'}: {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
        if low is not None and (value <= low if above else value < low):
            raise argparse.ArgumentTypeError(f"must be {'more than' if above else 'at least'} {low:g}, got {text}")
        if high is not None and value > high:
            raise argparse.ArgumentTypeError(f"must be at most {high:g}, got {text}")
        return value

    convert.__name__ = "integer" if integer else "number"  # what argparse names in its messages
    return convert


positive = number(0.0, above=True)
"""A converter to a positive finite number."""
non_negative = number(0.0)
"""A converter to a non-negative finite number."""
count = number(1, integer=True)
"""A converter to a positive integer."""
port = number(0, 65535, integer=True)
"""A converter to a TCP port, 0 (pick a free one) to 65535."""


def add_model_options(parser: argparse.ArgumentParser) -> None:
    """--plant, --controller, --params, --controller-params, --substeps."""
    models = sorted(MODELS)
    parser.add_argument("--plant", default="paper", choices=models, help="model that moves (default: paper)")
    parser.add_argument("--controller", default="paper", choices=models, help="controller's model (default: paper)")
    parser.add_argument("--params", type=Path, metavar="TOML", help="plant parameters (default: the scenario's)")
    parser.add_argument("--controller-params", type=Path, metavar="TOML",
                        help="controller parameters (default: the scenario's)")
    parser.add_argument("--substeps", type=count, default=1, help="RK4 steps per sampling period (default: 1)")


def add_gain_options(parser: argparse.ArgumentParser) -> None:
    """--kp and --kv: one value for every axis or three (x, y, phi)."""
    parser.add_argument("--kp", type=float, nargs="+", metavar="K", help="Kp [1/s^2]: one value or three (x y phi)")
    parser.add_argument("--kv", type=float, nargs="+", metavar="K", help="Kv [1/s]: one value or three (x y phi)")


def gains(values: list[float] | None, name: str) -> tuple[float, float, float] | None:
    if values is None:
        return None
    if len(values) == 1:
        values = values * 3
    if len(values) != 3:
        raise CommandError(f"--{name} takes one value or three (x y phi), got {len(values)}")
    return tuple(values)  # type: ignore[return-value]


def load_params(path: Path | None) -> RobotParams | None:
    if path is None:
        return None
    try:
        return RobotParams.from_toml(path)
    except (OSError, ValueError) as exc:
        raise CommandError(str(exc)) from None


@contextlib.contextmanager
def progress(total: int, desc: str) -> Iterator[tqdm]:
    """A progress bar that shows itself only if the work takes more than a second."""
    with tqdm(total=total, desc=desc, unit="step", delay=1.0, leave=False, dynamic_ncols=True) as bar:
        yield bar


def run_with_progress(sim, duration: float, desc: str):
    """:func:`twin.sim.run` with a progress bar."""
    from twin.sim import run

    steps = round(duration / sim.period)
    with progress(steps, desc) as bar:
        return run(sim, duration, progress=lambda k: bar.update(k - bar.n))


def write_output(path: Path | None, what: str, writer: Callable[..., object], *args: Any, **kwargs: Any) -> None:
    """Call ``writer(*args, path, **kwargs)`` and say so; a file-system error becomes a CommandError."""
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        writer(*args, path, **kwargs)
    except OSError as exc:
        raise CommandError(f"cannot write {what} {path}: {exc}") from None
    print(f"wrote {path}")


def check_viewer_address(args: argparse.Namespace) -> None:
    """Before anything starts: the viewer's address must be one this machine can listen on."""
    if args.no_viewer:
        return
    try:
        from twin.viewer import ViewerError, check_address
    except ImportError:
        return
    try:
        check_address(args.viewer_host, args.viewer_port)
    except ViewerError as exc:
        raise CommandError(str(exc)) from None
