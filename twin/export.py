"""Export a run to the web: a viser scene recording (``.viser``) for viser's static client.

:func:`export_scenario` runs a scenario headless and writes ``NAME.viser``;
:func:`export_run` does it for a :class:`twin.sim.Run` you already have. The recording holds
the ground grid, the desired and actual paths, the robot (platform, both active casters
turning about their steering axes at phi_i, each wheel spinning at its integrated angle)
and a translucent footprint of the desired pose, animated at ``fps`` frames per simulated
second. :func:`update_index` keeps ``runs/index.json`` (the list the static page shows)
in step with the ``.viser`` files of a folder, and :func:`ensure_client` puts viser's
built client in ``web/client``.

Frames (MODEL.md section 1): world Xw-Yw on the ground, z up; the platform frame X-Y at the
centre of gravity p; steering axis 1 at +L1 X, axis 2 at -L2 X; caster frame Xi-Yi on its
steering axis, the axle at -s Xi, the right wheel at -d Yi and the left at +d Yi.
"""

from __future__ import annotations

import contextlib
import datetime
import io
import json
import math
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from twin.params import RobotParams
from twin.sim import Run

__all__ = ["PLATFORM_COLOR", "ensure_client", "export_run", "export_scenario", "update_index"]

PLATFORM_SIZE = (1.1, 0.6, 0.34)  # X (between the steering axes), Y, height [m], Section 5.1
PLATFORM_COLOR = (230, 120, 20)  # the browser test looks for this orange
CASTER_COLOR = (60, 90, 160)
WHEEL_COLOR = (40, 40, 40)
DESIRED_COLOR = (40, 170, 80)
ACTUAL_COLOR = (230, 120, 20)
CLEARANCE = 0.04  # gap between the wheel tops and the platform's underside [m]


def _quat_z(angle: float | np.ndarray) -> np.ndarray:
    """wxyz quaternion(s) of a rotation by ``angle`` [rad] about z."""
    a = np.asarray(angle, dtype=float) / 2
    zero = np.zeros_like(a)
    return np.stack([np.cos(a), zero, zero, np.sin(a)], axis=-1)


def _quat_y(angle: float | np.ndarray) -> np.ndarray:
    """wxyz quaternion(s) of a rotation by ``angle`` [rad] about y."""
    a = np.asarray(angle, dtype=float) / 2
    zero = np.zeros_like(a)
    return np.stack([np.cos(a), zero, np.sin(a), zero], axis=-1)


WHEEL_AXIS_ALONG_Y = (math.cos(-math.pi / 4), math.sin(-math.pi / 4), 0.0, 0.0)  # Rx(-90 deg): z -> y


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """Silence viser's console banners while an export runs."""
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        yield


class _RobotScene:
    """One robot's nodes in a viser scene: platform, casters, wheels, desired-pose ghost."""

    def __init__(self, scene: Any, name: str, p: RobotParams) -> None:
        self.p = p
        r = max(p.r1, p.r2)
        length, width, height = PLATFORM_SIZE
        bottom = 2 * r + CLEARANCE
        self.root = scene.add_frame(f"/{name}", show_axes=False)
        scene.add_box(f"/{name}/platform", color=PLATFORM_COLOR, dimensions=PLATFORM_SIZE, opacity=0.8,
                      position=(0.0, 0.0, bottom + height / 2))
        scene.add_box(f"/{name}/front", color=(250, 250, 250), dimensions=(0.06, width * 0.6, 0.01),
                      position=(length / 2 - 0.06, 0.0, bottom + height + 0.005))
        self.casters = []
        self.wheels = []
        for i, (sign, L, s, d, rw) in enumerate(((1.0, p.L1, p.s1, p.d1, p.r1), (-1.0, p.L2, p.s2, p.d2, p.r2)),
                                                start=1):
            caster = scene.add_frame(f"/{name}/caster{i}", show_axes=False, position=(sign * L, 0.0, 0.0))
            scene.add_cylinder(f"/{name}/caster{i}/axis", radius=0.012, height=bottom - rw,
                               color=CASTER_COLOR, position=(0.0, 0.0, rw + (bottom - rw) / 2))
            scene.add_box(f"/{name}/caster{i}/body", color=CASTER_COLOR, dimensions=(s + 0.04, 2 * d - 0.05, 0.03),
                          position=(-s / 2, 0.0, rw + 0.02))
            self.casters.append(caster)
            for side, y in (("right", -d), ("left", d)):
                wheel = scene.add_frame(f"/{name}/caster{i}/{side}", show_axes=False, position=(-s, y, rw))
                scene.add_cylinder(f"/{name}/caster{i}/{side}/tyre", radius=rw, height=0.03, color=WHEEL_COLOR,
                                   wxyz=WHEEL_AXIS_ALONG_Y)
                scene.add_box(f"/{name}/caster{i}/{side}/spoke", color=(220, 220, 220),
                              dimensions=(2 * rw * 0.9, 0.034, 0.012))
                self.wheels.append(wheel)
        # the desired pose: the platform's footprint on the ground, translucent
        self.ghost_z = 0.004
        self.ghost = scene.add_box(f"/{name}_desired", color=DESIRED_COLOR, dimensions=(length, width, 0.006),
                                   opacity=0.45, position=(0.0, 0.0, self.ghost_z), cast_shadow=False)

    def update(self, q: np.ndarray, theta: np.ndarray, xd: np.ndarray) -> None:
        """Pose the robot at q (5) with wheel angles theta (4) and the ghost at xd (3)."""
        x, y, phi, phi1, phi2 = (float(v) for v in q)
        self.root.position = (x, y, 0.0)
        self.root.wxyz = _quat_z(phi)
        self.casters[0].wxyz = _quat_z(phi1 - phi)  # caster posture relative to the platform
        self.casters[1].wxyz = _quat_z(phi2 - phi)
        for wheel, angle in zip(self.wheels, theta):  # order r1, l1, r2, l2, spin about +Yi
            wheel.wxyz = _quat_y(float(angle))
        self.ghost.position = (float(xd[0]), float(xd[1]), self.ghost_z)
        self.ghost.wxyz = _quat_z(float(xd[2]))


