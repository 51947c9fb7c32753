"""Retune a twin's controller gains from outside, with the client library.

Start a twin (``omnitwin serve``, or ``--rate 0`` for a quick run), then:

    python examples/tune_gains.py --connect tcp/127.0.0.1:7447 --robot robot0

For each candidate pair (Kp, Kv) it puts the robot back at its start, runs a circle from
there for a few simulated seconds, and measures the RMS tracking error from the state
stream; then it keeps the best pair. It pauses the twin's clock to step it, so it is best run
against a twin of its own. Every command goes through ``twin.TwinClient``: a command
the twin refuses raises ``TwinClientError`` with the twin's own message.
"""

from __future__ import annotations

import argparse
import math

from twin import TwinClient, TwinClientError

CANDIDATES = [(1.0, 2.0), (4.0, 4.0), (16.0, 8.0), (36.0, 12.0)]  # (Kp [1/s^2], Kv [1/s]), critically damped


def rms_error(twin: TwinClient, kp: float, kv: float, seconds: float) -> float:
    """RMS of the position error [m] over a circle of ``seconds`` with gains Kp, Kv."""
    twin.pause()
    twin.reset()
    twin.gains(kp=kp, kv=kv)
    k0 = twin.trajectory("circle", radius=0.5, period=20.0, ramp=1.0)["k"]
    stream = twin.subscribe()
    periods = round(seconds / twin.info()["period"])
    twin.step(periods)
    errors = {}
    while len(errors) < periods:
        state = stream.get(timeout=10)
        if k0 < state.k <= k0 + periods:
            errors[state.k] = state.e[0] ** 2 + state.e[1] ** 2
    stream.close()
    return math.sqrt(sum(errors.values()) / len(errors))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--connect", default=None,
                        help="the twin's Zenoh endpoint (default: tcp/127.0.0.1:7447, tls/... with --secure)")
    parser.add_argument("--secure", metavar="DIR", help="join the secure profile with the certificates in DIR")
    parser.add_argument("--role", default="operator", help="the role to join as with --secure (default: operator)")
    parser.add_argument("--robot", default="robot0")
    parser.add_argument("--seconds", type=float, default=5.0, help="simulated seconds per candidate")
    parser.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for the twin and each reply")
    args = parser.parse_args()
    try:
        connect = args.connect or ("tls/127.0.0.1:7447" if args.secure else "tcp/127.0.0.1:7447")
        with TwinClient(connect=connect, robot=args.robot, timeout=args.timeout, secure=args.secure,
                        role=args.role) as twin:
            before = twin.info()["gains"]
            print(f"{args.robot}: gains now Kp = {before['kp']}, Kv = {before['kv']}")
            results = []
            for kp, kv in CANDIDATES:
                rms = rms_error(twin, kp, kv, args.seconds)
                results.append((rms, kp, kv))
                print(f"  Kp = {kp:5.1f}  Kv = {kv:5.1f}   RMS position error {rms:.3e} m")
            rms, kp, kv = min(results)
            twin.gains(kp=kp, kv=kv)
            twin.reset()
            twin.resume()
            print(f"{args.robot}: kept Kp = {kp:g}, Kv = {kv:g} (RMS {rms:.3e} m); the twin runs again")
    except TwinClientError as exc:
        print(f"tune_gains: {exc}")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
