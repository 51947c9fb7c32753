"""The fleet state in a compact binary encoding (``omnitwin serve --state fleet --fleet-encoding binary``).

The JSON fleet message (:func:`twin.protocol.state.encode_fleet_state`) writes every number
as text: some 1.2 kB per robot per tick, and a subscriber parses each. This encoding keeps the
tick's scalars, the robot ids and the per-robot scalars as a small JSON header (validated
by :class:`FleetHeader`, the fleet message's fields less its arrays) and puts every array of
every robot into one block of little-endian float64, which a subscriber takes with one
``numpy.frombuffer``. The same key carries either encoding (``omnitwin/@fleet/<server>/state``);
:func:`decode_fleet_state` tells them apart by the first bytes. Layout, version 1:

====== ============= ==============================================================
offset size [bytes]  content
====== ============= ==============================================================
0      4             :data:`MAGIC`, ``b"OTFB"`` (a JSON message starts with ``{``)
4      2             version, uint16 little-endian: :data:`VERSION`
6      2             reserved, zero
8      4             H, the header's length, uint32 little-endian
12     H             the header: UTF-8 JSON, an object of :class:`FleetHeader`'s fields
12 + H P             zeros, so that the block starts at a multiple of 8
A      N * 32 * 8    the block: float64 little-endian, N rows (one per robot, in the order of
                     ``robots``) of the 32 numbers q (5), xv (3), theta (4), w (4), u (4),
                     xd (3), xvd (3), xad (3), e (3): :data:`ROW`
====== ============= ==============================================================

The message ends with the block: its length is exactly A + 256 N. A decoder refuses any
other length, another magic or version, a header that breaks a rule of the JSON message, and
a number in the block that is not finite or is beyond :data:`twin.protocol.state.VALUE_MAX`.
A new version changes :data:`VERSION`; a decoder of version 1 refuses every other.
"""

from __future__ import annotations

import struct
from collections.abc import Mapping, Sequence
from typing import Any

import msgspec
import numpy as np

from twin.protocol.state import (
    FLEET_PER_ROBOT,
    MAX_FLEET_STATE,
    STATE_ARRAYS,
    VALUE_MAX,
    FleetState,
    FleetStateMessage,
    fleet_state_fields,
)
from twin.protocol.wire import ProtocolError, decode, encode

__all__ = ["FLEET_ENCODINGS", "MAGIC", "ROW", "VERSION", "FleetHeader", "decode_fleet_state",
           "encode_fleet_state_binary"]

FLEET_ENCODINGS = ("json", "binary")
"""Encodings of the fleet message (``--fleet-encoding``); JSON is the default."""

MAGIC = b"OTFB"
"""The first four bytes of a binary fleet message."""
VERSION = 1
"""The layout's version (bytes 4-5): a decoder accepts its own only."""
ROW = sum(size for size, _ in STATE_ARRAYS.values())
"""Numbers per robot in the block (32): every array of :data:`twin.protocol.STATE_ARRAYS`, in order."""
_PREFIX = struct.Struct("<4sHHI")  # magic, version, reserved, header length

FleetHeader = msgspec.defstruct(
    "FleetHeader",
    [(f.name, f.type, f.default) if f.default is not msgspec.NODEFAULT else (f.name, f.type)
     for f in msgspec.structs.fields(FleetStateMessage) if f.name not in STATE_ARRAYS],
    frozen=True, forbid_unknown_fields=True, kw_only=True,
)
FleetHeader.__doc__ = ("The JSON header of a binary fleet message: the fleet message's fields (the tick's scalars, "
                       "server, robots, the per-robot scalars as lists) without its arrays.")
FleetHeader.__module__ = __name__


def encode_fleet_state_binary(server: str, robot_ids: Sequence[str], arrays: Mapping[str, np.ndarray],
                              per_robot: Mapping[str, Sequence[Any]] | None = None, **scalars: Any) -> bytes:
    """The binary fleet message of one tick: the arguments of
    :func:`twin.protocol.encode_fleet_state`, laid out as the module's docstring says."""
    n = len(robot_ids)
    head = fleet_state_fields(server, robot_ids, per_robot, scalars)
    block = np.empty((n, ROW), dtype="<f8")
    start = 0
    for name, (size, _) in STATE_ARRAYS.items():
        block[:, start:start + size] = np.asarray(arrays[name], dtype=float)
        start += size
    header = encode(head)
    pad = -(_PREFIX.size + len(header)) % 8
    return b"".join((_PREFIX.pack(MAGIC, VERSION, 0, len(header)), header, bytes(pad), block.tobytes()))


def decode_fleet_state(raw: bytes | bytearray | memoryview) -> FleetState:
    """A fleet message in either encoding (binary if it starts with :data:`MAGIC`, else JSON),
    decoded and checked; :class:`ProtocolError` saying what is wrong."""
    data = memoryview(raw).cast("B")
    if bytes(data[:4]) != MAGIC:
        return FleetState.from_json(data)
    if len(data) > MAX_FLEET_STATE:
        raise ProtocolError(f"fleet state: {len(data)} bytes, more than the {MAX_FLEET_STATE} accepted")
    if len(data) < _PREFIX.size:
        raise ProtocolError(f"fleet state (binary): {len(data)} bytes, shorter than its {_PREFIX.size}-byte prefix")
    _, version, _, length = _PREFIX.unpack_from(data)
    if version != VERSION:
        raise ProtocolError(f"fleet state (binary): version {version}, this decoder reads version {VERSION}")
    end = _PREFIX.size + length
    if end > len(data):
        raise ProtocolError(f"fleet state (binary): the header's length {length} runs past the message's end")
    head = decode(data[_PREFIX.size:end], FleetHeader, "fleet state (binary) header", limit=MAX_FLEET_STATE)
    n = len(head.robots)
    for name in FLEET_PER_ROBOT:
        if len(getattr(head, name)) != n:
            raise ProtocolError(f"fleet state (binary): {name}: must hold one entry per robot ({n}), "
                                f"got {len(getattr(head, name))}")
    start = end + (-end % 8)
    if len(data) != start + n * ROW * 8:
        raise ProtocolError(f"fleet state (binary): {len(data)} bytes, {n} robots need exactly {start + n * ROW * 8}")
    block = np.frombuffer(data, dtype="<f8", count=n * ROW, offset=start).reshape(n, ROW)
    bad = ~(np.abs(block) <= VALUE_MAX)  # NaN too
    if bad.any():
        i, j = divmod(int(np.argmax(bad)), ROW)
        raise ProtocolError(f"fleet state (binary): robot {head.robots[i]!r}: number {j} of its row is "
                            f"{float(block[i, j])!r}, not a finite value within +-{VALUE_MAX:g}")
    arrays = {}
    column = 0
    for name, (size, _) in STATE_ARRAYS.items():
        arrays[name] = block[:, column:column + size].astype(float)  # its own copy, native order
        column += size
    return FleetState(head, arrays)

