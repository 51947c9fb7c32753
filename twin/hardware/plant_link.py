"""The server's end of the emulated board: the drives' torques of each period, and faults flagged.

:class:`PlantLink` subscribes to ``omnitwin/<id>/plant/torque`` (what the bridge's drives
deliver) and watches the bridge's liveliness token; :class:`Supervisor` decides, period by
period, what torque the plant holds and what the state reports about the bridge.
"""

from __future__ import annotations

import dataclasses
import logging
from typing import Any

import numpy as np
import zenoh

from twin.hardware.board import BoardParams, brake_torque
from twin.infra import Declarations, Recent
from twin.protocol import TorqueMessage, bridge_alive_key, check_robot_id, counts_key, torque_key
from twin.protocol.guard import Ignored, SequenceGuard

__all__ = ["PlantLink", "Supervisor"]

log = logging.getLogger(__name__)

class PlantLink:
    """The server's end of the bridge: the torques of each period and the bridge's liveliness.

    ``session`` is an open Zenoh session (the caller closes it). Torque messages that do not
    decode, or whose instant is far from the stream's, are ignored and counted, and never
    hide the real ones (the server waits for the one of its instant).
    """

    def __init__(self, session: zenoh.Session, robot: str) -> None:
        self.robot = check_robot_id(robot)
        self._guard = SequenceGuard()
        self._torque: Recent[TorqueMessage] = Recent(TorqueMessage.from_json, lambda m: m.seq,
                                                     believe=self._guard.accept,
                                                     on_ignored=Ignored(log.warning, f"{robot}'s torques").note)
        self._alive = False
        self._counted = False  # the bridge has published counts since its token appeared
        self._declared = Declarations(session)
        self._declared.subscriber(torque_key(robot), self._torque.feed)
        self._declared.subscriber(counts_key(robot), self._on_counts)
        self._declared.liveliness_subscriber(bridge_alive_key(robot), self._on_token)

    def _on_token(self, sample: zenoh.Sample) -> None:
        with self._torque.cond:
            self._alive = sample.kind == zenoh.SampleKind.PUT
            if not self._alive:  # the next bridge must show it sees the states before it is waited for
                self._counted = False
            self._torque.cond.notify_all()

    def _on_counts(self, sample: zenoh.Sample) -> None:
        self._counted = True

    @property
    def ready(self) -> bool:
        """Whether a bridge is there and has answered a state (one that has just started has not
        seen one yet, so waiting for it would be in vain)."""
        return self._alive and self._counted

    @property
    def alive(self) -> bool:
        """Whether a bridge holds its liveliness token."""
        return self._alive

    @property
    def invalid(self) -> int:
        """Malformed torque messages received."""
        return self._torque.invalid

    @property
    def ignored(self) -> int:
        """Torque messages whose instant could not be believed."""
        return self._torque.ignored

    def wait(self, seq: int, deadline: float | None) -> TorqueMessage | None:
        """The torques for instant ``seq``, or ``None`` at ``deadline`` (monotonic s) or when the bridge is gone."""
        sentinel = object()

        def ready(by_seq: Any) -> Any:
            if not self._alive:
                return sentinel
            return by_seq.get(seq)

        msg = self._torque.wait(ready, deadline)
        return None if msg is sentinel or not self._alive else msg  # type: ignore[return-value]

    def reset(self) -> None:
        """Accept torques of any instant again (after the twin's clock went back)."""
        self._guard.reset()
        self._torque.clear()

    def close(self) -> None:
        self._declared.close()


class Supervisor:
    """What the server applies in hardware mode, period by period, and how it flags the bridge.

    ``update(msg, alive, w)`` takes the bridge's torque message for the period (``None`` if it
    missed the deadline), whether its liveliness token is held, and the true wheel rates w (4,)
    [rad/s]; it returns the torques to hold and sets ``status``:

    - ``none``: no period has passed yet;
    - ``ok`` / ``hold`` / ``watchdog``: the bridge answered in time (its own status);
    - ``late``: it missed this period's deadline: no torque (coast), never a stale one;
    - ``lost``: the token is gone, or ``lost_after`` periods in a row were missed: a fault; the
      drives brake the wheels to rest with the bounded torque of :func:`twin.hardware.brake_torque`.

    ``missed`` counts missed deadlines, ``faults`` the times the bridge was lost, and
    ``saturated`` says whether a D/A channel was at its rail over the period (so part of the
    controller's torque was not delivered; only a message in time says so).
    """

    def __init__(self, board: BoardParams | None = None, lost_after: int = 5) -> None:
        if not (isinstance(lost_after, int) and lost_after >= 1):
            raise ValueError(f"lost_after must be a positive number of periods, got {lost_after!r}")
        self.board = board or BoardParams()
        self.lost_after = lost_after
        self.status = "none"  # no period yet
        self.missed = 0
        self.faults = 0
        self.saturated = False
        self._in_a_row = 0

    @property
    def fault(self) -> bool:
        return self.status == "lost"

    def update(self, msg: TorqueMessage | None, alive: bool, w: np.ndarray) -> np.ndarray:
        if msg is not None and alive:
            self._in_a_row = 0
            self.status = msg.status
            self.saturated = any(msg.saturated)
            return np.array(msg.u)
        self.saturated = False
        self.missed += 1
        self._in_a_row += 1
        if not alive or self._in_a_row >= self.lost_after:
            if self.status != "lost":
                self.faults += 1
            self.status = "lost"
            return brake_torque(np.nan_to_num(w), self.board.brake_gain, self.board.brake_limit)
        if self.status != "lost":
            self.status = "late"
            return np.zeros(4)
        return brake_torque(np.nan_to_num(w), self.board.brake_gain, self.board.brake_limit)

    def to_dict(self) -> dict[str, Any]:
        return {"status": self.status, "missed": self.missed, "faults": self.faults,
                "lost_after": self.lost_after, "board": dataclasses.asdict(self.board)}
