"""The binary fleet encoding: read back by the test's own reading of the documented layout,
equal to the JSON message, and every broken message refused."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

from twin import protocol
from twin.protocol import ProtocolError, fleet_binary

SCALARS = dict(seq=7, k=5, t=0.1, wall=1.5e9, period=0.02, running=True, clock="running", mode="ideal", rate=1.0,
               overruns=2, late=1e-4, dropped=0)
PER_ROBOT = {"resets": [0, 3, 1], "bridge": ["ok", "late", "lost"], "fault": [False, False, True],
             "fault_reason": ["", "", "bridge lost"], "missed": [0, 2, 9]}
IDS = ["a", "b", "c"]


def _arrays(n: int, seed: int = 5) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {name: rng.normal(size=(n, size)) for name, (size, _) in protocol.STATE_ARRAYS.items()}


def _both(arrays=None):
    arrays = _arrays(3) if arrays is None else arrays
    args = ("lab", IDS, arrays)
    return (protocol.encode_fleet_state(*args, per_robot=PER_ROBOT, lockstep=True, **SCALARS),
            protocol.encode_fleet_state_binary(*args, per_robot=PER_ROBOT, lockstep=True, **SCALARS))


def test_the_layout_is_the_documented_one():
    arrays = _arrays(3)
    _, raw = _both(arrays)
    magic, version, reserved, length = struct.unpack_from("<4sHHI", raw, 0)
    assert (magic, version, reserved) == (b"OTFB", 1, 0)
    header = json.loads(raw[12:12 + length])
    assert header["robots"] == IDS and header["server"] == "lab" and header["missed"] == [0, 2, 9]
    assert "q" not in header
    start = 12 + length + (-(12 + length) % 8)
    assert start % 8 == 0 and set(raw[12 + length:start]) <= {0}
    assert len(raw) == start + 3 * 32 * 8
    rows = struct.unpack_from(f"<{3 * 32}d", raw, start)
    expected = np.hstack([arrays[name] for name in ("q", "xv", "theta", "w", "u", "xd", "xvd", "xad", "e")])
    assert list(rows) == expected.ravel().tolist()


def test_it_decodes_to_the_json_messages_values_to_the_bit_its_arrays_in_under_half_the_bytes():
    text, raw = _both()
    from_json, from_binary = protocol.decode_fleet_state(text), protocol.decode_fleet_state(raw)
    for name in protocol.STATE_ARRAYS:
        assert np.array_equal(from_json.arrays[name], from_binary.arrays[name]), name
    for rid in IDS:
        assert from_binary.state(rid) == from_json.state(rid)
    assert from_binary.robots == tuple(IDS) and from_binary.bridge == ("ok", "late", "lost")
    assert from_binary.seq == 7 and from_binary.lockstep is True
    # the scalars are the same JSON in both (the binary's header); the arrays are what shrinks
    (length,) = struct.unpack_from("<I", raw, 8)
    head = json.loads(raw[12:12 + length])
    assert {k: v for k, v in json.loads(text).items() if k not in protocol.STATE_ARRAYS} == head
    binary_arrays, json_arrays = len(raw) - 12 - length, len(text) - length
    assert binary_arrays <= 3 * 32 * 8 + 7 and binary_arrays < json_arrays / 2, (binary_arrays, json_arrays)


def _broken(raw: bytes, offset: int, value: bytes) -> bytes:
    return raw[:offset] + value + raw[offset + len(value):]


def test_broken_messages_are_refused():
    _, raw = _both()
    length = struct.unpack_from("<I", raw, 8)[0]
    start = 12 + length + (-(12 + length) % 8)
    cases = {
        "version 2, this decoder reads version 1": _broken(raw, 4, struct.pack("<H", 2)),
        "runs past": _broken(raw, 8, struct.pack("<I", len(raw))),
        "need exactly": raw[:-8],
        "shorter than its 12-byte prefix": raw[:7],
        "robot .b.: number 3 of its row is nan": _broken(raw, start + 32 * 8 + 3 * 8, struct.pack("<d", float("nan"))),
        "robot .a.: number 0 of its row is 10000000000000.0": _broken(raw, start, struct.pack("<d", 1e13)),
    }
    for message, data in cases.items():
        with pytest.raises(ProtocolError, match=message):
            protocol.decode_fleet_state(data)
    header = json.loads(raw[12:12 + length])
    for change in ({"resets": [0]}, {"schema": 99}, {"q": [[0.0] * 5] * 3}):
        bad = json.dumps({**header, **change}).encode()
        pad = -(12 + len(bad)) % 8
        data = struct.pack("<4sHHI", b"OTFB", 1, 0, len(bad)) + bad + bytes(pad) + raw[start:]
        with pytest.raises(ProtocolError, match="fleet state"):
            protocol.decode_fleet_state(data)
    assert fleet_binary.ROW == 32