def _path_segments(xy: np.ndarray, z: float) -> np.ndarray:
    """A polyline (K, 2) as (K-1, 2, 3) segments at height z; repeated points dropped."""
    keep = np.ones(len(xy), dtype=bool)
    keep[1:] = np.any(np.abs(np.diff(xy, axis=0)) > 1e-6, axis=1)
    pts = xy[keep]
    if len(pts) < 2:
        pts = np.vstack([xy[:1], xy[:1]])
    p3 = np.column_stack([pts, np.full(len(pts), z)])
    return np.stack([p3[:-1], p3[1:]], axis=1)


def export_run(run: Run, params: RobotParams, out: str | Path, *, fps: float = 25.0,
               title: str = "", index: bool = True) -> Path:
    """Write ``run`` as a viser scene recording at ``out`` (``.viser``), animated at ``fps``
    frames per simulated second (played back in real time by the static client). A fleet
    (q of shape (K, N, 5)) shows every robot. With ``index``, the folder's ``index.json``
    is updated. Returns the path written."""
    import viser

    out = Path(out)
    if out.suffix != ".viser":
        raise ValueError(f"the output must be a .viser file, got {out}")
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps}")
    q = run.q if run.q.ndim == 3 else run.q[:, None, :]
    theta = run.theta if run.theta.ndim == 3 else run.theta[:, None, :]
    xd = run.xd if run.xd.ndim == 3 else run.xd[:, None, :]
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(xd))):
        raise ValueError("the run holds non-finite poses (did it diverge?): nothing to show")
    theta = np.nan_to_num(theta)  # a run read from CSV has no wheel angles
    stride = max(1, round(1.0 / (fps * run.period)))
    frames = list(range(0, len(run.t), stride))
    if frames[-1] != len(run.t) - 1:
        frames.append(len(run.t) - 1)

    with _quiet():
        server = viser.ViserServer(host="127.0.0.1", port=_free_port(), verbose=False)
    try:
        scene = server.scene
        scene.set_up_direction("+z")
        extent = np.ptp(np.concatenate([q[:, :, :2].reshape(-1, 2), xd[:, :, :2].reshape(-1, 2)]), axis=0)
        size = float(max(4.0, 2 * math.ceil(float(extent.max()) / 2 + 1.5)))
        centre = np.concatenate([q[:, :, :2].reshape(-1, 2), xd[:, :, :2].reshape(-1, 2)]).mean(axis=0)
        scene.add_grid("/ground", width=size, height=size, cell_size=0.25, section_size=1.0,
                       position=(float(centre[0]), float(centre[1]), 0.0))
        robots = [_RobotScene(scene, f"robot{i}", params) for i in range(q.shape[1])]
        for i in range(q.shape[1]):
            scene.add_line_segments(f"/paths/desired{i}", _path_segments(xd[:, i, :2], 0.003), DESIRED_COLOR,
                                    thickness=0.008)
            scene.add_line_segments(f"/paths/actual{i}", _path_segments(q[:, i, :2], 0.006), ACTUAL_COLOR,
                                    thickness=0.006)
        for robot, qi, th, xdi in zip(robots, q[0], theta[0], xd[0]):
            robot.update(qi, th, xdi)
        serializer = server.get_scene_serializer()
        span = max(float(extent.max()), 1.4)
        server.initial_camera.look_at = (float(centre[0]), float(centre[1]), 0.2)
        server.initial_camera.position = (float(centre[0]) - 0.8 * span, float(centre[1]) - 1.1 * span, 0.9 * span)
        previous = frames[0]
        for k in frames[1:]:
            serializer.insert_sleep(float(run.t[k] - run.t[previous]))
            for i, robot in enumerate(robots):
                robot.update(q[k, i], theta[k, i], xd[k, i])
            previous = k
        data = serializer.serialize()
    finally:
        with _quiet():
            server.stop()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".part")
    tmp.write_bytes(data)
    os.replace(tmp, out)
    if index:
        summary = run.summary()
        update_index(out.parent, {out.name: {
            "title": title or run.scenario or out.stem, "scenario": run.scenario, "robots": int(q.shape[1]),
            "duration": float(run.t[-1] - run.t[0]), "period": run.period,
            "max_abs_error": [float(v) for v in np.ravel(summary["max_abs_error"])[:3]],
            "bytes": len(data), "exported": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        }})
    return out


