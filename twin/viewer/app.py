"""The viewer: a viser server showing a running twin, on its own thread.

The twin's loop calls :meth:`Viewer.observe` after every step; it only keeps the snapshot and
wakes the viewer's thread, so the loop never waits for a browser. The thread pushes the scene
at up to ``scene_rate`` Hz and the plots at ``plot_rate`` Hz; viser keeps one buffer of scene
messages for every client and drops superseded updates for a client that falls behind, and a
client that connects late is sent the whole current scene.
"""

from __future__ import annotations

import errno
import math
import queue
import socket
import sys
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import viser

from twin import assets
from twin.model.params import RobotParams
from twin.service.interface import Twin
from twin.viewer.access import Gatekeeper, allowed_origins
from twin.viewer.estimate import EstimatePanel
from twin.viewer.gui import ControlPanel, StatusLine
from twin.viewer.plots import LivePlots
from twin.viewer.scene import FleetScene

__all__ = ["Viewer", "ViewerConfig", "ViewerError", "check_address"]


class ViewerError(RuntimeError):
    """The viewer cannot start: its address cannot be bound (a host that is not this
    machine's, a name that does not resolve, a port in use)."""


def check_address(host: str, port: int) -> None:
    """``ViewerError`` unless ``host:port`` can be listened on now.

    viser, given an address it cannot bind, tries the next 999 ports and then waits forever
    for a server that never comes up; and given a port in use it moves to another one
    silently. So the viewer checks first, and says what is wrong in one line.
    """
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except socket.gaierror as exc:
        raise ViewerError(f"viewer host {host!r} does not resolve: {exc.strerror}") from None
    family, kind, proto, _, address = infos[0]
    with socket.socket(family, kind, proto) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(address)
        except OSError as exc:
            what = "is in use (pick another with --viewer-port)" if exc.errno == errno.EADDRINUSE else (
                f"cannot be listened on: {exc.strerror}")
            raise ViewerError(f"viewer address {host}:{port} {what}") from None


@dataclass(frozen=True)
class ViewerConfig:
    """Where the viewer listens and how often it updates.

    host, port: the HTTP/websocket address (loopback unless asked otherwise).
    scene_rate, plot_rate [Hz]: most scene and plot updates per second.
    info_interval [s]: how often the GUI re-reads the selected robot's info.
    plot_window [s]: the plots' sliding window. trail_length [s]: how much path is kept.
    read_only: no controls at all. token: a browser gets controls of its own once it has
    entered this token in the panel (the others stay read-only). origins: page origins
    accepted besides the viewer's own (:mod:`twin.viewer.access`).
    """

    host: str = "127.0.0.1"
    port: int = 8080
    scene_rate: float = 25.0
    plot_rate: float = 10.0
    info_interval: float = 0.5
    plot_window: float = 10.0
    trail_length: float = 120.0
    label: str = "omnitwin"
    read_only: bool = False
    token: str | None = None
    origins: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.read_only and self.token is not None:
            raise ValueError("a read-only viewer has no controls to unlock: give read_only or a token, not both")
        if self.token is not None and not (isinstance(self.token, str) and len(self.token) >= 8):
            raise ValueError("a viewer token must be at least 8 characters")
        object.__setattr__(self, "origins", tuple(self.origins))
        for name in ("scene_rate", "plot_rate", "info_interval", "plot_window", "trail_length"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"viewer {name} must be a positive number, got {value!r}")
        if not (isinstance(self.port, int) and 0 <= self.port <= 65535):
            raise ValueError(f"viewer port must be 0-65535, got {self.port!r}")


VIEW_DIRECTION = np.array([-0.55, -0.68, 0.48]) / np.linalg.norm([-0.55, -0.68, 0.48])
"""From the target towards the camera when the viewer frames: behind and to the right of the
robot's start heading (+Xw), about 29 degrees above the ground."""
ASSUMED_ASPECT = 0.6
"""The canvas's width over height the first camera is framed for, before a browser says (the
canvas between the docked plots and panel of a 1280 x 800 window)."""
FRAME_MARGIN = 1.15
"""The framed circle's radius over the robots' reach: a little ground around them."""


