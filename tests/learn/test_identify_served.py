"""Identification from a real hardware-mode recording: ``omnitwin serve --mode hardware``'s
server and ``omnitwin bridge`` on loopback, lockstep, recorded, then ``omnitwin identify
--from counts`` on the file. The plant is heavier than the controller believes by a payload
drawn at random (seeded) and sitting at O (the server's plant has no c.g. offset)."""

from __future__ import annotations

import pytest

from tests.hardware.test_bridge import _bridge_ready, _hardware_server, bridge_process
from tests.serving import wait_for
from twin.cli import main
from twin.io.learning import series_from_counts
from twin.io.recorder import record_server
from twin.io.recording import open_recording
from twin.learn.batch import identify
from twin.model.params import RobotParams

from .emulate import random_payload

SEED = 20261219


@pytest.mark.timeout(240)
def test_m_and_I_from_the_counts_of_a_served_hardware_run(tmp_path, capsys) -> None:
    payload = random_payload(SEED)
    nominal = RobotParams()
    plant = nominal.replace(m=nominal.m + payload.payload_mass, I=nominal.I + payload.payload_inertia)
    path = tmp_path / "hardware.mcap"
    with _hardware_server(duration=30.0, plant="exact", controller="exact", plant_params=plant) as server, \
            bridge_process(server.config.listen[0]) as bridge:
        recorder = record_server(server, path)
        recorder.listen(server.session, server.robot_ids)
        try:
            wait_for(lambda: _bridge_ready(server), 60, what="the bridge")
            server.submit("robot0", "resume").result(5)
            assert server.wait(180)
        finally:
            recorder.close()
        assert bridge.poll() is None
    rec = open_recording(path)
    result = identify(series_from_counts(rec, "robot0", nominal), nominal)
    for name, truth, bound in (("m", plant.m, 0.05), ("I", plant.I, 0.10)):
        error = result.value(name) - truth
        with capsys.disabled():
            print(f"\n{name}: truth {truth:.6g}, estimate {result.value(name):.6g} +- {result.error(name):.3g}")
        assert abs(error) <= bound * truth, (name, result.value(name), truth)
        assert abs(error) <= 3 * result.error(name), (name, error, result.error(name))
    assert main(["identify", str(path), "--from", "counts"]) == 0
    assert "periods of counts" in capsys.readouterr().out
