"""The twin in Foxglove's own schemas: frames, the robot's meshes, the plots.

One encoder, :class:`FoxgloveEncoder`, turns each tick of a fleet into the channels Foxglove's
panels recognise; recordings (:mod:`twin.io.recorder`, :mod:`twin.io.runs`) write them beside
the twin's JSON channels and ``omnitwin serve --foxglove-port`` (:mod:`twin.io.foxglove_live`)
serves the same on Foxglove's websocket protocol. The schemas and their protobuf encoding are
foxglove-sdk's message classes (``foxglove.messages``), not written here.

Frames (Z up, metres, the twin's world frame W and platform frame O of docs/model.md), named
as the URDF's links (:mod:`twin.assets.urdf`) and the ROS 2 topics' frames (:mod:`twin.ros.messages`):

``world``
    the ground frame W, common to the fleet.
``<id>/odom``
    robot ``<id>``'s odometry frame: W itself (an identity transform from ``world``), the root
    of the robot's frames on its ROS 2 topics.
``<id>/base_link``
    frame O of robot ``<id>``: at (x, y, 0) in ``<id>/odom``, turned by phi about Z.
``<id>/caster1_link``, ``<id>/caster2_link``
    caster frame i: on steering axis i (+L1 or -L2 on X of O), turned by phi_i - phi about Z.
``<id>/caster<i>_wheel_right_link``, ``<id>/caster<i>_wheel_left_link``
    the right and left wheel of caster i: at their centres (-s_i, -+d_i, r_i) in caster frame
    i, spun by theta about Y (the axle).
``<id>/desired``
    the desired pose (x_d, y_d, phi_d) of the trajectory, on the ground (a child of ``world``).

Channels:

``/tf`` (``foxglove.FrameTransforms``)
    every tick: world to each odom frame and each desired pose, odom to base, base to each
    caster link, caster links to wheels.
``/scene`` (``foxglove.SceneUpdate``)
    the meshes of :mod:`twin.assets` as models frame-locked to those frames (the ghost, a
    translucent platform, on ``<id>/desired``), sent at the first tick and again every
    ``keyframe`` seconds of log time, and at once to a live client that subscribes. Only the
    meshes are on this channel, so the last message before any instant holds them all: a
    player that seeks gives a panel each channel's last message before the new instant.
``/trails`` (``foxglove.SceneUpdate``)
    the desired pose's and the platform's paths (of p and of the desired position) as line
    strips in ``world``, one entity per ``trail_chunk`` seconds of each, each kept
    ``trail_length`` seconds (its lifetime).
``/<id>/tracking`` (JSON, schema ``omnitwin.Tracking``)
    every tick, named numbers for the plot panel: ``t``, the tracking error ``e`` {x, y, phi}
    (Eq 33), the torques ``u`` {r1, l1, r2, l2} [N m], the casters' postures ``caster``
    {phi1, phi2} [rad] (absolute) and ``steer`` {phi1, phi2} (relative to the platform),
    the ``pose`` {x, y, phi} and the ``desired`` pose.

Meshes and Foxglove's up axis: the twin's GLB files keep the twin's Z-up frames, but glTF is
Y-up (+Y up, +Z forward, -X right) and Foxglove's 3D panel, following it, turns every glTF
model it loads by :data:`GLTF_TO_FOXGLOVE` (Y up to Z up, glTF's forward +Z to +X). The
models sent here are therefore the meshes re-expressed in glTF's convention
(:func:`foxglove_glb`: (x, y, z) in the twin's frame becomes (y, z, x)), which Foxglove's turn
brings back exactly onto the twin's frames.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh
from foxglove.messages import (
    Color,
    CubePrimitive,
    Duration,
    FrameTransform,
    FrameTransforms,
    LinePrimitive,
    LinePrimitiveLineType,
    ModelPrimitive,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    Timestamp,
    Vector3,
)

from twin import assets
from twin.io.recording import Encoded
from twin.model.params import RobotParams
from twin.sim import Sample

__all__ = [
    "GLTF_TO_FOXGLOVE",
    "MESHES_UP_TO",
    "SCENE_TOPIC",
    "TF_TOPIC",
    "TRACKING_SCHEMA",
    "TRAILS_TOPIC",
    "WORLD",
    "FoxgloveEncoder",
    "encode",
    "foxglove_glb",
    "frame",
    "params_of",
    "stamp",
    "tracking_topic",
]

TF_TOPIC = "/tf"
SCENE_TOPIC = "/scene"
TRAILS_TOPIC = "/trails"
WORLD = "world"

MESHES_UP_TO = 16
"""Fleets up to this size get the meshes; a larger one gets a box per platform (a keyframe of
meshes for every robot would cost about 60 kB per robot)."""

GLTF_TO_FOXGLOVE = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
"""The turn Foxglove's 3D panel gives a glTF model (rotate Z by 90 degrees, then X by 90
degrees, in three.js's order: R = Rz Rx): a vector in the model maps to ``R @ v`` in the frame
the model is placed in; glTF's up +Y goes to +Z, its forward +Z to +X, its left +X to +Y."""

