"""The robot as files, built from its parameters: meshes of the platform, casters and wheels
(GLB) and the robot as an MJCF model for MuJoCo.

:mod:`twin.assets.meshes` builds the meshes and :mod:`twin.assets.mjcf` the MJCF; ``omnitwin
assets`` writes them into ``assets/`` (the MJCF with ``--mjcf``).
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
    "wheel",
    "wheel_centres",
    "write",
]
