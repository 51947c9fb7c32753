"""How the twin serves ROS 2 (``omnitwin serve --ros``): a config without heavy imports."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["MAX_DOMAIN", "RosConfig"]

MAX_DOMAIN = 232
"""Largest ROS domain id (ROS 2's limit for its DDS middlewares; the same ids everywhere)."""


@dataclass(frozen=True)
class RosConfig:
    """``domain``: the ROS domain id (``ROS_DOMAIN_ID``, 0 to :data:`MAX_DOMAIN`); ``clock``:
    publish ``/clock`` (the twin's simulated time) and stamp every message with it, instead of
    the tick's wall time."""

    domain: int = 0
    clock: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.domain, bool) or not isinstance(self.domain, int) or not 0 <= self.domain <= MAX_DOMAIN:
            raise ValueError(f"ros domain: an integer from 0 to {MAX_DOMAIN}, got {self.domain!r}")
        if not isinstance(self.clock, bool):
            raise ValueError(f"ros clock: true or false, got {self.clock!r}")
