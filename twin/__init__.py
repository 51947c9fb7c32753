"""omnitwin: a digital twin of the holonomic omnidirectional mobile robot with two active
dual-wheel caster assemblies (Yamada, Watanabe, Kiguchi, Izumi, Autonomous Robots 11, 2001).

The model layers are pure NumPy and know nothing of networking or viewing:

- :mod:`twin.params` Table 1's parameters;
- :mod:`twin.kinematics` Eqs 1-9;
- :mod:`twin.dynamics` the paper's direct and inverse models (Eqs 28, 32) and the
  first-principles model beside them;
- :mod:`twin.control` resolved acceleration control (Eqs 33-35);
- :mod:`twin.trajectory` desired trajectories, the paper's and a small library;
- :mod:`twin.sim` the sampled-data simulator and the paper's scenarios.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("omnitwin")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0"

__all__ = ["__version__"]
