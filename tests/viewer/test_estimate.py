"""The viewer's estimate tab: the online estimate's table, the residual's chart, the divergence
flag and "Adopt estimate", on a real twin server (in-process) with online estimation."""

from __future__ import annotations

import pytest

from tests.serving import free_port, wait_for
from twin.protocol import EstimateMessage
from twin.viewer.estimate import EstimateHistory, estimate_table


def _message(k: int, t: float, diverged: bool = False) -> EstimateMessage:
    return EstimateMessage(k, k, t, ["m", "I"], [30.0, 4.0], [0.1, 0.2], [22.0, 3.65], (0.1, -0.2, 0.03), 2.0,
                           diverged, k)


def test_the_history_is_a_window_that_skips_repeats_and_restarts() -> None:
    h = EstimateHistory(window=1.0, period=0.1)
    assert h.push(_message(1, 0.1)) and not h.push(_message(1, 0.1))
    for k in range(2, 30):
        h.push(_message(k, 0.1 * k, diverged=k == 25))
    data = h.arrays()
    assert len(data) == h.capacity == 11 and data[-1, 0] == pytest.approx(2.9) and data[:, 4].sum() == 1
    h.push(_message(1, 0.1))  # time went back: a restart
    assert len(h) == 1
    assert "| m [kg] | 22 | 30 | 0.1 |" in estimate_table(_message(1, 0.1))


@pytest.mark.timeout(120)
def test_the_tab_follows_the_estimate_flags_a_payload_and_adopts_it() -> None:
    from twin.model.params import RobotParams
    from twin.service.config import ServerConfig
    from twin.service.estimation import OnlineEstimation
    from twin.service.server import TwinServer
    from twin.viewer import Viewer, ViewerConfig

    server = TwinServer(ServerConfig(scenario="table3", plant="exact", controller="exact", rate=10.0,
                                     zenoh=False)).start()
    estimation = OnlineEstimation(server).start()
    try:
        viewer = Viewer(server, ViewerConfig(port=free_port(), info_interval=0.2), estimation.latest).start()
        try:
            tab = viewer.estimate_panel
            wait_for(lambda: "m [kg]" in tab.table.content and "explains" in tab.flag.content, timeout=30,
                     what="the estimate's table")
            nominal = RobotParams()
            viewer.panel.payload.value = 12.0
            viewer.panel.add_payload.value = True  # the plant gets heavier; the controller does not know
            wait_for(lambda: server.info("robot0")["plant"]["params"]["m"] == nominal.m + 12.0, what="the payload")
            wait_for(lambda: "diverged" in tab.flag.content, timeout=30, what="the divergence flag")  # shown once seen
            wait_for(lambda: abs(dict(zip(estimation.latest("robot0").names,
                                          estimation.latest("robot0").theta))["m"] - (nominal.m + 12.0)) < 0.2,
                     timeout=30, what="the payload estimated")
            tab.button.value = True  # "Adopt estimate"
            wait_for(lambda: abs(server.info("robot0")["controller"]["params"]["m"] - (nominal.m + 12.0)) < 0.3,
                     timeout=30, what="the controller given the estimate")
        finally:
            viewer.stop()
    finally:
        estimation.close()
        server.stop()
    assert estimation.error is None
