"""A Twist on rmw_zenoh's cmd_vel key, with rmw_zenoh's attachment, drives the robot at the
commanded body velocity (within 2 % in steady state), and the deadman stops it once Twists stop.
The twin is paused and stepped, so the test follows simulated time, not the wall clock."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from tests.serving import running_server
from tests.waiting import wait_for
from twin.ros import RosConfig
from twin.ros import messages as msg
from twin.ros.rmw import Attachment, Entity, gid, topic_key
from twin.service.client import TwinClient
from twin.service.config import ServerConfig

pytestmark = pytest.mark.timeout(180)
T = 0.02


def body_velocity(state) -> np.ndarray:
    phi = state.q[2]
    c, s = math.cos(phi), math.sin(phi)
    return np.array([c * state.xv[0] + s * state.xv[1], -s * state.xv[0] + c * state.xv[1], state.xv[2]])


class Teleop:
    """What a ROS 2 teleop node on rmw_zenoh puts: Twists on /robot0/cmd_vel, each with an attachment."""

    def __init__(self, session) -> None:
        self.session = session
        self.key = topic_key(0, "/robot0/cmd_vel", "geometry_msgs/msg/Twist")
        entity = Entity(0, "a1b2c3", 0, 1, "MP", "/", "teleop_twist_keyboard", topic="/robot0/cmd_vel",
                        typename="geometry_msgs/msg/Twist")
        self.gid, self.sequence = gid(entity.key), 0

    def send(self, vx: float, vy: float, wz: float) -> None:
        types = msg.TYPESTORE.types
        vector = types["geometry_msgs/msg/Vector3"]
        twist = types["geometry_msgs/msg/Twist"](linear=vector(x=vx, y=vy, z=0.0), angular=vector(x=0.0, y=0.0, z=wz))
        self.sequence += 1
        self.session.put(self.key, msg.serialize(twist),
                         attachment=Attachment(self.sequence, time.time_ns(), self.gid).to_bytes())


def test_a_twist_drives_the_robot_and_the_deadman_stops_it():
    with running_server(ServerConfig(scenario="table3", rate=0.0, paused=True, ros=RosConfig())) as server:
        node = server.ros
        with TwinClient(connect=server.config.listen[0], robot="robot0", timeout=30) as client:
            states: dict[int, object] = {}
            lock = threading.Lock()

            def keep(state) -> None:
                with lock:
                    states[state.k] = state

            client.subscribe(keep)
            teleop = Teleop(client.session)
            command = np.array([0.25, 0.1, -0.3])
            k0 = client.info()["k"]
            for _ in range(20):  # a Twist every 0.2 s of simulated time, for 4 s
                sent = node.commands
                teleop.send(*command)
                wait_for(lambda sent=sent: node.commands > sent, timeout=10, what="the Twist taken by the node")
                # the node submitted it before this step is submitted: the loop applies it first
                client.step(10)
            k_last = k0 + 200
            client.step(round(2.0 / T))  # no more Twists: the deadman (0.5 s) brings it to rest
            k_end = k_last + round(2.0 / T)
            wait_for(lambda: k_end in states, timeout=30, what=f"the state at k = {k_end}")
            with lock:
                steady = [states[k] for k in range(k0 + round(1.5 / T), k_last) if k in states]
                after = [states[k] for k in range(k_last + round(0.5 / T) + 1, k_end + 1) if k in states]
            assert len(steady) > 100 and node.bad_messages == 0
            assert all(s.motion == "velocity" and not s.deadman for s in steady)
            errors = np.array([body_velocity(s) - command for s in steady])
            linear = np.hypot(errors[:, 0], errors[:, 1]) / np.hypot(command[0], command[1])
            turn = np.abs(errors[:, 2]) / abs(command[2])
            print(f"steady state over {len(steady)} states: body speed error at most {linear.max():.2e} of |v|, "
                  f"turn rate at most {turn.max():.2e} of |wz|")
            assert linear.max() < 0.02 and turn.max() < 0.02
            assert after and all(s.deadman for s in after)
            last = after[-1]
            assert np.hypot(*last.xv[:2]) < 2e-3 and abs(last.xv[2]) < 2e-3


def test_a_twist_beyond_the_bounds_is_refused_and_never_applied():
    with running_server(ServerConfig(scenario="table3", rate=0.0, paused=True, ros=RosConfig())) as server:
        node = server.ros
        with TwinClient(connect=server.config.listen[0], robot="robot0", timeout=30) as client:
            teleop = Teleop(client.session)
            refusals: list[dict] = []
            server.add_command_observer(lambda rid, verb, payload, reply: refusals.append(reply)
                                        if verb == "velocity" and not reply.get("ok", True) else None)
            for bad in ((1e9, 0.0, 0.0), (math.nan, 0.0, 0.0), (0.0, 0.0, math.inf)):
                teleop.send(*bad)
            wait_for(lambda: len(refusals) == 3, timeout=10, what="three refused Twists")
            assert all("vx" in r["error"] or "wz" in r["error"] for r in refusals), refusals
            assert client.info()["motion"] == "trajectory" and node.commands == 3


def test_a_burst_of_twists_is_thinned_to_the_newest():
    """A paused twin takes one command at a time: 50 Twists sent at once reach it as far fewer
    velocity commands, and the last one applied is the last one sent."""
    with running_server(ServerConfig(scenario="table3", rate=0.0, paused=True, ros=RosConfig())) as server:
        node = server.ros
        applied: list[dict] = []
        server.add_command_observer(lambda rid, verb, payload, reply: applied.append(reply)
                                    if verb == "velocity" else None)
        with TwinClient(connect=server.config.listen[0], robot="robot0", timeout=30) as client:
            teleop = Teleop(client.session)
            for i in range(50):
                teleop.send(0.01 * (i + 1), 0.0, 0.0)
            wait_for(lambda: node.commands == 50, timeout=10, what="the 50 Twists taken")
            wait_for(lambda: not node._in_flight and applied and applied[-1]["velocity"][0] == 0.5, timeout=10,
                     what=lambda: f"the newest Twist applied last (applied: {[a.get('velocity') for a in applied]})")
        assert len(applied) < 50 and all(a["ok"] for a in applied)


def test_a_withdrawn_twist_does_not_stop_the_next_ones():
    """A velocity command the loop never took (withdrawn at its deadline) leaves the robot's
    cmd_vel open: the next Twist is still submitted."""
    import concurrent.futures

    from twin.ros.node import RosNode

    submitted: list[tuple[str, dict]] = []
    futures: list[concurrent.futures.Future] = []

    def submit(rid: str, verb: str, payload: dict) -> concurrent.futures.Future:
        submitted.append((rid, payload))
        futures.append(concurrent.futures.Future())
        return futures[-1]

    with running_server(ServerConfig(scenario="table3", rate=0.0, paused=True)) as server:
        node = RosNode(server, server.session, RosConfig(), submit=submit)
        node._drive("robot0", {"vx": 0.1, "vy": 0.0, "wz": 0.0})
        node._drive("robot0", {"vx": 0.2, "vy": 0.0, "wz": 0.0})  # waits behind the first
        assert len(submitted) == 1
        futures[0].cancel()  # withdrawn: its done-callback runs now
        assert [p["vx"] for _, p in submitted] == [0.1, 0.2] and "robot0" in node._in_flight
        futures[1].set_result({"ok": True})
        node._drive("robot0", {"vx": 0.3, "vy": 0.0, "wz": 0.0})
        assert [p["vx"] for _, p in submitted] == [0.1, 0.2, 0.3]
