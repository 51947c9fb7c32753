"""The browser twin: a viser scene of the fleet, a control panel and live plots.

>>> from twin.viewer import Viewer, ViewerConfig
>>> viewer = Viewer(twin_server, ViewerConfig(port=8080)).start()   # doctest: +SKIP
>>> viewer.url                                                     # doctest: +SKIP
'http://127.0.0.1:8080'

:class:`Viewer` follows any :class:`twin.service.Twin` (the live server or a replay); the parts are usable alone:
:class:`FleetScene` (the 3D scene, :mod:`twin.viewer.scene`), :class:`ControlPanel` (the
GUI, :mod:`twin.viewer.gui`) and :class:`LivePlots` (:mod:`twin.viewer.plots`).
"""

from twin.viewer.app import Viewer, ViewerConfig, ViewerError, check_address
from twin.viewer.gui import ControlPanel
from twin.viewer.plots import LivePlots, PlotHistory
from twin.viewer.scene import FleetScene, fleet_poses

__all__ = [
    "ControlPanel",
    "FleetScene",
    "LivePlots",
    "PlotHistory",
    "Viewer",
    "ViewerConfig",
    "ViewerError",
    "check_address",
    "fleet_poses",
]
