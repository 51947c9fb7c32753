"""The robot as an MJCF model for MuJoCo, built from its parameters.

:func:`mjcf` returns the XML text; ``omnitwin assets --mjcf`` writes it to ``assets/omnitwin.xml``.
The bodies are those of :class:`twin.model.exact.ExactModel` (docs/exact-model.md section 1),
so MuJoCo's mass matrix reduced to the platform's velocity xv = [x', y', phi'] is the exact
model's M(q) (``tests/assets/test_mjcf.py`` checks it to 1e-12):

- ``platform``: a free body of mass m with inertia I about the vertical through its centre of
  gravity, the body's origin (at the wheels' axle height).
- ``caster1``, ``caster2``: each pinned to the platform by a vertical hinge (``steer1``,
  ``steer2``) on its steering axis at +L1 / -L2 along X; the hinge angle is phi_i - phi.
- four wheels (``wheel_r1``, ``wheel_l1``, ``wheel_r2``, ``wheel_l2``) on hinges along +Yi,
  the axle at -s_i Xi, the right wheel at -d_i Yi, the left at +d_i Yi; rolling forward
  (+Xi) is a positive rotation. Each touches the floor with a sphere of radius r_i, so its
  contact point is under its centre whatever it turns about.

Table 1 gives each caster assembly's mass m_i and vertical inertia I_i *with* its wheels and
each wheel's spin inertia Iw_i (the motor's reflected rotor included), not how they split. The
split here: each wheel body is a uniform disc of :func:`wheel_mass` (a small share of m_i);
the spin inertia it lacks to Iw_i is the hinge's ``armature`` (a rotor's inertia, as in a
geared drive); the caster body takes the rest of m_i, with its centre of gravity and its
inertia chosen so that the assembly, wheels included, has its centre of gravity at
-(s_i - sg_i) Xi and inertia I_i about it. Horizontal inertias, which the planar model never
sees, are those of a thin plate (the platform) and equal to the vertical one (caster bodies).

The drives are ``motor`` actuators on the wheel hinges, gear k_i (Eq 26: the wheel gets
k_i u), control range +-:data:`twin.model.limits.DRIVE_TORQUE_LIMIT` N m, in the order
u_r1, u_l1, u_r2, u_l2 of the twin. Only spheres touch the floor: the four tyres, with
friction (mu = 2, elliptic cone), and under each caster its passive auxiliary wheel ahead of
the steering axis (as on the prototype, which needs it to stand: when both casters turn
sideways the four driven wheels come onto one line), frictionless (``condim`` 1), so it
carries weight and nothing else. The floor's ``condim`` is 1 so that each contact takes the
larger of its two geoms'. Contacts are as stiff as MuJoCo allows at the step (``solref``
time constant twice the step, ``solimp`` impedance 0.9999): under the robot's weight the tyres
sink by a few 1e-8 m, so they roll on their radius r_i, and the soft contacts enforce rolling
and no side slip to about 1e-4 of the accelerations. :data:`TIMESTEP` (5 ms, ``implicitfast``), the
largest step that divides the twin's 20 ms period and keeps an open-loop replay of the exact
model's Table 3 run within 1 mm over 60 s (0.77 mm; 10 ms gives 1.5 mm), is the one written and
recommended (docs/performance.md has the figures for other steps).
"""

from __future__ import annotations

from pathlib import Path

from twin.assets.meshes import _AUX_AHEAD, AUX_WHEEL_RADIUS, PLATFORM_SIZE, WHEEL_WIDTH
from twin.model.limits import DRIVE_TORQUE_LIMIT
from twin.model.params import RobotParams

__all__ = ["FILE_NAME", "JOINTS", "TIMESTEP", "WHEEL_SHARE", "caster_body", "mjcf", "wheel_mass", "write"]

FILE_NAME = "omnitwin.xml"
"""What ``omnitwin assets --mjcf`` writes into its output folder."""

TIMESTEP = 0.005
"""The step the model is written with and the step recommended [s] (``<option timestep>``): the
largest that divides the twin's 20 ms period and stays within 1 mm, see the module's docstring."""

