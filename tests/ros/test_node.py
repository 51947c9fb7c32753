"""The twin as ROS 2 nodes on rmw_zenoh's wire format, seen by a plain Zenoh session: every
publication decoded with rosbags' CDR deserializer and checked against the twin's own state of
the same tick; key expressions and type hashes against values captured from ROS 2 Jazzy
systems; attachments decoded; liveliness tokens parsed back; hostile cmd_vel bytes dropped."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from tests.serving import running_server, wait_for
from twin.infra import open_session, tokens
from twin.model import RobotParams
from twin.protocol import State, state_key
from twin.ros import RosConfig
from twin.ros import messages as msg
from twin.ros.rmw import Attachment, Entity, QoS, gid
from twin.service.config import ServerConfig

# Key expressions of these types as rmw_zenoh writes them, captured from ROS 2 Jazzy systems
# (public write-ups of rmw_zenoh traffic), not computed by this project's code.
JAZZY_KEYS = {
    "/robot0/odom": "0/robot0/odom/nav_msgs::msg::dds_::Odometry_/"
                    "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
    "/robot0/joint_states": "0/robot0/joint_states/sensor_msgs::msg::dds_::JointState_/"
                            "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
    "/tf": "0/tf/tf2_msgs::msg::dds_::TFMessage_/"
           "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
    "/robot0/robot_description": "0/robot0/robot_description/std_msgs::msg::dds_::String_/"
                                 "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
    "/robot0/cmd_vel": "0/robot0/cmd_vel/geometry_msgs::msg::dds_::Twist_/"
                       "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a",
}


class Capture:
    """Every ROS sample and every twin state a listener session sees."""

    def __init__(self, session, robots=("robot0",)) -> None:
        self.lock = threading.Lock()
        self.samples: list[tuple[str, bytes, bytes | None]] = []
        self.states: dict[tuple[str, float], State] = {}
        self.subs = [session.declare_subscriber("0/**", self._ros)]
        self.subs += [session.declare_subscriber(state_key(r), self._state) for r in robots]

    def _ros(self, sample) -> None:
        attachment = None if sample.attachment is None else sample.attachment.to_bytes()
        with self.lock:
            self.samples.append((str(sample.key_expr), sample.payload.to_bytes(), attachment))

    def _state(self, sample) -> None:
        state = State.from_json(sample.payload.to_bytes())
        with self.lock:
            self.states[(state.robot, state.wall)] = state

    def on(self, key: str) -> list[tuple[bytes, bytes | None]]:
        with self.lock:
            return [(p, a) for k, p, a in self.samples if k == key]

    def close(self) -> None:
        for sub in self.subs:
            sub.undeclare()


@pytest.fixture(scope="module")
def ros_twin():
    with running_server(ServerConfig(scenario="table3", robots=2, spacing=2.0, ros=RosConfig())) as server:
        with open_session(connect=server.config.listen, mode="client") as session:
            capture = Capture(session, ("robot0", "robot1"))
            try:
                yield server, session, capture
            finally:
                capture.close()


def _seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def _state_at(capture: Capture, robot: str, seconds: float) -> State:
    with capture.lock:
        found = [s for (r, wall), s in capture.states.items() if r == robot and abs(wall - seconds) < 1e-6]
    assert len(found) == 1, f"no state of {robot} stamped {seconds}"
    return found[0]


def test_the_key_expressions_are_rmw_zenohs(ros_twin):
    _, _, capture = ros_twin
    for topic, key in JAZZY_KEYS.items():
        if topic.endswith(("cmd_vel", "robot_description")):  # in, and published once (a late subscriber's test)
            continue
        wait_for(lambda key=key: capture.on(key), timeout=20, what=f"a sample on {key}")


def test_every_publication_is_the_twins_state_of_its_tick(ros_twin):
    _, _, capture = ros_twin
    p = RobotParams()
    for robot in ("robot0", "robot1"):
        odom_key = JAZZY_KEYS["/robot0/odom"].replace("robot0", robot)
        joints_key = JAZZY_KEYS["/robot0/joint_states"].replace("robot0", robot)
        wait_for(lambda k=joints_key: len(capture.on(k)) >= 30, timeout=30, what=f"30 joint states of {robot}")
        odoms = [msg.deserialize(raw, "nav_msgs/msg/Odometry") for raw, _ in capture.on(odom_key)[5:30]]
        for odom in odoms:
            state = _state_at(capture, robot, _seconds(odom.header.stamp))
            x, y, phi = state.q[:3]
            assert (odom.header.frame_id, odom.child_frame_id) == (f"{robot}/odom", f"{robot}/base_link")
            pose = odom.pose.pose
            assert (pose.position.x, pose.position.y, pose.position.z) == (x, y, 0.0)
            assert math.atan2(2 * pose.orientation.w * pose.orientation.z,
                              1 - 2 * pose.orientation.z**2) == pytest.approx(phi, abs=1e-12)
            c, s = math.cos(phi), math.sin(phi)  # the body twist, from the world velocity
            expected = (c * state.xv[0] + s * state.xv[1], -s * state.xv[0] + c * state.xv[1], state.xv[2])
            twist = odom.twist.twist
            assert (twist.linear.x, twist.linear.y, twist.angular.z) == pytest.approx(expected, abs=1e-12)
        joints = [msg.deserialize(raw, "sensor_msgs/msg/JointState") for raw, _ in capture.on(joints_key)[5:30]]
        previous = None
        for js in joints:
            state = _state_at(capture, robot, _seconds(js.header.stamp))
            assert js.name == [f"{robot}/{j}" for j in msg.JOINTS]
            phi = state.q[2]
            relative = [(a - phi + math.pi) % (2 * math.pi) - math.pi for a in state.q[3:5]]
            np.testing.assert_allclose(js.position, [*relative, *state.theta], atol=1e-12)
            np.testing.assert_allclose(js.velocity[2:], state.w, atol=0)
            np.testing.assert_allclose(js.effort, [0, 0, *state.u], atol=0)
            if previous is not None:  # steering rates: rolling without slip against the postures' change
                dt = state.t - previous.t
                moved = [(a - b + math.pi) % (2 * math.pi) - math.pi for a, b in zip(state.q[3:5], previous.q[3:5],
                                                                                      strict=True)]
                mean_rate = np.array(moved) / dt - (state.q[2] - previous.q[2]) / dt
                rates = msg.steering_rates(state, p)
                rates_before = msg.steering_rates(previous, p)
                trapezoid = [(a + b) / 2 - (state.xv[2] + previous.xv[2]) / 2 for a, b in zip(rates, rates_before,
                                                                                               strict=True)]
                np.testing.assert_allclose(trapezoid, mean_rate, atol=2e-3)
            previous = state
    tf_key = JAZZY_KEYS["/tf"]
    for raw, _ in capture.on(tf_key)[5:15]:
        tf = msg.deserialize(raw, "tf2_msgs/msg/TFMessage")
        assert [t.child_frame_id for t in tf.transforms] == ["robot0/base_link", "robot1/base_link"]
        for t in tf.transforms:
            state = _state_at(capture, t.child_frame_id.split("/")[0], _seconds(t.header.stamp))
            assert (t.transform.translation.x, t.transform.translation.y) == tuple(state.q[:2])


def test_attachments_are_rmw_zenohs_and_name_their_publisher(ros_twin):
    _, session, capture = ros_twin
    entities = {e.topic: e for e in map(Entity.parse, tokens(session, "@ros2_lv/0/**")) if e.kind == "MP"}
    key = JAZZY_KEYS["/robot0/odom"]
    wait_for(lambda: len(capture.on(key)) >= 10, timeout=20, what="10 odometry messages")
    attachments = [Attachment.parse(a) for _, a in capture.on(key)]
    sequence = [a.sequence_number for a in attachments]
    assert sequence == list(range(sequence[0], sequence[0] + len(sequence))) and sequence[0] >= 1
    assert all(a.gid == gid(entities["/robot0/odom"].key) for a in attachments)
    assert all(abs(a.source_timestamp / 1e9 - time.time()) < 60 for a in attachments)
    assert len({e.gid for e in entities.values()}) == len(entities)


def test_the_liveliness_tokens_name_nodes_topics_types_and_qos(ros_twin):
    _, session, _ = ros_twin
    zid = format(int(str(session.info.zid()), 16), "x")  # only to show the listener is another session
    found = [Entity.parse(k) for k in tokens(session, "@ros2_lv/0/**")]
    nodes = {(e.namespace, e.node) for e in found if e.kind == "NN"}
    assert nodes == {("/robot0", "omnitwin"), ("/robot1", "omnitwin")}
    zids = {e.zid for e in found}
    assert len(zids) == 1 and zid not in zids
    by_topic = {(e.kind, e.topic): e for e in found if e.kind != "NN"}
    for rid in ("robot0", "robot1"):
        assert by_topic[("MP", f"/{rid}/odom")].typename == "nav_msgs/msg/Odometry"
        assert by_topic[("MP", f"/{rid}/joint_states")].typename == "sensor_msgs/msg/JointState"
        assert by_topic[("MP", f"/{rid}/robot_description")].qos == QoS(durability=1, depth=1)
        assert by_topic[("MS", f"/{rid}/cmd_vel")].typename == "geometry_msgs/msg/Twist"
    assert by_topic[("MP", "/tf")].qos == QoS(depth=100)
    odom = by_topic[("MP", "/robot0/odom")]
    assert odom.key.endswith("/MP/%/%robot0/omnitwin/%robot0%odom/nav_msgs::msg::dds_::Odometry_/"
                             + JAZZY_KEYS["/robot0/odom"].rsplit("/", 1)[1] + "/::,10:,:,:,,")
    ids = [(e.node_id, e.entity_id) for e in found]
    assert len(set(ids)) == len(ids)


def test_a_late_subscriber_gets_the_robot_description(ros_twin):
    import zenoh.ext

    _, session, _ = ros_twin
    got: list[bytes] = []
    sub = zenoh.ext.declare_advanced_subscriber(session, JAZZY_KEYS["/robot0/robot_description"],
                                                lambda s: got.append(s.payload.to_bytes()),
                                                history=zenoh.ext.HistoryConfig(detect_late_publishers=True))
    try:
        wait_for(lambda: got, timeout=20, what="the robot description from the publisher's cache")
    finally:
        sub.undeclare()
    text = msg.deserialize(got[0], "std_msgs/msg/String").data
    assert text.startswith('<?xml version="1.0"?>\n<robot name="robot0">') and "caster1_steering" in text


def test_hostile_cmd_vel_bytes_are_dropped_and_the_twin_goes_on(ros_twin):
    server, session, _ = ros_twin
    node = server.ros
    before, bad = server.info("robot0")["k"], node.bad_messages
    key = JAZZY_KEYS["/robot0/cmd_vel"]
    good_twist = msg.serialize(msg.TYPESTORE.types["geometry_msgs/msg/Twist"](
        linear=msg._vector(0.1, 0, 0), angular=msg._vector(0, 0, 0)))
    hostile = [b"", b"\x00\x01\x00\x00", b"\xff" * 7, b"\x00\x01\x00\x00" + b"\x00" * 10, good_twist[:20] * 3]
    for payload in hostile:
        session.put(key, payload)
    session.put(key, good_twist, attachment=b"not an attachment")
    wait_for(lambda: node.bad_messages >= bad + len(hostile) + 1, timeout=10, what="every hostile Twist counted")
    wait_for(lambda: server.info("robot0")["k"] > before + 5, timeout=10, what="the twin stepping on")
    assert server.running


@pytest.mark.timeout(60)
def test_a_params_command_reaches_the_description_and_the_joint_states():
    """A plant's wheel radius changed by a params command: the next robot_description is the
    new robot's URDF, and the node's parameters (what its joint states are computed with) are
    the new ones (they stayed the old robot's)."""
    with running_server(ServerConfig(scenario="table3", ros=RosConfig())) as server:
        with open_session(connect=server.config.listen, mode="client") as session:
            capture = Capture(session)
            try:
                reply = server.submit("robot0", "params", {"plant": {"r1": 0.061}}).result(10)
                assert reply["ok"]
                key = JAZZY_KEYS["/robot0/robot_description"]

                def described() -> bool:
                    return any('xyz="-0.075 0.13 0.061"' in msg.deserialize(p, "std_msgs/msg/String").data
                               for p, _ in capture.on(key))

                wait_for(described, what="a robot description with the new wheel radius")
                assert server.ros.params["robot0"].r1 == 0.061
            finally:
                capture.close()
