"""Velocity mode end to end: velocity commands over a real Zenoh session drive the robot at the
commanded body velocity, the deadman brings it to rest, and the mode is in the state."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest

from tests.serving import running_server
from tests.waiting import wait_for
from twin.service.client import TwinClient, TwinClientError

pytestmark = pytest.mark.timeout(120)

T = 0.02


@pytest.fixture(scope="module")
def server():
    with running_server(scenario="table3", rate=0.0, paused=True) as s:
        yield s


class States:
    """Every state of robot0 received, by sampling instant k."""

    def __init__(self, client: TwinClient) -> None:
        self.by_k: dict[int, object] = {}
        self._lock = threading.Lock()
        client.subscribe(self._push)

    def _push(self, state) -> None:
        with self._lock:
            self.by_k[state.k] = state

    def at(self, k: int):
        """The state at instant k (waiting for it to arrive)."""
        return wait_for(lambda: self.by_k.get(k), what=f"the state at k = {k}")

    def between(self, k0: int, k1: int) -> list:
        with self._lock:
            return [self.by_k[k] for k in sorted(self.by_k) if k0 <= k <= k1]


def body_velocity(state) -> np.ndarray:
    """The state's platform velocity in the platform frame: R(phi)^T (x', y'), phi'."""
    phi = state.q[2]
    c, s = math.cos(phi), math.sin(phi)
    xv = state.xv
    return np.array([c * xv[0] + s * xv[1], -s * xv[0] + c * xv[1], xv[2]])


def test_a_velocity_command_drives_the_robot_at_the_body_velocity_and_the_deadman_stops_it(server):
    with TwinClient(connect=server.config.listen[0], robot="robot0", timeout=30) as client:
        states = States(client)
        k0 = client.info()["k"]
        before = states.at(k0)
        assert before.motion == "trajectory" and before.deadman is False
        command = np.array([0.2, -0.08, 0.3])  # forward, to the right, turning left
        reply = client.velocity(*command, deadman=4.0)
        assert reply["motion"] == "velocity" and reply["velocity"] == command.tolist()
        assert reply["deadman"] == 4.0 and math.isclose(reply["stop"], k0 * T + 4.0)
        assert client.info()["motion"] == "velocity"
        client.step(round(6.0 / T))  # 4 s of command, then 2 s for the deadman's stop
        states.at(k0 + round(6.0 / T))
        # steady state: from 1.5 s (shaping 0.65 s, the controller's transient) to the stop at 4 s
        steady = states.between(k0 + round(1.5 / T), k0 + round(4.0 / T))
        assert len(steady) >= 100
        errors = np.array([body_velocity(s) - command for s in steady])
        linear = np.hypot(errors[:, 0], errors[:, 1]) / np.hypot(command[0], command[1])
        turn = np.abs(errors[:, 2]) / abs(command[2])
        print(f"steady state over {len(steady)} states: body speed error at most {linear.max():.2e} of "
              f"|v|, turn rate at most {turn.max():.2e} of wz")
        assert linear.max() < 0.02 and turn.max() < 0.02
        assert all(s.motion == "velocity" and s.deadman is False for s in steady[:-1])
        # it moved: 4 s at 0.216 m/s on a circle of radius 0.72 m, about 0.8 m from where it was
        assert math.dist(steady[-1].q[:2], before.q[:2]) > 0.5
        # the deadman: from the stop on the state says so, and the robot comes to rest smoothly
        after = states.between(k0 + round(4.0 / T), k0 + round(6.0 / T))
        assert all(s.deadman is True and s.motion == "velocity" for s in after)
        last = after[-1]
        assert np.abs(last.xvd).max() == 0.0  # the reference is at rest
        assert np.hypot(*last.xv[:2]) < 2e-3 and abs(last.xv[2]) < 2e-3  # and the robot nearly so
        speeds = [np.hypot(*s.xv[:2]) for s in after]
        assert max(speeds) <= np.hypot(*steady[-1].xv[:2]) * 1.01  # slowing down, no lurch


def test_commands_before_the_deadman_keep_it_going_and_a_trajectory_ends_velocity_mode(server):
    with TwinClient(connect=server.config.listen[0], robot="robot0", timeout=30) as client:
        states = States(client)
        k0 = client.info()["k"]
        for _ in range(8):  # every 0.3 s, within the server's 0.5 s deadman
            reply = client.velocity(0.1, 0.0, 0.0)
            assert reply["deadman"] == server.config.deadman == 0.5
            client.step(15)
        k1 = k0 + 8 * 15
        states.at(k1)
        held = states.between(k0 + 1, k1)
        assert all(s.deadman is False for s in held)
        assert abs(body_velocity(held[-1])[0] - 0.1) < 0.002
        # no jump of the reference from one command to the next: consecutive desired poses are
        # one period's motion apart (0.1 m/s: 2 mm), desired velocities change by at most a_max T
        xd = np.array([s.xd for s in held])
        xvd = np.array([s.xvd for s in held])
        assert np.abs(np.diff(xd[:, :2], axis=0)).max() <= 0.1 * T * 1.001
        assert np.abs(np.diff(xvd, axis=0)).max() <= 0.5 * T * 1.001
        client.step(round(0.5 / T))  # silence: the deadman runs out at the last command + 0.5 s
        last_command_k = k0 + 7 * 15
        stop_k = last_command_k + round(0.5 / T)
        assert states.at(stop_k - 1).deadman is False and states.at(stop_k).deadman is True
        reply = client.trajectory("move", frame="robot", x1=0.3)
        assert "trajectory" in reply
        client.step(1)
        state = states.at(client.info()["k"])
        assert state.motion == "trajectory" and state.deadman is False
        assert client.info()["motion"] == "trajectory"


def test_bad_velocity_commands_are_refused_and_change_nothing(server):
    with TwinClient(connect=server.config.listen[0], robot="robot0", timeout=30) as client:
        before = client.info()
        for payload, match in [({"vx": 6.0}, r"vx: must be a number between -5 and 5"),
                               ({"vx": 4.0, "vy": 4.0}, r"hypot\(vx, vy\) must be at most 5 m/s"),
                               ({"wz": -11}, r"wz: must be a number between -10 and 10"),
                               ({"deadman": 0.0}, r"deadman: must be a number between 0.02 and 60"),
                               ({"vz": 1.0}, r"unknown field 'vz'")]:
            with pytest.raises(TwinClientError, match=match):
                client.call("velocity", payload)
        after = client.info()
        assert after["motion"] == before["motion"] and after["trajectory"] == before["trajectory"]
