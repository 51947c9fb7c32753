"""The robot as a URDF, generated from its parameters (``omnitwin assets`` writes
``assets/omnitwin.urdf``), for ROS 2 tools (robot_state_publisher, rviz) and URDF loaders.

Links and joints (names as :data:`twin.ros.messages.JOINTS`; frames as the meshes', Z up, m):

- ``base_link``: the platform frame O, origin on the ground below the platform's centre of
  gravity p, X towards steering axis 1. Inertial: the platform's mass m and inertia I about
  the vertical through p (Table 1); its inertia about X and Y is not in the paper and is that
  of a uniform box of the drawn platform's size.
- ``caster1_steering``, ``caster2_steering``: continuous joints about Z at (+L1, 0, 0) and
  (-L2, 0, 0); the joint angle is the caster's posture relative to the platform, phi_i - phi.
  Child ``caster<i>_link`` is caster frame i: mass m_i (wheels included, Table 1) at the
  caster's centre of gravity, s_i - sg_i behind the steering axis, with inertia I_i about
  the vertical (I_i / 2 about X and Y: not in the paper).
- ``caster<i>_wheel_right``, ``caster<i>_wheel_left``: continuous joints about Y (the axle) at
  (-s_i, -d_i, r_i) and (-s_i, +d_i, r_i) in caster frame i; a positive angle rolls the wheel
  forward. The wheel links carry the spin inertia Iw_i about Y and no mass (their mass is in
  m_i); about their diameters Iw_i / 2, a thin disc's (the model does not use it).

Meshes are the GLB files beside the URDF (``platform.glb``, ``caster<i>.glb``, ``wheel<i>.glb``),
in these same frames.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from twin.assets.meshes import PLATFORM_SIZE, platform_underside, steering_axis, wheel_centres
from twin.model.params import RobotParams

__all__ = ["urdf", "write_urdf"]


def _num(value: float) -> str:
    return repr(float(value))  # the shortest text that reads back as the same float


def _origin(parent: ET.Element, xyz: tuple[float, float, float]) -> None:
    ET.SubElement(parent, "origin", xyz=" ".join(_num(v) for v in xyz), rpy="0 0 0")


def _inertial(link: ET.Element, mass: float, xyz: tuple[float, float, float],
              diagonal: tuple[float, float, float]) -> None:
    inertial = ET.SubElement(link, "inertial")
    _origin(inertial, xyz)
    ET.SubElement(inertial, "mass", value=_num(mass))
    ixx, iyy, izz = diagonal
    ET.SubElement(inertial, "inertia", ixx=_num(ixx), ixy="0", ixz="0", iyy=_num(iyy), iyz="0", izz=_num(izz))


def _visual(link: ET.Element, mesh: str) -> None:
    visual = ET.SubElement(link, "visual")
    _origin(visual, (0.0, 0.0, 0.0))
    ET.SubElement(ET.SubElement(visual, "geometry"), "mesh", filename=mesh)


def _joint(robot: ET.Element, name: str, parent: str, child: str, xyz: tuple[float, float, float],
           axis: str) -> None:
    joint = ET.SubElement(robot, "joint", name=name, type="continuous")
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)
    _origin(joint, xyz)
    ET.SubElement(joint, "axis", xyz=axis)


def urdf(params: RobotParams = RobotParams(), name: str = "omnitwin") -> str:
    """The URDF text of the robot with ``params``."""
    robot = ET.Element("robot", name=name)
    base = ET.SubElement(robot, "link", name="base_link")
    length, width, height = PLATFORM_SIZE
    m = params.m
    _inertial(base, m, (0.0, 0.0, platform_underside(params) + height / 2),
              (m * (width**2 + height**2) / 12, m * (length**2 + height**2) / 12, params.I))
    _visual(base, "platform.glb")
    for i in (1, 2):
        s, sg, mi, Ii, Iw = (getattr(params, f"{k}{i}") for k in ("s", "sg", "m", "I", "Iw"))
        r = getattr(params, f"r{i}")
        caster = ET.SubElement(robot, "link", name=f"caster{i}_link")
        _inertial(caster, mi, (-(s - sg), 0.0, r), (Ii / 2, Ii / 2, Ii))
        _visual(caster, f"caster{i}.glb")
        x, y = steering_axis(params, i)
        _joint(robot, f"caster{i}_steering", "base_link", f"caster{i}_link", (float(x), float(y), 0.0), "0 0 1")
        for side, centre in zip(("right", "left"), wheel_centres(params, i), strict=True):
            wheel = ET.SubElement(robot, "link", name=f"caster{i}_wheel_{side}_link")
            _inertial(wheel, 0.0, (0.0, 0.0, 0.0), (Iw / 2, Iw, Iw / 2))
            _visual(wheel, f"wheel{i}.glb")
            _joint(robot, f"caster{i}_wheel_{side}", f"caster{i}_link", f"caster{i}_wheel_{side}_link",
                   tuple(float(v) for v in centre), "0 1 0")
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def write_urdf(out: str | Path, params: RobotParams = RobotParams()) -> Path:
    """Write ``<out>/omnitwin.urdf`` (beside the meshes it names); returns its path."""
    path = Path(out) / "omnitwin.urdf"
    path.write_text(urdf(params))
    return path
