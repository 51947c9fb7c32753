"""Render what Foxglove's 3D panel is given, without Foxglove: a recording's ``/scene`` meshes placed
by its ``/tf`` at one instant, and its ``/trails``, drawn with matplotlib (docs/foxglove-scene.png).

    python scripts/foxglove_scene.py RUN.mcap docs/foxglove-scene.png [--at SECONDS]

Everything is read back as a Foxglove client would: the messages decoded with protobuf's decoder
from the schemas in the file (mcap-protobuf-support), each model's GLB read by trimesh and turned
as Foxglove turns a glTF model (:data:`twin.io.foxglove.GLTF_TO_FOXGLOVE`), then placed at its
frame by composing the transforms up to ``world``. A check of the meshes' up axis and of the frames
that a test makes with numbers (tests/io/test_foxglove.py), here made visible.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import trimesh
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from twin.io.foxglove import GLTF_TO_FOXGLOVE


def _matrix(t: object) -> np.ndarray:
    """The 4x4 transform of a foxglove FrameTransform (child to parent)."""
    x, y, z, w = t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w
    m = np.eye(4)
    m[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    m[:3, 3] = [t.translation.x, t.translation.y, t.translation.z]
    return m


def render(path: Path, out: Path, at: float | None) -> None:
    scene, trails, tfs = None, [], []
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages(topics=["/scene", "/trails", "/tf"]):
            if channel.topic == "/scene" and scene is None:
                scene = decoded
            elif channel.topic == "/trails":
                trails.append(decoded)
            elif channel.topic == "/tf":
                tfs.append((message.log_time, decoded))
    if scene is None or not tfs:
        raise SystemExit(f"{path} has no /scene or no /tf")
    start = tfs[0][0]
    when = tfs[-1][0] if at is None else start + round(at * 1e9)
    tf = min(tfs, key=lambda item: abs(item[0] - when))[1]
    parents = {t.child_frame_id: (t.parent_frame_id, _matrix(t)) for t in tf.transforms}

    def to_world(frame: str) -> np.ndarray:
        m = np.eye(4)
        while frame in parents:
            frame, step = parents[frame]
            m = step @ m
        return m

    fig = plt.figure(figsize=(9, 6), dpi=110)
    ax = fig.add_subplot(projection="3d")
    points = []
    for entity in scene.entities:
        for model in entity.models:
            mesh = trimesh.load(trimesh.util.wrap_as_stream(model.data), file_type="glb", force="scene")
            for geometry_name, geometry in mesh.geometry.items():
                nodes = mesh.graph.geometry_nodes[geometry_name]
                for node in nodes:
                    local = mesh.graph.get(node)[0]
                    v = trimesh.transform_points(geometry.vertices, local) @ GLTF_TO_FOXGLOVE.T
                    v = trimesh.transform_points(v, to_world(entity.frame_id))
                    material = getattr(geometry.visual, "material", None)
                    factor = getattr(material, "baseColorFactor", None)
                    colour = (np.asarray(factor, dtype=float) / (255.0 if np.max(factor) > 1 else 1.0)
                              if factor is not None else (0.5, 0.5, 0.5, 1.0))
                    if model.override_color:
                        colour = (model.color.r, model.color.g, model.color.b, min(model.color.a, 0.15))
                    ax.add_collection3d(Poly3DCollection(v[geometry.faces], facecolor=colour, edgecolor="none"))
                    points.append(v)
    for update in trails:
        for entity in update.entities:
            for line in entity.lines:
                xyz = np.array([[p.x, p.y, p.z] for p in line.points])
                ax.plot(xyz[:, 0], xyz[:, 1], xyz[:, 2], color=(line.color.r, line.color.g, line.color.b), lw=1.5)
    allp = np.concatenate(points)
    centre, half = allp.mean(axis=0), max(np.ptp(allp[:, 0]), np.ptp(allp[:, 1])) / 2 + 0.4
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(0, 2 * half * 0.6)
    ax.set_box_aspect((1, 1, 0.6))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.view_init(elev=28, azim=-60)
    ax.set_title(f"{path.name}: /scene placed by /tf at t = {(when - start) / 1e9:.1f} s, /trails (blue: p, "
                 "green: desired)", fontsize=9)
    fig.tight_layout()
    fig.savefig(out)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("recording", type=Path)
    p.add_argument("out", type=Path)
    p.add_argument("--at", type=float, help="seconds from the start (default: the last tick)")
    args = p.parse_args()
    render(args.recording, args.out, args.at)


if __name__ == "__main__":
    main()
