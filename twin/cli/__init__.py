"""The ``omnitwin`` command line.

Each module of this package is one command (or a few close ones): it defines
``register(subparsers)``, which adds its parser and sets ``func`` to a function taking the
parsed arguments and returning an exit code. Commands are found by listing the package.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import pkgutil
import sys
from collections.abc import Sequence
from typing import NoReturn

from twin import __version__

__all__ = ["SWITCH_INTERVAL", "CommandError", "build_parser", "main", "tune_for_real_time"]


class CommandError(Exception):
    """A user-facing error: printed as one line, exit code 2."""


SWITCH_INTERVAL = 0.001
"""Seconds a thread holding the interpreter runs before another may take it, in a real-time
command (Python's default is 5 ms)."""


def tune_for_real_time() -> None:
    """Settle a long-running real-time command's process, once everything is set up.

    - The heap: what is alive now is exempted from the garbage collector. A full collection
      walks every tracked object (with Numba and viser loaded some 140 000, about 40 ms here),
      and a large fleet's allocations trigger one about once a second: a late tick each.
    - The interpreter's switch interval: :data:`SWITCH_INTERVAL`. The loop shares the
      interpreter with the threads that take queries and send replies; under a flood of
      queries they always want it, and each time the loop wakes it waits for one interval
      before it runs: 5 ms at Python's default, a quarter of a 20 ms period.

    The library never does either, so a server embedded in a notebook leaves the user's
    process alone.
    """
    gc.collect()
    gc.freeze()
    sys.setswitchinterval(SWITCH_INTERVAL)


class _UsageError(Exception):
    """A command line argparse refused: ``prog`` and the message, printed as one line."""

    def __init__(self, prog: str, message: str) -> None:
        super().__init__(message)
        self.prog = prog


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (no usage block) and exit code 2."""

    def error(self, message: str) -> NoReturn:
        raise _UsageError(self.prog, message.removeprefix("argument "))


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="omnitwin",
        description="Digital twin of the omnidirectional robot with two active dual-wheel casters.",
    )
    parser.add_argument("--version", action="version", version=f"omnitwin {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if not info.name.startswith("_"):
            importlib.import_module(f"{__name__}.{info.name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except _UsageError as exc:
        print(f"{exc.prog}: error: {exc} (see {exc.prog} --help)", file=sys.stderr)
        return 2
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except CommandError as exc:
        print(f"omnitwin {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
