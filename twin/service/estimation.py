"""Online estimation in the server: a recursive estimator per robot, published and recorded.

:class:`OnlineEstimation` watches a :class:`twin.service.TwinServer`'s ticks (an observer: the
loop only queues the snapshot) and, on its own thread, feeds each robot's
:class:`twin.learn.rls.RecursiveEstimator` with every period: the twin's state at the
period's two ends and the torque held over it (in ideal mode the one the previous state
shows, held from there; in hardware mode the one the drives delivered, which the state at
the period's end shows). After each period it publishes an
:class:`twin.protocol.EstimateMessage` on ``omnitwin/<id>/estimate`` (and hands it to the
``listeners``, a recorder's say). A period across a reset, a fault, a paused or skipped
clock is not used; when the estimators fall behind the loop (a large fleet), ticks are dropped
rather than queued without end. ``latest(robot)`` is the last message.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from twin import protocol
from twin.infra import Declarations
from twin.infra.backlog import Backlog
from twin.learn.regressor import PARAMETERS, platform_frame
from twin.learn.rls import FORGETTING_TIME, RecursiveEstimator
from twin.model.params import RobotParams

__all__ = ["OnlineEstimation"]

log = logging.getLogger(__name__)
QUEUE_SIZE = 1000
"""Ticks queued for the estimators at most; beyond it the oldest is dropped (counted in
``dropped``): a period whose ends are not both seen is not used, so a dropped tick costs two
periods."""


class OnlineEstimation:
    """A recursive estimator per robot of ``server`` (see the module docstring).

    ``params``: each robot's starting values (default: its controller's, from its info);
    ``casters``, ``friction``, ``forgetting_time``: the estimators'; ``listeners``: called
    with (key, JSON bytes, seq) for every message published. Call :meth:`start` once the
    server has started (it publishes on the server's session) and :meth:`close` before the
    server stops.
    """

    def __init__(self, server: Any, params: Sequence[RobotParams] | None = None, casters: str = "exact",
                 friction: bool = False, forgetting_time: float = FORGETTING_TIME,
                 listeners: Sequence[Callable[[str, bytes, int], None]] = ()) -> None:
        self.server = server
        self.ids = list(server.robot_ids)
        if params is None:
            params = [RobotParams.from_dict(server.info(rid)["controller"]["params"]) for rid in self.ids]
        self.estimators = [RecursiveEstimator(p, server.period, casters, friction, forgetting_time) for p in params]
        self.listeners = list(listeners)
        self.published = 0
        self.error: BaseException | None = None
        self._latest: dict[str, protocol.EstimateMessage] = {}
        self._diverged_at: list[float | None] = [None] * len(self.ids)
        self._previous: Any = None
        self._backlog: Backlog[Any] = Backlog(QUEUE_SIZE, self._consume, "omnitwin-estimation")
        self._declared: Declarations | None = None
        self._publishers: list[Any] = []
        self._lock = threading.Lock()

    @property
    def dropped(self) -> int:
        """Ticks not used because the estimators were behind."""
        return self._backlog.dropped

    def start(self) -> OnlineEstimation:
        """Declare the publishers on the server's session and start watching its ticks."""
        session = self.server.session
        if session is not None:
            self._declared = Declarations(session)
            self._publishers = [self._declared.publisher(protocol.estimate_key(rid)) for rid in self.ids]
        self._backlog.start()
        self.server.add_observer(self._backlog.push)  # the loop only queues the tick
        return self

    def latest(self, robot: str) -> protocol.EstimateMessage | None:
        """The robot's last estimate message (None before its first period)."""
        with self._lock:
            return self._latest.get(robot)

    def close(self, timeout: float = 5.0) -> None:
        """Stop watching, drop what is still queued, undeclare the publishers."""
        self.server.remove_observer(self._backlog.push)
        self._backlog.close(timeout=timeout)
        if self._declared is not None:
            self._declared.close()
            self._declared = None

    def _consume(self, snapshot: Any) -> None:
        if self.error is not None:
            return
        try:
            self._update(snapshot)
        except Exception as exc:  # report it, keep the server running
            self.error = exc
            log.exception("online estimation failed; it stops")

    def _update(self, snap: Any) -> None:
        prev, self._previous = self._previous, snap
        if prev is None or snap.k != prev.k + 1:
            return
        s, p = snap.sample, prev.sample
        psi0, v0 = platform_frame(np.asarray(p.q), np.asarray(p.xv))
        psi1, v1 = platform_frame(np.asarray(s.q), np.asarray(s.xv))
        held = np.asarray(s.u if snap.mode == "hardware" else p.u, dtype=float)
        for i, (rid, estimator) in enumerate(zip(self.ids, self.estimators)):
            if (snap.resets and snap.resets[i] != prev.resets[i]) or (snap.fault and (snap.fault[i] or prev.fault[i])):
                continue
            if not (np.all(np.isfinite(v0[i])) and np.all(np.isfinite(v1[i])) and np.all(np.isfinite(held[i]))):
                continue
            residual = estimator.update([*psi0[i].tolist(), *v0[i].tolist()], [*psi1[i].tolist(), *v1[i].tolist()],
                                        held[i].tolist())
            free = estimator.free
            if residual.diverged:
                self._diverged_at[i] = snap.t
            msg = protocol.EstimateMessage(
                snap.seq, snap.k, snap.t, [PARAMETERS[j] for j in free], estimator.theta[free].tolist(),
                estimator.std[free].tolist(), estimator.nominal[free].tolist(),
                tuple(residual.acceleration.tolist()), residual.normalised, residual.diverged, estimator.updates,
                self._diverged_at[i])
            raw = msg.to_json()
            with self._lock:
                self._latest[rid] = msg
            if self._publishers:
                self._publishers[i].put(raw)
            for listener in self.listeners:
                listener(protocol.estimate_key(rid), raw, snap.seq)
            self.published += 1