_WHEELS = ("r1", "l1", "r2", "l2")  # the order of theta, w and u

TRACKING_SCHEMA: dict[str, Any] = {
    "title": "omnitwin.Tracking",
    "description": "One robot at one tick, as named numbers for plotting (SI units: m, rad, N m, s).",
    "type": "object",
    "properties": {
        "t": {"type": "number", "description": "simulated time [s]"},
        "seq": {"type": "integer", "description": "the server's tick count"},
        **{name: {"type": "object", "properties": {k: {"type": ["number", "null"]} for k in keys},
                  "description": text + "; null: not a number"}
           for name, keys, text in (
               ("e", ("x", "y", "phi"), "tracking error x_d - x (Eq 33) [m, m, rad]"),
               ("u", _WHEELS, "wheel torques [N m]"),
               ("caster", ("phi1", "phi2"), "absolute caster postures phi_i [rad]"),
               ("steer", ("phi1", "phi2"), "caster angles relative to the platform, phi_i - phi [rad]"),
               ("pose", ("x", "y", "phi"), "the platform's pose [m, m, rad]"),
               ("desired", ("x", "y", "phi"), "the desired pose [m, m, rad]"),
           )},
    },
    "required": ["t", "e", "u", "caster", "pose", "desired"],
}

_COLOURS = {"actual": Color(r=0.12, g=0.43, b=0.9, a=1.0), "desired": Color(r=0.24, g=0.7, b=0.35, a=1.0),
            "ghost": Color(r=0.24, g=0.7, b=0.35, a=0.35), "box": Color(r=0.43, g=0.55, b=0.69, a=0.6)}


def frame(robot: str, part: str) -> str:
    """The frame id of a robot's part: ``base_link``, ``caster1_link``,
    ``caster1_wheel_right_link``, ``desired``..."""
    return f"{robot}/{part}"


def _wheel_link(caster: int, side: str) -> str:
    return f"caster{caster}_wheel_{side}_link"


def tracking_topic(robot: str) -> str:
    """The plot channel of a robot: ``/<id>/tracking``."""
    return f"/{robot}/tracking"


def params_of(info: dict[str, Any]) -> RobotParams:
    """A robot's plant parameters from its ``info`` reply (the defaults where it has none)."""
    return RobotParams.from_dict(info.get("plant", {}).get("params", {}) or {})


def stamp(log_time: int) -> Timestamp:
    """A Foxglove timestamp of a log time [ns since the Unix epoch]."""
    sec, nsec = divmod(int(log_time), 1_000_000_000)
    return Timestamp(sec=sec, nsec=nsec)


_TRACKING_SCHEMA_BYTES = json.dumps(TRACKING_SCHEMA).encode()


