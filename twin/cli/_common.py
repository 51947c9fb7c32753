"""Argument helpers shared by the commands: option groups, and converters for argparse's ``type=``.

A converter turns the text of an option into its value or raises
``argparse.ArgumentTypeError``, so a bad value is reported by argparse before any work
starts, naming the option. What a value means beyond its form (a gain for the controller, a
rate for the clock) is checked once, by the library's own configs.
"""

from __future__ import annotations

import argparse
import contextlib
import ipaddress
import logging
import math
import os
import re
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from tqdm import tqdm

from twin.cli import CommandError
from twin.infra import SessionError, check_endpoint
from twin.model import trajectory
from twin.model.control import KP_MAX, KV_MAX
from twin.model.machine import Machine
from twin.model.models import MODELS
from twin.model.params import RobotParams
from twin.protocol import ProtocolError, check_robot_id
from twin.sim.scenarios import SCENARIOS
from twin.sim.simulation import SUBSTEPS_MAX

__all__ = [
    "LISTEN_ENV",
    "LOG_LEVELS",
    "RECORD_PROFILES",
    "SCENARIO_HELP",
    "SCENARIO_NAMES",
    "absolute_path",
    "add_foxglove_options",
    "add_gain_options",
    "add_log_level",
    "add_machine_options",
    "add_model_options",
    "add_record_profile",
    "add_secure_options",
    "check_viewer_address",
    "configure_logging",
    "count",
    "default_connect",
    "endpoint",
    "env_listen",
    "existing_folder",
    "figure_file",
    "folder",
    "gain",
    "gains",
    "hosts",
    "input_file",
    "ip_address",
    "load_machine",
    "load_params",
    "load_secure",
    "local_endpoint",
    "loopback_endpoint",
    "non_negative",
    "number",
    "origin",
    "output_file",
    "port",
    "positive",
    "progress",
    "robot_id",
    "robot_ids",
    "role",
    "run_with_progress",
    "scenario_name",
    "scenario_or_recording",
    "staged_progress",
    "start_foxglove",
    "stop_signals",
    "timed_file",
    "viewer_token",
    "warn_if_unlinked",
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

SCENARIO_NAMES = (*SCENARIOS, *(name for name in trajectory.TRAJECTORIES if name not in SCENARIOS))
SCENARIO_HELP = ("table2 or table3 (the paper's Section 6 runs), or a trajectory from rest: "
                 + ", ".join(name for name in trajectory.TRAJECTORIES if name not in SCENARIOS))


def scenario_name(text: str) -> str:
    """A converter to a scenario's name (:data:`SCENARIO_NAMES`)."""
    if text not in SCENARIO_NAMES:
        raise argparse.ArgumentTypeError(f"unknown scenario {text!r}; known: {', '.join(SCENARIO_NAMES)}")
    return text


def scenario_or_recording(text: str) -> str | Path:
    """A converter to a scenario's name, or to an MCAP recording (a ``.mcap`` file that exists)."""
    if text.lower().endswith(".mcap"):
        return input_file(text)
    try:
        return scenario_name(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"neither a scenario ({', '.join(SCENARIO_NAMES)}) nor a recording "
                                         f"(RUN.mcap): {text!r}") from None


def endpoint(text: str) -> str:
    """A converter to a Zenoh endpoint (``tcp/127.0.0.1:7447``)."""
    try:
        return check_endpoint(text)
    except SessionError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def robot_id(text: str) -> str:
    """A converter to a robot id (or a server name: the same rules)."""
    try:
        return check_robot_id(text)
    except ProtocolError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def role(text: str) -> str:
    """A converter to a role of the secure profile (:mod:`twin.infra.security`)."""
    from twin.infra import SecurityError
    from twin.infra.security import check_role

    try:
        return check_role(text)
    except SecurityError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def hosts(text: str) -> list[str]:
    """A converter of ``A,B,...`` to host names or IP addresses (a certificate's names)."""
    names = [part.strip() for part in text.split(",")]
    for name in names:
        if not re.fullmatch(r"[A-Za-z0-9]([A-Za-z0-9.-]{0,251}[A-Za-z0-9])?|[0-9A-Fa-f:.]+", name):
            raise argparse.ArgumentTypeError(f"not a host name or IP address: {name!r}")
    return names


def ip_address(text: str) -> str:
    """A converter to an IP address literal (an address to listen on: 127.0.0.1, ::1, 0.0.0.0)."""
    try:
        return str(ipaddress.ip_address(text.strip("[]")))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an IP address: {text!r}") from None


def absolute_path(text: str) -> str:
    """A converter to an absolute path, as another machine or a container sees it (not checked here)."""
    if not text.startswith("/"):
        raise argparse.ArgumentTypeError(f"must be an absolute path, got {text!r}")
    return text


def viewer_token(text: str) -> str:
    """A converter to a viewer token: 8 to 256 printable characters, no spaces."""
    if not (8 <= len(text) <= 256 and text.isprintable() and " " not in text):
        raise argparse.ArgumentTypeError("must be 8 to 256 printable characters without spaces")
    return text


def origin(text: str) -> str:
    """A converter to a web origin: ``http(s)://host[:port]``, no path."""
    if not re.fullmatch(r"https?://[A-Za-z0-9.\-\[\]:]+", text):
        raise argparse.ArgumentTypeError(f"not an origin (scheme://host[:port]): {text!r}")
    return text.rstrip("/").lower()


def add_secure_options(parser: argparse.ArgumentParser, default_role: str | None) -> None:
    """--secure DIR, and --role ROLE unless the command's role is fixed (``default_role`` None)."""
    parser.add_argument("--secure", type=existing_folder, metavar="DIR",
                        help="join the secure profile with the certificates in DIR (omnitwin secure init): TLS with "
                             "mutual authentication, endpoints tls/... (default tls/127.0.0.1:7447)")
    if default_role is not None:
        parser.add_argument("--role", type=role, default=None,
                            help=f"the role to join as with --secure (default: {default_role})")


def load_secure(args: argparse.Namespace, default_role: str) -> Any:
    """The :class:`twin.infra.Identity` of ``--secure``/``--role`` (None without ``--secure``),
    its files checked now: a CommandError naming the file that cannot be used."""
    if getattr(args, "secure", None) is None:
        return None
    from twin.infra import SecurityError, load_identity

    try:
        return load_identity(args.secure, getattr(args, "role", None) or default_role)
    except SecurityError as exc:
        raise CommandError(str(exc)) from None


LISTEN_ENV = "OMNITWIN_LISTEN"
"""The environment variable naming the endpoints ``serve`` listens on when no ``--listen`` (or
``--zenoh-config``) says otherwise, comma-separated; the tools that connect to the twin on
the same machine (``health``, ``ls``, ``bridge``) connect there by default. The container
image sets it, so that its health check follows the endpoint the twin is served on."""


def env_listen() -> list[str] | None:
    """The endpoints of :data:`LISTEN_ENV`, each checked, or None if it is unset or empty."""
    text = os.environ.get(LISTEN_ENV, "").strip()
    if not text:
        return None
    try:
        return [check_endpoint(part.strip()) for part in text.split(",") if part.strip()]
    except SessionError as exc:
        raise CommandError(f"{LISTEN_ENV}: {exc}") from None


_WILDCARD = re.compile(r"^(?P<proto>[a-z]+)/(?P<host>0\.0\.0\.0|\[::\])(?P<rest>:.*)$")


def local_endpoint(listen: str) -> str:
    """Where a process on this machine reaches an endpoint listened on: the wildcard address
    (``0.0.0.0``, ``[::]``) becomes loopback; any other endpoint is itself."""
    m = _WILDCARD.match(listen)
    if m is None:
        return listen
    return f"{m['proto']}/{'127.0.0.1' if m['host'] == '0.0.0.0' else '[::1]'}{m['rest']}"


def loopback_endpoint(endpoint: str) -> bool:
    """True if ``endpoint`` (``tcp/127.0.0.1:7447``) is on this machine's loopback only."""
    host = endpoint.partition("/")[2].rpartition(":")[0].strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a name: it may resolve anywhere


def default_connect(args: argparse.Namespace) -> list[str]:
    """``--connect`` as given; else the twin's endpoints on this machine from :data:`LISTEN_ENV`;
    else the server's default endpoint (TLS with ``--secure``)."""
    from twin.infra import DEFAULT_ENDPOINT, SECURE_ENDPOINT

    if args.connect:
        return list(args.connect)
    listen = env_listen()
    if listen:
        return [local_endpoint(ep) for ep in listen]
    return [SECURE_ENDPOINT if getattr(args, "secure", None) is not None else DEFAULT_ENDPOINT]


def stop_signals() -> tuple[threading.Event, Callable[[], None]]:
    """An event set by SIGINT or SIGTERM, and the function that puts back the handlers before.

    A long-running command waits on the event and, on every way out, calls the function after
    it has closed what it opened: a signal during the clean-up only sets the event again.
    """
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}

    def restore() -> None:
        for sig, handler in previous.items():
            signal.signal(sig, handler)

    return stop, restore


