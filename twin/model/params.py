"""Physical parameters of the robot (Table 1 of Yamada et al., 2001).

Index 1 is the front caster assembly (steering axis at +L1 along the platform's X axis),
index 2 the rear one (steering axis at -L2). All values are SI: metres, kilograms,
kilogram square metres; the driving gain factors k1, k2 are dimensionless.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, ClassVar

import tomli_w

__all__ = ["RANGES", "ParameterError", "ParameterSet", "RobotParams"]


class ParameterError(ValueError):
    """A parameter value or name that the model cannot accept. ``field`` names it."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field


_DESCRIPTIONS = {
    "d1": "half the distance between the wheels of caster 1 [m]",
    "d2": "half the distance between the wheels of caster 2 [m]",
    "r1": "wheel radius of caster 1 [m]",
    "r2": "wheel radius of caster 2 [m]",
    "s1": "offset from steering axis 1 to its axle [m]",
    "s2": "offset from steering axis 2 to its axle [m]",
    "sg1": "offset from the axle of caster 1 to its centre of gravity [m]",
    "sg2": "offset from the axle of caster 2 to its centre of gravity [m]",
    "Iw1": "spin inertia of one wheel of caster 1 [kg m^2]",
    "Iw2": "spin inertia of one wheel of caster 2 [kg m^2]",
    "m1": "mass of caster assembly 1, wheels included [kg]",
    "m2": "mass of caster assembly 2, wheels included [kg]",
    "I1": "inertia of caster assembly 1 about its centre of gravity [kg m^2]",
    "I2": "inertia of caster assembly 2 about its centre of gravity [kg m^2]",
    "L1": "distance from the platform's centre of gravity to steering axis 1 [m]",
    "L2": "distance from the platform's centre of gravity to steering axis 2 [m]",
    "m": "mass of the platform [kg]",
    "I": "inertia of the platform about its centre of gravity [kg m^2]",
    "k1": "driving gain factor of caster 1 [-]",
    "k2": "driving gain factor of caster 2 [-]",
}


RANGES: dict[str, tuple[float, float]] = {
    **{f"d{i}": (0.01, 1.0) for i in (1, 2)},  # half-track: a toy to a cart
    **{f"r{i}": (0.005, 1.0) for i in (1, 2)},  # wheel radius
    **{f"s{i}": (0.001, 1.0) for i in (1, 2)},  # trail
    **{f"sg{i}": (1e-12, 1.0) for i in (1, 2)},  # c.g. offset from the axle (on it, in the limit)
    **{f"Iw{i}": (1e-7, 10.0) for i in (1, 2)},  # wheel spin inertia
    **{f"m{i}": (0.01, 500.0) for i in (1, 2)},  # caster assembly mass
    **{f"I{i}": (1e-6, 100.0) for i in (1, 2)},  # caster assembly inertia
    "L1": (0.01, 10.0), "L2": (0.01, 10.0),  # c.g. to steering axes
    "m": (0.1, 10_000.0), "I": (1e-4, 100_000.0),  # platform: a tray to a forklift
    "k1": (0.01, 1000.0), "k2": (0.01, 1000.0),  # driving gain factors
}
"""The range each of Table 1's parameters may take [its unit, see :meth:`RobotParams.describe`]:
wide enough for any robot of this build from a toy to a warehouse cart (Table 1's values sit
well inside), narrow enough that no accepted set makes the equations overflow or the mass
matrix numerically singular."""


def _unit(description: str) -> str:
    """The unit at the end of a description, ``[kg m^2]`` -> ``kg m^2`` (``-`` for none)."""
    return description.rsplit("[", 1)[-1].rstrip("]") if description.endswith("]") else ""


