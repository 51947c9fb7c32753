"""The twin's state as standard ROS 2 messages: one encoder for the live ROS 2 topics
(:mod:`twin.ros.node`, rmw_zenoh's wire format) and for recordings in ROS 2 bags.

Messages are built and serialized with ``rosbags`` (its ROS 2 Jazzy type store: the message
definitions, CDR, and the RIHS01 type hashes of REP 2016); nothing here writes CDR by hand.

Frames (every name prefixed by the robot id, ``<id>/``, so a fleet shares one ``/tf``):

- ``<id>/odom``: the world frame of the twin (x, y on the ground, z up), fixed;
- ``<id>/base_link``: the platform frame O (origin at the platform's reference point p, X
  ahead, Z up), at (x, y, 0) turned by phi about Z;
- the URDF's links below ``base_link``: ``caster1_link`` and ``caster2_link`` on the steering
  joints, a wheel link on each wheel joint (:data:`JOINTS`).

Conventions: the odometry's twist is in the body frame (``base_link``): vx = cos(phi) x' +
sin(phi) y', vy = -sin(phi) x' + cos(phi) y', wz = phi'. Steering joint angles are the
casters' postures relative to the platform, phi_i - phi; their rates come from the wheel
rates under rolling without slip (a differential pair turns at r_i (w_ri - w_li) / (2 d_i),
the right wheel at -d_i Y_i); wheel joint angles and rates are theta and w, positive forward
(spin about the axle Y_i); efforts are the wheel torques u [N m] and 0 for the passive
steering joints.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore

from twin.model import RobotParams
from twin.protocol import State

__all__ = [
    "JOINTS",
    "TYPES",
    "TYPESTORE",
    "Tick",
    "base_frame",
    "clock",
    "dds_type_name",
    "deserialize",
    "joint_state",
    "msgdef",
    "odom_frame",
    "odometry",
    "robot_description",
    "serialize",
    "stamp",
    "tf_message",
    "twist_velocity",
    "type_hash",
]

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
"""rosbags' store of the ROS 2 Jazzy message types (definitions, CDR, hashes)."""

TYPES = {
    "odom": "nav_msgs/msg/Odometry",
    "joint_states": "sensor_msgs/msg/JointState",
    "tf": "tf2_msgs/msg/TFMessage",
    "robot_description": "std_msgs/msg/String",
    "clock": "rosgraph_msgs/msg/Clock",
    "cmd_vel": "geometry_msgs/msg/Twist",
}
"""The ROS type of each topic the twin speaks (by its last name)."""

JOINTS = ("caster1_steering", "caster2_steering", "caster1_wheel_right", "caster1_wheel_left",
          "caster2_wheel_right", "caster2_wheel_left")
"""The URDF's joints, in the order of every JointState: the two steering joints, then the
wheels in the state's order [r1, l1, r2, l2]."""

_T = TYPESTORE.types


@dataclass(frozen=True)
class Tick:
    """One robot's numbers at one tick, as the messages read them: a :class:`twin.protocol.State`
    or this (from a snapshot's arrays, or a recording's rows), the same fields and units."""

    robot: str
    q: Sequence[float]
    xv: Sequence[float]
    theta: Sequence[float]
    w: Sequence[float]
    u: Sequence[float]


Robot = State | Tick


def odom_frame(robot: str) -> str:
    return f"{robot}/odom"


def base_frame(robot: str) -> str:
    return f"{robot}/base_link"


def stamp(seconds: float) -> Any:
    """A ``builtin_interfaces/msg/Time`` for ``seconds`` (>= 0) since the clock's epoch."""
    sec = math.floor(seconds)
    nanosec = min(round((seconds - sec) * 1e9), 999_999_999)
    return _T["builtin_interfaces/msg/Time"](sec=int(sec), nanosec=int(nanosec))


def _header(seconds: float, frame: str) -> Any:
    return _T["std_msgs/msg/Header"](stamp=stamp(seconds), frame_id=frame)


def _yaw(phi: float) -> Any:
    return _T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(phi / 2), w=math.cos(phi / 2))


def _vector(x: float, y: float, z: float) -> Any:
    return _T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))


def body_twist(state: Robot) -> tuple[float, float, float]:
    """The platform's velocity in its own frame: (vx [m/s], vy [m/s], wz [rad/s])."""
    phi = state.q[2]
    xd, yd, phid = state.xv
    c, s = math.cos(phi), math.sin(phi)
    return c * xd + s * yd, -s * xd + c * yd, phid


