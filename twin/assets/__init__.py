"""The robot as files, built from its parameters: meshes of the platform, casters and wheels
(GLB), a URDF, and an MJCF model for MuJoCo.

:mod:`twin.assets.meshes` builds the meshes, :mod:`twin.assets.urdf` the URDF and
:mod:`twin.assets.mjcf` the MJCF; ``omnitwin assets`` writes them into ``assets/`` (the MJCF
with ``--mjcf``).
"""

from twin.assets import mjcf
from twin.assets.meshes import (
    AUX_WHEEL_RADIUS,
    PARTS,
    PLATFORM_SIZE,
    WHEEL_WIDTH,
    build,
    caster,
    ghost,
    glb,
    load_glb,
    platform,
    platform_underside,
    reach,
    steering_axis,
    wheel,
    wheel_centres,
    write,
)
from twin.assets.urdf import urdf, write_urdf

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
    "mjcf",
    "platform",
    "platform_underside",
    "reach",
    "steering_axis",
    "urdf",
    "wheel",
    "wheel_centres",
    "write",
    "write_urdf",
]
