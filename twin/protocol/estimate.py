"""The online estimate: ``omnitwin/<id>/estimate``, published by a server that estimates.

Once per sampling period, per robot: what a recursive estimator (docs/learning.md section 6)
has learnt of the machine's parameters from every period so far, with its standard errors,
and the twin-vs-machine residual of the period (the measured acceleration minus the one the
estimate predicted) with the divergence flag. :class:`EstimateMessage` is declared once with
its bounds; ``from_json`` refuses what breaks them (naming the field), ``to_json`` encodes.
"""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

from msgspec import Meta, Struct

from twin.protocol.wire import MAX_PAYLOAD, SCHEMA_VERSION, decode, encode

__all__ = ["ESTIMATE_NAMES", "EstimateMessage"]

ESTIMATE_NAMES = ("m", "mx", "my", "I", "mu1", "J1", "ms1", "mu2", "J2", "ms2", "bw", "cw", "bs", "cs")
"""The parameters a message may name (twin.learn.regressor.PARAMETERS): the platform's mass [kg],
first moments about O [kg m] and inertia about O [kg m^2]; per caster its effective mass [kg],
inertia [kg m^2] and first moment [kg m]; the wheels' and steering axes' viscous [N m s/rad]
and Coulomb [N m] friction."""

_VALUE_MAX = 1e9
_Value = Annotated[float, Meta(ge=-_VALUE_MAX, le=_VALUE_MAX)]
_Spread = Annotated[float, Meta(ge=0.0, le=_VALUE_MAX)]
_Name = Literal[ESTIMATE_NAMES]
_Count = Annotated[int, Meta(ge=0, le=2**53)]


class EstimateMessage(Struct, frozen=True, forbid_unknown_fields=True):
    """``omnitwin/<id>/estimate``: the online estimate after the period that ended at instant ``k``."""

    what: ClassVar[str] = "estimate"
    seq: Annotated[_Count, Meta(description="the server's tick of the state this estimate follows")]
    k: Annotated[_Count, Meta(description="sampling instant at the end of the period used last: t = k T")]
    t: Annotated[float, Meta(ge=0.0, le=1e12, description="simulated time of that instant [s]")]
    names: Annotated[list[_Name], Meta(max_length=len(ESTIMATE_NAMES), description="the parameters estimated")]
    theta: Annotated[list[_Value], Meta(max_length=len(ESTIMATE_NAMES),
                                        description="their estimates, in the order of names (SI units)")]
    std: Annotated[list[_Spread], Meta(max_length=len(ESTIMATE_NAMES),
                                       description="their standard errors, in the order of names")]
    nominal: Annotated[list[_Value], Meta(max_length=len(ESTIMATE_NAMES),
                                          description="the values the estimator started from, in the order of names")]
    residual: Annotated[tuple[_Value, _Value, _Value],
                        Meta(description="measured minus predicted acceleration over the period, platform frame "
                                         "[m/s^2, m/s^2, rad/s^2]")]
    normalised: Annotated[_Spread, Meta(description="the residual's square against the recent residuals' spread "
                                                    "(about 3 while the model explains the machine)")]
    diverged: Annotated[bool, Meta(description="the residual exceeds what noise explains: the machine changed")]
    updates: Annotated[_Count, Meta(description="periods the estimator has used since it started")]
    diverged_at: Annotated[float | None, Meta(description="simulated time [s] of the last period whose residual "
                                                          "diverged (null: none yet), so a reader that samples the "
                                                          "stream does not miss a flag of one period")] = None
    schema: Literal[SCHEMA_VERSION] = SCHEMA_VERSION

    def __post_init__(self) -> None:
        if not len(self.names) == len(self.theta) == len(self.std) == len(self.nominal):
            raise ValueError("names, theta, std and nominal must have the same length")
        if len(set(self.names)) != len(self.names):
            raise ValueError("names: each parameter at most once")

    @classmethod
    def from_json(cls, raw: bytes | bytearray | memoryview | str) -> EstimateMessage:
        """Decode and check one message; :class:`~twin.protocol.wire.ProtocolError` if it breaks a rule."""
        return decode(raw, cls, cls.what, limit=MAX_PAYLOAD)

    def to_json(self) -> bytes:
        return encode(self)