def export_scenario(name: str, out: str | Path, *, duration: float | None = None, fps: float = 25.0,
                    **build: Any) -> Path:
    """Run the scenario ``name`` headless (:func:`twin.sim.build` keyword arguments in
    ``build``: plant, controller, kp, kv...) and export it with :func:`export_run`."""
    from twin import sim

    sc = sim.scenario(name)
    simulation = sim.build(sc, **build)
    run = sim.run(simulation, sc.duration if duration is None else duration)
    run.scenario = name
    return export_run(run, simulation.plant.params, out, fps=fps, title=sc.description or name)


def update_index(folder: str | Path, entries: dict[str, dict[str, Any]] | None = None) -> Path:
    """Rewrite ``folder/index.json``: one entry per ``.viser`` file in the folder (new
    ``entries`` merged in by file name, entries of removed files dropped), newest first."""
    folder = Path(folder)
    path = folder / "index.json"
    try:
        old = {run["file"]: run for run in json.loads(path.read_text()).get("runs", [])}
    except (OSError, ValueError, AttributeError, KeyError, TypeError):
        old = {}
    for name, entry in (entries or {}).items():
        old[name] = {**entry, "file": name}
    runs = []
    for file in sorted(folder.glob("*.viser")):
        entry = old.get(file.name, {"title": file.stem})
        runs.append({**entry, "file": file.name, "name": file.stem})
    runs.sort(key=lambda r: r.get("exported", ""), reverse=True)
    tmp = path.with_name("index.json.part")
    tmp.write_text(json.dumps({"runs": runs}, indent=1) + "\n")
    os.replace(tmp, path)
    return path


def ensure_client(client_dir: str | Path) -> Path:
    """Put viser's built static client in ``client_dir`` if it is not there yet.

    Runs ``viser-build-client --out-dir client_dir``: with the viser wheel installed this copies
    the client build that ships in the wheel (no network, no Node.js); only a source checkout
    of viser without a build would need Node.js to build it. Returns the client's index.html.
    """
    client_dir = Path(client_dir)
    index = client_dir / "index.html"
    if index.exists():
        return index
    tool = Path(sys.executable).with_name("viser-build-client")
    command = [str(tool)] if tool.exists() else [shutil.which("viser-build-client") or "viser-build-client"]
    if client_dir.exists() and not any(client_dir.iterdir()):
        client_dir.rmdir()  # viser-build-client copies into a folder that does not exist yet
    try:
        result = subprocess.run([*command, "--out-dir", str(client_dir)], capture_output=True, text=True,
                                timeout=600, check=False)
    except OSError as exc:
        raise RuntimeError(f"cannot run viser-build-client: {exc}") from None
    if not index.exists():
        raise RuntimeError(f"viser-build-client did not produce {index}:\n{result.stdout}{result.stderr}")
    return index
