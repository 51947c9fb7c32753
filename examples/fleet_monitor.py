"""Watch a whole fleet through one message per period: the worst tracking error, live.

Start a fleet that publishes its fleet state, then watch it:

    omnitwin serve --robots 1000 --spacing 3 --state fleet --no-viewer
    python examples/fleet_monitor.py                   # the server named twin on tcp/127.0.0.1:7447
    python examples/fleet_monitor.py --count 20

Each message (``omnitwin/@fleet/<name>/state``, docs/protocol.md) holds every robot, so the
fleet-wide figures below are NumPy reductions over arrays of shape (N, 3).
"""

from __future__ import annotations

import argparse

import numpy as np

from twin import TwinClient, TwinClientError


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--connect", default=None,
                        help="the twin's Zenoh endpoint (default: tcp/127.0.0.1:7447, tls/... with --secure)")
    parser.add_argument("--secure", metavar="DIR", help="join the secure profile with the certificates in DIR")
    parser.add_argument("--role", default="observer", help="the role to join as with --secure (default: observer)")
    parser.add_argument("--server", default="twin", help="the server's --name (default: twin)")
    parser.add_argument("--count", type=int, default=0, help="stop after this many periods (default: never)")
    parser.add_argument("--every", type=int, default=50, help="print one period in this many (default: 50)")
    args = parser.parse_args()

    connect = args.connect or ("tls/127.0.0.1:7447" if args.secure else "tcp/127.0.0.1:7447")
    with TwinClient(connect=connect, wait=False, secure=args.secure, role=args.role) as client:
        stream = client.subscribe_fleet(server=args.server)
        seen = 0
        try:
            while not args.count or seen < args.count:
                try:
                    fleet = stream.get(timeout=5.0)
                except TwinClientError:
                    print(f"no fleet state from server {args.server!r} on {args.connect} within 5 s "
                          "(is it serving with --state fleet or both?)")
                    return 1
                seen += 1
                if (seen - 1) % args.every:
                    continue
                position = np.hypot(fleet.e[:, 0], fleet.e[:, 1])  # each robot's position error [m]
                worst = int(np.argmax(position))
                print(f"t = {fleet.t:8.2f} s  {len(fleet.robots)} robots  position error mean {position.mean():.3e} m, "
                      f"worst {position[worst]:.3e} m ({fleet.robots[worst]})  overruns {fleet.overruns}", flush=True)
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