class ParameterSet:
    """Names, descriptions, dict and TOML round trips for a frozen dataclass of parameters.

    A subclass sets ``_TABLE`` (its TOML table), ``_KIND`` (what its errors call a field) and
    ``_DESCRIPTIONS`` (a line per field, with its unit), and validates in ``__post_init__``.
    """

    _TABLE: ClassVar[str]
    _KIND: ClassVar[str]
    _DESCRIPTIONS: ClassVar[dict[str, str]]

    def _check_number(self, name: str, lo: float, hi: float, positive: bool = False) -> None:
        """Field ``name`` made a float within [``lo``, ``hi``] (and above 0 with ``positive``), or
        :class:`ParameterError` naming it, with the unit of its description."""
        value = getattr(self, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(name, f"must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ParameterError(name, f"must be finite, got {value!r}")
        if positive and value <= 0.0:
            raise ParameterError(name, f"must be positive, got {value!r}")
        if not lo <= value <= hi:
            raise ParameterError(name, f"must be between {lo:g} and {hi:g} {_unit(self._DESCRIPTIONS[name])}, "
                                       f"got {value!r}")
        object.__setattr__(self, name, float(value))

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The field names, in order."""
        return tuple(f.name for f in fields(cls))  # type: ignore[arg-type]

    @classmethod
    def describe(cls, name: str) -> str:
        """A one-line description of field ``name``, with its unit."""
        if name not in cls._DESCRIPTIONS:
            raise ParameterError(name, f"unknown {cls._KIND}")
        return cls._DESCRIPTIONS[name]

    @classmethod
    def from_dict(cls, values: Mapping[str, Any], base: Any = None) -> Any:
        """An instance from a mapping of field names; missing fields keep ``base`` (the defaults)."""
        known = set(cls.names())
        for key in values:
            if key not in known:
                raise ParameterError(str(key), f"unknown {cls._KIND} (known: {', '.join(cls.names())})")
        return dataclasses.replace(base or cls(), **dict(values))  # type: ignore[type-var]

    def replace(self, **changes: Any) -> Any:
        """A copy with some fields changed, validated like a new instance."""
        return type(self).from_dict(changes, base=self)

    def to_dict(self) -> dict[str, Any]:
        """Every field by name (floats: no deep copy needed)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}  # type: ignore[arg-type]

    @classmethod
    def from_toml(cls, path: str | Path) -> Any:
        """Read an instance from a TOML file: a flat table, or one table named ``_TABLE``."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise FileNotFoundError(f"{cls._KIND} file not found: {path}") from None
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{path}: not valid TOML: {exc}") from None
        if set(data) == {cls._TABLE} and isinstance(data[cls._TABLE], dict):
            data = data[cls._TABLE]
        return cls.from_dict(data)

    def to_toml(self, path: str | Path) -> None:
        """Write every field to a TOML file under a ``[_TABLE]`` table."""
        Path(path).write_text(tomli_w.dumps({self._TABLE: self.to_dict()}))


@dataclass(frozen=True)
class RobotParams(ParameterSet):
    """Table 1's measured parameters; every field must be finite and within :data:`RANGES`.

    The defaults are the prototype's values. ``k1`` and ``k2`` multiply the commanded wheel
    torques (Eq 26); the paper's simulation (Section 6.1) sets both to 1.
    """

    d1: float = 0.13
    d2: float = 0.13
    r1: float = 0.05
    r2: float = 0.05
    s1: float = 0.075
    s2: float = 0.075
    sg1: float = 0.0595
    sg2: float = 0.0595
    Iw1: float = 0.00407
    Iw2: float = 0.00407
    m1: float = 6.51
    m2: float = 6.51
    I1: float = 0.103
    I2: float = 0.101
    L1: float = 0.39
    L2: float = 0.41
    m: float = 22.0
    I: float = 3.65
    k1: float = 2.6
    k2: float = 2.6

    def __post_init__(self) -> None:
        for f in fields(self):
            self._check_number(f.name, *RANGES[f.name], positive=True)

    _TABLE: ClassVar[str] = "robot"
    _KIND: ClassVar[str] = "parameter"
    _DESCRIPTIONS: ClassVar[dict[str, str]] = _DESCRIPTIONS