def odometry(state: Robot, seconds: float) -> Any:
    """``nav_msgs/msg/Odometry`` of ``state``: pose in ``<id>/odom``, twist in ``<id>/base_link``,
    stamped ``seconds``. The covariances are zero: the twin knows its state exactly."""
    x, y, phi = state.q[:3]
    vx, vy, wz = body_twist(state)
    pose = _T["geometry_msgs/msg/Pose"](position=_T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
                                        orientation=_yaw(phi))
    twist = _T["geometry_msgs/msg/Twist"](linear=_vector(vx, vy, 0.0), angular=_vector(0.0, 0.0, wz))
    zeros = np.zeros(36)
    return _T["nav_msgs/msg/Odometry"](
        header=_header(seconds, odom_frame(state.robot)), child_frame_id=base_frame(state.robot),
        pose=_T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=zeros),
        twist=_T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=zeros.copy()))


def steering_rates(state: Robot, params: RobotParams) -> tuple[float, float]:
    """The casters' absolute turning rates phi_i' [rad/s] from the wheel rates (rolling without slip)."""
    wr1, wl1, wr2, wl2 = state.w
    return (params.r1 * (wr1 - wl1) / (2 * params.d1), params.r2 * (wr2 - wl2) / (2 * params.d2))


def joint_state(state: Robot, params: RobotParams, seconds: float) -> Any:
    """``sensor_msgs/msg/JointState`` of the :data:`JOINTS` (names prefixed ``<id>/`` like the frames)."""
    phi, phi1, phi2 = state.q[2:5]
    rate1, rate2 = steering_rates(state, params)
    position = np.array([_wrap(phi1 - phi), _wrap(phi2 - phi), *state.theta])
    velocity = np.array([rate1 - state.xv[2], rate2 - state.xv[2], *state.w])
    effort = np.array([0.0, 0.0, *state.u])
    return _T["sensor_msgs/msg/JointState"](header=_header(seconds, base_frame(state.robot)),
                                            name=[f"{state.robot}/{j}" for j in JOINTS],
                                            position=position, velocity=velocity, effort=effort)


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def tf_message(states: Sequence[Robot], seconds: float) -> Any:
    """``tf2_msgs/msg/TFMessage``: ``<id>/odom`` to ``<id>/base_link`` for every state."""
    transforms = []
    for state in states:
        x, y, phi = state.q[:3]
        transforms.append(_T["geometry_msgs/msg/TransformStamped"](
            header=_header(seconds, odom_frame(state.robot)), child_frame_id=base_frame(state.robot),
            transform=_T["geometry_msgs/msg/Transform"](translation=_vector(x, y, 0.0), rotation=_yaw(phi))))
    return _T["tf2_msgs/msg/TFMessage"](transforms=transforms)


def clock(seconds: float) -> Any:
    """``rosgraph_msgs/msg/Clock`` at the twin's simulated time ``seconds``."""
    return _T["rosgraph_msgs/msg/Clock"](clock=stamp(seconds))


def robot_description(urdf: str) -> Any:
    """``std_msgs/msg/String`` holding the URDF."""
    return _T["std_msgs/msg/String"](data=urdf)


def twist_velocity(twist: Any) -> tuple[float, float, float]:
    """The body velocity a ``geometry_msgs/msg/Twist`` asks for: (linear.x, linear.y, angular.z);
    the other components do not apply to a planar robot."""
    return float(twist.linear.x), float(twist.linear.y), float(twist.angular.z)


def serialize(message: Any) -> bytes:
    """CDR (little endian, with the encapsulation header 00 01 00 00) of ``message``."""
    return bytes(TYPESTORE.serialize_cdr(message, message.__msgtype__, little_endian=True))


def deserialize(raw: bytes | memoryview, typename: str) -> Any:
    """The message of type ``typename`` in CDR ``raw`` (rosbags raises on malformed data)."""
    return TYPESTORE.deserialize_cdr(raw, typename)


def dds_type_name(typename: str) -> str:
    """The DDS name ROS 2 gives a type: ``nav_msgs/msg/Odometry`` -> ``nav_msgs::msg::dds_::Odometry_``."""
    package, kind, name = typename.split("/")
    return f"{package}::{kind}::dds_::{name}_"


def type_hash(typename: str) -> str:
    """The REP-2016 type hash, ``RIHS01_<sha256 hex>``."""
    return TYPESTORE.hash_rihs01(typename)


def msgdef(typename: str) -> str:
    """The ros2msg definition text of ``typename`` with its dependencies (for bag schemas)."""
    return TYPESTORE.generate_msgdef(typename, ros_version=2)[0]
