"""ROS 2 bags (``--record-profile ros2``, ``omnitwin convert``), opened with rosbags' AnyReader: its
own MCAP reader (which refuses any profile but ros2) and the definitions the file carries."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from tests.serving import running_server
from twin import sim
from twin.cli import main
from twin.io.convert import convert
from twin.io.recorder import record_server
from twin.io.recording import RecordingWriter, open_recording
from twin.io.runs import write_run
from twin.protocol import encode_states, state_key
from twin.service import ServerConfig

pytestmark = pytest.mark.timeout(120)


def _bag(path: Path) -> dict[str, list[tuple[int, object]]]:
    """Every message of a bag by topic: (log time, deserialized message)."""
    out: dict[str, list[tuple[int, object]]] = {}
    with AnyReader([path]) as reader:
        for connection, log_time, raw in reader.messages():
            out.setdefault(connection.topic, []).append((log_time, reader.deserialize(raw, connection.msgtype)))
    return out


def _ns(stamp: object) -> int:
    return stamp.sec * 10**9 + stamp.nanosec


def _check_odom(bag: dict, states: list[dict], times: list[int]) -> None:
    odoms = bag["/robot0/odom"]
    assert len(odoms) == len(states) > 50
    for (log_time, odom), state, t in zip(odoms, states, times):
        x, y, phi = state["q"][:3]
        assert log_time == t == _ns(odom.header.stamp)
        assert (odom.header.frame_id, odom.child_frame_id) == ("robot0/odom", "robot0/base_link")
        p, o = odom.pose.pose.position, odom.pose.pose.orientation
        assert (p.x, p.y, p.z) == (x, y, 0.0)
        assert 2 * math.atan2(o.z, o.w) == pytest.approx(math.remainder(phi, 2 * math.pi), abs=1e-12)
        xd, yd, phid = state["xv"]
        c, s = math.cos(phi), math.sin(phi)
        v = odom.twist.twist
        assert (v.linear.x, v.linear.y, v.angular.z) == pytest.approx((c * xd + s * yd, -s * xd + c * yd, phid),
                                                                      abs=1e-12)


def test_served_ros2_recording_opens_with_rosbags_and_its_odom_is_the_state(tmp_path: Path) -> None:
    """Two recorders on one server: a ros2 bag, and the twin's own JSON states to compare it with
    (tick by tick, matched by the simulated time the bag's /clock gives)."""
    path, json_path = tmp_path / "served.mcap", tmp_path / "served-json.mcap"
    with running_server(ServerConfig(scenario="table3", rate=0.0, paused=True)) as server:
        recorder = record_server(server, path, profile="ros2")
        reference = record_server(server, json_path)
        server.submit("robot0", "step", {"n": 75}).result(60)
    recorder.close()
    reference.close()
    with open(path, "rb") as fh:
        assert fh.read(8) == b"\x89MCAP0\r\n"
    bag = _bag(path)
    assert {"/robot0/odom", "/robot0/joint_states", "/tf", "/clock", "/robot0/robot_description"} <= set(bag)
    n = len(bag["/robot0/odom"])
    assert n == len(bag["/tf"]) == len(bag["/clock"]) == len(bag["/robot0/joint_states"]) >= 75
    by_t = {round(r.data["t"] * 1e9): r.data for r in open_recording(json_path).states("robot0")}
    clocks = [_ns(m.clock) for _, m in bag["/clock"]]
    assert len(set(clocks)) == n
    both = [i for i, c in enumerate(clocks) if c in by_t]  # a tick may come between the two recorders' start
    assert len(both) >= 75 and both == list(range(n - len(both), n))
    states = [by_t[clocks[i]] for i in both]
    odoms = {"/robot0/odom": bag["/robot0/odom"][both[0]:]}
    _check_odom(odoms, states, [t for t, _ in odoms["/robot0/odom"]])
    for (_, joints), state in zip(bag["/robot0/joint_states"][both[0]:], states):
        assert list(joints.position[2:]) == state["theta"] and list(joints.effort[2:]) == state["u"]
    assert "<robot" in bag["/robot0/robot_description"][0][1].data


def test_simulate_ros2_recording_odom_equals_every_state(tmp_path: Path) -> None:
    run = sim.run(sim.build("table3"), 2.0)
    run.scenario = "table3"
    path = tmp_path / "run.mcap"
    epoch = 1_780_000_000 * 10**9
    write_run(run, path, epoch_ns=epoch, profile="ros2")
    states = [{"q": list(run.q[i]), "xv": list(run.xv[i])} for i in range(len(run.t))]
    _check_odom(_bag(path), states, [epoch + round(t * 1e9) for t in run.t])


def test_cli_simulate_writes_a_ros2_bag(tmp_path: Path) -> None:
    path = tmp_path / "cli.mcap"
    assert main(["simulate", "table2", "--duration", "1", "--record", str(path), "--record-profile", "ros2"]) == 0
    bag = _bag(path)
    assert len(bag["/robot0/odom"]) == 51


def _old_recording(path: Path) -> tuple[list[dict], list[int]]:
    """A headless run written as recordings were before epochs and Foxglove channels: states
    only, log times the simulated time from 0; and a velocity command accepted midway."""
    run = sim.run(sim.build("table3"), 1.2)
    arrays = ("q", "xv", "theta", "w", "u", "xd", "xvd", "xad", "e")
    states, times = [], []
    with RecordingWriter(path, clock="sim", metadata={"source": "simulate", "period": "0.02",
                                                      "robots": "robot0"}) as writer:
        for i, t in enumerate(run.t):
            (payload,) = encode_states(["robot0"], {n: np.asarray(getattr(run, n))[i][None] for n in arrays}, seq=i,
                                       k=i, t=float(t), wall=0.0, period=0.02, running=True, clock="running",
                                       mode="ideal", rate=0.0, overruns=0, late=0.0, dropped=0)
            writer.write(state_key("robot0"), payload, round(t * 1e9), i)
            if i == 30:
                writer.write_command("robot0", "velocity", {"vx": 0.1, "vy": 0.0, "wz": 0.2}, {"ok": True},
                                     round(t * 1e9), 0, float(t))
            states.append({"q": list(run.q[i]), "xv": list(run.xv[i])})
            times.append(round(t * 1e9))
    return states, times


def test_convert_an_old_recording_to_ros2_and_foxglove(tmp_path: Path) -> None:
    old = tmp_path / "old.mcap"
    states, times = _old_recording(old)
    epoch = old.stat().st_mtime_ns
    ros2 = tmp_path / "old-ros2.mcap"
    assert main(["convert", str(old), str(ros2), "--profile", "ros2"]) == 0
    bag = _bag(ros2)
    _check_odom(bag, states, [epoch + t for t in times])
    ((when, twist),) = bag["/robot0/cmd_vel"]
    assert when == epoch + times[30] and (twist.linear.x, twist.angular.z) == (0.1, 0.2)

    fox = tmp_path / "old-fox.mcap"
    count = convert(open_recording(old), fox, "foxglove")
    rec = open_recording(fox)
    assert rec.metadata["epoch_ns"] == str(epoch) and rec.metadata["converted_from"] == "old.mcap"
    assert {"/tf", "/scene", "/trails", "/robot0/tracking"} <= set(rec.keys)
    assert [r.data["q"] for r in rec.states("robot0")] == [s["q"] for s in states]
    assert [r.log_time for r in rec.states("robot0")] == [epoch + t for t in times]
    assert count == len(states) * 3 + 1 + 1 + 1  # state, /tf, tracking per tick; the command; /scene; /trails at 1 s
    with pytest.raises(ValueError, match="being converted"):
        convert(open_recording(old), old, "ros2")


def test_a_velocity_command_is_recorded_as_cmd_vel(tmp_path: Path) -> None:
    """The velocity verb the twin accepted, as the Twist on /<id>/cmd_vel; a refused one is not."""
    path = tmp_path / "cmd.mcap"
    with running_server(ServerConfig(scenario="table3", rate=0.0, paused=True)) as server:
        recorder = record_server(server, path, profile="ros2")
        assert server.submit("robot0", "velocity", {"vx": 0.1, "vy": -0.05, "wz": 0.2}).result(30)["ok"]
        assert not server.submit("robot0", "velocity", {"vx": 99.0}).result(30)["ok"]
        assert server.submit("robot0", "step", {"n": 5}).result(30)["ok"]
    recorder.close()
    bag = _bag(path)
    ((_, twist),) = bag["/robot0/cmd_vel"]
    assert (twist.linear.x, twist.linear.y, twist.linear.z) == (0.1, -0.05, 0.0)
    assert (twist.angular.x, twist.angular.y, twist.angular.z) == (0.0, 0.0, 0.2)
