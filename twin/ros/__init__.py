"""ROS 2 for the twin: standard messages (:mod:`twin.ros.messages`), rmw_zenoh's wire format
(:mod:`twin.ros.rmw`) and a ROS 2 node per robot on the server's Zenoh session
(:mod:`twin.ros.node`). No ROS installation is needed: messages come from ``rosbags``.

Only :class:`RosConfig` is imported here (it is light); import the modules for the rest.
"""

from twin.ros.config import MAX_DOMAIN, RosConfig

__all__ = ["MAX_DOMAIN", "RosConfig"]