def robot_ids(text: str) -> list[str]:
    """A converter of ``A,B,...`` to distinct robot ids."""
    ids = [robot_id(part.strip()) for part in text.split(",")]
    if len(set(ids)) != len(ids):
        raise argparse.ArgumentTypeError(f"robot ids repeat: {text!r}")
    return ids


def input_file(text: str) -> Path:
    """A converter to the path of a file that exists."""
    path = Path(text)
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"no such file: {text}" if not path.exists() else f"not a file: {text}")
    return path


def folder(text: str) -> Path:
    """A converter to a folder that exists or can be made (its nearest existing parent is a
    folder this process may write into)."""
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"not a folder: {text}")
    parent = next(p for p in (path, *path.parents) if p.exists() or p == Path(p.anchor or "."))
    if not (parent.is_dir() and os.access(parent, os.W_OK)):
        raise argparse.ArgumentTypeError(f"cannot write into {parent} (for {text})")
    return path


def existing_folder(text: str) -> Path:
    """A converter to a folder that exists."""
    path = Path(text)
    if not path.is_dir():
        raise argparse.ArgumentTypeError(f"no such folder: {text}")
    return path


def output_file(*suffixes: str) -> Callable[[str], Path]:
    """A converter to a file to write, whose name ends with one of ``suffixes`` (any, if none
    is given) in a folder that exists or can be made."""
    def convert(text: str) -> Path:
        path = Path(text)
        if suffixes and path.suffix.lower() not in suffixes:
            wanted = suffixes[0] if len(suffixes) == 1 else "one of " + ", ".join(suffixes)
            raise argparse.ArgumentTypeError(f"{text}: the file name must end with {wanted}")
        if path.is_dir():
            raise argparse.ArgumentTypeError(f"{text} is a folder, not a file")
        try:
            folder(str(path.parent))
        except argparse.ArgumentTypeError as exc:
            raise argparse.ArgumentTypeError(f"cannot write {text}: {exc}") from None
        return path

    convert.__name__ = "file name"
    return convert


