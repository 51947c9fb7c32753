"""Drive the twin through the hardware-emulation bridge alone, as a program written for the prototype would.

This controller sees only what the prototype's PC saw (paper Section 5.2): encoder pulse
counts in, D/A voltages out. From the counts it dead-reckons the pose (Eqs 42-49 and Eq 6),
runs the resolved acceleration controller (Eqs 33-35) and turns its torques into voltages
(Eq 40). It never reads the twin's state; from the server it takes only what the prototype's
operator knew before the run: the sampling period and the robot's initial pose (Eq 48).

Run a server in hardware mode with its own controller off, a bridge, then this:

    omnitwin serve --mode hardware --external-controller --lockstep --paused --no-viewer
    omnitwin bridge --robot robot0
    python examples/external_controller.py --duration 20 --resume

With ``--lockstep`` the server waits for the bridge every period, so the run is as fast as
this program answers. It prints the dead-reckoned tracking error at the end.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from twin import TwinClient, TwinClientError
from twin.hardware.board import BoardParams
from twin.hardware.controller_link import BoardClient, BoardController
from twin.hardware.prototype import PrototypeController
from twin.model import trajectory
from twin.model.control import Gains, ResolvedAccelerationController
from twin.model.paper import PaperModel
from twin.model.params import RobotParams


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--connect", default=None,
                        help="the server's Zenoh endpoint (default: tcp/127.0.0.1:7447, tls/... with --secure)")
    parser.add_argument("--robot", default="robot0", help="robot id (default: robot0)")
    parser.add_argument("--trajectory", default="table3", help="what to track (default: table3, Section 6.2)")
    parser.add_argument("--duration", type=float, default=20.0, help="simulated seconds to drive (default: 20)")
    parser.add_argument("--resume", action="store_true", help="resume the server's clock once connected")
    parser.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for counts (default: 5)")
    parser.add_argument("--secure", metavar="DIR", help="join the secure profile with the certificates in DIR")
    parser.add_argument("--role", default=None,
                        help="the role to join as with --secure (default: controller-ROBOT; --resume also joins "
                             "as operator, the role that may send commands)")
    args = parser.parse_args(argv)
    connect = args.connect or ("tls/127.0.0.1:7447" if args.secure else "tcp/127.0.0.1:7447")
    role = args.role or f"controller-{args.robot}"

    try:
        twin = TwinClient(connect, args.robot, timeout=args.timeout, secure=args.secure, role=role)
        clock = twin if not (args.secure and args.resume) else TwinClient(
            connect, args.robot, timeout=args.timeout, secure=args.secure, role="operator")
    except TwinClientError as exc:
        print(f"external_controller: {exc}", file=sys.stderr)
        return 2
    with twin:
        info = twin.info()
        period = float(info["period"])
        q0 = np.array(info["initial"]["q0"])  # the pose the robot starts from (Eq 48)
        path = trajectory.make(args.trajectory)
        # Section 6.2's controller: Table 1's parameters, Kp = 1.69, Kv = 2.6.
        rac = ResolvedAccelerationController(PaperModel(RobotParams()), Gains(1.69, 2.6))
        program = BoardController(PrototypeController(rac, BoardParams(), period, q0))
        board = BoardClient(twin.session, args.robot, source="examples/external_controller.py")
        try:
            errors = []
            for n in range(round(args.duration / period)):
                counts = board.next(args.timeout)
                if counts is None:
                    print(f"external_controller: no counts within {args.timeout:g} s; is the bridge running?",
                          file=sys.stderr)
                    return 1
                if n == 0 and args.resume:  # the bridge is there and we hear it: start the clock
                    clock.resume()
                desired = path.sample(counts.t)
                volts = program.step(counts, desired.position, desired.velocity, desired.acceleration)
                board.write(counts.seq, volts)
                errors.append(desired.position - program.program.dead_reckoning.q[:3])
        finally:
            board.close()
            if clock is not twin:
                clock.close()
    e = np.abs(np.array(errors))
    print(f"drove {len(errors)} periods ({len(errors) * period:g} s) through the bridge; dead-reckoned "
          f"|e| max [{e[:, 0].max():.4f} m, {e[:, 1].max():.4f} m, {e[:, 2].max():.4f} rad], "
          f"final [{e[-1, 0]:.4f} m, {e[-1, 1]:.4f} m, {e[-1, 2]:.4f} rad]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
