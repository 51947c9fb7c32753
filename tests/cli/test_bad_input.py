"""Every option of every subcommand, given bad values: a one-line error that names it, exit 2.

The walk reads the parser itself, so an option added later is walked too, and one added
without a converter (``type=``) or ``choices`` fails :func:`test_every_option_is_checked`
unless it is listed in :data:`CHECKED_AT_START` with the reason it is checked later.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from twin.cli import build_parser, main

REPO = Path(__file__).resolve().parents[2]
A_FILE = str(REPO / "pyproject.toml")

BAD_VALUES: dict[str, tuple[str, ...]] = {
    "number": ("x", "nan", "1e999", "-1"),
    "integer": ("x", "1.5", "-1", "99999999999999999999x"),
    "Kp": ("x", "0", "-1", "1e12", "nan"),
    "Kv": ("x", "0", "-1", "1e12", "inf"),
    "file name": (f"{A_FILE}/inside-a-file.csv",),
    "figure_file": ("x.txt", f"{A_FILE}/x.png"),
    "folder": (A_FILE,),
    "existing_folder": ("/nonexistent-omnitwin-folder",),
    "input_file": ("/nonexistent-omnitwin-file.toml", str(REPO)),
    "scenario_name": ("table4", ""),
    "scenario_or_recording": ("table4", "/nonexistent-omnitwin.mcap"),
    "endpoint": ("localhost:7447", "tcp/127.0.0.1:99999", "tcp/127.0.0.1"),
    "robot_id": ("a/b", "", "-x", "x" * 65),
    "robot_ids": ("a,a", "a,,b", "ok,a/b"),
    "role": ("admin", "bridge-a/b", "bridge-"),
    "hosts": ("a b", "-x", "a,,b"),
    "ip_address": ("localhost", "1.2.3", ""),
    "absolute_path": ("relative/path",),
    "viewer_token": ("short", "has a space", ""),
    "origin": ("evil.com", "ftp://evil.com", "http://x/path"),
    "timed_file": ("x", "5", f"-1:{A_FILE}", "1:/nonexistent-omnitwin-file.toml", f"nan:{A_FILE}"),
}
"""Values each converter (named as argparse names it) must refuse."""

PORT_OPTIONS = {"--port", "--viewer-port", "--foxglove-port"}
OUTPUT_SUFFIXES = {"--out": "x.bogus", "--record": "x.bogus"}

CHECKED_AT_START = {
    ("serve", "--viewer-host"): "the viewer's address is checked before anything starts (serve: check_viewer_address)",
    ("replay", "--viewer-host"): "as serve",
    ("web", "--host"): "bound before serving; a bind error is a one-line error",
}
"""Options without a converter, and why: their value is checked when the command starts,
before any work, with a one-line error (walked below with a bad value too)."""

START_BAD = {"--viewer-host": "::2", "--host": "::2"}
"""A bad value for each option of :data:`CHECKED_AT_START`: an address not on this machine."""

POSITIONALS = {"simulate": ["table3"], "compare": ["table3"], "export": ["table3"], "replay": [A_FILE],
               "convert": [A_FILE, "/tmp/omnitwin-never-written.mcap"],
               "secure init": ["/tmp/omnitwin-never-written"], "secure config": [str(REPO)],
               "identify": [A_FILE], "adapt": ["figure8"]}
"""What the subcommands need besides the option under test."""

POSITIONALS_BEFORE = {("convert", "out"): [A_FILE]}
"""Good values of the positionals before a positional under test."""

POSITIONAL_NAMES = {("convert", "recording"): "recording", ("convert", "out"): "out"}
"""The name a positional's error gives, where it is not the subcommand's usual one."""


def _subcommands(parser: argparse.ArgumentParser | None = None, prefix: str = "") -> dict[str, argparse.ArgumentParser]:
    """Every (sub)subcommand's parser by its words (``"secure init"``)."""
    parser = parser or build_parser()
    found: dict[str, argparse.ArgumentParser] = {}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                words = f"{prefix} {name}".strip()
                nested = _subcommands(sub, words)
                found.update(nested or {words: sub})
    return found