def figure_file(text: str) -> Path:
    """A converter to a figure's file name, in a format matplotlib writes (.png, .pdf, .svg ...)."""
    from matplotlib.backend_bases import FigureCanvasBase

    common = (".png", ".pdf", ".svg")
    formats = (*common, *(f".{e}" for e in sorted(FigureCanvasBase.get_supported_filetypes()) if f".{e}" not in common))
    return output_file(*formats)(text)


def gain(limit: float, name: str) -> Callable[[str], float]:
    """A converter to a gain: positive, at most ``limit``."""
    convert = number(0.0, limit, above=True)
    convert.__name__ = name
    return convert


LOG_LEVELS = ("debug", "info", "warning", "error")


def add_log_level(parser: argparse.ArgumentParser) -> None:
    """--log-level, for a long-running command (see :func:`configure_logging`)."""
    parser.add_argument("--log-level", default="info", choices=LOG_LEVELS,
                        help="the least severe log messages shown (default: info)")


class _PerSecond(logging.Filter):
    """At most one record a second from each logger under ``prefix`` (a library that logs one line
    per bad frame a peer sends, or per client gone), the next one saying how many were left out."""

    def __init__(self, prefix: str) -> None:
        super().__init__()
        self.prefix = prefix
        self._last: dict[str, float] = {}
        self._left_out: dict[str, int] = {}

    def filter(self, record: logging.LogRecord) -> bool:
        if not record.name.startswith(self.prefix):
            return True
        now = time.monotonic()
        if now - self._last.get(record.name, -math.inf) < 1.0:
            self._left_out[record.name] = self._left_out.get(record.name, 0) + 1
            return False
        self._last[record.name] = now
        left_out = self._left_out.pop(record.name, 0)
        if left_out:
            record.msg = f"{record.getMessage()} (and {left_out} more from {record.name} since the last one shown)"
            record.args = ()
        return True