WHEEL_SHARE = 0.05
"""Each wheel body's mass as a share of its caster assembly's mass m_i (at most)."""

JOINTS = ("steer1", "wheel_r1", "wheel_l1", "steer2", "wheel_r2", "wheel_l2")
"""The hinge joints after the platform's free joint, in the model's order (and qvel's)."""

_FRICTION = 2.0  # sliding friction coefficient of the wheels on the floor [-]
_IMPEDANCE = "0.9999 0.9999 0.001"  # solimp: the contacts' impedance, as close to hard as MuJoCo takes


def wheel_mass(params: RobotParams, i: int) -> float:
    """Mass of one wheel body of caster i [kg]: :data:`WHEEL_SHARE` of m_i, less where that
    would leave the caster body less than three quarters of I_i or exceed the spin inertia Iw_i
    a disc of that mass has (a uniform disc: m r^2 / 2)."""
    m, I, Iw, r, d, sg = (getattr(params, f"{name}{i}") for name in ("m", "I", "Iw", "r", "d", "sg"))
    reach2 = sg * sg + d * d + r * r / 4  # a wheel's vertical inertia about the assembly's c.g., per kg
    return min(WHEEL_SHARE * m, Iw / r**2, I / (8 * reach2))


def caster_body(params: RobotParams, i: int) -> tuple[float, float, float]:
    """The caster body of assembly i without its wheels: (mass [kg], its c.g. along Xi from the
    steering axis [m], its vertical inertia about that c.g. [kg m^2]), such that with both
    wheels the assembly has mass m_i, c.g. at -(s_i - sg_i) Xi and vertical inertia I_i."""
    m, I, r, d, s, sg = (getattr(params, f"{name}{i}") for name in ("m", "I", "r", "d", "s", "sg"))
    mw = wheel_mass(params, i)
    e = s - sg  # the assembly's c.g. sits at -e Xi
    mc = m - 2 * mw
    xc = (2 * mw * s - e * m) / mc  # so that (mc xc - 2 mw s) / m = -e
    wheels = 2 * (mw * r * r / 4 + mw * (sg * sg + d * d))  # both wheels' vertical inertia about -e Xi
    Ic = I - wheels - mc * (xc + e) ** 2
    return mc, xc, Ic


def _f(x: float) -> str:
    return repr(float(x))


def _vec(*xs: float) -> str:
    return " ".join(_f(x) for x in xs)


