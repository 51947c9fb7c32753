"""``omnitwin web``: serve web/ (the exported runs and viser's static client) locally."""

from __future__ import annotations

import argparse
import functools
import http.server
import signal
import socket
import threading
from pathlib import Path
from typing import ClassVar

from twin.cli import CommandError
from twin.cli._common import existing_folder, port


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "web", help="serve web/ locally: the exported runs in viser's static client",
        description="Serve the static web viewer: web/index.html lists the runs exported into web/runs/ and opens "
                    "each in viser's static client (web/client/, built on first use with viser-build-client).")
    p.add_argument("--dir", type=existing_folder, default=Path("web"), help="the folder to serve (default: web)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default: 127.0.0.1, this machine only)")
    p.add_argument("--port", type=port, default=8090, help="port (default: 8090; 0 picks a free one)")
    p.set_defaults(func=web)


class _Handler(http.server.SimpleHTTPRequestHandler):
    extensions_map: ClassVar[dict[str, str]] = {
        **http.server.SimpleHTTPRequestHandler.extensions_map,
        ".viser": "application/octet-stream", ".json": "application/json"}

    def log_message(self, format: str, *args: object) -> None:
        return  # quiet: one line per request drowns the URL


def web(args: argparse.Namespace) -> int:
    from twin.io.export import ensure_client, update_index

    root: Path = args.dir
    if not (root / "index.html").is_file():
        raise CommandError(f"{root} has no index.html: run from the repository's folder or pass --dir")
    try:
        (root / "runs").mkdir(exist_ok=True)
        update_index(root / "runs")
        ensure_client(root / "client")
    except (OSError, RuntimeError) as exc:
        raise CommandError(str(exc)) from None
    handler = functools.partial(_Handler, directory=str(root))
    try:
        family = socket.getaddrinfo(args.host, args.port, type=socket.SOCK_STREAM)[0][0]
        server_class = type("_Server", (http.server.ThreadingHTTPServer,), {"address_family": family})
        server = server_class((args.host, args.port), handler)
    except OSError as exc:
        raise CommandError(f"--host {args.host} --port {args.port}: cannot listen there: "
                           f"{getattr(exc, 'strerror', None) or exc}") from None
    host, port = server.server_address[:2]
    runs = len(list((root / "runs").glob("*.viser")))
    print(f"serving {root} at http://{host}:{port}/ ({runs} runs); Ctrl-C to stop", flush=True)
    stop = threading.Event()

    def on_signal(signum: int, frame: object) -> None:
        stop.set()

    previous = signal.signal(signal.SIGTERM, on_signal)
    thread = threading.Thread(target=server.serve_forever, name="omnitwin-web", daemon=True)
    thread.start()
    try:
        while not stop.wait(0.2):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        server.shutdown()
        server.server_close()
        signal.signal(signal.SIGTERM, previous)
    return 0
