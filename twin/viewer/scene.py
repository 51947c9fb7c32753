"""The 3D scene of a fleet: platforms, casters turning, wheels spinning, ghosts, trails.

World frame W: the Xw-Yw ground grid, Z up, metres. Every part is one instanced node for the
whole fleet, so a fleet of a thousand costs as many messages per update as one robot:

``/grid``
    the ground, 0.5 m cells.
``/fleet/platform``
    each platform at its pose (x, y, phi).
``/fleet/caster1``, ``/fleet/caster2``
    caster i on steering axis i (p + L1 X or p - L2 X), turned to its absolute posture
    phi_i about the axis (relative to the platform: phi_i - phi).
``/fleet/wheels1``, ``/fleet/wheels2``
    caster i's right and left wheels at -s_i Xi -+ d_i Yi, height r_i, spun to their
    integrated angles theta.
``/fleet/ghost``
    a translucent platform at the desired pose (x_d, y_d, phi_d).
``/fleet/frames/platform``, ``/fleet/frames/casters``
    the axes of frame O and of the caster frames, hidden until asked for.
``/fleet/selected``
    a label on the robot the GUI acts on.
``/trails/actual``, ``/trails/desired``, ``/trails/axis1``, ``/trails/axis2``
    the paths of p, of the desired position and of both steering axes, bounded in length
    (every robot's in a fleet of up to :data:`TRAIL_ALL_UP_TO`, else the selected robot's).

The meshes come from :mod:`twin.assets` built with one reference set of parameters; a robot
whose casters differ (s, d, r) gets its caster and wheels scaled per instance, and its
frames are always placed from its own parameters. :func:`fleet_poses` is the pose maths,
pure NumPy; :class:`FleetScene` puts it on a viser server.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import viser

from twin import assets
from twin.model.params import RobotParams

__all__ = [
    "TRAIL_ALL_UP_TO", "FleetGeometry", "FleetPoses", "FleetScene", "Trail", "fleet_poses", "quat_mul", "quat_y",
    "quat_z",
]

TRAIL_ALL_UP_TO = 16
"""Fleets up to this size trail every robot; larger ones trail the selected robot only."""

TRAIL_COLOURS = {
    "actual": (30, 110, 230),
    "desired": (60, 180, 90),
    "axis1": (230, 120, 40),
    "axis2": (40, 160, 150),
}


def quat_z(angle: np.ndarray) -> np.ndarray:
    """Quaternions (w, x, y, z) of rotations by ``angle`` [rad] about Z, shape angle.shape + (4,)."""
    half = 0.5 * np.asarray(angle, dtype=float)
    zero = np.zeros_like(half)
    return np.stack([np.cos(half), zero, zero, np.sin(half)], axis=-1)


def quat_y(angle: np.ndarray) -> np.ndarray:
    """Quaternions (w, x, y, z) of rotations by ``angle`` [rad] about Y, shape angle.shape + (4,)."""
    half = 0.5 * np.asarray(angle, dtype=float)
    zero = np.zeros_like(half)
    return np.stack([np.cos(half), zero, np.sin(half), zero], axis=-1)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products a b of quaternions (w, x, y, z), broadcast over leading axes."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=float), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=float), -1, 0)
    return np.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ], axis=-1)


@dataclass(frozen=True)
class FleetGeometry:
    """The parameters that place a fleet's parts, one row per robot.

    L (N, 2): [L1, L2] [m]; s, d, r (N, 2): per caster [m].
    """

    L: np.ndarray
    s: np.ndarray
    d: np.ndarray
    r: np.ndarray

    @classmethod
    def from_params(cls, params: Sequence[RobotParams]) -> FleetGeometry:
        """Geometry of robots with these parameters (one :class:`RobotParams` per robot)."""
        if len(params) == 0:
            raise ValueError("a fleet needs at least one robot")

        def col(a: str, b: str) -> np.ndarray:
            return np.array([[getattr(p, a), getattr(p, b)] for p in params], dtype=float)

        return cls(col("L1", "L2"), col("s1", "s2"), col("d1", "d2"), col("r1", "r2"))

    def __len__(self) -> int:
        return len(self.L)


class FleetPoses(NamedTuple):
    """World poses of every part, positions (M, 3) [m] and quaternions (M, 4) (w, x, y, z).

    platform, ghost: M = N. caster: (N, 2) robots by caster. wheels: (N, 2, 2) robots by
    caster by [right, left]. axes: steering axis positions (N, 2, 3).
    """

    platform_pos: np.ndarray
    platform_wxyz: np.ndarray
    caster_pos: np.ndarray
    caster_wxyz: np.ndarray
    wheel_pos: np.ndarray
    wheel_wxyz: np.ndarray
    axes: np.ndarray
    ghost_pos: np.ndarray
    ghost_wxyz: np.ndarray


def fleet_poses(q: np.ndarray, theta: np.ndarray, xd: np.ndarray, geometry: FleetGeometry) -> FleetPoses:
    """Where every part of every robot is, from pose q (N, 5), wheel angles theta (N, 4)
    ordered [r1, l1, r2, l2] [rad] and desired pose xd (N, 3).

    Steering axis 1 at p + L1 X, axis 2 at p - L2 X (X = (cos phi, sin phi)); caster i at
    its axis, turned to phi_i; wheel centres at axis_i - s_i Xi -+ d_i Yi (right, left),
    height r_i, turned to phi_i then spun by theta about the axle (Yi).
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    theta = np.atleast_2d(np.asarray(theta, dtype=float)).reshape(len(q), 2, 2)
    xd = np.atleast_2d(np.asarray(xd, dtype=float))
    n = len(q)
    zeros = np.zeros(n)
    x, y, phi = q[:, 0], q[:, 1], q[:, 2]
    phi_i = q[:, 3:5]  # (N, 2)
    heading = np.stack([np.cos(phi), np.sin(phi)], axis=-1)  # X of frame O, (N, 2)
    sign = np.array([1.0, -1.0])  # axis 1 ahead of p, axis 2 behind
    axes_xy = np.stack([x, y], axis=-1)[:, None, :] + (sign * geometry.L)[..., None] * heading[:, None, :]
    xi = np.stack([np.cos(phi_i), np.sin(phi_i)], axis=-1)  # Xi, (N, 2, 2)
    yi = np.stack([-np.sin(phi_i), np.cos(phi_i)], axis=-1)  # Yi
    axle = axes_xy - geometry.s[..., None] * xi
    side = np.array([-1.0, 1.0])  # right wheel at -d Yi, left at +d Yi
    wheels_xy = axle[:, :, None, :] + side[None, None, :, None] * (geometry.d[..., None, None] * yi[:, :, None, :])
    wheel_z = np.broadcast_to(geometry.r[..., None], (n, 2, 2))
    caster_q = quat_z(phi_i)
    return FleetPoses(
        platform_pos=np.stack([x, y, zeros], axis=-1),
        platform_wxyz=quat_z(phi),
        caster_pos=np.concatenate([axes_xy, np.zeros((n, 2, 1))], axis=-1),
        caster_wxyz=caster_q,
        wheel_pos=np.concatenate([wheels_xy, wheel_z[..., None]], axis=-1),
        wheel_wxyz=quat_mul(caster_q[:, :, None, :], quat_y(theta)),
        axes=np.concatenate([axes_xy, np.zeros((n, 2, 1))], axis=-1),
        ghost_pos=np.stack([xd[:, 0], xd[:, 1], zeros], axis=-1),
        ghost_wxyz=quat_z(xd[:, 2]),
    )


