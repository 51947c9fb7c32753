"""Viewer update cost per frame: the viewer's batched FleetScene (one mesh node per part for the
whole fleet) against viser's ViserUrdf on assets/omnitwin.urdf (one per robot), medians, in one run.

    python scripts/viewer_urdf_cost.py      # from the repository's root; no browser needed
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np
import viser
import yourdfpy
from viser.extras import ViserUrdf

from twin.model.params import RobotParams
from twin.viewer.scene import FleetScene


def median_seconds(update: Callable[[int], None], repeats: int) -> float:
    times = []
    for i in range(repeats):
        start = time.perf_counter()
        update(i)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    urdf = yourdfpy.URDF.load("assets/omnitwin.urdf", load_meshes=True, build_scene_graph=True)
    try:
        for n in (1, 10, 100):
            scene = FleetScene(server, [RobotParams()] * n, [f"r{i}" for i in range(n)], trail_length=0)
            q, theta, xd = np.zeros((n, 5)), np.zeros((n, 4)), np.zeros((n, 3))
            batched = median_seconds(lambda i, s=scene, q=q, th=theta, xd=xd: s.update(i * 0.02, q + i * 1e-3,
                                                                                     th + i * 0.01, xd), 200)
            robots = [ViserUrdf(server, urdf, root_node_name=f"/urdf{k}_{n}") for k in range(n)]
            frames = [server.scene.add_frame(f"/urdf{k}_{n}", show_axes=False) for k in range(n)]

            def per_robot(i: int, robots: list = robots, frames: list = frames) -> None:
                for robot, frame in zip(robots, frames, strict=True):
                    frame.position = (i * 1e-3, 0.0, 0.0)
                    robot.update_cfg(np.array([0.1 * i, -0.1 * i, i * 0.01, i * 0.01, i * 0.01, i * 0.01]))

            urdf_time = median_seconds(per_robot, 100 if n < 100 else 20)
            print(f"{n} robot(s): FleetScene.update {batched * 1e3:.3f} ms, ViserUrdf (one per robot) "
                  f"{urdf_time * 1e3:.3f} ms per frame, ratio {urdf_time / batched:.1f}")
    finally:
        server.stop()


if __name__ == "__main__":
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    main()
