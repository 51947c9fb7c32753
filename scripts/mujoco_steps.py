"""The MJCF's accuracy at other MuJoCo steps and friction cones (docs/performance.md, "The MJCF").

Replays the torques of the exact plant's Table 3 run (16 RK4 substeps, 60 s) open loop in
MuJoCo at each step that divides the 20 ms period, with the MJCF's elliptic cone and with
MuJoCo's defaults (pyramidal cone, impratio 1), and prints the largest position error.

    .venv/bin/python scripts/mujoco_steps.py
"""

from __future__ import annotations

import argparse

import numpy as np

from twin import sim
from twin.bench import mujoco_robot
from twin.bench.mujoco_robot import MujocoRobot

STEPS = (0.002, 0.004, 0.005, 0.01)
CONES = {"elliptic cone, impratio 10 (the MJCF's)": None,
         "pyramidal cone, impratio 1 (MuJoCo's defaults)": 'cone="pyramidal" impratio="1"'}


def main() -> None:
    reference = sim.run(sim.build("table3", plant="exact", substeps=16), 60.0)
    written = mujoco_robot.mjcf
    try:
        for cone, option in CONES.items():
            if option is not None:  # this script's process only: the robot built with other options
                mujoco_robot.mjcf = lambda params, timestep, option=option: written(params, timestep).replace(
                    'cone="elliptic" impratio="10"', option)
            for step in STEPS:
                robot = MujocoRobot(timestep=step)
                robot.put(reference.q[0], reference.xv[0])
                poses = robot.replay(reference.u[:-1], reference.period)
                error = np.hypot(*(poses[:, :2] - reference.q[:, :2]).T).max()
                print(f"{cone}, step {step * 1e3:g} ms: largest position error over 60 s {error * 1e3:.2f} mm",
                      flush=True)
    finally:
        mujoco_robot.mjcf = written


if __name__ == "__main__":
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    main()
