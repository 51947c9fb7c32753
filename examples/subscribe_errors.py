"""Print a twin's tracking errors live, with nothing but Zenoh.

Start a twin (``omnitwin serve``), then:

    python examples/subscribe_errors.py                      # every robot on tcp/127.0.0.1:7447
    python examples/subscribe_errors.py --robot robot0 --count 100
    python examples/subscribe_errors.py --secure certs       # a twin served with --secure certs

This is a plain Zenoh subscriber on ``omnitwin/*/state``: the messages are JSON documents
(see docs/protocol.md), so any Zenoh client in any language reads them the same way; with
``--secure`` it shows the observer's certificate over TLS, as any Zenoh program can.
"""

from __future__ import annotations

import argparse
import json
import threading
from pathlib import Path

import zenoh


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--connect", default=None,
                        help="the twin's Zenoh endpoint (default: tcp/127.0.0.1:7447, tls/... with --secure)")
    parser.add_argument("--robot", default="*", help="a robot id, or * for every robot (default)")
    parser.add_argument("--secure", metavar="DIR", help="link over TLS with the certificates in DIR (omnitwin "
                                                         "secure init), as plain Zenoh does it")
    parser.add_argument("--role", default="observer", help="the certificate to show with --secure (default: observer)")
    parser.add_argument("--count", type=int, default=0, help="stop after this many messages (default: never)")
    args = parser.parse_args()

    conf = zenoh.Config()
    connect = args.connect or ("tls/127.0.0.1:7447" if args.secure else "tcp/127.0.0.1:7447")
    conf.insert_json5("mode", '"client"' if args.secure else '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps([connect]))
    if args.secure:  # TLS with mutual authentication: the CA, this role's certificate and key
        d = Path(args.secure)
        conf.insert_json5("transport/link/tls", json.dumps({
            "root_ca_certificate": str(d / "ca.pem"), "enable_mtls": True,
            "connect_certificate": str(d / f"{args.role}.pem"), "connect_private_key": str(d / f"{args.role}-key.pem"),
        }))
    else:
        conf.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")

    done = threading.Event()
    seen = 0

    def on_state(sample: zenoh.Sample) -> None:
        nonlocal seen
        if done.is_set():
            return
        s = json.loads(sample.payload.to_bytes())
        ex, ey, ephi = s["e"]
        print(f"{s['robot']:>10} t = {s['t']:8.2f} s   e_x = {ex:+.3e} m   e_y = {ey:+.3e} m   "
              f"e_phi = {ephi:+.3e} rad   {'running' if s['running'] else 'paused'}", flush=True)
        seen += 1
        if args.count and seen >= args.count:
            done.set()

    with zenoh.open(conf) as session:
        session.declare_subscriber(f"omnitwin/{args.robot}/state", on_state)
        try:
            while not done.wait(0.2):
                pass
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
