"""The control panel: every control sends a command through the twin's one command path.

A change made here is a command like any Zenoh client's (``submit(robot, verb, payload)``);
the panel never touches the simulation. It shows what the server reports instead of what was
typed: :meth:`ControlPanel.apply_info` sets every control from the robot's ``info`` (called
when a command is answered and every half second), so a change made by a Zenoh client shows
here too. A control the user moved in the last second is left alone, so a slider does not
jump back under the pointer while its command is on the way; a parameter or trajectory input
keeps what was typed until its Apply button is pressed or the server's value changes.

Controls: robot selector (a fleet), clock (play, pause, step, reset, real-time factor),
view (camera follow, frames, trails), trajectory (every one of :mod:`twin.model.trajectory`, with
inputs built from :func:`twin.model.trajectory.parameters`), gains Kp and Kv per axis with the
ideal closed loop's natural frequency sqrt(Kp) and damping ratio Kv / (2 sqrt(Kp)) (Eq 36),
driving gain factors k1, k2, plant and controller parameters (and a payload added to the
plant alone, to see a mismatched controller), and the feedback mode when the server offers
more than one.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

import viser

from twin.model import trajectory as trajectories
from twin.model.control import GainError, Gains
from twin.model.models import MODELS
from twin.model.params import RobotParams
from twin.service.interface import Twin

__all__ = ["PAYLOAD_FOOTPRINT", "ControlPanel", "payload_inertia"]

AXES = ("x", "y", "phi")
MODES = ("ideal", "hardware")
HOLD_AFTER_EDIT = 1.0  # seconds a control the user moved is not overwritten from info
PAYLOAD_FOOTPRINT = (1.1, 0.6)
"""A payload is drawn as a uniform slab over the platform's footprint (Section 5.1) [m]."""


def payload_inertia(mass: float) -> float:
    """Inertia [kg m^2] about the vertical axis of a uniform slab of ``mass`` [kg] over the
    platform's footprint, centred on its centre of gravity: m (a^2 + b^2) / 12."""
    a, b = PAYLOAD_FOOTPRINT
    return mass * (a * a + b * b) / 12.0


