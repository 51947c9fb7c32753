"""omnitwin: a digital twin of the holonomic omnidirectional mobile robot with two active
dual-wheel caster assemblies (Yamada, Watanabe, Kiguchi, Izumi, Autonomous Robots 11, 2001).

The model layers are pure NumPy and know nothing of networking or viewing:

- :mod:`twin.params` Table 1's parameters;
- :mod:`twin.kinematics` Eqs 1-9;
- :mod:`twin.dynamics` the paper's direct and inverse models (Eqs 28, 32) and the
  first-principles model beside them;
- :mod:`twin.control` resolved acceleration control (Eqs 33-35);
- :mod:`twin.trajectory` desired trajectories, the paper's and a small library;
- :mod:`twin.sim` the sampled-data simulator and the paper's scenarios;
- :mod:`twin.hardware` the prototype's interface board (Eqs 37-49): D/A, drives, encoders,
  dead reckoning.

Around them, the service: :mod:`twin.protocol` (the Zenoh key space and its messages),
:mod:`twin.server` (the real-time loop), :mod:`twin.client`, :mod:`twin.bridge` (the
emulated board as a process of its own), :mod:`twin.viewer` (the browser scene),
:mod:`twin.recording` and :mod:`twin.replay` (MCAP), :mod:`twin.export` (viser recordings
for the web), and :mod:`twin.cli`.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("omnitwin")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0"

__all__ = ["__version__"]
