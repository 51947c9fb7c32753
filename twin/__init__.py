"""omnitwin: a digital twin of the holonomic omnidirectional mobile robot with two active
dual-wheel caster assemblies (Yamada, Watanabe, Kiguchi, Izumi, Autonomous Robots 11, 2001).

The packages are layers, each knowing only those below it (checked in CI)::

    cli                      one module per command
    bench                    omnitwin bench
    io                       MCAP recordings, the recorder, replay, web export
    viewer                   the viser scene, panel and plots
    service                  the real-time server, its Zenoh front, the client, discovery
    learn | ros              identification, online estimation, adaptive control | ROS 2 on rmw_zenoh
    hardware                 the interface board, the prototype's PC side, the bridge process
    infra                    the one Zenoh layer
    protocol                 the key space and every message, validated (pure)
    plotting | assets        matplotlib figures | meshes of the robot
    sim                      the sampled-data simulator, scenarios, compiled kernels
    model                    the paper's model: params, kinematics, dynamics, control, trajectory

The names below are the library's front door; each is imported when first used, so
``import twin`` is cheap and the model never pulls in Zenoh or viser::

    from twin import RobotParams, PaperModel, build, run
    result = run(build("table3"), 60.0)
"""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version
from typing import Any

try:
    __version__ = version("omnitwin")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0"

_EXPORTS = {
    "RobotParams": "twin.model",
    "PaperModel": "twin.model",
    "ExactModel": "twin.model",
    "Gains": "twin.model",
    "ResolvedAccelerationController": "twin.model",
    "make_model": "twin.model",
    "Simulation": "twin.sim",
    "Run": "twin.sim",
    "build": "twin.sim",
    "run": "twin.sim",
    "scenario": "twin.sim",
    "TwinServer": "twin.service",
    "ServerConfig": "twin.service",
    "TwinClient": "twin.service",
    "TwinClientError": "twin.service",
    "Viewer": "twin.viewer",
    "ViewerConfig": "twin.viewer",
}

__all__ = ["__version__", *sorted(_EXPORTS)]


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'twin' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
