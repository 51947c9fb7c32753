"""The control panel: every control sends a command through the twin's one command path.

A change made here is a command like any Zenoh client's (``submit(robot, verb, payload)``);
the panel never touches the simulation. It shows what the twin reports, not what was typed:
:meth:`ControlPanel.apply_info` puts the robot's ``info`` into the controls (called when a
command is answered and every half second), so a change made by a Zenoh client shows here
too. A control is written only when the twin's value changed since it was last shown, or
after the twin refused what the user typed there; and never within a second of the user
moving it, so an input does not change under the cursor while its command is on the way. The
inputs take any number: the twin decides, and a refusal is shown with its reason (as a
notice to the user who sent it and on the panel's "refused" line) while the control returns
to the twin's value. Their hints give the ranges the twin accepts.

Controls: robot selector (a fleet), clock (play, pause, step, reset, real-time factor),
view (camera follow, frames, trails), drive (a velocity pad, keys and click-to-go:
:mod:`twin.viewer.teleop`), trajectory (every one of :mod:`twin.model.trajectory`, with
inputs built from :func:`twin.model.trajectory.parameters`), gains Kp and Kv per axis with the
ideal closed loop's natural frequency sqrt(Kp) and damping ratio Kv / (2 sqrt(Kp)) (Eq 36),
driving gain factors k1, k2, plant and controller parameters (and a payload added to the
plant alone, to see a mismatched controller), and the feedback mode when the server offers
more than one.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

import viser

from twin.model import trajectory as trajectories
from twin.model.control import KP_MAX, KV_MAX, POORLY_DAMPED, GainError, Gains
from twin.model.models import MODELS
from twin.model.params import RANGES, RobotParams
from twin.protocol.commands import DEFAULT_FRAME, FRAMES, MAX_RATE, MAX_STEPS, MIN_RATE
from twin.service.interface import Twin
from twin.viewer.teleop import Teleop

__all__ = ["PAYLOAD_FOOTPRINT", "ControlPanel", "StatusLine", "payload_inertia"]

AXES = ("x", "y", "phi")
MODES = ("ideal", "hardware")
HOLD_AFTER_EDIT = 1.0  # seconds a control the user moved is not overwritten from info
PRECISION = 6  # decimals a number input shows: the twin's values as they are, not rounded to a step
_NOTHING = object()
PAYLOAD_FOOTPRINT = (1.1, 0.6)
"""A payload is drawn as a uniform slab over the platform's footprint (Section 5.1) [m]."""


def payload_inertia(mass: float) -> float:
    """Inertia [kg m^2] about the vertical axis of a uniform slab of ``mass`` [kg] over the
    platform's footprint, centred on its centre of gravity: m (a^2 + b^2) / 12."""
    a, b = PAYLOAD_FOOTPRINT
    return mass * (a * a + b * b) / 12.0


def _range_hint(help_text: str | None, meta: dict[str, Any]) -> str:
    """A trajectory parameter's help with the range the twin accepts, e.g. "travel speed, above 0, at most 5"."""
    bounds = []
    if "exclusiveMinimum" in meta:
        bounds.append(f"above {meta['exclusiveMinimum']:g}")
    elif "minimum" in meta:
        bounds.append(f"at least {meta['minimum']:g}")
    if "maximum" in meta:
        bounds.append(f"at most {meta['maximum']:g}")
    return ", ".join(filter(None, (help_text, *bounds)))


