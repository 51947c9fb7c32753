"""The robot's model, from the paper: pure NumPy, no I/O, batched over a leading shape.

- :mod:`twin.model.params`: Table 1's parameters (:class:`RobotParams`);
- :mod:`twin.model.kinematics`: Eqs 1-9;
- :mod:`twin.model.dynamics`: the interface every dynamic model has (:class:`Model`);
- :mod:`twin.model.paper`: the paper's direct and inverse models, Eqs 28 and 32, in closed form;
- :mod:`twin.model.reference`: the paper's matrices, literally: the reference for the above;
- :mod:`twin.model.exact`: the machine from first principles (docs/exact-model.md);
- :mod:`twin.model.models`: the models by name (:data:`MODELS`, :func:`make_model`);
- :mod:`twin.model.control`: resolved acceleration control, Eqs 33-36;
- :mod:`twin.model.trajectory`: desired trajectories, the paper's Tables 2 and 3 and a library.
"""

from twin.model.control import GainError, Gains, ResolvedAccelerationController
from twin.model.dynamics import Model
from twin.model.exact import ExactModel
from twin.model.models import MODELS, make_model
from twin.model.paper import PaperModel
from twin.model.params import ParameterError, RobotParams

__all__ = [
    "MODELS",
    "ExactModel",
    "GainError",
    "Gains",
    "Model",
    "PaperModel",
    "ParameterError",
    "ResolvedAccelerationController",
    "RobotParams",
    "make_model",
]