class ControlPanel:
    """The GUI on ``server`` for ``backend``'s robots.

    ``on_select(index)`` is called when the user picks another robot; ``on_view`` with
    ``("follow" | "frames" | "trails" | "clear_trails", value)`` for the view controls.
    """

    def __init__(
        self, server: viser.ViserServer, backend: Twin,
        on_select: Callable[[int], None] = lambda i: None,
        on_view: Callable[[str, Any], None] = lambda name, value: None,
    ) -> None:
        self.server, self.backend = server, backend
        self.robot_ids = list(backend.robot_ids)
        self.on_select, self.on_view = on_select, on_view
        self.selected = 0
        self._edited: dict[str, float] = {}
        self._refresh_wanted = True
        self._info: dict[str, Any] = {}
        self._trajectory_seen: dict[str, Any] | None = None
        self._seen_params: dict[str, dict[str, float]] = {}
        self.last_error: str | None = None
        gui = server.gui
        self.status = gui.add_markdown("connecting...")
        self.robot = gui.add_dropdown("Robot", self.robot_ids, initial_value=self.robot_ids[0],
                                      disabled=len(self.robot_ids) == 1, hint="the robot this panel acts on")
        self.robot.on_update(self._select)
        tabs = gui.add_tab_group()
        with tabs.add_tab("Run", viser.Icon.PLAYER_PLAY):
            self._build_clock(gui)
            self._build_view(gui)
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
        self.step_n = gui.add_number("Step n", 1, min=1, max=100000, step=1, hint="periods per Step")
        self.reset = gui.add_button("Reset robot", icon=viser.Icon.REFRESH,
                                    hint="back to the initial pose, at rest; time goes on")
        self.rate = gui.add_slider("Real-time factor", 0.0, 4.0, 0.05, 1.0,
                                   marks=((0.0, "max"), 1.0, 2.0, 4.0), hint="0 = as fast as possible")
        self.play.on_click(lambda e: self._send(e, "resume", {}))
        self.pause.on_click(lambda e: self._send(e, "pause", {}))
        self.step.on_click(lambda e: self._send(e, "step", {"n": int(self.step_n.value)}))
        self.reset.on_click(lambda e: self._send(e, "reset", {}))
        self.rate.on_update(lambda e: self._edit(e, "rate", "rate", {"factor": float(self.rate.value)}))

    def _build_view(self, gui: viser.GuiApi) -> None:
        with gui.add_folder("View"):
            self.follow = gui.add_checkbox("Camera follow", False, hint="keep the selected robot in view")
            self.frames = gui.add_checkbox("Show frames", False, hint="platform frame O and caster frames Xi-Yi")
            self.trails = gui.add_checkbox("Show trails", True,
                                           hint="actual (blue), desired (green), steering axes 1 and 2")
            self.clear = gui.add_button("Clear trails")
        self.follow.on_update(lambda e: self.on_view("follow", self.follow.value))
        self.frames.on_update(lambda e: self.on_view("frames", self.frames.value))
        self.trails.on_update(lambda e: self.on_view("trails", self.trails.value))
        self.clear.on_click(lambda e: self.on_view("clear_trails", True))

    def _build_mode(self, gui: viser.GuiApi) -> None:
        with gui.add_folder("Feedback"):
            self.mode_text = gui.add_markdown("mode: ideal (full state feedback)")
            self.mode = gui.add_dropdown("Mode", list(MODES), initial_value="ideal", disabled=True,
                                         hint="chosen when the server starts (omnitwin serve --mode)")
        self.mode.on_update(lambda e: self._edit(e, "mode", "mode", {"mode": self.mode.value}))

    def _build_trajectory(self, gui: viser.GuiApi) -> None:
        names = list(trajectories.TRAJECTORIES)
        self.trajectory = gui.add_dropdown("Trajectory", names, initial_value=names[0])
        self.frame = gui.add_dropdown("Start", ["robot", "world"], initial_value="robot",
                                      hint="robot: from the robot's pose now; world: as defined")
        self.trajectory_params = gui.add_folder("Parameters")
        self.apply_trajectory = gui.add_button("Track it", icon=viser.Icon.ROUTE)
        self.trajectory_inputs: dict[str, Any] = {}
        self.trajectory.on_update(self._pick_trajectory)
        self.apply_trajectory.on_click(self._send_trajectory)
        self._fill_trajectory_inputs(self.trajectory.value, None)

    def _pick_trajectory(self, event: Any) -> None:
        if event.client_id is not None:  # a user picked it: show its defaults
            self._fill_trajectory_inputs(self.trajectory.value, None)

    def _fill_trajectory_inputs(self, name: str, values: dict[str, Any] | None) -> None:
        """Inputs for trajectory ``name``'s parameters, set to ``values`` (default: its defaults)."""
        for handle in self.trajectory_inputs.values():
            handle.remove()
        self.trajectory_inputs = {}
        gui = self.server.gui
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
                    low = meta.get("minimum", meta.get("exclusiveMinimum"))
                    handle = gui.add_number(label, float(value), min=low, step=0.01, hint=hint)
                self.trajectory_inputs[pname] = handle

    def _build_gains(self, gui: viser.GuiApi) -> None:
        self.kp: list[Any] = []
        self.kv: list[Any] = []
        self.loop_text: list[Any] = []
        gui.add_markdown("Eq 34, a* = x_d'' + Kv e' + Kp e; per axis the ideal loop (Eq 36) has "
                         "ω_n = sqrt(Kp) and ζ = Kv / (2 sqrt(Kp)).")
        for axis in AXES:
            with gui.add_folder(f"Axis {axis}"):
                self.kp.append(gui.add_slider(f"Kp {axis}", 0.05, 25.0, 0.01, 1.69, hint="[1/s^2]"))
                self.kv.append(gui.add_slider(f"Kv {axis}", 0.05, 25.0, 0.01, 2.6, hint="[1/s]"))
                self.loop_text.append(gui.add_markdown(""))
        for handle in (*self.kp, *self.kv):
            handle.on_update(self._send_gains)
        self._show_loop()
        with gui.add_folder("Driving gain factors (Eq 26)"):
            self.k = [gui.add_slider(f"k{i}", 0.1, 5.0, 0.01, 2.6, hint="plant and controller together")
                      for i in (1, 2)]
        for i, handle in enumerate(self.k, start=1):
            handle.on_update(lambda e, i=i, h=handle: self._edit(
                e, f"k{i}", "params", {"plant": {f"k{i}": float(h.value)}, "controller": {f"k{i}": float(h.value)}}))

    def _show_loop(self) -> None:
        try:
            gains = Gains([h.value for h in self.kp], [h.value for h in self.kv])
        except GainError:
            return
        for k, text in enumerate(self.loop_text):
            text.content = (f"ω_n = {gains.natural_frequency[k]:.3g} rad/s, "
                            f"ζ = {gains.damping_ratio[k]:.3g}")

    def _build_params(self, gui: viser.GuiApi) -> None:
        self.params: dict[str, dict[str, Any]] = {}
        self.models: dict[str, Any] = {}
        for side in ("plant", "controller"):
            with gui.add_folder(side.capitalize()):
                self.models[side] = gui.add_dropdown(
                    "Model", sorted(MODELS), initial_value="paper",
                    hint="paper: Eqs 28 and 32; exact: the first-principles plant (every robot)")
                self.models[side].on_update(lambda e, side=side: self._edit(
                    e, f"model.{side}", "model", {side: self.models[side].value}))
                if side == "plant":
                    self.payload = gui.add_number("Payload [kg]", 10.0, min=0.0, step=0.5,
                                                  hint="a slab over the platform's footprint, plant only")
                    self.add_payload = gui.add_button("Add payload to plant")
                    self.add_payload.on_click(self._send_payload)
                else:
                    self.copy_plant = gui.add_button("Match the plant")
                    self.copy_plant.on_click(self._send_match)
                with gui.add_folder("Parameters (Table 1)", expand_by_default=False):
                    defaults = RobotParams().to_dict()
                    self.params[side] = {
                        name: gui.add_number(name, defaults[name], min=0.0, step=1e-4, hint=RobotParams.describe(name))
                        for name in RobotParams.names()
                    }
                    button = gui.add_button(f"Apply to {side}")
                button.on_click(lambda e, side=side: self._send_params(e, side))

    # -- sending -------------------------------------------------------------------------

    @property
    def robot_id(self) -> str:
        return self.robot_ids[self.selected]

    def _send(self, event: Any, verb: str, payload: dict[str, Any]) -> Future | None:
        """Submit a command for the selected robot; a refusal is shown to the user who sent it."""
        client = getattr(event, "client", None)
        try:
            future = self.backend.submit(self.robot_id, verb, payload)
        except Exception as exc:  # refused before queueing (a bad payload)
            self._notify(client, verb, str(exc))
            return None

        def done(f: Future) -> None:
            try:
                reply = f.result()
            except Exception as exc:
                self._notify(client, verb, str(exc))
            else:
                if not reply.get("ok", False):
                    self._notify(client, verb, str(reply.get("error", reply)))
            self._refresh_wanted = True

        future.add_done_callback(done)
        return future

    def _notify(self, client: Any, verb: str, message: str) -> None:
        self.last_error = message if message.startswith(f"{verb}: ") else f"{verb}: {message}"
        if client is not None:
            client.add_notification(f"{verb} refused", message, color="red", auto_close_seconds=8.0)

    def _edit(self, event: Any, key: str, verb: str, payload: dict[str, Any]) -> None:
        """A control the user changed: send it and keep it from being overwritten for a moment."""
        if event.client_id is None:  # set from info, not by a user
            return
        self._edited[key] = time.monotonic()
        self._send(event, verb, payload)

    def _send_gains(self, event: Any) -> None:
        self._show_loop()
        self._edit(event, "gains", "gains", {"kp": [float(h.value) for h in self.kp],
                                             "kv": [float(h.value) for h in self.kv]})

    def _send_trajectory(self, event: Any) -> None:
        payload: dict[str, Any] = {"name": self.trajectory.value, "frame": self.frame.value}
        for name, handle in self.trajectory_inputs.items():
            if isinstance(handle.value, str) and name == "points":
                try:
                    payload[name] = json.loads(handle.value)
                except json.JSONDecodeError as exc:
                    self._notify(event.client, "trajectory", f"points: not a JSON list of [x, y, phi]: {exc}")
                    return
            else:
                payload[name] = handle.value
        self._trajectory_seen = None
        self._send(event, "trajectory", payload)

    def _send_params(self, event: Any, side: str) -> None:
        current = self.backend.info(self.robot_id).get(side, {}).get("params", {})
        changed = {name: float(h.value) for name, h in self.params[side].items()
                   if not math.isclose(float(h.value), float(current.get(name, math.nan)), rel_tol=1e-12)}
        if changed:
            self._send(event, "params", {side: changed})

    def _send_payload(self, event: Any) -> None:
        mass = float(self.payload.value)
        current = self.backend.info(self.robot_id).get("plant", {}).get("params")
        if current is None or mass <= 0:
            return
        self._send(event, "params", {"plant": {"m": current["m"] + mass, "I": current["I"] + payload_inertia(mass)}})

    def _send_match(self, event: Any) -> None:
        plant = self.backend.info(self.robot_id).get("plant", {}).get("params")
        if plant:
            self._send(event, "params", {"controller": dict(plant)})

    def _select(self, event: Any) -> None:
        self.selected = self.robot_ids.index(self.robot.value)
        self._trajectory_seen = None
        self._seen_params = {}
        self._edited.clear()
        self._refresh_wanted = True
        self.on_select(self.selected)

    # -- showing the server's values -----------------------------------------------------

    def refresh_due(self) -> bool:
        """True once after a command was answered or the robot changed."""
        wanted, self._refresh_wanted = self._refresh_wanted, False
        return wanted

    def _fresh(self, key: str) -> bool:
        return time.monotonic() - self._edited.get(key, -math.inf) > HOLD_AFTER_EDIT

    def apply_info(self, info: dict[str, Any]) -> None:
        """Set every control from the selected robot's ``info``."""
        self._info = info
        verbs = info.get("verbs", ())
        if self._fresh("rate") and "rate" in info:
            self.rate.value = min(max(float(info["rate"]), self.rate.min), self.rate.max)
        gains = info.get("gains", {})
        if self._fresh("gains") and "kp" in gains and "kv" in gains:
            for handles, values in ((self.kp, gains["kp"]), (self.kv, gains["kv"])):
                for handle, value in zip(handles, values):
                    handle.value = min(max(float(value), handle.min), handle.max)
            self._show_loop()
        for side in ("plant", "controller"):
            part = info.get(side, {})
            self.models[side].disabled = "model" not in verbs
            if "model" in part and self._fresh(f"model.{side}"):
                self.models[side].options = sorted({*self.models[side].options, part["model"]})
                self.models[side].value = part["model"]
            seen = self._seen_params.setdefault(side, {})
            for name, value in part.get("params", {}).items():
                # Only a value the server changed: an input being edited keeps its text until "Apply".
                if name in self.params[side] and seen.get(name) != value:
                    self.params[side][name].value = float(value)
                    seen[name] = value
        plant = info.get("plant", {}).get("params", {})
        for i, handle in enumerate(self.k, start=1):
            if self._fresh(f"k{i}") and f"k{i}" in plant:
                handle.value = min(max(float(plant[f"k{i}"]), handle.min), handle.max)
        mode = str(info.get("mode", "ideal"))
        self.mode.disabled = "mode" not in verbs
        if self._fresh("mode"):
            self.mode.options = sorted({*MODES, mode})
            self.mode.value = mode
        self.mode_text.content = self._describe_mode(info)
        traj = info.get("trajectory")
        if isinstance(traj, dict) and traj != self._trajectory_seen and traj.get("name") in trajectories.TRAJECTORIES:
            self._trajectory_seen = traj
            self.trajectory.value = traj["name"]
            self._fill_trajectory_inputs(traj["name"], traj)
            if traj.get("frame") in ("robot", "world"):
                self.frame.value = traj["frame"]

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
            text += f" · bridge {ready}{external}{lockstep}"
        return text

    def show_status(self, t: float, running: bool, mode: str, overruns: int, rate: float | None = None,
                    note: str = "") -> None:
        """The status line: simulated time, clock, real-time factor, mode, overruns, a note."""
        clock = "running" if running else "paused"
        factor = "" if rate is None else (" · as fast as possible" if rate == 0 else f" · ×{rate:g}")
        extra = f" · {note}" if note else ""
        self.status.content = (f"**{self.robot_id}** · t = {t:.2f} s · {clock}{factor} · mode {mode}{extra} · "
                               f"overruns {overruns}")