class ControlPanel:
    """The GUI on ``server`` for ``backend``'s robots.

    ``gui`` is where the controls go: the server's (every browser shares them) or one
    client's (``client.gui``: that browser's own). ``on_select(index)`` is called when the user
    picks another robot; ``on_view`` with ``("follow" | "frames" | "trails" | "clear_trails",
    value)`` for the view controls and ``("frame", client_id)`` for the browser that asked to
    frame the selected robot. ``may_drive(client_id)`` says whether a browser may change
    anything: an event from one that may not is refused and changes nothing. ``pose(index)``
    is robot ``index``'s pose now (for click-to-go, :mod:`twin.viewer.teleop`).
    """

    def __init__(
        self, gui: viser.GuiApi, backend: Twin,
        on_select: Callable[[int], None] = lambda i: None,
        on_view: Callable[[str, Any], None] = lambda name, value: None,
        may_drive: Callable[[int], bool] = lambda client_id: True,
        pose: Callable[[int], Any] = lambda index: None,
    ) -> None:
        self.gui, self.backend, self.may_drive = gui, backend, may_drive
        self.robot_ids = list(backend.robot_ids)
        self.on_select, self.on_view = on_select, on_view
        self.selected = 0
        self._edited: dict[str, float] = {}  # control group: when the user last moved it [monotonic s]
        self._shown: dict[str, Any] = {}  # control: the twin's value last put in it
        self._refused: set[str] = set()  # control groups to rewrite from info: the twin refused them
        self._refused_verb: str | None = None  # the verb of the refusal shown
        self._refresh_wanted = True
        self._lock = threading.RLock()  # info (the viewer's thread) and GUI callbacks (viser's) both write controls
        self._info: dict[str, Any] = {}
        self._trajectory_seen: dict[str, Any] | None = None
        self.last_error: str | None = None
        self.refusal = gui.add_markdown("", visible=False)
        self.robot = gui.add_dropdown("Robot", self.robot_ids, initial_value=self.robot_ids[0],
                                      disabled=len(self.robot_ids) == 1, hint="the robot this panel acts on")
        self.robot.on_update(self._select)
        tabs = gui.add_tab_group()
        with tabs.add_tab("Run", viser.Icon.PLAYER_PLAY):
            self._build_clock(gui)
            self._build_view(gui)
        with tabs.add_tab("Drive", viser.Icon.STEERING_WHEEL):
            self.teleop = Teleop(gui, self._send, lambda: pose(self.selected),
                                 lambda: float(self._info.get("rate", 1.0)))
        with tabs.add_tab("Trajectory", viser.Icon.ROUTE):
            self._build_trajectory(gui)
        with tabs.add_tab("Gains", viser.Icon.ADJUSTMENTS):
            self._build_gains(gui)
        with tabs.add_tab("Model", viser.Icon.ENGINE):
            self._build_params(gui)
            self._build_mode(gui)

    # -- building ------------------------------------------------------------------------

    def _build_clock(self, gui: viser.GuiApi) -> None:
        self.play = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY)
        self.pause = gui.add_button("Pause", icon=viser.Icon.PLAYER_PAUSE)
        self.step = gui.add_button("Step", icon=viser.Icon.PLAYER_TRACK_NEXT, hint="advance n periods, then pause")
        self.step_n = gui.add_number("Step n", 1, min=1, max=MAX_STEPS, step=1, hint="periods per Step")
        self.reset = gui.add_button("Reset robot", icon=viser.Icon.REFRESH,
                                    hint="back to the initial pose, at rest; time goes on")
        self.rate = self._number(gui, "Real-time factor", 1.0, 0.1,
                                 f"simulated s per wall s: 0 (as fast as possible) or {MIN_RATE:g} to {MAX_RATE:g}")
        self.play.on_click(lambda e: self._send(e, "resume", {}))
        self.pause.on_click(lambda e: self._send(e, "pause", {}))
        self.step.on_click(lambda e: self._send(e, "step", {"n": int(self.step_n.value)}))
        self.reset.on_click(lambda e: self._send(e, "reset", {}))
        self.rate.on_update(lambda e: self._edit(e, "rate", "rate", {"factor": float(self.rate.value)}))

    def _build_view(self, gui: viser.GuiApi) -> None:
        with gui.add_folder("View"):
            self.frame_robot = gui.add_button("Frame robot", icon=viser.Icon.FOCUS_CENTERED,
                                              hint="point the camera at the selected robot, close enough to see it")
            self.follow = gui.add_checkbox("Camera follow", False, hint="keep the selected robot in view")
            self.frames = gui.add_checkbox("Show frames", False, hint="platform frame O and caster frames Xi-Yi")
            self.trails = gui.add_checkbox("Show trails", True,
                                           hint="actual (blue), desired (green), steering axes 1 and 2")
            self.clear = gui.add_button("Clear trails")
        self.frame_robot.on_click(lambda e: self._view(e, "frame", e.client_id))
        self.follow.on_update(lambda e: self._view(e, "follow", self.follow.value))
        self.frames.on_update(lambda e: self._view(e, "frames", self.frames.value))
        self.trails.on_update(lambda e: self._view(e, "trails", self.trails.value))
        self.clear.on_click(lambda e: self._view(e, "clear_trails", True))

    def _build_mode(self, gui: viser.GuiApi) -> None:
        with gui.add_folder("Feedback"):
            self.mode_text = gui.add_markdown("mode: ideal (full state feedback)")
            self.mode = gui.add_dropdown("Mode", list(MODES), initial_value="ideal", disabled=True,
                                         hint="chosen when the server starts (omnitwin serve --mode)")
        self.mode.on_update(lambda e: self._edit(e, "mode", "mode", {"mode": self.mode.value}))

    def _build_trajectory(self, gui: viser.GuiApi) -> None:
        names = list(trajectories.TRAJECTORIES)
        self.trajectory = gui.add_dropdown("Trajectory", names, initial_value=names[0])
        self.frame = gui.add_dropdown("Start", list(FRAMES), initial_value=DEFAULT_FRAME,
                                      hint="robot: from the robot's pose now; world: as defined")
        self.trajectory_params = gui.add_folder("Parameters")
        self.apply_trajectory = gui.add_button("Track it", icon=viser.Icon.ROUTE)
        self.trajectory_inputs: dict[str, Any] = {}
        self.trajectory.on_update(self._pick_trajectory)
        self.apply_trajectory.on_click(self._send_trajectory)
        self._fill_trajectory_inputs(self.trajectory.value, None)

    def _pick_trajectory(self, event: Any) -> None:
        if event.client_id is not None:  # a user picked it: its defaults, as a command would have
            with self._lock:
                self._fill_trajectory_inputs(self.trajectory.value, None)
                self.frame.value = DEFAULT_FRAME

    def _fill_trajectory_inputs(self, name: str, values: dict[str, Any] | None) -> None:
        """Inputs for trajectory ``name``'s parameters, set to ``values`` (default: its defaults)."""
        for handle in self.trajectory_inputs.values():
            handle.remove()
        inputs: dict[str, Any] = {}
        gui = self.gui
        with self.trajectory_params:
            for pname, meta in trajectories.parameters(name).items():
                value = meta["default"] if values is None or pname not in values else values[pname]
                label = pname + (f" [{meta['unit']}]" if meta.get("unit") else "")
                hint = meta.get("help")
                if "choices" in meta:
                    handle = gui.add_dropdown(label, list(meta["choices"]), initial_value=str(value), hint=hint)
                elif isinstance(meta["default"], (tuple, list)):
                    handle = gui.add_text(label, json.dumps([list(p) for p in value]), hint=hint)
                else:
                    handle = self._number(gui, label, float(value), 0.01, _range_hint(hint, meta))
                inputs[pname] = handle
        self.trajectory_inputs = inputs

    def _build_gains(self, gui: viser.GuiApi) -> None:
        self.kp: list[Any] = []
        self.kv: list[Any] = []
        self.loop_text: list[Any] = []
        gui.add_markdown("Eq 34, a* = x_d'' + Kv e' + Kp e; per axis the ideal loop (Eq 36) has "
                         "ω_n = sqrt(Kp) and ζ = Kv / (2 sqrt(Kp)). The twin refuses gains its "
                         "sampled loop cannot hold at its period T (it needs Kp T/2 < Kv < 2/T).")
        for axis in AXES:
            with gui.add_folder(f"Axis {axis}"):
                self.kp.append(self._number(gui, f"Kp {axis}", 1.69, 0.01, f"[1/s^2], above 0, at most {KP_MAX:g}"))
                self.kv.append(self._number(gui, f"Kv {axis}", 2.6, 0.01, f"[1/s], above 0, at most {KV_MAX:g}"))
                self.loop_text.append(gui.add_markdown(""))
        for handle in (*self.kp, *self.kv):
            handle.on_update(self._send_gains)
        with gui.add_folder("Driving gain factors (Eq 26)"):
            self.k = [self._number(gui, f"k{i}", 2.6, 0.01, "plant and controller together, "
                                   f"{RANGES[f'k{i}'][0]:g} to {RANGES[f'k{i}'][1]:g}") for i in (1, 2)]
        for i, handle in enumerate(self.k, start=1):
            handle.on_update(lambda e, i=i, h=handle: self._edit(
                e, f"k{i}", "params", {"plant": {f"k{i}": float(h.value)}, "controller": {f"k{i}": float(h.value)}}))

    @staticmethod
    def _number(gui: viser.GuiApi, label: str, value: float, step: float, hint: str) -> Any:
        """A number input that takes whatever is typed (the twin checks it) and shows the
        twin's value to :data:`PRECISION` decimals."""
        handle = gui.add_number(label, value, step=step, hint=hint)
        handle.precision = PRECISION
        return handle

    def _show_loop(self, gains: dict[str, Any], period: float) -> None:
        """Beside each axis, the ideal loop's ω_n and ζ and the damping ratio of the loop
        sampled at ``period`` [s], from the twin's ``gains``."""
        try:
            actual = Gains(gains["kp"], gains["kv"])
        except (GainError, KeyError, TypeError, ValueError):
            return
        sampled = actual.sampled_damping(period)
        for k, text in enumerate(self.loop_text):
            held = f"ζ = {sampled[k]:.3g}" if sampled[k] > 0 else "unstable"
            warn = " (poorly damped)" if 0 < sampled[k] < POORLY_DAMPED else ""
            text.content = (f"ω_n = {actual.natural_frequency[k]:.3g} rad/s, ζ = {actual.damping_ratio[k]:.3g}; "
                            f"sampled at T = {period * 1e3:g} ms: {held}{warn}")

    def _build_params(self, gui: viser.GuiApi) -> None:
        self.params: dict[str, dict[str, Any]] = {}
        self.models: dict[str, Any] = {}
        for side in ("plant", "controller"):
            with gui.add_folder(side.capitalize()):
                self.models[side] = gui.add_dropdown(
                    "Model", sorted(MODELS) + (["adaptive"] if side == "controller" else []), initial_value="paper",
                    hint="paper: Eqs 28 and 32; exact: the first-principles plant (every robot)" + (
                        "; adaptive (serve --controller adaptive only): the exact model on the online estimate"
                        if side == "controller" else ""))
                self.models[side].on_update(lambda e, side=side: self._edit(
                    e, f"model.{side}", "model", {side: self.models[side].value}))
                if side == "plant":
                    self.payload = self._number(gui, "Payload [kg]", 10.0, 0.5,
                                                "a slab over the platform's footprint, plant only")
                    self.add_payload = gui.add_button("Add payload to plant")
                    self.add_payload.on_click(self._send_payload)
                else:
                    self.copy_plant = gui.add_button("Match the plant")
                    self.copy_plant.on_click(self._send_match)
                with gui.add_folder("Parameters (Table 1)", expand_by_default=False):
                    defaults = RobotParams().to_dict()
                    self.params[side] = {
                        name: self._number(gui, name, defaults[name], 1e-4, f"{RobotParams.describe(name)}, "
                                           f"{RANGES[name][0]:g} to {RANGES[name][1]:g}")
                        for name in RobotParams.names()
                    }
                    button = gui.add_button(f"Apply to {side}")
                button.on_click(lambda e, side=side: self._send_params(e, side))

    # -- sending -------------------------------------------------------------------------

    @property
    def robot_id(self) -> str:
        return self.robot_ids[self.selected]

    def _allowed(self, event: Any) -> bool:
        """Whether the browser behind ``event`` may change anything (see ``may_drive``); an event
        that no browser sent (a call from code in this process) may."""
        client_id = getattr(event, "client_id", None)
        if client_id is None or self.may_drive(client_id):
            return True
        client = getattr(event, "client", None)
        if client is not None:
            client.add_notification("read-only", "this browser may not change the twin", color="red",
                                    auto_close_seconds=8.0)
        return False

    def _view(self, event: Any, name: str, value: Any) -> None:
        if self._allowed(event):
            self.on_view(name, value)

    def _send(self, event: Any, verb: str, payload: dict[str, Any], group: str | None = None) -> Future | None:
        """Submit a command for the selected robot. A refusal is shown to the user who sent it
        and on the refusal line, and the controls of ``group`` go back to the twin's values."""
        client = getattr(event, "client", None)
        if not self._allowed(event):  # nothing sent; the control goes back to the twin's value
            if group is not None:
                with self._lock:
                    self._refused.add(group)
                    self._edited.pop(group, None)
            self._refresh_wanted = True
            return None
        try:
            future = self.backend.submit(self.robot_id, verb, payload)
        except Exception as exc:  # refused before queueing (a bad payload)
            self._refuse(client, verb, str(exc), group)
            return None

        def done(f: Future) -> None:
            try:
                reply = f.result()
            except Exception as exc:
                self._refuse(client, verb, str(exc), group)
            else:
                if reply.get("ok", False):
                    self._accepted(verb)
                else:
                    self._refuse(client, verb, str(reply.get("error", reply)), group)
            self._refresh_wanted = True

        future.add_done_callback(done)
        return future

    def _refuse(self, client: Any, verb: str, message: str, group: str | None) -> None:
        message = message.removeprefix(f"{verb}: ")
        # Under the lock: the reply comes on the twin's thread, and a refusal marked between
        # ``_apply_info`` writing the controls and pruning the refused groups would be pruned
        # unwritten, leaving the refused value in the control for good.
        with self._lock:
            self.last_error = f"{verb}: {message}"
            self.refusal.content = f"**{verb} refused**: {message}"
            self.refusal.visible = True
            self._refused_verb = verb
            if group is not None:
                self._refused.add(group)
                self._edited.pop(group, None)
        if client is not None:
            client.add_notification(f"{verb} refused", message, color="red", auto_close_seconds=8.0)

    def _accepted(self, verb: str) -> None:
        """A command of ``verb`` was applied: a refusal of the same verb shown before is over."""
        with self._lock:
            if self._refused_verb == verb:
                self.refusal.visible = False
                self._refused_verb = None

    def _edit(self, event: Any, group: str, verb: str, payload: dict[str, Any]) -> None:
        """A control the user changed: send it and keep it from being overwritten for a moment."""
        if event.client_id is None:  # set from info, not by a user
            return
        self._edited[group] = time.monotonic()
        self._send(event, verb, payload, group)

    def _send_gains(self, event: Any) -> None:
        self._edit(event, "gains", "gains", {"kp": [float(h.value) for h in self.kp],
                                             "kv": [float(h.value) for h in self.kv]})

    def _send_trajectory(self, event: Any) -> None:
        payload: dict[str, Any] = {"name": self.trajectory.value, "frame": self.frame.value}
        for name, handle in self.trajectory_inputs.items():
            if isinstance(handle.value, str) and name == "points":
                try:
                    payload[name] = json.loads(handle.value)
                except json.JSONDecodeError as exc:
                    self._refuse(event.client, "trajectory", f"points: not a JSON list of [x, y, phi]: {exc}", None)
                    return
            else:
                payload[name] = handle.value
        self._send(event, "trajectory", payload, "trajectory")

    def _send_params(self, event: Any, side: str) -> None:
        current = self.backend.info(self.robot_id).get(side, {}).get("params", {})
        changed = {name: float(h.value) for name, h in self.params[side].items()
                   if not math.isclose(float(h.value), float(current.get(name, math.nan)), rel_tol=1e-12)}
        if changed:
            self._send(event, "params", {side: changed}, f"params.{side}")

    def _send_payload(self, event: Any) -> None:
        mass = float(self.payload.value)
        current = self.backend.info(self.robot_id).get("plant", {}).get("params")
        if current is None:
            return
        if not (math.isfinite(mass) and mass > 0):
            self._refuse(event.client, "params", f"payload: must be a positive mass in kg, got {mass:g}", None)
            return
        self._send(event, "params", {"plant": {"m": current["m"] + mass, "I": current["I"] + payload_inertia(mass)}},
                   "params.plant")

    def send_estimate(self, event: Any, message: Any) -> None:
        """"Adopt estimate": the selected robot's controller gets the online estimate
        (``message``, a :class:`twin.protocol.EstimateMessage`) as Table 1's parameters
        (:func:`twin.learn.batch.robot_params`, from the controller's current ones)."""
        from twin.learn.batch import params_from_estimate

        current = self.backend.info(self.robot_id).get("controller", {}).get("params")
        if current is None:
            return
        changes, _ = params_from_estimate(message.names, message.theta, RobotParams.from_dict(current))
        if changes:
            self._send(event, "params", {"controller": changes}, "params.controller")

    def _send_match(self, event: Any) -> None:
        plant = self.backend.info(self.robot_id).get("plant", {}).get("params")
        if plant:
            self._send(event, "params", {"controller": dict(plant)}, "params.controller")

    def _select(self, event: Any) -> None:
        if not self._allowed(event):
            return
        with self._lock:
            self.selected = self.robot_ids.index(self.robot.value)
            self._trajectory_seen = None
            self._shown.clear()
            self._edited.clear()
        self._refresh_wanted = True
        self.on_select(self.selected)

    # -- showing the twin's values -------------------------------------------------------

    def refresh_due(self) -> bool:
        """True once after a command was answered or the robot changed."""
        wanted, self._refresh_wanted = self._refresh_wanted, False
        return wanted

    def _fresh(self, group: str) -> bool:
        return time.monotonic() - self._edited.get(group, -math.inf) > HOLD_AFTER_EDIT

    def _put(self, group: str, name: str, handle: Any, value: Any) -> None:
        """Show the twin's ``value`` in ``handle`` if the twin changed it since it was last shown
        there, or the twin refused what was typed in ``group``; never while the user edits it."""
        key = f"{group}/{name}"
        if not self._fresh(group) or (group not in self._refused and self._shown.get(key, _NOTHING) == value):
            return
        handle.value = value
        self._shown[key] = value

    def apply_info(self, info: dict[str, Any]) -> None:
        """Show the selected robot's ``info`` in the controls (see the module docstring)."""
        with self._lock:
            self._apply_info(info)

    def _apply_info(self, info: dict[str, Any]) -> None:
        self._info = info
        verbs = info.get("verbs", ())
        if "rate" in info:
            self._put("rate", "factor", self.rate, float(info["rate"]))
        gains = info.get("gains", {})
        if "kp" in gains and "kv" in gains:
            for axis, kp, kv, kp_handle, kv_handle in zip(AXES, gains["kp"], gains["kv"], self.kp, self.kv):
                self._put("gains", f"kp.{axis}", kp_handle, float(kp))
                self._put("gains", f"kv.{axis}", kv_handle, float(kv))
            self._show_loop(gains, float(info.get("period", 0.02)))
        for side in ("plant", "controller"):
            part = info.get(side, {})
            self.models[side].disabled = "model" not in verbs
            if "model" in part:
                self.models[side].options = sorted({*self.models[side].options, part["model"]})
                self._put(f"model.{side}", "model", self.models[side], part["model"])
            for name, value in part.get("params", {}).items():
                if name in self.params[side]:
                    self._put(f"params.{side}", name, self.params[side][name], float(value))
        plant = info.get("plant", {}).get("params", {})
        for i, handle in enumerate(self.k, start=1):
            if f"k{i}" in plant:
                self._put(f"k{i}", "k", handle, float(plant[f"k{i}"]))
        mode = str(info.get("mode", "ideal"))
        self.mode.disabled = "mode" not in verbs
        self.mode.options = sorted({*MODES, mode})
        self._put("mode", "mode", self.mode, mode)
        self.mode_text.content = self._describe_mode(info)
        traj = info.get("trajectory")
        refused = "trajectory" in self._refused
        if isinstance(traj, dict) and (traj != self._trajectory_seen or refused) and \
                traj.get("name") in trajectories.TRAJECTORIES:
            self._trajectory_seen = traj
            self.trajectory.value = traj["name"]
            self._fill_trajectory_inputs(traj["name"], traj)
            if traj.get("frame") in FRAMES:
                self.frame.value = traj["frame"]
        self._refused = {group for group in self._refused if not self._fresh(group)}

    @staticmethod
    def _describe_mode(info: dict[str, Any]) -> str:
        mode = info.get("mode", "ideal")
        if mode == "ideal":
            return "mode **ideal**: the controller reads the plant's state (full state feedback)"
        text = f"mode **{mode}**: the controller runs from encoder counts through the interface board"
        hardware = info.get("hardware")
        if isinstance(hardware, dict):
            ready = "ready" if hardware.get("bridge_ready") else "not connected"
            external = ", external controller" if hardware.get("external_controller") else ""
            lockstep = ", lockstep" if hardware.get("lockstep") else ""
            waiting = " · the clock waits for every robot's bridge" if hardware.get("waiting_for_bridges") else ""
            text += f" · bridge {ready}{external}{lockstep}{waiting}"
        return text



class StatusLine:
    """One line at the top of the panel, for every browser: the robot shown, simulated time,
    clock, real-time factor, mode, overruns and a note (the bridge's status)."""

    def __init__(self, gui: viser.GuiApi) -> None:
        self.text = gui.add_markdown("connecting...")

    def show(self, robot: str, t: float, running: bool, mode: str, overruns: int, rate: float | None = None,
             note: str = "") -> None:
        clock = "running" if running else "paused"
        factor = "" if rate is None else (" · as fast as possible" if rate == 0 else f" · ×{rate:g}")
        extra = f" · {note}" if note else ""
        self.text.content = (f"**{robot}** · t = {t:.2f} s · {clock}{factor} · mode {mode}{extra} · "
                             f"overruns {overruns}")