def mjcf(params: RobotParams = RobotParams(), timestep: float = TIMESTEP) -> str:
    """The MJCF text of the robot with parameters ``params`` (see the module's docstring)."""
    p = params
    length, width, height = PLATFORM_SIZE
    r_max = max(p.r1, p.r2)
    plate = 0.02  # the platform's drawn thickness, at its underside [m]
    contact = f"{_f(2 * timestep)} 1"  # solref: time constant, damping ratio
    platform_inertia = (p.I / 2 + p.m * plate**2 / 12, p.I / 2 + p.m * plate**2 / 12, p.I)
    lines = [
        '<mujoco model="omnitwin">',
        "  <!-- Generated by `omnitwin assets --mjcf` from the robot's parameters (twin/assets/mjcf.py). -->",
        '  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>',
        f'  <option timestep="{_f(timestep)}" integrator="implicitfast" cone="elliptic" impratio="10"'
        '/>',
        "  <visual><global offwidth=\"1280\" offheight=\"720\"/></visual>",
        "  <default>",
        '    <geom contype="0" conaffinity="0" group="1"/>',
        '    <default class="tyre">',
        f'      <geom type="sphere" contype="1" conaffinity="0" condim="3" friction="{_f(_FRICTION)} 0 0"'
        f' solref="{contact}" solimp="{_IMPEDANCE}" group="3" rgba="0.1 0.1 0.1 0.3"/>',
        "    </default>",
        '    <default class="support">',
        '      <geom type="sphere" contype="1" conaffinity="0" condim="1"'
        f' solref="{contact}" solimp="{_IMPEDANCE}" group="3" rgba="0.1 0.1 0.1 0.3"/>',
        "    </default>",
        "  </default>",
        "  <worldbody>",
        '    <light pos="0 0 3" dir="0 0 -1" directional="true"/>',
        '    <geom name="floor" type="plane" size="0 0 0.05" contype="0" conaffinity="1" condim="1"'
        f' friction="{_f(_FRICTION)} 0 0" solref="{contact}" solimp="{_IMPEDANCE}" rgba="0.8 0.8 0.8 1" group="0"/>',
        f'    <body name="platform" pos="0 0 {_f(r_max)}">',
        '      <freejoint name="platform"/>',
        f'      <inertial pos="0 0 0" mass="{_f(p.m)}" diaginertia="{_vec(*platform_inertia)}"/>',
        f'      <geom name="platform" type="box" pos="{_vec((p.L1 - p.L2) / 2, 0, height / 2)}"'
        f' size="{_vec(length / 2, width / 2, plate / 2)}" rgba="0.43 0.55 0.69 0.6"/>',
    ]
    for i, arm in ((1, p.L1), (2, -p.L2)):
        r, d, s = (getattr(p, f"{name}{i}") for name in ("r", "d", "s"))
        mc, xc, Ic = caster_body(p, i)
        mw = wheel_mass(p, i)
        Iw = getattr(p, f"Iw{i}")
        spin = mw * r * r / 2
        k = getattr(p, f"k{i}")
        z = r - r_max  # the wheels' centres at their own radius above the floor
        colour = "0.9 0.47 0.16 1" if i == 1 else "0.16 0.63 0.59 1"
        lines += [
            f'      <body name="caster{i}" pos="{_vec(arm, 0, z)}">',
            f'        <joint name="steer{i}" type="hinge" axis="0 0 1"/>',
            f'        <inertial pos="{_vec(xc, 0, 0)}" mass="{_f(mc)}" diaginertia="{_vec(Ic, Ic, Ic)}"/>',
            f'        <geom type="capsule" fromto="{_vec(0, 0, 0, 0, 0, height / 2 - z)}" size="0.015"'
            f' rgba="{colour}"/>',
            f'        <geom type="box" pos="{_vec(-s / 2, 0, 0)}" size="{_vec(s / 2 + 0.01, d, 0.01)}"'
            f' rgba="{colour}"/>',
            f'        <geom class="support" name="aux{i}" pos="{_vec(_AUX_AHEAD, 0, AUX_WHEEL_RADIUS - r)}"'
            f' size="{_f(AUX_WHEEL_RADIUS)}"/>',
        ]
        for side, y in (("r", -d), ("l", d)):
            lines += [
                f'        <body name="wheel_{side}{i}" pos="{_vec(-s, y, 0)}">',
                f'          <joint name="wheel_{side}{i}" type="hinge" axis="0 1 0" armature="{_f(Iw - spin)}"/>',
                f'          <inertial pos="0 0 0" mass="{_f(mw)}" diaginertia="{_vec(spin / 2, spin, spin / 2)}"/>',
                f'          <geom type="cylinder" size="{_vec(r, WHEEL_WIDTH / 2)}" quat="0.70710678118654757 '
                '0.70710678118654757 0 0" rgba="0.12 0.12 0.12 1"/>',
                f'          <geom class="tyre" name="tyre_{side}{i}" size="{_f(r)}"/>',
                "        </body>",
            ]
        lines.append("      </body>")
    lines += ["    </body>", "  </worldbody>", "  <actuator>"]
    for i in (1, 2):
        k = getattr(p, f"k{i}")
        for side in ("r", "l"):
            lines.append(f'    <motor name="u_{side}{i}" joint="wheel_{side}{i}" gear="{_f(k)}"'
                         f' ctrlrange="{_vec(-DRIVE_TORQUE_LIMIT, DRIVE_TORQUE_LIMIT)}"/>')
    lines += ["  </actuator>", "</mujoco>", ""]
    return "\n".join(lines)


def write(out: str | Path, params: RobotParams = RobotParams()) -> Path:
    """Write ``<out>/`` :data:`FILE_NAME`; returns its path."""
    path = Path(out) / FILE_NAME
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(mjcf(params))
    return path