def encode(message: Any) -> Encoded:
    """A message of :meth:`FoxgloveEncoder.tick` as recorded: a foxglove-sdk message
    (``foxglove.messages``) as its protobuf bytes and schema, a tracking dict as JSON with
    :data:`TRACKING_SCHEMA`."""
    if isinstance(message, dict):
        return Encoded(json.dumps(message, allow_nan=False).encode(), "omnitwin.Tracking", "jsonschema",
                       _TRACKING_SCHEMA_BYTES, "json")
    schema = type(message).get_schema()
    return Encoded(message.encode(), schema.name, schema.encoding, bytes(schema.data), "protobuf")


def foxglove_glb(scene: trimesh.Scene) -> bytes:
    """GLB bytes of a Z-up mesh of :mod:`twin.assets` in glTF's Y-up convention, so Foxglove's
    turn (:data:`GLTF_TO_FOXGLOVE`) puts it back on the twin's frame."""
    turn = np.eye(4)
    turn[:3, :3] = GLTF_TO_FOXGLOVE.T  # the inverse of Foxglove's turn
    turned = scene.copy()
    turned.apply_transform(turn)
    return assets.glb(turned)


def _quat_z(angle: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * angle), w=math.cos(0.5 * angle))


def _quat_y(angle: float) -> Quaternion:
    return Quaternion(x=0.0, y=math.sin(0.5 * angle), z=0.0, w=math.cos(0.5 * angle))


def _transform(ts: Timestamp, parent: str, child: str, xyz: Sequence[float], rotation: Quaternion) -> FrameTransform:
    return FrameTransform(timestamp=ts, parent_frame_id=parent, child_frame_id=child,
                          translation=Vector3(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])), rotation=rotation)


_ORIGIN = Pose(position=Vector3(x=0.0, y=0.0, z=0.0), orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))


@dataclass
class _Trail:
    """The points of one trail chunk not yet sent, and the last point sent (its joint)."""

    points: list[tuple[float, float]] = field(default_factory=list)
    chunk: int = 0


