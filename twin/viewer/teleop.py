"""Teleop in the browser: a velocity pad, keyboard keys and click-to-go, all sent as commands.

Everything here goes through the panel's one command path (``send(event, verb, payload)``,
:meth:`twin.viewer.gui.ControlPanel._send`), so a Zenoh or ROS client sees these commands as
any other, and the access rules (:mod:`twin.viewer.access`) apply: a browser that may not
drive gets no pad, and its events change nothing.

- The pad: a button per direction (forward, back, left, right in the platform frame, turn
  left and right) sends a ``velocity`` command when pressed and :data:`HOLD_HZ` times a second
  while held (viser's ``on_hold``), at the speed and turn rate of the two sliders; each command
  holds for :data:`PAD_DEADMAN`, so released, the robot starts to stop within that time and
  comes to rest smoothly. Stop sends a zero velocity at once.
- Keys: viser exposes key presses only as command-palette hotkeys (``gui.add_command(...,
  hotkey=...)``; it has no key-up event), so W/S (forward, back), A/D (left, right), Q/E (turn
  left, right) and X (stop) each send one ``velocity`` command per key event; the browser's
  key repeat keeps a held key sending. A key's command holds for :data:`KEY_DEADMAN` (more
  than the usual delay before a key repeats, 0.5 s), so a held key drives without a stutter.
- Click-to-go: with "Click to go" ticked, a click in the 3D scene (viser's scene ``on_click``)
  is cast onto the ground (z = 0) and sends a ``move`` trajectory (a quintic, rest to rest,
  :class:`twin.model.trajectory.Move`) from the robot's pose to the point, heading kept.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

import numpy as np
import viser

from twin.model.limits import SPEED_MAX, TURN_RATE_MAX, WORKSPACE
from twin.model.velocity import DEADMAN_MAX, DEADMAN_MIN

__all__ = ["DIRECTIONS", "HOLD_HZ", "KEYS", "KEY_DEADMAN", "PAD_DEADMAN", "Teleop", "ground_point"]

HOLD_HZ = 10.0
"""Velocity commands per second while a pad button is held."""
PAD_DEADMAN = 1.0
"""How long [s of simulated time, at rate 1] one pad command holds: ten hold periods, because a
browser busy drawing delays its timers (headless Chromium on SwiftShader, on 2 loaded cores,
left gaps of over half a second between hold messages); the server's 0.5 s default would let
the robot stutter while the button is held."""
KEY_DEADMAN = 0.8
"""How long [s of simulated time] one key press's command holds (a browser repeats a held key
after about 0.5 s, then about 30 times a second)."""
DIRECTIONS: dict[str, tuple[float, float, float]] = {
    "forward": (1.0, 0.0, 0.0), "back": (-1.0, 0.0, 0.0), "left": (0.0, 1.0, 0.0), "right": (0.0, -1.0, 0.0),
    "turn left": (0.0, 0.0, 1.0), "turn right": (0.0, 0.0, -1.0),
}
"""Each pad button's direction in the platform frame (vx, vy, wz), scaled by the sliders."""
KEYS = {"W": "forward", "S": "back", "A": "left", "D": "right", "Q": "turn left", "E": "turn right"}
"""The keys of the pad (X stops)."""
_ICONS = {"forward": viser.Icon.ARROW_UP, "back": viser.Icon.ARROW_DOWN, "left": viser.Icon.ARROW_LEFT,
          "right": viser.Icon.ARROW_RIGHT, "turn left": viser.Icon.ROTATE, "turn right": viser.Icon.ROTATE_CLOCKWISE}

Send = Callable[[Any, str, dict[str, Any]], "Future | None"]


def ground_point(origin: Any, direction: Any) -> tuple[float, float] | None:
    """Where the ray from ``origin`` along ``direction`` (world frame, [m]) meets the ground
    z = 0, as (x, y) [m]; None if it does not (pointing up or along the ground)."""
    o, d = np.asarray(origin, dtype=float), np.asarray(direction, dtype=float)
    if not (np.all(np.isfinite(o)) and np.all(np.isfinite(d))) or d[2] >= -1e-9:
        return None
    s = -o[2] / d[2]
    if s < 0:
        return None
    x, y = o[:2] + s * d[:2]
    return float(x), float(y)