class Trail:
    """A bounded path per robot, drawn as line segments in chunks.

    Each :meth:`append` adds one segment per robot from its last point; a full chunk of
    ``chunk`` appends is frozen as its own node and never re-sent, and only the newest
    ``chunks`` chunks are kept (older ones are removed). A robot that moves further than
    ``jump`` metres between two points (a reset) starts a new piece instead of a segment.
    """

    def __init__(
        self, scene: viser.SceneApi, name: str, colour: tuple[int, int, int], z: float,
        chunk: int = 50, chunks: int = 24, jump: float = 0.5, thickness: float = 0.012,
    ) -> None:
        self.scene, self.name, self.colour, self.z = scene, name, colour, z
        self.chunk, self.jump, self.thickness = chunk, jump, thickness
        self.root = scene.add_frame(name, show_axes=False)
        self._frozen: deque[viser.LineSegmentsHandle] = deque()
        self._max_chunks = chunks
        self._counter = 0
        self._live: list[np.ndarray] = []
        self._live_appends = 0
        self._live_handle: viser.LineSegmentsHandle | None = None
        self._last: np.ndarray | None = None

    @property
    def segments(self) -> int:
        """Number of segments drawn now (all robots)."""
        frozen = sum(len(h.points) for h in self._frozen)
        return frozen + sum(len(s) for s in self._live)

    def append(self, points: np.ndarray) -> None:
        """Extend every robot's path to ``points`` (N, 2) [m] in the world frame."""
        points = np.asarray(points, dtype=float)
        last, self._last = self._last, points
        if last is None or last.shape != points.shape:
            return
        ok = np.all(np.isfinite(points), axis=1) & np.all(np.isfinite(last), axis=1)
        ok &= np.hypot(*(points - last).T) <= self.jump
        z = np.full((int(ok.sum()), 2, 1), self.z)
        segments = np.concatenate([np.stack([last[ok], points[ok]], axis=1), z], axis=-1).astype(np.float32)
        self._live_appends += 1
        if len(segments):
            self._live.append(segments)
            data = np.concatenate(self._live)
            if self._live_handle is None:
                self._live_handle = self.scene.add_line_segments(
                    f"{self.name}/{self._counter}", data, self.colour, thickness=self.thickness,
                )
                self._counter += 1
            else:
                self._live_handle.points = data
        if self._live_appends >= self.chunk:
            self._freeze()

    def _freeze(self) -> None:
        if self._live_handle is not None:
            self._frozen.append(self._live_handle)
        self._live_handle, self._live, self._live_appends = None, [], 0
        while len(self._frozen) > self._max_chunks:
            self._frozen.popleft().remove()

    def clear(self) -> None:
        """Forget every robot's path."""
        self._freeze()
        while self._frozen:
            self._frozen.popleft().remove()
        self._last = None