class FoxgloveEncoder:
    """Each tick of a fleet as Foxglove channels (see the module docstring).

    ``robot_ids`` and one :class:`twin.model.params.RobotParams` per robot place the frames
    and build the meshes. :meth:`tick` returns ``(topic, message)`` pairs: a foxglove-sdk
    message object for ``/tf``, ``/scene`` and ``/trails``, a JSON-able dict for the tracking
    channels. A robot whose pose is not finite (diverged) has no transforms and no trail point.
    ``keyframe`` [s of log time]: how often the meshes are sent again; ``trail_length`` [s]:
    how long a trail segment stays; ``trail_chunk`` [s]: the time one trail entity covers;
    ``trail_step`` [s of simulated time]: the spacing of trail points. Not thread-safe: one
    encoder per writer.
    """

    def __init__(self, robot_ids: Sequence[str], params: Sequence[RobotParams], *, keyframe: float = 10.0,
                 trail_length: float = 30.0, trail_chunk: float = 1.0, trail_step: float = 0.1) -> None:
        if len(robot_ids) != len(params) or not robot_ids:
            raise ValueError(f"need one RobotParams per robot: {len(robot_ids)} ids, {len(params)} params")
        for name, value in (("keyframe", keyframe), ("trail_length", trail_length), ("trail_chunk", trail_chunk),
                            ("trail_step", trail_step)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive seconds, got {value!r}")
        self.robot_ids = tuple(robot_ids)
        self.params = tuple(params)
        self.keyframe_ns = round(keyframe * 1e9)
        self.trail_lifetime = Duration(sec=int(trail_length), nsec=round((trail_length % 1) * 1e9))
        self.trail_chunk = trail_chunk
        self.trail_step = trail_step
        self._next_keyframe: int | None = None
        self._meshes: dict[RobotParams, dict[str, bytes]] = {}
        self._trails = {(rid, kind): _Trail() for rid in self.robot_ids for kind in ("actual", "desired")}
        self._next_point = -math.inf
        self._chunk_start = 0.0
        self._links = [[(c, assets.steering_axis(p, c).tolist(),
                         [(side, centre.tolist(), _WHEELS.index(f"{side[0]}{c}"), _wheel_link(c, side))
                          for side, centre in zip(("right", "left"), assets.wheel_centres(p, c))])
                        for c in (1, 2)] for p in self.params]  # the fixed geometry, placed once

    def resend_meshes(self) -> None:
        """Send the meshes again at the next tick (a client subscribed to ``/scene``)."""
        self._next_keyframe = None

    def tick(self, log_time: int, sample: Sample, seq: int = 0) -> list[tuple[str, Any]]:
        """The messages of one tick at ``log_time`` [ns]: ``sample`` a :class:`twin.sim.Sample`
        with a leading robot axis (q (N, 5), theta (N, 4), xd e (N, 3), u (N, 4)) in
        ``robot_ids`` order."""
        n = len(self.robot_ids)
        q = np.asarray(sample.q, dtype=float).reshape(n, 5)
        theta = np.asarray(sample.theta, dtype=float).reshape(n, 4)
        xd = np.asarray(sample.xd, dtype=float).reshape(n, 3)
        e = np.asarray(sample.e, dtype=float).reshape(n, 3)
        u = np.asarray(sample.u, dtype=float).reshape(n, 4)
        ts = stamp(log_time)
        out: list[tuple[str, Any]] = [(TF_TOPIC, self._transforms(ts, q, theta, xd))]
        if self._next_keyframe is None or log_time >= self._next_keyframe:
            out.append((SCENE_TOPIC, SceneUpdate(entities=self._mesh_entities(ts))))
            self._next_keyframe = log_time + self.keyframe_ns
        trails = self._trail_entities(ts, float(sample.t), q, xd)
        if trails:
            out.append((TRAILS_TOPIC, SceneUpdate(entities=trails)))
        for i, rid in enumerate(self.robot_ids):
            out.append((tracking_topic(rid), self._tracking(float(sample.t), seq, q[i], xd[i], e[i], u[i])))
        return out

    def recorded(self, snapshot: Any, log_time: int) -> list[tuple[str, Encoded, int]]:
        """:meth:`tick` of a :class:`twin.service.Snapshot` as a recorder writes it:
        ``(topic, encoded message, sequence)`` triples (:func:`encode`), the sequence the tick's ``seq``."""
        return [(topic, encode(msg), snapshot.seq) for topic, msg in self.tick(log_time, snapshot.sample, snapshot.seq)]

    @classmethod
    def for_infos(cls, infos: Sequence[dict[str, Any]], **options: Any) -> FoxgloveEncoder:
        """An encoder for robots described by their ``info`` replies (robot id and plant params)."""
        return cls([info["robot"] for info in infos], [params_of(info) for info in infos], **options)

    def _transforms(self, ts: Timestamp, q: np.ndarray, theta: np.ndarray, xd: np.ndarray) -> FrameTransforms:
        transforms = []
        q, theta, xd = q.tolist(), theta.tolist(), xd.tolist()
        for i, (rid, links) in enumerate(zip(self.robot_ids, self._links)):
            if not all(math.isfinite(v) for v in (*q[i], *theta[i], *xd[i])):
                continue
            x, y, phi = q[i][:3]
            base, odom = frame(rid, "base_link"), frame(rid, "odom")
            transforms.append(_transform(ts, WORLD, odom, (0.0, 0.0, 0.0), _quat_z(0.0)))
            transforms.append(_transform(ts, odom, base, (x, y, 0.0), _quat_z(phi)))
            transforms.append(_transform(ts, WORLD, frame(rid, "desired"), (xd[i][0], xd[i][1], 0.0),
                                         _quat_z(xd[i][2])))
            for c, (ax, ay), wheels in links:
                link = frame(rid, f"caster{c}_link")
                transforms.append(_transform(ts, base, link, (ax, ay, 0.0), _quat_z(q[i][2 + c] - phi)))
                for _, centre, index, name in wheels:
                    transforms.append(_transform(ts, link, frame(rid, name), centre, _quat_y(theta[i][index])))
        return FrameTransforms(transforms=transforms)

    def _glbs(self, params: RobotParams) -> dict[str, bytes]:
        glbs = self._meshes.get(params)
        if glbs is None:
            glbs = {name: foxglove_glb(scene) for name, scene in assets.build(params).items()}
            self._meshes[params] = glbs
        return glbs

    def _mesh_entities(self, ts: Timestamp) -> list[SceneEntity]:
        entities = []
        meshes = len(self.robot_ids) <= MESHES_UP_TO
        for rid, params in zip(self.robot_ids, self.params):
            if not meshes:
                length, width, height = assets.PLATFORM_SIZE
                z = assets.platform_underside(params) + height / 2
                box = CubePrimitive(pose=Pose(position=Vector3(x=(params.L1 - params.L2) / 2, y=0.0, z=z),
                                              orientation=_ORIGIN.orientation),
                                    size=Vector3(x=length, y=width, z=height), color=_COLOURS["box"])
                entities.append(SceneEntity(timestamp=ts, frame_id=frame(rid, "base_link"), id=f"{rid}/platform",
                                            frame_locked=True, cubes=[box]))
                continue
            glbs = self._glbs(params)
            parts = [("platform", "base_link", "platform"), ("ghost", "desired", "ghost")]
            parts += [(f"caster{c}", f"caster{c}_link", f"caster{c}") for c in (1, 2)]
            parts += [(f"caster{c}_wheel_{s}", _wheel_link(c, s), f"wheel{c}") for c in (1, 2)
                      for s in ("right", "left")]
            for name, link, mesh in parts:
                model = ModelPrimitive(pose=_ORIGIN, scale=Vector3(x=1.0, y=1.0, z=1.0), data=glbs[mesh],
                                       media_type="model/gltf-binary",
                                       color=_COLOURS["ghost"], override_color=name == "ghost")
                entities.append(SceneEntity(timestamp=ts, frame_id=frame(rid, link), id=f"{rid}/{name}",
                                            frame_locked=True, models=[model]))
        return entities

    def _trail_entities(self, ts: Timestamp, t: float, q: np.ndarray, xd: np.ndarray) -> list[SceneEntity]:
        if t < self._next_point - 1e-9 and t >= self._chunk_start:
            return []
        if t < self._chunk_start:  # the clock went back (a reset, a replay restarting): start afresh
            for trail in self._trails.values():
                trail.points.clear()
            self._chunk_start = t
        self._next_point = t + self.trail_step
        done = t - self._chunk_start >= self.trail_chunk - 1e-9
        entities = []
        for i, rid in enumerate(self.robot_ids):
            for kind, xy in (("actual", q[i, :2]), ("desired", xd[i, :2])):
                trail = self._trails[(rid, kind)]
                if np.all(np.isfinite(xy)):
                    trail.points.append((float(xy[0]), float(xy[1])))
                if done and len(trail.points) > 1:
                    line = LinePrimitive(type=LinePrimitiveLineType.LineStrip, pose=_ORIGIN, thickness=0.01,
                                         points=[Point3(x=px, y=py, z=0.002) for px, py in trail.points],
                                         color=_COLOURS[kind])
                    entities.append(SceneEntity(timestamp=ts, frame_id=WORLD, id=f"{rid}/trail/{kind}/{trail.chunk}",
                                                lifetime=self.trail_lifetime, lines=[line]))
                    trail.points[:] = trail.points[-1:]  # the joint to the next chunk
                    trail.chunk += 1
        if done:
            self._chunk_start = t
        return entities

    @staticmethod
    def _tracking(t: float, seq: int, q: np.ndarray, xd: np.ndarray, e: np.ndarray, u: np.ndarray) -> dict[str, Any]:
        def named(keys: Sequence[str], values: np.ndarray) -> dict[str, float | None]:
            return {k: float(v) if math.isfinite(v) else None for k, v in zip(keys, values)}

        return {"t": t, "seq": int(seq), "e": named(("x", "y", "phi"), e), "u": named(_WHEELS, u),
                "caster": named(("phi1", "phi2"), q[3:5]), "steer": named(("phi1", "phi2"), q[3:5] - q[2]),
                "pose": named(("x", "y", "phi"), q[:3]), "desired": named(("x", "y", "phi"), xd)}