def configure_logging(args: argparse.Namespace) -> None:
    """Log to stderr from ``args.log_level`` on: time, logger and level on every line; foxglove-sdk's
    own lines (one per bad frame or broken pipe of a client) at most once a second per logger."""
    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s %(name)s %(levelname)s: %(message)s")
    for handler in logging.getLogger().handlers:
        if not any(isinstance(f, _PerSecond) for f in handler.filters):
            handler.addFilter(_PerSecond("foxglove"))


def add_model_options(parser: argparse.ArgumentParser, adaptive: bool = False) -> None:
    """--plant, --controller, --params, --controller-params, --substeps (with ``adaptive``, the
    controller may be ``adaptive``: the exact model on the online estimate)."""
    models = sorted(MODELS)
    parser.add_argument("--plant", default="paper", choices=models, help="model that moves (default: paper)")
    controllers = [*models, "adaptive"] if adaptive else models
    parser.add_argument("--controller", default="paper", choices=controllers,
                        help="controller's model (default: paper)" + (
                            "; adaptive: the exact model with the parameters estimated online (certainty "
                            "equivalence, docs/learning.md), starting from --controller-params" if adaptive else ""))
    parser.add_argument("--params", type=input_file, metavar="TOML", help="plant parameters (default: the scenario's)")
    parser.add_argument("--controller-params", type=input_file, metavar="TOML",
                        help="controller parameters (default: the scenario's)")
    parser.add_argument("--substeps", type=number(1, SUBSTEPS_MAX, integer=True), default=1,
                        help=f"RK4 steps per sampling period (default: 1, at most {SUBSTEPS_MAX})")


def timed_file(text: str) -> tuple[float, Path]:
    """A converter to (time [s], file) from ``SECONDS:FILE``: a non-negative time, a file that exists."""
    seconds, sep, name = text.partition(":")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected SECONDS:FILE, got {text!r}")
    return non_negative(seconds), input_file(name)


def add_machine_options(parser: argparse.ArgumentParser) -> None:
    """--machine and --machine-change: what the plant carries beyond its parameters (a payload,
    friction: a [machine] table, docs/learning.md section 1), from the start and from a time on."""
    parser.add_argument("--machine", type=input_file, metavar="TOML",
                        help="the plant's payload and friction (a [machine] table; the controller does not know them)")
    parser.add_argument("--machine-change", type=timed_file, action="append", metavar="SECONDS:TOML",
                        help="from this time on the plant's payload and friction are those of TOML (a payload "
                             "picked up); may be repeated")


def load_machine(path: Path | None) -> Machine | None:
    if path is None:
        return None
    try:
        return Machine.from_toml(path)
    except (OSError, ValueError) as exc:
        raise CommandError(str(exc)) from None


def add_gain_options(parser: argparse.ArgumentParser) -> None:
    """--kp and --kv: one value for every axis or three (x, y, phi)."""
    parser.add_argument("--kp", type=gain(KP_MAX, "Kp"), nargs="+", metavar="K",
                        help=f"Kp [1/s^2]: one value or three (x y phi), above 0, at most {KP_MAX:g}")
    parser.add_argument("--kv", type=gain(KV_MAX, "Kv"), nargs="+", metavar="K",
                        help=f"Kv [1/s]: one value or three (x y phi), above 0, at most {KV_MAX:g}")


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
def progress(total: int, desc: str, unit: str = "step") -> Iterator[tqdm]:
    """A progress bar that shows itself only if the work takes more than a second."""
    with tqdm(total=total, desc=desc, unit=unit, delay=1.0, leave=False, dynamic_ncols=True) as bar:
        yield bar


