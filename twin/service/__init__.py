"""The twin as a service: the real-time server, its Zenoh front, clients and discovery.

- :mod:`twin.service.interface`: what a twin is from outside (:class:`Twin`), which the
  server and a replay both implement;
- :mod:`twin.service.snapshot`: one tick as observers see it, and its state messages;
- :mod:`twin.service.config`: :class:`ServerConfig`;
- :mod:`twin.service.fleet`: the simulation of every robot and the per-robot commands;
- :mod:`twin.service.server`: :class:`TwinServer`, the loop, its clock and command queue;
- :mod:`twin.service.hardware_mode`: the server's side of the emulated interface board;
- :mod:`twin.service.front`: a twin on Zenoh (states, commands, info, liveliness);
- :mod:`twin.service.client`: :class:`TwinClient`, a program's end of it;
- :mod:`twin.service.discovery`: what is live on a network of twins.

Everything on Zenoh goes through :mod:`twin.infra`.
"""

from twin.service.client import StateStream, Subscription, TwinClient, TwinClientError
from twin.service.config import MODES, ServerConfig
from twin.service.hardware_mode import HardwareConfig
from twin.service.interface import Observers, Twin
from twin.service.server import ServerError, TwinServer
from twin.service.snapshot import Snapshot, encode_fleet_snapshot, encode_snapshot

__all__ = [
    "MODES",
    "HardwareConfig",
    "Observers",
    "ServerConfig",
    "ServerError",
    "Snapshot",
    "StateStream",
    "Subscription",
    "Twin",
    "TwinClient",
    "TwinClientError",
    "TwinServer",
    "encode_fleet_snapshot",
    "encode_snapshot",
]
