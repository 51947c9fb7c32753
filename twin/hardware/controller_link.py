"""A controller's end of the emulated board: read the encoder counters, write the D/A.

What the prototype's PC saw (Section 5.2): :class:`BoardClient` subscribes to
``omnitwin/<id>/hw/counts`` and publishes ``omnitwin/<id>/hw/dac``; :class:`BoardController`
runs the prototype's control program (:class:`twin.hardware.prototype.PrototypeController`)
through it. Any controller of your own can take its seat (``examples/external_controller.py``).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import zenoh

from twin.hardware.prototype import PrototypeController
from twin.infra import Declarations, Recent
from twin.protocol import CountsMessage, DacMessage, check_robot_id, counts_key, dac_key
from twin.protocol.guard import Ignored, SequenceGuard

__all__ = ["BoardClient", "BoardController"]

log = logging.getLogger(__name__)

class BoardClient:
    """A controller's end of the bridge: read the counters, write the D/A.

    ``session`` is an open Zenoh session (the caller closes it). :meth:`next` waits for the
    counts of a new sampling instant; :meth:`write` sends the voltages for it. Counts that do
    not decode, or whose instant is far from the stream's (:class:`twin.protocol.guard.SequenceGuard`),
    are ignored and counted (``invalid``, ``ignored``), and never hide the real ones.
    """

    def __init__(self, session: zenoh.Session, robot: str, source: str = "controller") -> None:
        self.robot = check_robot_id(robot)
        self.source = source
        self._guard = SequenceGuard()
        self._counts: Recent[CountsMessage] = Recent(CountsMessage.from_json, lambda m: m.seq,
                                                     believe=self._guard.accept,
                                                     on_ignored=Ignored(log.warning, "counts").note)
        self._declared = Declarations(session)
        self._pub = self._declared.publisher(dac_key(robot), block=False)
        self._declared.subscriber(counts_key(robot), self._counts.feed)
        self.last_seq = -1

    @property
    def invalid(self) -> int:
        """Counts messages that did not decode."""
        return self._counts.invalid

    @property
    def ignored(self) -> int:
        """Counts messages whose instant could not be believed."""
        return self._counts.ignored

    def next(self, timeout: float | None = None) -> CountsMessage | None:
        """The counts of the newest instant after the last one read, or ``None`` after ``timeout`` [s]."""
        deadline = None if timeout is None else time.monotonic() + timeout
        return self._take(self._counts.wait(lambda by_seq: _newest_after(by_seq, self.last_seq), deadline))

    def read(self, seq: int, deadline: float | None) -> CountsMessage | None:
        """The counts of instant ``seq`` (or of the earliest later one), waiting until ``deadline`` (monotonic s)."""
        return self._take(self._counts.wait(lambda by_seq: _earliest_from(by_seq, seq), deadline))

    def _take(self, msg: CountsMessage | None) -> CountsMessage | None:
        if msg is not None:
            self.last_seq = msg.seq
        return msg

    def write(self, seq: int, v: Any) -> None:
        """Send the voltages v (4,) [V] for the period that starts at instant ``seq``."""
        self._pub.put(DacMessage(int(seq), tuple(float(x) for x in v), self.source).to_json())  # type: ignore[arg-type]

    def reset(self) -> None:
        """Accept counts of any instant again (after the twin's clock went back)."""
        self.last_seq = -1
        self._guard.reset()
        self._counts.clear()

    def close(self) -> None:
        self._declared.close()


def _newest_after(by_seq: Mapping[int, CountsMessage], seq: int) -> CountsMessage | None:
    later = [n for n in by_seq if n > seq]
    return by_seq[max(later)] if later else None


def _earliest_from(by_seq: Mapping[int, CountsMessage], seq: int) -> CountsMessage | None:
    later = [n for n in by_seq if n >= seq]
    return by_seq[min(later)] if later else None


class BoardController:
    """The prototype's control program (:class:`twin.hardware.PrototypeController`) on a board.

    Each :meth:`step` takes the counts of one instant, turns the free-running counters into
    pulses (over however many periods passed since the last counts it saw), runs dead
    reckoning, resolved acceleration control and Eq 40, and returns the voltages to write. A
    new ``boot`` of the bridge is a power-up of the board: the D/A is back at 0 V, so the Eq 40
    sum starts again from 0 (dead reckoning carries on: the counters follow the twin's angles).
    A change of ``resets`` (the twin moved the robot) needs :meth:`reset` with the new pose;
    without it the counts of that instant are only taken as the new baseline.
    """

    def __init__(self, program: PrototypeController) -> None:
        self.program = program
        self._last: CountsMessage | None = None

    def reset(self, q0: np.ndarray) -> None:
        """Start again from the known pose q0 (after the twin was reset); the next counts are the baseline."""
        self.program.reset(q0)
        self._last = None

    def step(self, counts: CountsMessage, xd: np.ndarray, xvd: np.ndarray, xad: np.ndarray) -> np.ndarray:
        """Voltages (4,) [V] for the instant of ``counts``, given the desired pose, velocity, acceleration (3,)."""
        last = self._last
        self._last = counts
        if last is None or counts.resets != last.resets:
            if last is not None:
                self.program.restorative.reset()
            P, Ps, periods = np.zeros(4, np.int64), np.zeros(2, np.int64), 1
        else:
            P = np.subtract(counts.wheel_total, last.wheel_total)
            Ps = np.subtract(counts.steer_total, last.steer_total)
            periods = max(1, counts.seq - last.seq)
            if counts.boot != last.boot:
                self.program.restorative.reset()
        return self.program.step(P, Ps, xd, xvd, xad, periods)