@contextlib.contextmanager
def staged_progress(desc: str) -> Iterator[Callable[[str, int, int], None]]:
    """A callback ``(stage, done, total)`` that shows one progress bar per stage."""
    bars: dict[str, tqdm] = {}

    def update(stage: str, done: int, total: int) -> None:
        if stage not in bars:
            for bar in bars.values():
                bar.close()
            bars[stage] = tqdm(total=total, desc=f"{desc}: {stage}", delay=1.0, leave=False, dynamic_ncols=True)
        bars[stage].update(done - bars[stage].n)

    try:
        yield update
    finally:
        for bar in bars.values():
            bar.close()


def run_with_progress(sim, duration: float, desc: str, events: Sequence[tuple[float, Callable]] = ()):
    """:func:`twin.sim.run` with a progress bar (and its ``events``)."""
    from twin.sim import run

    steps = round(duration / sim.period)
    with progress(steps, desc) as bar:
        return run(sim, duration, progress=lambda k: bar.update(k - bar.n), events=events)


RECORD_PROFILES = ("foxglove", "ros2")
"""``--record-profile`` values (:data:`twin.io.recorder.PROFILES`, kept here so the CLI
parses without importing the recorder)."""


def add_record_profile(p: argparse.ArgumentParser) -> None:
    """``--record-profile``: what a recording holds (docs/recording.md)."""
    p.add_argument("--record-profile", choices=RECORD_PROFILES, default="foxglove",
                   help="foxglove: the twin's JSON channels and Foxglove's /tf, /scene and plot channels (the "
                        "default); ros2: a rosbag2 MCAP (ros2msg schemas, CDR) of the standard ROS 2 messages")


def add_foxglove_options(p: argparse.ArgumentParser) -> None:
    """``--foxglove-port`` and ``--foxglove-host``: the live Foxglove socket (docs/recording.md)."""
    f = p.add_argument_group("Foxglove")
    f.add_argument("--foxglove-port", type=port, metavar="PORT",
                   help="serve /tf, /scene, /trails and the plot channels live on Foxglove's websocket protocol on "
                        "this port (connect the Foxglove app to ws://HOST:PORT)")
    f.add_argument("--foxglove-host", type=ip_address, default="127.0.0.1", metavar="ADDRESS",
                   help="the address the Foxglove server listens on (default: 127.0.0.1, loopback only)")


def warn_if_unlinked(session: Any, connect: Sequence[str] | None, command: str) -> None:
    """Say so when a session told to ``connect`` is linked to nothing yet (Zenoh keeps trying in
    the background, silently)."""
    if not connect or session is None:
        return
    info = session.info
    if not list(info.peers_zid()) and not list(info.routers_zid()):
        logging.getLogger(f"twin.cli.{command}").warning(
            "nothing answers at %s yet; Zenoh keeps trying to connect in the background", ", ".join(connect))


def start_foxglove(twin: Any, args: argparse.Namespace, command: str) -> Any:
    """The live Foxglove socket on ``twin`` (:class:`twin.io.foxglove_live.FoxgloveLive`) with
    ``--foxglove-port``, else None; a port that cannot be taken is a CommandError."""
    if args.foxglove_port is None:
        return None
    from twin.io.foxglove_live import FoxgloveError, FoxgloveLive

    try:
        live = FoxgloveLive(twin, args.foxglove_host, args.foxglove_port).start()
    except FoxgloveError as exc:
        raise CommandError(str(exc)) from None
    print(f"omnitwin {command}: Foxglove on {live.url}", flush=True)
    if not ipaddress.ip_address(args.foxglove_host).is_loopback:
        logging.getLogger(f"twin.cli.{command}").warning(
            "the Foxglove server listens on %s: anyone who can reach it sees the twin (read-only)", args.foxglove_host)
    return live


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
        raise CommandError(f"--viewer-host {args.viewer_host} --viewer-port {args.viewer_port}: {exc}") from None
