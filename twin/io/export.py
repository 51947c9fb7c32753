"""Export a run to the web: a viser scene recording (``.viser``) for viser's static client.

:func:`export_scenario` runs a scenario headless and writes ``NAME.viser``;
:func:`export_run` does it for a :class:`twin.sim.Run` you already have. The recording is
the live viewer's scene (:class:`twin.viewer.scene.FleetScene`: the ground grid, the
platform, both active casters turning about their steering axes at phi_i, the wheels
spinning at their integrated angles, the translucent ghost of the desired pose, the trails
of the actual and desired paths and of both steering axes), animated at ``fps`` frames per
simulated second. :func:`update_index` keeps ``runs/index.json`` (the list the static page
shows) in step with the ``.viser`` files of a folder, and :func:`ensure_client` puts
viser's built client in ``web/client``.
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
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from twin.model.params import RobotParams
from twin.sim import Run
from twin.viewer.scene import FleetScene

__all__ = ["Progress", "ensure_client", "export_run", "export_scenario", "update_index"]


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


Progress = Callable[[str, int, int], None]
"""Told ``(stage, done, total)`` as an export goes: stage ``"simulating"`` (periods) then
``"drawing"`` (frames)."""


def export_run(run: Run, params: RobotParams, out: str | Path, *, fps: float = 25.0,
               title: str = "", index: bool = True, progress: Progress | None = None) -> Path:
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
        n = q.shape[1]
        scene = FleetScene(server, [params] * n, [f"robot{i}" for i in range(n)],
                           trail_length=float(run.t[-1] - run.t[0]) + 10.0, trail_spacing=max(run.period, 1.0 / fps))
        scene.update(float(run.t[0]), q[0], theta[0], xd[0])
        serializer = server.get_scene_serializer()
        xy = np.concatenate([q[:, :, :2].reshape(-1, 2), xd[:, :, :2].reshape(-1, 2)])
        centre, span = xy.mean(axis=0), max(float(np.ptp(xy, axis=0).max()), 1.4)
        server.initial_camera.look_at = (float(centre[0]), float(centre[1]), 0.2)
        server.initial_camera.position = (float(centre[0]) - 0.8 * span, float(centre[1]) - 1.1 * span, 0.9 * span)
        previous = frames[0]
        for done, k in enumerate(frames[1:], start=2):
            serializer.insert_sleep(float(run.t[k] - run.t[previous]))
            with server.atomic():
                scene.update(float(run.t[k]), q[k], theta[k], xd[k])
            previous = k
            if progress is not None:
                progress("drawing", done, len(frames))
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
            "max_abs_error": np.reshape(summary["max_abs_error"], (-1, 3)).max(axis=0).tolist(),
            "bytes": len(data), "exported": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        }})
    return out


def export_scenario(name: str, out: str | Path, *, duration: float | None = None, fps: float = 25.0,
                    progress: Progress | None = None, **build: Any) -> Path:
    """Run the scenario ``name`` headless (:func:`twin.sim.build` keyword arguments in
    ``build``: plant, controller, kp, kv...) and export it with :func:`export_run`."""
    from twin import sim

    sc = sim.scenario(name)
    simulation = sim.build(sc, **build)
    seconds = sc.duration if duration is None else duration
    steps = round(seconds / simulation.period)
    simulated = None if progress is None else lambda k: progress("simulating", k, steps)
    run = sim.run(simulation, seconds, progress=simulated)
    run.scenario = name
    return export_run(run, simulation.plant.params, out, fps=fps, title=sc.description or name, progress=progress)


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
