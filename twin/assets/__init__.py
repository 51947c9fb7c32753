"""The robot as files: meshes of the platform, casters and wheels (GLB) and a URDF, built from
its parameters.

:mod:`twin.assets.meshes` builds the meshes, :mod:`twin.assets.urdf` the URDF; ``omnitwin
assets`` writes them into ``assets/``.
"""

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