class FleetScene:
    """The fleet's scene on a viser server (see the module docstring for its nodes).

    ``params`` gives one :class:`RobotParams` per robot (the plant's: the machine that
    moves), ``labels`` one name per robot. ``trail_length`` [s] bounds the trails, drawn
    from a point every ``trail_spacing`` [s] of simulated time.
    """

    def __init__(
        self, server: viser.ViserServer, params: Sequence[RobotParams], labels: Sequence[str],
        trail_length: float = 120.0, trail_spacing: float = 0.1,
    ) -> None:
        if len(labels) != len(params):
            raise ValueError(f"need one label per robot ({len(params)}), got {len(labels)}")
        self.server = server
        self.labels = list(labels)
        self.reference = params[0]
        self.geometry = FleetGeometry.from_params(params)
        self.trail_spacing = trail_spacing
        self._last_trail_t: float | None = None
        self._selected = 0
        scene = server.scene
        n = len(params)
        scene.add_grid("/grid", width=20.0, height=20.0, cell_size=0.5, section_size=1.0, plane="xy",
                       position=(0.0, 0.0, -0.001), shadow_opacity=0.2)
        meshes = {name: assets.glb(part) for name, part in assets.build(self.reference).items()}
        ident = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        origin = np.zeros((n, 3))
        self.platform = scene.add_batched_glb("/fleet/platform", meshes["platform"], ident, origin, lod="off")
        self.casters = [
            scene.add_batched_glb(f"/fleet/caster{i}", meshes[f"caster{i}"], ident, origin, lod="off") for i in (1, 2)
        ]
        self.wheels = [
            scene.add_batched_glb(f"/fleet/wheels{i}", meshes[f"wheel{i}"], np.tile(ident, (2, 1)),
                                  np.tile(origin, (2, 1)), lod="off")
            for i in (1, 2)
        ]
        ghost = assets.ghost(self.reference)
        self.ghost = scene.add_batched_meshes_simple(
            "/fleet/ghost", ghost.vertices, ghost.faces, ident, origin, batched_colors=(70, 200, 100),
            opacity=0.25, lod="off", cast_shadow=False, receive_shadow=False,
        )
        self.frames = scene.add_frame("/fleet/frames", show_axes=False, visible=False)
        self.platform_frames = scene.add_batched_axes("/fleet/frames/platform", ident, origin,
                                                      axes_length=0.25, axes_radius=0.006)
        self.caster_frames = scene.add_batched_axes("/fleet/frames/casters", np.tile(ident, (2, 1)),
                                                    np.tile(origin, (2, 1)), axes_length=0.15, axes_radius=0.005)
        top = assets.platform_underside(self.reference) + assets.PLATFORM_SIZE[2]
        self._frame_height = top + 0.01
        self.label = scene.add_label("/fleet/selected", self.labels[0], position=(0.0, 0.0, top + 0.15))
        # A small fleet trails every robot; a large one only the selected robot (the segments
        # of a thousand robots every tenth of a second would swamp the clients).
        self.trail_all = n <= TRAIL_ALL_UP_TO
        self.trails_root = scene.add_frame("/trails", show_axes=False)
        chunk = 50
        chunks = max(1, int(np.ceil(trail_length / (trail_spacing * chunk))))
        self.trails = {
            name: Trail(scene, f"/trails/{name}", colour, z=0.002 + 0.001 * k, chunk=chunk, chunks=chunks)
            for k, (name, colour) in enumerate(TRAIL_COLOURS.items())
        }
        self._scales()
        self.poses: FleetPoses | None = None

    def _scales(self) -> None:
        """Per-instance scales of casters and wheels relative to the reference meshes."""
        ref = FleetGeometry.from_params([self.reference])
        s, d, r = self.geometry.s / ref.s, self.geometry.d / ref.d, self.geometry.r / ref.r
        for i, (caster, wheels) in enumerate(zip(self.casters, self.wheels)):
            caster.batched_scales = np.stack([s[:, i], d[:, i], r[:, i]], axis=-1).astype(np.float32)
            wheel = np.stack([r[:, i], np.ones(len(r)), r[:, i]], axis=-1)
            wheels.batched_scales = np.repeat(wheel, 2, axis=0).astype(np.float32)

    def set_robot_params(self, index: int, params: RobotParams) -> None:
        """New plant parameters for robot ``index`` alone."""
        rows = FleetGeometry.from_params([params])
        if all(np.array_equal(getattr(self.geometry, k)[index], getattr(rows, k)[0]) for k in ("L", "s", "d", "r")):
            return
        arrays = {k: getattr(self.geometry, k).copy() for k in ("L", "s", "d", "r")}
        for k, a in arrays.items():
            a[index] = getattr(rows, k)[0]
        self.geometry = FleetGeometry(**arrays)
        self._scales()

    @property
    def selected(self) -> int:
        """Index of the robot the GUI acts on (labelled in the scene)."""
        return self._selected

    def select(self, index: int) -> None:
        """Make robot ``index`` the selected one (labelled; a large fleet trails it alone)."""
        if not 0 <= index < len(self.labels):
            raise ValueError(f"robot index {index} out of range (fleet of {len(self.labels)})")
        if index != self._selected and not self.trail_all:
            self.clear_trails()
        self._selected = index
        self.label.text = self.labels[index]

    def show_frames(self, visible: bool) -> None:
        """Show or hide the platform frames (drawn on the platform's top) and caster frames (on the ground)."""
        self.frames.visible = visible

    def show_trails(self, visible: bool) -> None:
        """Show or hide every trail (they keep growing while hidden)."""
        self.trails_root.visible = visible

    def clear_trails(self) -> None:
        """Forget every trail."""
        for trail in self.trails.values():
            trail.clear()
        self._last_trail_t = None

    def update(self, t: float, q: np.ndarray, theta: np.ndarray, xd: np.ndarray) -> FleetPoses:
        """Move every node to the state at time t [s]: q (N, 5), theta (N, 4), xd (N, 3).

        Call it inside ``server.atomic()`` so a client sees every part move together.
        """
        poses = fleet_poses(q, theta, xd, self.geometry)
        n = len(poses.platform_pos)
        f32 = np.float32
        self.platform.batched_positions = poses.platform_pos.astype(f32)
        self.platform.batched_wxyzs = poses.platform_wxyz.astype(f32)
        for i in (0, 1):
            self.casters[i].batched_positions = poses.caster_pos[:, i].astype(f32)
            self.casters[i].batched_wxyzs = poses.caster_wxyz[:, i].astype(f32)
            self.wheels[i].batched_positions = poses.wheel_pos[:, i].reshape(2 * n, 3).astype(f32)
            self.wheels[i].batched_wxyzs = poses.wheel_wxyz[:, i].reshape(2 * n, 4).astype(f32)
        self.ghost.batched_positions = poses.ghost_pos.astype(f32)
        self.ghost.batched_wxyzs = poses.ghost_wxyz.astype(f32)
        if self.frames.visible:
            lifted = poses.platform_pos + np.array([0.0, 0.0, self._frame_height])
            self.platform_frames.batched_positions = lifted.astype(f32)
            self.platform_frames.batched_wxyzs = poses.platform_wxyz.astype(f32)
            raised = poses.caster_pos + np.array([0.0, 0.0, 0.01])
            self.caster_frames.batched_positions = raised.reshape(2 * n, 3).astype(f32)
            self.caster_frames.batched_wxyzs = poses.caster_wxyz.reshape(2 * n, 4).astype(f32)
        sel = self._selected
        self.label.position = (float(poses.platform_pos[sel, 0]), float(poses.platform_pos[sel, 1]),
                               self._frame_height + 0.15)
        self._trails(t, poses)
        self.poses = poses
        return poses

    def _trails(self, t: float, poses: FleetPoses) -> None:
        if self._last_trail_t is not None and t < self._last_trail_t:
            self.clear_trails()  # time went back: a restart
        if self._last_trail_t is not None and t - self._last_trail_t < self.trail_spacing - 1e-9:
            return
        self._last_trail_t = t
        rows = slice(None) if self.trail_all else slice(self._selected, self._selected + 1)
        self.trails["actual"].append(poses.platform_pos[rows, :2])
        self.trails["desired"].append(poses.ghost_pos[rows, :2])
        self.trails["axis1"].append(poses.axes[rows, 0, :2])
        self.trails["axis2"].append(poses.axes[rows, 1, :2])