def framing(points: np.ndarray, reach: float, fov: float, aspect: float) -> tuple[np.ndarray, np.ndarray]:
    """Camera position and look-at point [m, world frame] that show every robot whose point O
    is in ``points`` (N, 2) [m] and whose parts are within ``reach`` [m] of it, for a camera of
    vertical field of view ``fov`` [rad] on a canvas ``aspect`` = width / height.

    The camera looks along :data:`VIEW_DIRECTION` at the middle of the robots' bounding box,
    from just far enough that a sphere around them all fits the narrower field of view.
    """
    points = np.atleast_2d(np.asarray(points, dtype=float))
    middle = (points.min(axis=0) + points.max(axis=0)) / 2
    radius = FRAME_MARGIN * (float(np.max(np.linalg.norm(points - middle, axis=1))) + reach)
    half = min(fov / 2, math.atan(math.tan(fov / 2) * aspect))
    look_at = np.array([middle[0], middle[1], 0.15])
    return look_at + radius / math.sin(half) * VIEW_DIRECTION, look_at


def _params(info: dict[str, Any]) -> RobotParams:
    return RobotParams.from_dict(info.get("plant", {}).get("params", {}))


class Viewer:
    """The browser twin of ``twin``: scene, GUI and live plots on a viser server.

    >>> viewer = Viewer(server, ViewerConfig(port=8080)).start()   # doctest: +SKIP
    >>> print(viewer.url)                                          # doctest: +SKIP
    >>> viewer.stop()                                              # doctest: +SKIP
    """

    def __init__(self, twin: Twin, config: ViewerConfig = ViewerConfig(),
                 estimates: Callable[[str], Any] | None = None) -> None:
        self.twin = twin
        self.config = config
        self.estimates = estimates  # robot id -> its latest online estimate (serve --estimate), or None
        self.estimate_panel: EstimatePanel | None = None
        self.server: viser.ViserServer | None = None
        self.scene: FleetScene | None = None
        self.plots: LivePlots | None = None
        self.panel: ControlPanel | None = None  # the shared controls (open mode)
        self.panels: dict[int | None, ControlPanel] = {}  # by browser (None: the shared one)
        self.selected = 0  # the robot the status, plots and scene label follow
        self.gate: Gatekeeper | None = None
        self.updates = 0
        self._latest: Any = None
        self._pending: deque[Any] = deque(maxlen=512)
        self._wake = threading.Event()
        self._stopped = threading.Event()
        self._thread: threading.Thread | None = None
        self._follow = False
        self._framed: dict[int, tuple[float, np.ndarray]] = {}  # client: (aspect, position) framed for
        self._frame_asked: dict[int, bool] = {}  # clients that asked to frame the selected robot
        self._errors: set[str] = set()
        self._observer = self.observe  # one bound method, so the twin can remove it by identity
        self._actions: queue.SimpleQueue[Callable[[], None]] = queue.SimpleQueue()  # GUI -> thread

    @property
    def url(self) -> str:
        """The viewer's address, e.g. ``http://127.0.0.1:8080`` (viser may move off a taken port)."""
        if self.server is None:
            raise RuntimeError("the viewer is not started")
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    def start(self) -> Viewer:
        """Open the viser server, build the scene and GUI, start following the twin."""
        if self.server is not None:
            raise RuntimeError("this viewer was already started")
        ids = list(self.twin.robot_ids)
        infos = [self.twin.info(rid) for rid in ids]
        cfg = self.config
        check_address(cfg.host, cfg.port)
        self.server = viser.ViserServer(host=cfg.host, port=cfg.port, label=cfg.label, verbose=False)
        try:
            server = self.server
            server.gui.configure_theme(control_width="large", dark_mode=False)
            self._starts = np.array([i["initial"]["q0"][:2] if "initial" in i else [0.0, 0.0] for i in infos])
            self._reach = assets.reach(_params(infos[0]))
            position, look_at = framing(self._starts, self._reach, server.initial_camera.fov, ASSUMED_ASPECT)
            server.initial_camera.position, server.initial_camera.look_at = position, look_at
            self.scene = FleetScene(server, [_params(i) for i in infos], ids, trail_length=cfg.trail_length)
            self.status = StatusLine(server.gui)
            self.gate = Gatekeeper(server, allowed_origins(cfg.host, server.get_port(), cfg.origins), cfg.token,
                                   cfg.read_only, on_unlock=self._give_controls)
            server.on_client_connect(self.gate.on_connect)
            server.on_client_disconnect(self._forget)
            if self.gate.mode == "open":
                self.panel = self.panels[None] = self._panel(server.gui)
                self.panel.apply_info(infos[0])
            elif self.gate.mode == "read-only":
                server.gui.add_markdown("**Read-only viewer**: the twin is driven over Zenoh only.")
            if self.gate.mode != "read-only":
                server.scene.on_click()(self._clicked)
            period = float(infos[0].get("period", 0.02))
            self.plot_panel = server.gui.add_panel()
            with self.plot_panel.add_tab("Plots", viser.Icon.CHART_LINE):
                self.plots = LivePlots(server.gui, window=cfg.plot_window, period=period)
            if self.estimates is not None:
                with self.plot_panel.add_tab("Estimate", viser.Icon.GAUGE):
                    self.estimate_panel = EstimatePanel(server.gui, self.estimates, self._adopt_estimate,
                                                        window=cfg.plot_window, period=period)
            self.plot_panel.dock_left()
            server.gui.main_panel.dock_right()
            self.plot_panel.set_width(400)
        except BaseException:
            self.server.stop()
            raise
        self._thread = threading.Thread(target=self._run, name="omnitwin-viewer", daemon=True)
        self._thread.start()
        self.twin.add_observer(self._observer)
        return self

    def stop(self) -> None:
        """Stop the thread and the viser server (the twin keeps running)."""
        self._stopped.set()
        remove = getattr(self.twin, "remove_observer", None)
        if remove is not None:
            remove(self._observer)
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        if self.server is not None:
            self.server.stop()

    def __enter__(self) -> Viewer:
        return self.start() if self.server is None else self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- the twin's side: return at once ------------------------------------------------

    def observe(self, snapshot: Any) -> None:
        """Called from the twin's loop after every step: keep the snapshot, wake the thread."""
        if self._stopped.is_set():
            return
        self._latest = snapshot
        self._pending.append(snapshot)
        self._wake.set()

    # -- the viewer's thread ------------------------------------------------------------

    def _select(self, index: int) -> None:
        """From a GUI callback: hand the change to the viewer's thread, which owns the scene."""
        self._actions.put(lambda: self._apply_select(index))
        self._wake.set()

    def _view(self, name: str, value: Any) -> None:
        self._actions.put(lambda: self._apply_view(name, value))
        self._wake.set()

    def _panel(self, gui: viser.GuiApi) -> ControlPanel:
        assert self.gate is not None
        return ControlPanel(gui, self.twin, on_select=self._select, on_view=self._view,
                            may_drive=self.gate.may_drive, pose=self._pose)

    def _pose(self, index: int) -> np.ndarray | None:
        """Robot ``index``'s pose [x, y, phi, phi1, phi2] at the last tick (None before it)."""
        snapshot = self._latest
        return None if snapshot is None else np.atleast_2d(snapshot.sample.q)[index]

    def _clicked(self, event: Any) -> None:
        """A click in the scene: click-to-go for the panel of the browser that clicked, if it has one."""
        panel = self.panels.get(event.client_id, self.panels.get(None))
        if panel is not None:
            panel.teleop.go_to(event)

    def _give_controls(self, client: viser.ClientHandle) -> None:
        """A browser entered the token: controls of its own, in its own panel."""
        panel = self._panel(client.gui)
        panel.apply_info(self.twin.info(panel.robot_id))
        self.panels[client.client_id] = panel
        self._wake.set()

    def _forget(self, client: viser.ClientHandle) -> None:
        assert self.gate is not None
        self.gate.on_disconnect(client)
        self.panels.pop(client.client_id, None)

    def _apply_select(self, index: int) -> None:
        assert self.scene is not None and self.plots is not None
        self.selected = index
        self.scene.select(index)
        self._pending.clear()
        self.plots.clear()

    def _apply_view(self, name: str, value: Any) -> None:
        assert self.scene is not None
        if name == "follow":
            self._follow = bool(value)
        elif name == "frames":
            self.scene.show_frames(bool(value))
        elif name == "trails":
            self.scene.show_trails(bool(value))
        elif name == "clear_trails":
            self.scene.clear_trails()
        elif name == "frame":
            self._frame_asked[int(value)] = True

    def _run(self) -> None:
        cfg = self.config
        last_scene = last_plot = last_info = last_status = -math.inf
        shown = None
        while not self._stopped.is_set():
            now = time.monotonic()
            wait = max(0.0, min(last_scene + 1.0 / cfg.scene_rate, last_info + cfg.info_interval) - now)
            if self._wake.wait(timeout=max(wait, 1e-3)) and time.monotonic() < last_scene + 1.0 / cfg.scene_rate:
                time.sleep(max(0.0, last_scene + 1.0 / cfg.scene_rate - time.monotonic()))
            self._wake.clear()
            if self._stopped.is_set():
                break
            now = time.monotonic()
            try:
                assert self.server is not None and self.plots is not None
                with self.server.atomic():
                    while not self._actions.empty():
                        self._actions.get_nowait()()
                    self._drain_plots()
                    self._frame_clients()
                    snapshot = self._latest
                    if snapshot is not None and snapshot is not shown:
                        self._show(snapshot)
                        shown, last_scene = snapshot, now
                        self.updates += 1
                    if now - last_plot >= 1.0 / cfg.plot_rate:
                        self.plots.refresh()
                        if self.estimate_panel is not None:
                            self.estimate_panel.update(self.twin.robot_ids[self.selected])
                        last_plot = now
                    due = now - last_info >= cfg.info_interval
                    self._refresh_info(due)
                    if due:
                        last_info = now
                    if snapshot is not None and now - last_status >= 0.25:
                        self.status.show(self.twin.robot_ids[self.selected], float(snapshot.t),
                                         bool(snapshot.running), str(snapshot.mode), int(snapshot.overruns),
                                         getattr(snapshot, "rate", None),
                                         " · ".join(filter(None, (self._motion_note(snapshot),
                                                                  self._bridge_note(snapshot)))))
                        last_status = now
                self.server.flush()
            except Exception as exc:  # keep showing: report each distinct failure once
                key = f"{type(exc).__name__}: {exc}"
                if key not in self._errors:
                    self._errors.add(key)
                    print(f"omnitwin viewer: {key}", file=sys.stderr)
                    traceback.print_exc(file=sys.stderr)

    def _motion_note(self, snapshot: Any) -> str:
        """The selected robot in velocity mode: say so, and when its deadman has run out."""
        motion = getattr(snapshot, "motion", ())
        if not motion or motion[self.selected] != "velocity":
            return ""
        deadman = getattr(snapshot, "deadman", ())
        return "velocity mode" + (" (no command: stopping)" if deadman and deadman[self.selected] else "")

    def _bridge_note(self, snapshot: Any) -> str:
        """The selected robot's bridge status in hardware mode, else nothing."""
        bridge = getattr(snapshot, "bridge", None)
        if not bridge:
            return ""
        i = self.selected
        fault = getattr(snapshot, "fault", None)
        note = f"bridge {bridge[i]}"
        if fault and fault[i]:
            note += f" ({fault[i]})"
        saturated = getattr(snapshot, "saturated", None)
        if saturated and saturated[i]:
            note += ", D/A at its rail: part of the torque not delivered"
        return note

    def _drain_plots(self) -> None:
        assert self.plots is not None
        i = self.selected
        while self._pending:
            snap = self._pending.popleft()
            s = snap.sample
            self.plots.push(float(snap.t), np.atleast_2d(s.e)[i], np.atleast_2d(s.u)[i], np.atleast_2d(s.q)[i])

    def _show(self, snapshot: Any) -> None:
        assert self.scene is not None
        s = snapshot.sample
        poses = self.scene.update(float(snapshot.t), np.atleast_2d(s.q), np.atleast_2d(s.theta), np.atleast_2d(s.xd))
        if self._follow:
            self._camera_follow(poses.platform_pos[self.scene.selected])

    def _frame_clients(self) -> None:
        """Frame the fleet for each browser that connected since, once its camera is known (the
        canvas's shape decides the distance), and again when its canvas changes shape while the
        camera is still where it was put; frame the selected robot for a browser that asked."""
        assert self.server is not None and self.scene is not None
        clients = self._browsers()
        for gone in set(self._framed) - set(clients):
            del self._framed[gone]
        for client_id, client in clients.items():
            camera = client.camera
            try:
                fov, aspect, position = camera.fov, camera.aspect, np.asarray(camera.position)
            except AssertionError:  # no camera message from this client yet
                continue
            asked = self._frame_asked.pop(client_id, False)
            if client_id in self._framed and not asked:
                framed_aspect, framed_position = self._framed[client_id]
                moved = not np.allclose(position, framed_position, atol=1e-3)
                if moved or math.isclose(aspect, framed_aspect, rel_tol=0.01):
                    continue
            points = self._starts if self.scene.poses is None else self.scene.poses.platform_pos[:, :2]
            if asked:
                points = points[self.scene.selected: self.scene.selected + 1]
            camera.position, camera.look_at = framing(points, self._reach, fov, aspect)
            self._framed[client_id] = (aspect, np.asarray(camera.position).copy())

    def _adopt_estimate(self, event: Any, message: Any) -> None:
        """The Estimate tab's "Adopt estimate", through the controls of the browser that pressed it
        (the shared ones in open mode; none for a read-only or locked browser: nothing is sent)."""
        client = getattr(event, "client", None)
        panel = self.panels.get(None) or (self.panels.get(client.client_id) if client is not None else None)
        if panel is not None:
            panel.send_estimate(event, message)

    def _browsers(self) -> dict[int, Any]:
        """The connected browsers, without those being disconnected for their origin."""
        assert self.server is not None and self.gate is not None
        return {cid: c for cid, c in self.server.get_clients().items() if not self.gate.refused(cid)}

    def _camera_follow(self, target: np.ndarray) -> None:
        assert self.server is not None
        target = np.asarray(target, dtype=float) + np.array([0.0, 0.0, 0.3])
        for client in self._browsers().values():
            camera = client.camera
            try:
                offset = np.asarray(camera.position) - np.asarray(camera.look_at)
            except AssertionError:  # no camera message from this client yet
                continue
            if np.linalg.norm(np.asarray(camera.look_at) - target) > 1e-3:
                camera.position = target + offset  # moves look_at with it, onto the target

    def _refresh_info(self, due: bool) -> None:
        """Every panel that asked (a command answered, another robot picked), or all when
        ``due``, shown its robot's info; the scene drawn with the selected robot's plant."""
        assert self.scene is not None
        infos: dict[int, dict[str, Any]] = {}
        for panel in list(self.panels.values()):
            if panel.refresh_due() or due:
                if panel.selected not in infos:
                    infos[panel.selected] = self.twin.info(panel.robot_id)
                panel.apply_info(infos[panel.selected])
        if due and self.selected not in infos:
            infos[self.selected] = self.twin.info(self.twin.robot_ids[self.selected])
        for i, info in infos.items():
            if "plant" in info:
                self.scene.set_robot_params(i, _params(info))
