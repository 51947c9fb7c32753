"""Meshes of the robot, built with trimesh from its parameters.

Five parts, each in its own frame (docs/model.md section 1), Z up, metres:

- ``platform``: in the platform frame O, origin on the ground below the centre of gravity p,
  X forward (towards steering axis 1), Y to the left. A box of Section 5.1's size (1.1 m
  long, 0.6 m wide, 0.34 m high) resting on the steering axes, which sit at +L1 and -L2 on
  X; the box is centred between them. Its sides are translucent so the casters show.
- ``caster1``, ``caster2``: caster assembly i in caster frame i, origin on steering axis i
  at ground level, Xi the caster's heading. The axle sits at -s_i Xi (the wheels trail the
  axis), at the wheels' height r_i; the steering shaft rises along the axis to the platform;
  the passive auxiliary caster the prototype carries for balance sits in front of the axis
  on +Xi. The two driven wheels are separate parts, since they spin.
- ``wheel1``, ``wheel2``: one driven wheel of caster i, centred on its own centre, spin axis
  along Y. Rolling forward (+Xi) is a positive rotation about +Y; the wheel's centre sits
  at :func:`wheel_centres` in caster frame i (right wheel at -d_i Yi, left at +d_i Yi).
- ``ghost``: a plain closed box of the platform's size, for a translucent marker of the
  desired pose.

The GLB files keep these Z-up frames (the twin's convention, not glTF's Y-up). Every part's
sub-meshes are named (``axle``, ``steering_shaft``, ``tire``, ...) so a reader can find them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh
from trimesh.visual.material import PBRMaterial

from twin.model.params import RobotParams

__all__ = [
    "AUX_WHEEL_RADIUS",
    "PARTS",
    "PLATFORM_SIZE",
    "WHEEL_WIDTH",
    "build",
    "caster",
    "ghost",
    "glb",
    "load_glb",
    "platform",
    "platform_underside",
    "reach",
    "steering_axis",
    "wheel",
    "wheel_centres",
    "write",
]

PLATFORM_SIZE = (1.1, 0.6, 0.34)
"""Length along X, width along Y, height along Z of the platform [m] (Section 5.1)."""

WHEEL_WIDTH = 0.03
"""Width of a driven wheel's tyre [m] (not in the paper; drawn only)."""

AUX_WHEEL_RADIUS = 0.025
"""Radius of the passive auxiliary caster wheel [m] (not in the paper; drawn only)."""

_AUX_AHEAD = 0.07  # distance of the auxiliary wheel ahead of the steering axis along +Xi [m]
_PLATE = 0.015  # thickness of the caster's frame plate [m]
_SHAFT_GAP = 0.045  # length of steering shaft between the caster's plate and the platform [m]
_BEAM = 0.02  # side of the platform's edge beams [m]

PARTS = ("platform", "caster1", "caster2", "wheel1", "wheel2", "ghost")
"""The names :func:`build` returns and :func:`write` writes (``<name>.glb``)."""

_COLOURS = {
    "platform_body": (110, 140, 175, 56),
    "platform_frame": (55, 65, 80, 255),
    "heading": (235, 200, 40, 255),
    "caster1": (230, 120, 40, 255),
    "caster2": (40, 160, 150, 255),
    "metal": (170, 170, 175, 255),
    "motor": (60, 60, 70, 255),
    "tire": (30, 30, 30, 255),
    "hub": (200, 200, 205, 255),
    "spoke": (240, 240, 240, 255),
}


def _material(colour: tuple[int, int, int, int]) -> PBRMaterial:
    return PBRMaterial(
        baseColorFactor=list(colour),
        metallicFactor=0.1,
        roughnessFactor=0.7,
        alphaMode="BLEND" if colour[3] < 255 else "OPAQUE",
    )


def _part(mesh: trimesh.Trimesh, colour: str) -> trimesh.Trimesh:
    mesh.visual = trimesh.visual.TextureVisuals(material=_material(_COLOURS[colour]))
    return mesh


def _box(lo: tuple[float, float, float], hi: tuple[float, float, float], colour: str) -> trimesh.Trimesh:
    lo_a, hi_a = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    transform = trimesh.transformations.translation_matrix((lo_a + hi_a) / 2)
    return _part(trimesh.creation.box(hi_a - lo_a, transform=transform), colour)


def _cylinder(
    radius: float, length: float, centre: tuple[float, float, float], axis: str, colour: str
) -> trimesh.Trimesh:
    """A cylinder along ``axis`` ("x", "y" or "z") centred at ``centre``."""
    rotations = {
        "x": trimesh.transformations.rotation_matrix(np.pi / 2, (0, 1, 0)),
        "y": trimesh.transformations.rotation_matrix(-np.pi / 2, (1, 0, 0)),
        "z": np.eye(4),
    }
    transform = trimesh.transformations.translation_matrix(centre) @ rotations[axis]
    return _part(trimesh.creation.cylinder(radius, length, sections=32, transform=transform), colour)


