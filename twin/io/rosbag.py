"""Recordings as ROS 2 bags: rosbag2's MCAP (profile ``ros2``, ``ros2msg`` schemas, CDR messages).

:class:`BagEncoder` turns each tick into the standard ROS 2 messages of the twin's ROS 2 topics,
built and serialized by :mod:`twin.ros.messages` (the one encoder of the live ROS 2 node too;
rosbags' Jazzy type store underneath, no CDR written here):

``/<id>/odom`` (``nav_msgs/msg/Odometry``), ``/<id>/joint_states`` (``sensor_msgs/msg/JointState``)
    every tick, per robot; frames ``<id>/odom`` and ``<id>/base_link``, joints of the URDF.
``/tf`` (``tf2_msgs/msg/TFMessage``)
    every tick, every robot's ``<id>/odom`` to ``<id>/base_link``.
``/clock`` (``rosgraph_msgs/msg/Clock``)
    every tick, the twin's simulated time.
``/<id>/robot_description`` (``std_msgs/msg/String``)
    the URDF (:mod:`twin.assets.urdf`), once at the start.
``/<id>/cmd_vel`` (``geometry_msgs/msg/Twist``)
    each ``velocity`` command the twin accepted, when one is given.

Header stamps are the message's log time to the nanosecond (the wall time of a served tick, epoch + t of a
headless run), so ``ros2 bag play`` and the bag's own times agree; ``/clock`` gives the
simulated time beside. Files open with ``rosbags.highlevel.AnyReader`` and ``ros2 bag``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from twin.assets import urdf
from twin.io.recording import Encoded
from twin.model.params import RobotParams
from twin.ros import messages as ros
from twin.sim import Sample

__all__ = ["BagEncoder", "cmd_vel_topic", "encoded"]

_SCHEMAS: dict[str, bytes] = {}


def encoded(message: Any) -> Encoded:
    """A rosbags message object as a bag records it: CDR, with its type's ros2msg definition."""
    typename = message.__msgtype__
    schema = _SCHEMAS.get(typename)
    if schema is None:
        schema = _SCHEMAS[typename] = ros.msgdef(typename).encode()
    return Encoded(ros.serialize(message), typename, "ros2msg", schema, "cdr")


def _stamped(message: Any, log_time: int) -> Any:
    """``message`` with its header stamps (its own, and its transforms') set to ``log_time``
    [ns] exactly: the float seconds of :mod:`twin.ros.messages` are ~200 ns off at today's date."""
    sec, nanosec = divmod(int(log_time), 1_000_000_000)
    time_type = ros.TYPESTORE.types["builtin_interfaces/msg/Time"]
    for header in [getattr(message, "header", None)] + [t.header for t in getattr(message, "transforms", [])]:
        if header is not None:
            header.stamp = time_type(sec=sec, nanosec=nanosec)
    return message


def cmd_vel_topic(robot: str) -> str:
    return f"/{robot}/cmd_vel"


class BagEncoder:
    """Each tick of a fleet as ROS 2 bag messages (see the module docstring): ``robot_ids`` and
    one :class:`twin.model.params.RobotParams` per robot (the defaults if None)."""

    def __init__(self, robot_ids: Sequence[str], params: Sequence[RobotParams] | None = None) -> None:
        self.robot_ids = tuple(robot_ids)
        self.params = tuple(params) if params is not None else (RobotParams(),) * len(self.robot_ids)
        if len(self.params) != len(self.robot_ids) or not self.robot_ids:
            raise ValueError(f"need one RobotParams per robot: {len(self.robot_ids)} ids, {len(self.params)} params")
        self._described = False

    def tick(self, log_time: int, sample: Sample, seq: int = 0) -> list[tuple[str, Encoded]]:
        """The messages of one tick at ``log_time`` [ns]: ``sample`` a :class:`twin.sim.Sample`
        with a leading robot axis, in ``robot_ids`` order."""
        n = len(self.robot_ids)
        arrays = {name: np.asarray(getattr(sample, name), dtype=float).reshape(n, -1)
                  for name in ("q", "xv", "theta", "w", "u")}
        seconds = log_time * 1e-9
        out: list[tuple[str, Encoded]] = []
        if not self._described:
            for rid, params in zip(self.robot_ids, self.params):
                out.append((f"/{rid}/robot_description", encoded(ros.robot_description(urdf(params, name=rid)))))
            self._described = True
        ticks = [ros.Tick(rid, *(arrays[name][i] for name in ("q", "xv", "theta", "w", "u")))
                 for i, rid in enumerate(self.robot_ids)]
        for tick, params in zip(ticks, self.params):
            if not np.all(np.isfinite(tick.q)):
                continue  # a diverged robot: no pose to publish
            out.append((f"/{tick.robot}/odom", encoded(_stamped(ros.odometry(tick, seconds), log_time))))
            out.append((f"/{tick.robot}/joint_states",
                        encoded(_stamped(ros.joint_state(tick, params, seconds), log_time))))
        finite = [t for t in ticks if np.all(np.isfinite(t.q))]
        out.append(("/tf", encoded(_stamped(ros.tf_message(finite, seconds), log_time))))
        out.append(("/clock", encoded(ros.clock(max(float(sample.t), 0.0)))))
        return out

    def recorded(self, snapshot: Any, log_time: int) -> list[tuple[str, Encoded, int]]:
        """:meth:`tick` of a :class:`twin.service.Snapshot` as a recorder writes it."""
        return [(topic, message, snapshot.seq) for topic, message in self.tick(log_time, snapshot.sample, snapshot.seq)]

    @staticmethod
    def cmd_vel(robot: str, request: Mapping[str, Any]) -> tuple[str, Encoded]:
        """A ``velocity`` command's request {vx, vy, wz} (body frame, m/s and rad/s) as the
        ``geometry_msgs/msg/Twist`` on ``/<id>/cmd_vel``."""
        t = ros.TYPESTORE.types
        vector = t["geometry_msgs/msg/Vector3"]
        twist = t["geometry_msgs/msg/Twist"](
            linear=vector(x=float(request.get("vx", 0.0)), y=float(request.get("vy", 0.0)), z=0.0),
            angular=vector(x=0.0, y=0.0, z=float(request.get("wz", 0.0))))
        return cmd_vel_topic(robot), encoded(twist)
