"""Hardware-mode messages: the interface board of the prototype (Section 5.2-5.3), emulated
by ``omnitwin bridge`` (:mod:`twin.hardware.bridge`).

A controller writes D/A voltages and reads encoder pulse counts; the bridge turns voltages
into wheel torques for the server's plant:

- ``omnitwin/<id>/hw/dac``        controller -> bridge: :class:`DacMessage`, four voltages per period
- ``omnitwin/<id>/hw/counts``     bridge -> controller: :class:`CountsMessage`, pulses per period
- ``omnitwin/<id>/plant/torque``  bridge -> server: :class:`TorqueMessage`, the drives' wheel torques
- ``omnitwin/<id>/bridge/alive``  liveliness token held while the bridge runs

Each message is a :class:`msgspec.Struct` declared once with its bounds; ``from_json``
refuses what breaks them (naming the field), ``to_json`` encodes.
"""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

from msgspec import Meta, Struct

from twin.protocol.wire import SCHEMA_VERSION, decode, encode

__all__ = ["HW_STATUSES", "MAX_HW_PAYLOAD", "CountsMessage", "DacMessage", "TorqueMessage"]

HW_STATUSES = ("ok", "hold", "watchdog")
"""What the drives did in a period: ``ok`` a fresh command, ``hold`` no command this period (the
D/A holds its voltage, no torque), ``watchdog`` the controller silent too long (0 V, braking)."""

MAX_HW_PAYLOAD = 4096
"""Largest hw/dac, hw/counts or plant/torque payload accepted [bytes]."""
VOLTAGE_MAX = 100.0
"""Largest |voltage| a message may carry [V] (the board clips to its own range, +-8 V)."""
TORQUE_MAX = 100.0
"""Largest |torque| a torque message may carry [N m] (the plant clamps to the drive limit anyway)."""
PULSES_MAX = 2**62
"""Largest |count| of a pulse counter."""

_Seq = Annotated[int, Meta(ge=0, le=2**53, description="the sampling instant k of the server's state it answers")]
_Pulses = Annotated[int, Meta(ge=-PULSES_MAX, le=PULSES_MAX)]
_Volts = Annotated[float, Meta(ge=-VOLTAGE_MAX, le=VOLTAGE_MAX)]
_Torque = Annotated[float, Meta(ge=-TORQUE_MAX, le=TORQUE_MAX)]
_Text = Annotated[str, Meta(min_length=1, max_length=64)]
_Status = Literal[HW_STATUSES]
_Schema = Literal[SCHEMA_VERSION]


class _Message(Struct, frozen=True, forbid_unknown_fields=True):
    what: ClassVar[str] = ""

    @classmethod
    def from_json(cls, raw: bytes | bytearray | memoryview | str):
        """Decode and check one message; :class:`~twin.protocol.wire.ProtocolError` if it breaks a rule."""
        return decode(raw, cls, cls.what, limit=MAX_HW_PAYLOAD)

    def to_json(self) -> bytes:
        return encode(self)


class DacMessage(_Message, frozen=True):
    """``omnitwin/<id>/hw/dac``: the voltages a controller writes to the D/A for period ``seq``."""

    what: ClassVar[str] = "hw/dac"
    seq: _Seq
    v: Annotated[tuple[_Volts, _Volts, _Volts, _Volts],
                 Meta(description="D/A voltages [V_r1, V_l1, V_r2, V_l2] V; clipped to the board's range")]
    source: Annotated[_Text, Meta(description="who writes (free text, for logs)")] = "controller"
    schema: _Schema = SCHEMA_VERSION


class CountsMessage(_Message, frozen=True):
    """``omnitwin/<id>/hw/counts``: what the board's pulse counters read at instant ``seq``.

    ``wheel`` and ``steer`` are the pulses of the last period (P of Eq 42, Ps of Eq 43);
    ``wheel_total`` and ``steer_total`` the free-running counters, functions of the twin's
    wheel angles and relative steering angles, so they stay consistent across a restart of
    the bridge. ``boot`` names this run of the bridge: a new boot means the board powered up
    (D/A at 0 V, drives at rest). ``resets`` is the twin's reset count of the robot: when it
    changes the counters start again from the new pose (the board powers up again too).
    ``voltage`` is the D/A output of the previous period.
    """

    what: ClassVar[str] = "hw/counts"
    seq: _Seq
    t: Annotated[float, Meta(ge=0.0, le=1e12, description="simulated time of the instant [s]")]
    boot: Annotated[_Text, Meta(description="this run of the bridge; a new value means a new power-up")]
    resets: Annotated[int, Meta(ge=0, le=2**53, description="the twin's resets of this robot")]
    wheel: Annotated[tuple[_Pulses, _Pulses, _Pulses, _Pulses],
                     Meta(description="pulses during the last period [P_r1, P_l1, P_r2, P_l2] (Eq 42)")]
    steer: Annotated[tuple[_Pulses, _Pulses], Meta(description="steering pulses during the last period (Eq 43)")]
    wheel_total: Annotated[tuple[_Pulses, _Pulses, _Pulses, _Pulses], Meta(description="free-running wheel counters")]
    steer_total: Annotated[tuple[_Pulses, _Pulses], Meta(description="free-running steering counters")]
    status: Annotated[_Status, Meta(description="what the drives did in the last period")]
    voltage: Annotated[tuple[_Volts, _Volts, _Volts, _Volts], Meta(description="D/A output in the last period [V]")]
    saturated: Annotated[tuple[bool, bool, bool, bool],
                         Meta(description="which D/A channels were at a rail in the last period")]
    schema: _Schema = SCHEMA_VERSION


class TorqueMessage(_Message, frozen=True):
    """``omnitwin/<id>/plant/torque``: the wheel torques the drives deliver over period ``seq``."""

    what: ClassVar[str] = "plant/torque"
    seq: _Seq
    boot: Annotated[_Text, Meta(description="the bridge run that sends it")]
    u: Annotated[tuple[_Torque, _Torque, _Torque, _Torque],
                 Meta(description="wheel torques [u_r1, u_l1, u_r2, u_l2] N m, held over the period")]
    status: Annotated[_Status, Meta(description="ok, hold (no command: no torque) or watchdog")]
    voltage: Annotated[tuple[_Volts, _Volts, _Volts, _Volts], Meta(description="the D/A output over the period [V]")]
    saturated: Annotated[tuple[bool, bool, bool, bool],
                         Meta(description="which D/A channels were at a rail over the period: the torque that "
                                          "would have pushed them further was not delivered")] = (False,) * 4
    schema: _Schema = SCHEMA_VERSION