def _scene(parts: dict[str, trimesh.Trimesh]) -> trimesh.Scene:
    scene = trimesh.Scene()
    for name, mesh in parts.items():
        scene.add_geometry(mesh, geom_name=name, node_name=name)
    return scene


def _caster(params: RobotParams, i: int) -> tuple[float, float, float]:
    if i not in (1, 2):
        raise ValueError(f"caster index must be 1 or 2, got {i!r}")
    return getattr(params, f"d{i}"), getattr(params, f"r{i}"), getattr(params, f"s{i}")


def steering_axis(params: RobotParams, i: int) -> np.ndarray:
    """Position of steering axis i in the platform frame, shape (2,) [m]: (+L1, 0) or (-L2, 0)."""
    _caster(params, i)
    return np.array([params.L1, 0.0]) if i == 1 else np.array([-params.L2, 0.0])


def wheel_centres(params: RobotParams, i: int) -> np.ndarray:
    """Centres of caster i's right and left wheels in caster frame i, shape (2, 3) [m].

    The axle midpoint sits at -s_i Xi from the steering axis, at height r_i; the right
    wheel at -d_i Yi from it, the left at +d_i Yi.
    """
    d, r, s = _caster(params, i)
    return np.array([[-s, -d, r], [-s, d, r]])


def platform_underside(params: RobotParams) -> float:
    """Height of the platform's underside above the ground [m]: the casters' plates plus a shaft."""
    return 2.0 * max(params.r1, params.r2) + 0.005 + _PLATE + _SHAFT_GAP


def platform(params: RobotParams = RobotParams()) -> trimesh.Scene:
    """The platform in its frame O: a translucent box on an opaque frame, a heading arrow on top."""
    length, width, height = PLATFORM_SIZE
    z0 = platform_underside(params)
    z1 = z0 + height
    xc = (params.L1 - params.L2) / 2  # centred between the steering axes
    x0, x1, y0, y1 = xc - length / 2, xc + length / 2, -width / 2, width / 2
    b = _BEAM
    parts = {"body": _box((x0 + b, y0 + b, z0 + b), (x1 - b, y1 - b, z1 - b), "platform_body")}
    for k, (zlo, zhi) in enumerate(((z0, z0 + b), (z1 - b, z1))):
        parts[f"beam_x{k}_right"] = _box((x0, y0, zlo), (x1, y0 + b, zhi), "platform_frame")
        parts[f"beam_x{k}_left"] = _box((x0, y1 - b, zlo), (x1, y1, zhi), "platform_frame")
        parts[f"beam_y{k}_rear"] = _box((x0, y0 + b, zlo), (x0 + b, y1 - b, zhi), "platform_frame")
        parts[f"beam_y{k}_front"] = _box((x1 - b, y0 + b, zlo), (x1, y1 - b, zhi), "platform_frame")
    for k, (x, y) in enumerate(((x0, y0), (x0, y1 - b), (x1 - b, y0), (x1 - b, y1 - b))):
        parts[f"post{k}"] = _box((x, y, z0 + b), (x + b, y + b, z1 - b), "platform_frame")
    # A heading arrow on the top deck, pointing along +X, set into the top beams' thickness.
    za, zb = z1 - 0.006, z1
    parts["heading_shaft"] = _box((xc - 0.25, -0.04, za), (xc + 0.1, 0.04, zb), "heading")
    head = [(xc + 0.1, -0.12), (xc + 0.1, 0.12), (xc + 0.4, 0.0)]
    corners = [(x, y, z) for x, y in head for z in (za, zb)]
    parts["heading_head"] = _part(trimesh.convex.convex_hull(np.array(corners)), "heading")
    return _scene(parts)


