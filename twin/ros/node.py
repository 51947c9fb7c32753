"""Each robot of a twin as a ROS 2 node on rmw_zenoh's wire format (:mod:`twin.ros.rmw`), on the
twin's own Zenoh session: no bridge process, no ROS installation.

Robot ``<id>`` is node ``omnitwin`` in namespace ``/<id>`` of ROS domain ``domain``. It publishes
``/<id>/odom``, ``/<id>/joint_states`` and ``/<id>/robot_description`` (the URDF, transient
local: an advanced publisher's cache answers a late subscriber), all robots share ``/tf``, and with
``clock`` the twin publishes ``/clock`` (its simulated time; every stamp is then simulated time,
else the tick's wall time). It subscribes to ``/<id>/cmd_vel``: each Twist becomes a ``velocity``
command on the twin's usual command path (``twin.submit``), so it is checked, bounded and
refused exactly like one from Zenoh; while one robot's command waits for the loop, later
Twists only replace the one to send next (each velocity command re-plans the reference, so a
stream faster than the loop is thinned to the newest). A Twist that does not decode, or carries
an attachment that is not rmw_zenoh's, is dropped and counted (``bad_messages``), and never
reaches the twin.

Publishing runs on a thread of its own with a bounded backlog (the oldest ticks dropped and
counted in ``dropped``) that spends at most :data:`MAX_SHARE` of the wall time publishing, so
ROS does not take the twin's loop's time: a fleet too large to publish every tick in that share
is published on fewer ticks, the newest each time.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import zenoh
import zenoh.ext

from twin.assets import urdf
from twin.infra import Declarations
from twin.infra.backlog import Backlog
from twin.model import RobotParams
from twin.ros import messages as msg
from twin.ros.config import RosConfig
from twin.ros.rmw import BEST_EFFORT, TRANSIENT_LOCAL, Attachment, Entity, QoS, topic_key, zid_string

__all__ = ["NODE_NAME", "QOS", "RosNode"]

log = logging.getLogger(__name__)


def _worth_logging(count: int) -> bool:
    """Log the 1st, 10th, 100th, ... of a kind of message trouble, not every one."""
    return count == 10 ** round(math.log10(count))

NODE_NAME = "omnitwin"
BACKLOG_TICKS = 2
"""Ticks waiting for the ROS publisher; past them the oldest is dropped (counted in ``dropped``)."""
MAX_SHARE = 0.25
"""Most of the wall time the ROS publisher spends publishing: after each tick it rests three times
as long as that tick took, so it never holds the interpreter from the twin's loop for long; a
fleet too large for that is published on fewer ticks (the newest each time) instead."""


QOS = {  # what the usual ROS 2 publishers and subscribers of these topics declare
    "odom": QoS(depth=10),
    "joint_states": QoS(depth=10),
    "tf": QoS(depth=100),
    "clock": QoS(reliability=BEST_EFFORT, depth=1),
    "robot_description": QoS(durability=TRANSIENT_LOCAL, depth=1),
    "cmd_vel": QoS(depth=10),
}


class _Publisher:
    """A Zenoh publisher with rmw_zenoh's liveliness token and attachments. A transient-local
    topic is, as in rmw_zenoh, an advanced publisher whose cache (its last ``depth`` samples)
    answers late subscribers' history queries."""

    def __init__(self, declared: Declarations, entity: Entity, domain: int) -> None:
        assert entity.topic is not None and entity.typename is not None
        self.key = topic_key(domain, entity.topic, entity.typename)
        if entity.qos.durability == TRANSIENT_LOCAL:
            self.publisher = declared.add(zenoh.ext.declare_advanced_publisher(
                declared.session, self.key, encoding=zenoh.Encoding.ZENOH_BYTES,
                cache=zenoh.ext.CacheConfig(entity.qos.depth), sample_miss_detection=zenoh.ext.MissDetectionConfig(),
                publisher_detection=True))
        else:
            self.publisher = declared.publisher(self.key, encoding=zenoh.Encoding.ZENOH_BYTES)
        self.gid = entity.gid
        self.sequence = 0
        declared.token(entity.key)

    def put(self, payload: bytes) -> None:
        self.sequence += 1
        attachment = Attachment(self.sequence, time.time_ns(), self.gid).to_bytes()
        self.publisher.put(payload, attachment=attachment)


