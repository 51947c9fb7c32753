"""The simulator: plant and controller on one sampled clock, headless, one robot or a fleet.

- :mod:`twin.sim.fields`: the table of a tick's fields, and :class:`Sample`;
- :mod:`twin.sim.simulation`: :class:`Simulation` (zero-order hold, RK4 with substeps, two
  backends);
- :mod:`twin.sim.compiled`: the same equations compiled with Numba for the hot loop;
- :mod:`twin.sim.runs`: :class:`Run` and :func:`run`, a recorded run and its CSV;
- :mod:`twin.sim.scenarios`: the paper's Section 6 conditions and :func:`build`;
- :mod:`twin.sim.compare`: one scenario on the paper's plant and on the exact plant.
"""

from twin.sim.fields import TICK_ARRAYS, Sample
from twin.sim.runs import CSV_COLUMNS, Run, run
from twin.sim.scenarios import SCENARIOS, Scenario, ScenarioError, build, scenario
from twin.sim.simulation import BACKENDS, Simulation

__all__ = [
    "BACKENDS",
    "CSV_COLUMNS",
    "SCENARIOS",
    "TICK_ARRAYS",
    "Run",
    "Sample",
    "Scenario",
    "ScenarioError",
    "Simulation",
    "build",
    "run",
    "scenario",
]