def caster(params: RobotParams = RobotParams(), i: int = 1) -> trimesh.Scene:
    """Caster assembly i without its driven wheels, in caster frame i (see the module docstring)."""
    d, r, s = _caster(params, i)
    colour = f"caster{i}"
    w = WHEEL_WIDTH
    plate_lo = 2 * r + 0.005
    plate_hi = plate_lo + _PLATE
    z_platform = platform_underside(params)
    motor_len = d - w / 2 - 0.025
    ax = _AUX_AHEAD
    parts = {
        "plate": _box((-s - 0.7 * r, -d - w / 2, plate_lo), (_AUX_AHEAD + 0.03, d + w / 2, plate_hi), colour),
        "axle": _cylinder(0.006, 2 * d, (-s, 0.0, r), "y", "metal"),
        "motor_right": _cylinder(0.022, motor_len, (-s, -(0.02 + motor_len / 2), r), "y", "motor"),
        "motor_left": _cylinder(0.022, motor_len, (-s, 0.02 + motor_len / 2, r), "y", "motor"),
        "fork_right": _box((-s - 0.015, -d + w / 2 + 0.002, r), (-s + 0.015, -d + w / 2 + 0.008, plate_lo), "metal"),
        "fork_left": _box((-s - 0.015, d - w / 2 - 0.008, r), (-s + 0.015, d - w / 2 - 0.002, plate_lo), "metal"),
        "steering_shaft": _cylinder(0.012, z_platform - plate_hi, (0.0, 0.0, (plate_hi + z_platform) / 2), "z",
                                    "metal"),
        "bearing": _cylinder(0.035, 0.01, (0.0, 0.0, z_platform - 0.005), "z", "metal"),
        "aux_wheel": _cylinder(AUX_WHEEL_RADIUS, 0.015, (_AUX_AHEAD, 0.0, AUX_WHEEL_RADIUS), "y", "tire"),
        "aux_fork_right": _box((ax - 0.006, -0.013, AUX_WHEEL_RADIUS), (ax + 0.006, -0.009, plate_lo), "metal"),
        "aux_fork_left": _box((ax - 0.006, 0.009, AUX_WHEEL_RADIUS), (ax + 0.006, 0.013, plate_lo), "metal"),
    }
    return _scene(parts)


def wheel(params: RobotParams = RobotParams(), i: int = 1) -> trimesh.Scene:
    """A driven wheel of caster i centred on its centre, spin axis Y; its spokes show the spin."""
    _, r, _ = _caster(params, i)
    w = WHEEL_WIDTH
    parts = {
        "tire": _cylinder(r, w, (0.0, 0.0, 0.0), "y", "tire"),
        "hub": _cylinder(0.45 * r, w + 0.004, (0.0, 0.0, 0.0), "y", "hub"),
        "spoke_x": _box((-0.85 * r, -w / 2 - 0.004, -0.08 * r), (0.85 * r, w / 2 + 0.004, 0.08 * r), "spoke"),
        "spoke_z": _box((-0.08 * r, -w / 2 - 0.004, -0.85 * r), (0.08 * r, w / 2 + 0.004, 0.85 * r), "spoke"),
    }
    return _scene(parts)


def ghost(params: RobotParams = RobotParams()) -> trimesh.Trimesh:
    """A closed box of the platform's size and place in frame O, for the desired pose's marker."""
    length, width, height = PLATFORM_SIZE
    z0 = platform_underside(params)
    xc = (params.L1 - params.L2) / 2
    return trimesh.creation.box(
        (length, width, height), transform=trimesh.transformations.translation_matrix((xc, 0.0, z0 + height / 2))
    )


def build(params: RobotParams = RobotParams()) -> dict[str, trimesh.Scene]:
    """Every part of :data:`PARTS` built from ``params``, by name."""
    ghost_scene = trimesh.Scene()
    ghost_scene.add_geometry(_part(ghost(params), "platform_body"), geom_name="ghost", node_name="ghost")
    return {
        "platform": platform(params),
        "caster1": caster(params, 1),
        "caster2": caster(params, 2),
        "wheel1": wheel(params, 1),
        "wheel2": wheel(params, 2),
        "ghost": ghost_scene,
    }


def reach(params: RobotParams = RobotParams()) -> float:
    """The radius [m] about the platform's point O (the origin of frame O) of a vertical
    cylinder holding the whole robot at every caster angle: the platform's corners, and each
    caster's parts and wheels swung about its steering axis."""
    parts = build(params)
    corners = parts["platform"].bounds[:, :2]
    extent = float(np.max(np.hypot(corners[[0, 0, 1, 1], 0], corners[[0, 1, 0, 1], 1])))
    for i in (1, 2):
        bounds = parts[f"caster{i}"].bounds[:, :2]
        swing = float(np.max(np.hypot(bounds[[0, 0, 1, 1], 0], bounds[[0, 1, 0, 1], 1])))
        centres = wheel_centres(params, i)[:, :2]
        r = getattr(params, f"r{i}")
        swing = max(swing, float(np.max(np.hypot(np.abs(centres[:, 0]) + r, np.abs(centres[:, 1]) + WHEEL_WIDTH / 2))))
        extent = max(extent, float(np.linalg.norm(steering_axis(params, i))) + swing)
    return extent


def glb(scene: trimesh.Scene) -> bytes:
    """``scene`` as binary glTF (GLB) bytes."""
    return scene.export(file_type="glb")


def load_glb(data: bytes) -> trimesh.Scene:
    """Read GLB bytes back into a trimesh scene (its sub-meshes keep their names)."""
    import io

    return trimesh.load(io.BytesIO(data), file_type="glb", force="scene")


def write(out: str | Path, params: RobotParams = RobotParams()) -> list[Path]:
    """Write ``<out>/<part>.glb`` for every part of :data:`PARTS`; returns the paths written."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, scene in build(params).items():
        path = out / f"{name}.glb"
        path.write_bytes(glb(scene))
        paths.append(path)
    return paths
