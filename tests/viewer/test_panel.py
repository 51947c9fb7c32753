"""The control panel shows the twin's values, as they are, and says why it refuses one.

The panel runs on a real viser server beside a real twin server (no Zenoh: the panel uses the
same ``submit`` path a Zenoh client's command takes). A user's edit is played by setting a
control and calling its callback with an event from a client, as viser does.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from tests.serving import free_port
from tests.waiting import wait_for
from twin.protocol.commands import DEFAULT_FRAME

USER = SimpleNamespace(client_id=7, client=None)
"""A GUI event from a browser (viser gives its client; None here: no notification to show).
The panel under test lets every browser drive (``may_drive``): which may is the gatekeeper's
business, tested in tests/viewer/test_access.py."""


@pytest.fixture
def twin():
    """A running TwinServer (one robot, table3) and its Viewer on a free port."""
    from twin.service.config import ServerConfig
    from twin.service.server import TwinServer
    from twin.viewer import Viewer, ViewerConfig

    server = TwinServer(ServerConfig(scenario="table3", zenoh=False)).start()
    try:
        viewer = Viewer(server, ViewerConfig(port=free_port(), info_interval=0.2)).start()
        try:
            viewer.panel.may_drive = lambda client_id: True
            yield server, viewer.panel
        finally:
            viewer.stop()
    finally:
        server.stop()


@pytest.mark.timeout(30)
def test_gains_outside_the_old_slider_range_show_as_they_are(twin):
    server, panel = twin
    assert server.submit("robot0", "gains", {"kp": [40.0, 100.0, 1.69], "kv": [13.0, 20.0, 2.6]}).result(5)["ok"]
    wait_for(lambda: [h.value for h in panel.kp] == [40.0, 100.0, 1.69] and panel.kv[1].value == 20.0,
             what=lambda: f"Kp {[h.value for h in panel.kp]} in the panel")
    # The loop figures are the twin's: ω_n = sqrt(40), ζ = 13 / (2 sqrt(40)), and the sampled loop's.
    wait_for(lambda: panel.loop_text[0].content.startswith("ω_n = 6.32 rad/s, ζ = 1.03; sampled at T = 20 ms: ζ = "),
             what=lambda: f"the loop figures from Kp 40 (shows {panel.loop_text[0].content!r})")


@pytest.mark.timeout(30)
def test_a_refused_gain_goes_back_to_the_twins_value_and_says_why(twin):
    server, panel = twin
    before = server.info("robot0")["gains"]
    panel.kp[0].value = -5.0  # typed: the input takes it, the twin decides
    panel._send_gains(USER)
    wait_for(lambda: panel.refusal.visible, what="the refusal line")
    assert panel.refusal.content.startswith("**gains refused**: kp[0]: must be a number in (0, 10000]")
    wait_for(lambda: panel.kp[0].value == before["kp"][0], what=lambda: f"Kp x back at {before['kp'][0]}")
    assert server.info("robot0")["gains"] == before
    # Gains the sampled loop cannot hold at T = 20 ms: refused with the reason, shown.
    panel.kp[1].value, panel.kv[1].value = 100.0, 0.5
    panel._send_gains(USER)
    wait_for(lambda: "unstable at T = 0.02 s" in panel.refusal.content,
             what=lambda: f"the sampled-loop refusal (shows {panel.refusal.content!r})")
    wait_for(lambda: (panel.kp[1].value, panel.kv[1].value) == (before["kp"][1], before["kv"][1]),
             what="Kp y and Kv y back at the twin's values")
    # An accepted command of the same verb ends the refusal.
    panel.kp[0].value = 2.0
    panel._send_gains(USER)
    wait_for(lambda: not panel.refusal.visible and server.info("robot0")["gains"]["kp"][0] == 2.0,
             what="the refusal line gone after Kp x = 2 was applied")


@pytest.mark.timeout(30)
def test_a_refused_real_time_factor_and_parameter_go_back(twin):
    server, panel = twin
    panel.rate.value = 1e-4
    panel._edit(USER, "rate", "rate", {"factor": float(panel.rate.value)})
    wait_for(lambda: "factor: must be 0 (as fast as possible) or between 0.01 and 1000" in panel.refusal.content,
             what=lambda: f"the rate refusal (shows {panel.refusal.content!r})")
    wait_for(lambda: panel.rate.value == 1.0, what="the real-time factor back at 1")
    m = server.info("robot0")["plant"]["params"]["m"]
    panel.params["plant"]["m"].value = -3.0
    panel._send_params(USER, "plant")
    wait_for(lambda: "m: must be a number between 0.1 and 10000" in panel.refusal.content,
             what=lambda: f"the mass refusal (shows {panel.refusal.content!r})")
    wait_for(lambda: panel.params["plant"]["m"].value == m, what=f"the plant's m back at {m}")


@pytest.mark.timeout(30)
def test_picking_a_trajectory_starts_it_where_the_robot_is(twin):
    server, panel = twin
    assert server.submit("robot0", "trajectory", {"name": "circle", "frame": "world"}).result(5)["ok"]
    wait_for(lambda: panel.trajectory.value == "circle" and panel.frame.value == "world",
             what="the world-frame circle shown")
    panel.trajectory.value = "figure8"  # picked by a user: the command's default start, as over Zenoh
    panel._pick_trajectory(USER)
    assert panel.frame.value == DEFAULT_FRAME == "robot"
    panel._send_trajectory(USER)
    wait_for(lambda: server.info("robot0")["trajectory"]["name"] == "figure8", what="figure8 tracked")
    assert server.info("robot0")["trajectory"]["frame"] == "robot"


def test_charts_pick_the_si_scale_that_keeps_ticks_readable():
    from twin.viewer.plots import si_scale

    assert si_scale(np.array([0.004, -0.0002])) == (1e-3, "m")  # 4 mm
    assert si_scale(np.array([[2e-5, np.nan], [-3e-6, 0.0]])) == (1e-6, "µ")  # 20 µm
    assert si_scale(np.array([1.5])) == (1.0, "")
    assert si_scale(np.array([3e-13])) == (1e-9, "n")  # below nano: nano, not a tick of "0"
    assert si_scale(np.zeros(3)) == (1.0, "") and si_scale(np.array([])) == (1.0, "")
    # Near a boundary the current scale holds: 0.9 mm stays in mm, 0.4 mm goes to µm.
    assert si_scale(np.array([9e-4]), current=1e-3) == (1e-3, "m")
    assert si_scale(np.array([4e-4]), current=1e-3) == (1e-6, "µ")
    assert si_scale(np.array([1.5e-3]), current=1e-6) == (1e-6, "µ") and si_scale(np.array([3e-3]), 1e-6)[1] == "m"


def test_the_error_chart_shows_sub_millimetre_errors_in_micrometres(viser_server):
    from twin.viewer.plots import LivePlots

    plots = LivePlots(viser_server.gui, window=1.0, period=0.02)
    for k in range(20):
        plots.push(0.02 * k, np.array([3e-5, -1e-5, 2e-5]) * (1 - k / 40), np.full(4, 0.2), np.zeros(5))
    plots.refresh()
    assert [s["label"] for s in plots.errors.series] == ["t [s]", "e_x [µm]", "e_y [µm]", "e_phi [µrad]"]
    assert plots.errors.axes[1]["label"] == "µm, µrad"
    np.testing.assert_allclose(plots.errors.data[1][0], 30.0)  # 3e-5 m drawn as 30 µm
    assert [s["label"] for s in plots.torques.series][1] == "u_r1 [mN m]"
    np.testing.assert_allclose(plots.torques.data[1], 200.0)
    np.testing.assert_allclose(plots.errors.data[0], 0.02 * np.arange(20))  # time as it was


@pytest.fixture
def viser_server():
    import viser

    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        yield server
    finally:
        server.stop()
