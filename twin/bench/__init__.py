"""``omnitwin bench``: what the twin costs on this machine, measured, never asserted.

- :mod:`twin.bench.simulation`: the model calls, a control step, fleets, integration accuracy;
- :mod:`twin.bench.against_mujoco`: the twin and MuJoCo side by side, in the same run
  (:mod:`twin.bench.mujoco_robot` is the robot in MuJoCo; the optional extra ``bench``);
- :mod:`twin.bench.network`: the served twin over Zenoh (startup, latency, jitter, fleet sizes).
"""

from twin.bench.simulation import SECTIONS, machine, run

__all__ = ["SECTIONS", "machine", "run"]
