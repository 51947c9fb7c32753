"""Online estimation in a real server on loopback: the estimate converges to the plant's
parameters, is published on omnitwin/<id>/estimate and recorded, and can be adopted."""

from __future__ import annotations

import json

import pytest

from tests.serving import running_server, wait_for
from twin.cli import main
from twin.io.recorder import record_server
from twin.io.recording import open_recording
from twin.model.params import RobotParams
from twin.protocol import EstimateMessage, estimate_key
from twin.service import TwinClient
from twin.service.estimation import OnlineEstimation

PLANT = RobotParams(m=31.0, I=4.6)
"""A plant heavier than the controller believes (Table 1: m = 22 kg, I = 3.65 kg m^2)."""


@pytest.mark.timeout(120)
def test_the_estimate_is_published_recorded_and_adopted(tmp_path, capsys) -> None:
    path = tmp_path / "run.mcap"
    with running_server(scenario="table3", plant="exact", controller="exact", plant_params=PLANT, rate=0.0,
                        paused=True) as server:
        recorder = record_server(server, path)
        estimation = OnlineEstimation(server, listeners=[recorder.message]).start()
        client = TwinClient(server.config.listen[0], "robot0")
        try:
            received = client.subscribe_estimate()
            client.resume()
            wait_for(lambda: estimation.published >= 600, timeout=60)
            msg = estimation.latest("robot0")
            got = dict(zip(msg.names, msg.theta))
            assert got["m"] == pytest.approx(PLANT.m, rel=0.02)
            assert got["I"] == pytest.approx(PLANT.I, rel=0.05)
            assert not msg.diverged
            first = received.get(10)
            assert isinstance(first, EstimateMessage) and first.names == msg.names
            reply, notes = client.adopt_estimate(10)  # while it runs: estimates keep coming
            assert reply["ok"], reply
            assert client.info()["controller"]["params"]["m"] == pytest.approx(PLANT.m, rel=0.02)
            assert any("mx" in n for n in notes)  # the c.g. offset has no place in Table 1
            assert main(["adopt", "--connect", server.config.listen[0], "--timeout", "10"]) == 0
            assert "robot0's controller now has" in capsys.readouterr().out
        finally:
            client.close()
            estimation.close()
    recorder.close()
    assert estimation.error is None
    rec = open_recording(path)
    recorded = [r for r in rec.records(keys=[estimate_key("robot0")])]
    assert len(recorded) >= 600
    assert EstimateMessage.from_json(json.dumps(recorded[-1].data)).updates >= 600


@pytest.mark.timeout(120)
def test_a_served_machine_with_a_payload_off_centre_is_estimated() -> None:
    from tests.learn.emulate import random_payload
    from twin.model.machine import MachineModel

    machine = random_payload(20261220)
    with running_server(scenario="figure8", plant="exact", controller="exact", machine=machine, rate=0.0,
                        paused=True, zenoh=False) as server:
        assert server.info("robot0")["plant"]["machine"] == machine.to_dict()
        estimation = OnlineEstimation(server).start()
        try:
            server.submit("robot0", "resume").result(5)
            wait_for(lambda: estimation.published >= 500, timeout=60)
        finally:
            estimation.close()
    truth = dict(zip(("m", "mx", "my", "I"), MachineModel(RobotParams(), machine).theta[:4]))
    got = dict(zip(estimation.latest("robot0").names, estimation.latest("robot0").theta))
    for name in ("m", "mx", "my"):
        assert got[name] == pytest.approx(truth[name], abs=0.02 * truth["m"]), name


@pytest.mark.timeout(180)
def test_serve_with_the_adaptive_controller_tracks_a_machine_it_does_not_know() -> None:
    import numpy as np

    from tests.learn.emulate import random_payload
    from twin.model.machine import MachineModel

    machine = random_payload(20261221)
    errors = {}
    for controller in ("exact", "adaptive"):
        seen: list[np.ndarray] = []
        with running_server(scenario="figure8", plant="exact", controller=controller, machine=machine, rate=0.0,
                            paused=True, duration=20.0, zenoh=False) as server:
            server.add_observer(lambda snap, seen=seen: seen.append(np.array(snap.sample.e[0])))
            assert server.info("robot0")["controller"]["model"] == controller
            server.submit("robot0", "resume").result(5)
            assert server.wait(120)
            if controller == "adaptive":
                theta = np.atleast_2d(server._fleet.sim.controller.model.theta)
                assert theta[0, 0] == pytest.approx(MachineModel(RobotParams(), machine).theta[0], rel=0.02)
        e = np.array(seen)
        errors[controller] = float(np.hypot(e[len(e) // 2:, 0], e[len(e) // 2:, 1]).max())
    assert errors["adaptive"] <= errors["exact"] / 10, errors


@pytest.mark.timeout(60)
def test_adopt_without_an_estimating_server_says_so(capsys) -> None:
    with running_server(scenario="table3", rate=1.0) as server:
        assert main(["adopt", "--connect", server.config.listen[0], "--timeout", "5"]) == 2
    assert "is the server run with --estimate?" in capsys.readouterr().err