class RosNode:
    """The ROS 2 side of ``twin`` (a :class:`twin.service.interface.Twin`) on ``session``.
    :meth:`open`, then :meth:`close` (before the session is closed)."""

    def __init__(self, twin: Any, session: zenoh.Session, config: RosConfig | None = None,
                 submit: Callable[[str, str, dict[str, float]], Any] | None = None) -> None:
        self.twin, self.session, self.config = twin, session, config or RosConfig()
        self.submit = submit or twin.submit
        self.robot_ids = list(twin.robot_ids)
        self.params = {rid: RobotParams.from_dict(twin.info(rid).get("plant", {}).get("params", {}))
                       for rid in self.robot_ids}
        self.bad_messages = 0
        self.commands = 0  # Twists taken (a burst of them is submitted as its newest)
        self.refused = 0  # velocity commands of Twists refused or withdrawn
        self._lock = threading.Lock()
        self._in_flight: set[str] = set()  # robots with a velocity command waiting for the loop
        self._next: dict[str, dict[str, float]] = {}  # the newest Twist of each, to send once it is answered
        self._declared = Declarations(session)
        self._publishers: dict[tuple[str, str], _Publisher] = {}
        self._new_params: dict[str, RobotParams] = {}  # plants changed by a params command, not yet published
        self._backlog: Backlog[Any] = Backlog(BACKLOG_TICKS, self._paced, "omnitwin-ros")
        self._zid = zid_string(session.info.zid())

    # -- lifecycle ---------------------------------------------------------------------------

    def entities(self) -> list[Entity]:
        """Every node, publisher and subscription this twin declares (what its tokens name)."""
        found, d = [], self.config.domain
        topics = ["odom", "joint_states", "robot_description", "tf", *(["clock"] if self.config.clock else []),
                  "cmd_vel"]
        ids = iter(range(2**31))  # one counter for the session, as rmw_zenoh's context keeps
        for rid in self.robot_ids:
            node = next(ids)
            found.append(Entity(d, self._zid, node, node, "NN", f"/{rid}", NODE_NAME))
            for name in topics:
                topic = f"/{name}" if name in ("tf", "clock") else f"/{rid}/{name}"
                kind = "MS" if name == "cmd_vel" else "MP"
                found.append(Entity(d, self._zid, node, next(ids), kind, f"/{rid}", NODE_NAME, topic=topic,
                                    typename=msg.TYPES[name], qos=QOS[name]))
        return found

    def open(self) -> RosNode:
        d = self._declared
        try:
            for entity in self.entities():
                if entity.kind == "NN":
                    d.token(entity.key)
                    continue
                rid, name = entity.namespace.strip("/"), entity.topic.rsplit("/", 1)[-1]  # type: ignore[union-attr]
                if entity.kind == "MS":
                    d.token(entity.key)
                    d.add(self.session.declare_subscriber(topic_key(self.config.domain, entity.topic, entity.typename),
                                                          self._twist_handler(rid)))
                elif name in ("tf", "clock") and rid != self.robot_ids[0]:
                    d.token(entity.key)  # every node announces it; the first robot's publisher carries it
                else:
                    self._publishers[(rid, name)] = _Publisher(d, entity, self.config.domain)
            for rid in self.robot_ids:
                self._describe(rid)
        except BaseException:
            d.close()
            raise
        self._backlog.start()
        self.twin.add_observer(self._backlog.push)
        if hasattr(self.twin, "add_command_observer"):
            self.twin.add_command_observer(self._on_command)
        return self

    def _describe(self, rid: str) -> None:
        """Put robot ``rid``'s URDF on robot_description (kept for late subscribers)."""
        text = urdf(self.params[rid], name=rid)
        self._publishers[(rid, "robot_description")].put(msg.serialize(msg.robot_description(text)))

    def _on_command(self, robot: str, verb: str, payload: Any, reply: dict[str, Any]) -> None:
        """A params command applied to a plant: its wheels' radii and treads change the joint
        states and the URDF, taken up by the publisher thread at its next tick (this runs on the
        loop's thread)."""
        if verb == "params" and reply.get("ok") and isinstance(reply.get("plant"), dict) and robot in self.params:
            with self._lock:
                self._new_params[robot] = RobotParams.from_dict(reply["plant"])

    def close(self) -> None:
        self.twin.remove_observer(self._backlog.push)
        self._backlog.close()
        self._declared.close()

    @property
    def dropped(self) -> int:
        """Ticks dropped because ROS publishing fell behind, since the node opened."""
        return self._backlog.dropped

    # -- in ----------------------------------------------------------------------------------

    def _twist_handler(self, rid: str) -> Callable[[zenoh.Sample], None]:
        def on_twist(sample: zenoh.Sample) -> None:
            try:
                if sample.attachment is not None:
                    Attachment.parse(sample.attachment.to_bytes())
                twist = msg.deserialize(sample.payload.to_bytes(), msg.TYPES["cmd_vel"])
                vx, vy, wz = msg.twist_velocity(twist)
            except Exception as exc:  # hostile bytes: rosbags raises many kinds; none may reach the twin
                self.bad_messages += 1
                if _worth_logging(self.bad_messages):  # a flood of junk does not flood the log
                    log.warning("ros: /%s/cmd_vel: dropped a message that is not a Twist (%d so far): %s", rid,
                                self.bad_messages, exc)
                return
            self.commands += 1
            self._drive(rid, {"vx": vx, "vy": vy, "wz": wz})

        return on_twist

    def _drive(self, rid: str, payload: dict[str, float]) -> None:
        """Submit the velocity, unless one of this robot's is still waiting for the loop: then it
        replaces what is to be sent once that one is answered (a velocity command costs the loop
        a re-planned reference, so a Twist stream faster than the loop is thinned to the newest)."""
        with self._lock:
            if rid in self._in_flight:
                self._next[rid] = payload
                return
            self._in_flight.add(rid)
        self.submit(rid, "velocity", payload).add_done_callback(lambda fut: self._answered(rid, fut))

    def _answered(self, rid: str, fut: Any) -> None:
        if fut.cancelled() or not (reply := fut.result()).get("ok", False):
            self.refused += 1
            if _worth_logging(self.refused):
                why = "the loop did not take it in time" if fut.cancelled() else reply.get("error")
                log.warning("ros: /%s/cmd_vel not applied (%d so far): %s", rid, self.refused, why)
        with self._lock:
            self._in_flight.discard(rid)
            payload = self._next.pop(rid, None)
        if payload is not None:
            self._drive(rid, payload)

    # -- out ---------------------------------------------------------------------------------

    def _paced(self, snap: Any) -> None:
        start = time.perf_counter()
        self.publish(snap)
        time.sleep((time.perf_counter() - start) * (1 / MAX_SHARE - 1))

    def publish(self, snap: Any) -> None:
        """Put one tick's messages (the publisher thread calls this for every snapshot)."""
        with self._lock:
            changed, self._new_params = self._new_params, {}
        for rid, params in changed.items():
            if params != self.params[rid]:
                self.params[rid] = params
                self._describe(rid)
        s = snap.sample
        seconds = snap.t if self.config.clock else snap.wall
        ticks = [msg.Tick(rid, s.q[i], s.xv[i], s.theta[i], s.w[i], s.u[i]) for i, rid in enumerate(snap.robot_ids)
                 if np.all(np.isfinite(s.q[i]))]  # a diverged robot's NaN reaches no ROS message
        for tick in ticks:
            self._publishers[(tick.robot, "odom")].put(msg.serialize(msg.odometry(tick, seconds)))
            self._publishers[(tick.robot, "joint_states")].put(
                msg.serialize(msg.joint_state(tick, self.params[tick.robot], seconds)))
        first = self.robot_ids[0]
        self._publishers[(first, "tf")].put(msg.serialize(msg.tf_message(ticks, seconds)))
        if self.config.clock and math.isfinite(snap.t):
            self._publishers[(first, "clock")].put(msg.serialize(msg.clock(snap.t)))