def _options() -> list[tuple[str, argparse.Action]]:
    return [(name, action) for name, parser in _subcommands().items() for action in parser._actions
            if not isinstance(action, argparse._HelpAction) and action.nargs != 0
            and not isinstance(action, argparse._SubParsersAction)]


def _cases() -> list[tuple[str, str | tuple[str], str]]:
    """(subcommand, option or (dest,) for a positional, bad value)."""
    cases = []
    for name, action in _options():
        option = action.option_strings[0] if action.option_strings else None
        kind = getattr(action.type, "__name__", None)
        values: list[str] = []
        if action.choices is not None:
            values.append("bogus")
        if kind in BAD_VALUES:
            values.extend(BAD_VALUES[kind])
        if option in PORT_OPTIONS:
            values.extend(["-1", "65536", "99999"])
        if kind == "file name" and option in OUTPUT_SUFFIXES:
            values.append(OUTPUT_SUFFIXES[option])
        if (name, option) in CHECKED_AT_START:
            values.append(START_BAD[option])
        cases.extend((name, option or (action.dest,), value) for value in values)
    return cases


def test_every_option_is_checked():
    unchecked = [f"{name} {action.option_strings[0] if action.option_strings else action.dest}"
                 for name, action in _options()
                 if action.choices is None and getattr(action.type, "__name__", None) not in BAD_VALUES
                 and not (action.option_strings and action.option_strings[0] in PORT_OPTIONS)
                 and (name, action.option_strings[0] if action.option_strings else None) not in CHECKED_AT_START]
    assert not unchecked, f"options taken as free text, never checked: {unchecked}"


@pytest.mark.timeout(120)
def test_every_bad_value_is_a_one_line_error_with_exit_2(capsys):
    failures = []
    cases = _cases()
    assert len(cases) > 100
    for name, option, value in cases:
        positionals = POSITIONALS.get(name, [])
        words = name.split()
        if isinstance(option, tuple):  # a positional: the ones before it good, this one bad
            (dest,) = option
            argv = [*words, *POSITIONALS_BEFORE.get((name, dest), []), value]
            named = POSITIONAL_NAMES.get((name, dest)) or {
                "replay": "recording", "secure init": "DIR", "secure config": "DIR",
                "secure issue": "DIR", "identify": "RUN.mcap"}.get(name, "scenario")
        else:
            argv = [*words, *positionals, option, value]
            named = option
        code = main(argv)
        err = capsys.readouterr().err.strip()
        if code != 2 or "\n" in err or "Traceback" in err or not err.startswith("omnitwin") or named not in err:
            failures.append(f"{argv}: exit {code}, stderr {err!r}")
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("argv,message", [
    (["simulate", "table3", "--plot", "x.txt"], "--plot: x.txt: the file name must end with one of .png, .pdf, .svg, "),
    (["web", "--port", "99999"], "--port: must be at most 65535, got 99999"),
    (["serve", "--viewer-port", "99999"], "--viewer-port: must be at most 65535, got 99999"),
    (["replay", A_FILE, "--viewer-port", "-1"], "--viewer-port: must be at least 0, got -1"),
    (["simulate", "table3", "--kp", "1e12"], "--kp: must be at most 10000, got 1e12"),
    (["serve", "--spacing", "-1"], "--spacing: must be at least 0, got -1"),
    (["serve", "--substeps", "100000000"], "--substeps: must be at most 100, got 100000000"),
    (["simulate", "table3", "--substeps", "101"], "--substeps: must be at most 100, got 101"),
    (["serve", "--robots", "100000000"], "--robots: must be at most 20000, got 100000000"),
    (["serve", "--scenario", "table4"], "--scenario: unknown scenario 'table4'; known: table2, table3, circle"),
    (["simulate", "table2", "--kp", "1", "2"], "--kp takes one value or three"),
    (["simulate", "table2", "--params", "/nonexistent/robot.toml"], "--params: no such file: /nonexistent/robot.toml"),
])
def test_the_error_says_what_is_wrong(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