class Teleop:
    """The Drive tab's controls on ``gui``; commands go out through ``send`` (the panel's
    command path) for the panel's selected robot. ``pose()`` is that robot's pose now [x, y,
    phi, phi1, phi2] (None before the first tick), ``rate()`` the twin's real-time factor."""

    def __init__(self, gui: viser.GuiApi, send: Send, pose: Callable[[], Any], rate: Callable[[], float]) -> None:
        self.send, self.pose, self.rate = send, pose, rate
        gui.add_markdown("Hold a button to drive (platform frame: forward is towards caster 1); released, "
                         "the robot comes smoothly to rest. Keys: W/S forward/back, A/D left/right, Q/E turn, "
                         "X stop.")
        self.speed = gui.add_slider("Speed [m/s]", min=0.01, max=1.0, step=0.01, initial_value=0.2,
                                    hint=f"pad speed (commands take up to {SPEED_MAX:g} m/s)")
        self.turn_rate = gui.add_slider("Turn rate [rad/s]", min=0.05, max=2.0, step=0.05, initial_value=0.5,
                                        hint=f"pad turn rate (commands take up to {TURN_RATE_MAX:g} rad/s)")
        self.buttons: dict[str, Any] = {}
        for name, icon in _ICONS.items():
            button = gui.add_button(name.capitalize(), icon=icon, hint=f"hold to drive {name}")
            button.on_hold(lambda event, name=name: self.drive(event, name, PAD_DEADMAN), callback_hz=HOLD_HZ)
            self.buttons[name] = button
        self.stop = gui.add_button("Stop", icon=viser.Icon.PLAYER_STOP, hint="a zero velocity now")
        self.stop.on_click(lambda event: self.drive(event, None))
        self.click_to_go = gui.add_checkbox("Click to go", False,
                                            hint="a click on the ground sends a smooth move there (heading kept)")
        self.keys = []
        for key, name in (*KEYS.items(), ("X", None)):
            command = gui.add_command(f"Drive: {name or 'stop'}", hotkey=key, icon=viser.Icon.KEYBOARD,
                                      description="one velocity command per key press")
            command.on_trigger(lambda event, name=name: self.drive(event, name, KEY_DEADMAN))
            self.keys.append(command)

    def velocity(self, name: str | None) -> dict[str, float]:
        """The velocity payload of pad direction ``name`` (None: stop) at the sliders' values."""
        if name is None:
            return {"vx": 0.0, "vy": 0.0, "wz": 0.0}
        vx, vy, wz = DIRECTIONS[name]
        speed, turn = float(self.speed.value), float(self.turn_rate.value)
        return {"vx": vx * speed, "vy": vy * speed, "wz": wz * turn}

    def drive(self, event: Any, name: str | None, deadman: float | None = None) -> Future | None:
        """Send the velocity of pad direction ``name`` (None: stop). The command holds for
        ``deadman`` [s] (default: the server's) at rate 1, scaled by the twin's real-time factor
        (simulated seconds): the same wall time at every rate."""
        payload: dict[str, Any] = self.velocity(name)
        if deadman is not None:
            rate = self.rate()
            payload["deadman"] = min(max(deadman * (rate if rate > 0 else 1.0), DEADMAN_MIN), DEADMAN_MAX)
        return self.send(event, "velocity", payload)

    def go_to(self, event: Any) -> Future | None:
        """A scene click (viser's ``SceneClickEvent``): a ``move`` from the robot's pose to the
        ground point under the click, heading kept; nothing unless "Click to go" is ticked."""
        if not self.click_to_go.value:
            return None
        target = ground_point(event.ray_origin, event.ray_direction)
        pose = self.pose()
        if target is None or pose is None:
            return None
        x0, y0, phi0 = (float(v) for v in pose[:3])
        if not all(math.isfinite(v) and abs(v) <= WORKSPACE for v in (*target, x0, y0)):
            return None
        payload = {"name": "move", "frame": "world", "x0": x0, "y0": y0, "phi0": phi0,
                   "x1": target[0], "y1": target[1], "phi1": phi0}
        return self.send(event, "trajectory", payload)
