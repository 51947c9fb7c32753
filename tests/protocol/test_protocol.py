"""The wire protocol: keys, payload limits, every verb's validation and bounds, state encoding, schemas."""

from __future__ import annotations

import json
import math
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from twin import protocol
from twin.model import trajectory
from twin.protocol import ProtocolError, decode_command
from twin.protocol.commands import ParamsPatch

DOCS = Path(__file__).resolve().parents[2] / "docs" / "protocol.md"


# -- keys ----------------------------------------------------------------------------------


def test_keys_follow_the_documented_layout():
    assert protocol.state_key("robot0") == "omnitwin/robot0/state"
    assert protocol.cmd_key("robot0", "gains") == "omnitwin/robot0/cmd/gains"
    assert protocol.info_key("a-1") == "omnitwin/a-1/info"
    assert protocol.alive_key("r.2") == "omnitwin/r.2/alive"
    assert protocol.dac_key("r") == "omnitwin/r/hw/dac"
    assert protocol.parse_key("omnitwin/robot3/cmd/step") == ("robot3", "cmd", "step", None)
    assert protocol.parse_key("omnitwin/robot3/state") == ("robot3", "state", None, None)
    assert protocol.parse_key("omnitwin/r/plant/torque").kind == "plant/torque"
    assert protocol.parse_key("omnitwin/r/bridge/alive").kind == "bridge/alive"
    key = protocol.parse_key(protocol.fleet_state_key("shard-a"))
    assert (key.robot, key.kind, key.server) == (None, "fleet/state", "shard-a")


def test_every_key_the_builders_make_parses_back():
    for kind in protocol.KINDS:
        key = protocol.robot_key("r0", kind, "pause" if kind == "cmd" else None)
        parsed = protocol.parse_key(key)
        assert (parsed.robot, parsed.kind) == ("r0", kind)


@pytest.mark.parametrize("bad", ["", "a/b", "*", "**", "robot$", "-lead", "x" * 65, 7])
def test_robot_ids_that_would_break_the_key_space_are_refused(bad):
    with pytest.raises(ProtocolError, match="invalid robot id"):
        protocol.state_key(bad)


@pytest.mark.parametrize("key", ["other/robot0/state", "omnitwin/robot0/nope", "omnitwin/robot0",
                                 "omnitwin/r/state/x", "omnitwin/r/cmd", "omnitwin/r/cmd/", "omnitwin/@fleet/s/x",
                                 "omnitwin/r/hw/other"])
def test_parse_key_refuses_foreign_keys(key):
    with pytest.raises(ProtocolError):
        protocol.parse_key(key)


# -- payloads --------------------------------------------------------------------------------


@pytest.mark.parametrize("raw", [None, b"", b"  ", "", b"{}"])
def test_an_empty_payload_is_an_empty_object(raw):
    assert protocol.parse_payload(raw) == {}


@pytest.mark.parametrize(
    ("raw", "message"),
    [
        (b"{", "not valid JSON"),
        (b'{"a": 1,}', "not valid JSON"),
        (b"[1, 2]", "must be an object, not a list"),
        (b"3", "must be an object, not an integer"),
        (b'{"a": NaN}', "not valid JSON"),
        (b'{"a": Infinity}', "not valid JSON"),
        (b'{"a": -Infinity}', "not valid JSON"),
        (b'{"a": 1e400}', "must be a finite number"),
        (b'{"a": ' + b"9" * 70000 + b"}", "payload too large"),
        (b'{"a": ' + b"9" * 6000 + b"}", "must be an integer that fits in 64 bits"),
        (b"\xff\xfe{}", "not valid JSON"),
        (b'{"a": ' + b"[" * 30000 + b"]" * 30000 + b"}", "nested too deeply"),
        (b'{"a": "' + b"x" * protocol.MAX_PAYLOAD + b'"}', "too large"),
    ],
)
def test_malformed_payloads_get_a_clear_error(raw, message):
    with pytest.raises(ProtocolError, match=message):
        protocol.parse_payload(raw)


# -- commands ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("verb", "payload", "expected"),
    [
        ("pause", {}, protocol.Pause()),
        ("resume", None, protocol.Resume()),
        ("step", {}, protocol.Step(1)),
        ("step", {"n": 25}, protocol.Step(25)),
        ("reset", {}, protocol.Reset()),
        ("reset", {"q0": [1, 2, 0.5, 0, 0]}, protocol.Reset((1.0, 2.0, 0.5, 0.0, 0.0))),
        ("reset", {"xv0": [0.1, 0, 0]}, protocol.Reset(None, (0.1, 0.0, 0.0))),
        ("gains", {"kp": 4}, protocol.SetGains((4.0, 4.0, 4.0))),
        ("gains", {"kp": [1, 2, 3], "kv": [4, 5, 6]}, protocol.SetGains((1.0, 2.0, 3.0), (4.0, 5.0, 6.0))),
        ("params", {"plant": {"m": 30}}, protocol.SetParams(plant=ParamsPatch(m=30.0))),
        ("params", {"controller": {"k1": 1, "k2": 1}}, protocol.SetParams(controller=ParamsPatch(k1=1.0, k2=1.0))),
        ("rate", {"factor": 0}, protocol.SetRate(0.0)),
        ("rate", {"factor": 2.5}, protocol.SetRate(2.5)),
        ("rate", {"factor": 0.01}, protocol.SetRate(0.01)),
        ("model", {"plant": "exact"}, protocol.SetModel(plant="exact")),
        ("trajectory", {"name": "circle", "radius": 1.5},
         protocol.SetTrajectory(trajectory.Circle(radius=1.5), "robot")),
        ("trajectory", {"name": "table2", "frame": "world"}, protocol.SetTrajectory(trajectory.Table2(), "world")),
    ],
)
def test_valid_commands_decode_to_typed_values_and_round_trip(verb, payload, expected):
    cmd = decode_command(verb, payload)
    assert cmd == expected
    assert cmd.verb == verb
    assert decode_command(verb, json.dumps(cmd.to_payload()).encode()) == cmd
    jsonschema.validate(cmd.to_payload(), protocol.SCHEMAS[f"cmd/{verb}"])


def test_params_say_what_changes():
    cmd = decode_command("params", {"plant": {"m": 30, "I": 4}})
    assert cmd.changes("plant") == {"m": 30.0, "I": 4.0} and cmd.changes("controller") == {}


def test_a_waypoints_trajectory_round_trips_through_json():
    cmd = decode_command("trajectory", {"name": "waypoints", "points": [[0, 0, 0], [1, 0, 0.5], [1, 1, 0]]})
    assert cmd.trajectory.points == ((0.0, 0.0, 0.0), (1.0, 0.0, 0.5), (1.0, 1.0, 0.0))
    assert decode_command("trajectory", json.dumps(cmd.to_payload())) == cmd


# (verb, payload, a part of the message, whether the JSON schema refuses it too: the rules a
# schema cannot say are the trajectory's implied motion, at least one field given, a length
# in a "one or three" list, and rate factors between 0 and the smallest positive one)
BAD_COMMANDS = [
    ("fly", {}, "unknown verb 'fly'", None),
    ("gains/extra", {}, "unknown verb", None),
    ("pause", {"now": True}, "pause: unknown field 'now'", True),
    ("step", {"n": 0}, "n: must be an integer between 1 and 1000000, got 0", True),
    ("step", {"n": -3}, "between 1 and 1000000", True),
    ("step", {"n": 1.5}, "n: must be an integer, not a number", True),
    ("step", {"n": True}, "n: must be an integer, not true or false", True),
    ("step", {"n": "3"}, "n: must be an integer, not a text", True),
    ("step", {"n": protocol.MAX_STEPS + 1}, "between 1 and 1000000", True),
    ("reset", {"q0": [0, 0, 0]}, "q0: must be a list of 5 values", True),
    ("reset", {"q0": [0, 0, 0, 0, "x"]}, r"q0\[4\]: must be a number, not a text", True),
    ("reset", {"q0": [0, 0, 0, 0, math.nan]}, r"q0\[4\]: must be a finite number", True),
    ("reset", {"q0": [1e300, 0, 0, 0, 0]}, r"q0\[0\]: must be a number between -1000 and 1000, got 1e\+300", True),
    ("reset", {"xv0": [50, 0, 0]}, r"xv0\[0\]: must be a number between -5 and 5", True),
    ("reset", {"xv0": [[0, 0, 0]]}, r"xv0\[0\]: must be a number, not a list", True),
    ("reset", {"q": [0, 0, 0, 0, 0]}, "unknown field 'q'", True),
    ("gains", {}, "give kp, kv or both", False),
    ("gains", {"kp": [1, 2]}, "kp: must be one value or a list of three", False),
    ("gains", {"kp": [[1, 2, 3]]}, r"kp\[0\]: must be a number, not a list", True),
    ("gains", {"kp": "1"}, "kp: must be a number or a list, not a text", True),
    ("gains", {"kv": True}, "kv: must be a number or a list, not true or false", True),
    ("gains", {"kp": [1, math.inf, 1]}, "must be a finite number", True),
    ("gains", {"kp": [1, math.nan, 1]}, "must be a finite number", True),
    ("gains", {"kp": [0, 1, 1]}, r"kp\[0\]: must be a number in \(0, 10000\]", True),
    ("gains", {"kv": -2}, r"kv: must be a number in \(0, 1000\], got -2", True),
    ("gains", {"kp": 1e7, "kv": 1e-9}, r"kp: must be a number in \(0, 10000\], got 10000000.0", True),
    ("gains", {"kp": 1, "ki": 1}, "unknown field 'ki'", True),
    ("gains", {"kp": 10**400}, "must be a finite number", True),
    ("trajectory", {}, "name: required", True),
    ("trajectory", {"name": "loop"}, "name: must be one of table2, table3, circle", True),
    ("trajectory", {"name": 3}, "name", True),
    ("trajectory", {"name": "circle", "radius": -1}, r"radius: must be a number in \(0, 100\]", True),
    ("trajectory", {"name": "circle", "radius": 1e6, "period": 0.1}, r"radius: must be a number in \(0, 100\]", True),
    ("trajectory", {"name": "circle", "radius": 50, "period": 0.1}, "desired speed of .* more than the limit of 5",
     False),
    ("trajectory", {"name": "waypoints", "speed": 5, "blend": 0.01}, "desired acceleration", False),
    ("trajectory", {"name": "circle", "radius": "big"}, "radius: must be a number, not a text", True),
    ("trajectory", {"name": "circle", "period": 5e-324}, "period: must be a number between 0.01 and 100000", True),
    ("trajectory", {"name": "figure8", "period": 0.001}, "period: must be a number between 0.01 and 100000", True),
    ("trajectory", {"name": "move", "x1": 1, "speed": 5e-324}, "move.speed: the move would take inf s, more than "
     "the 100000 s", False),
    ("trajectory", {"name": "move", "x1": 1, "acceleration": 1e-300}, "move.acceleration: the move would take", False),
    ("trajectory", {"name": "move", "phi1": 1, "yaw_rate": 1e-9}, "move.yaw_rate: the move would take 1.87e", False),
    ("trajectory", {"name": "line", "speed": 5e-324}, "line.speed, line.yaw_rate: the line would take inf s", False),
    ("trajectory", {"name": "waypoints", "yaw_rate": 1e-9}, "waypoints.speed, waypoints.yaw_rate: the waypoints "
     "would take", False),
    ("trajectory", {"name": "circle", "colour": "red"}, "unknown field 'colour'", True),
    ("trajectory", {"name": "circle", "heading": "up"}, "heading: must be one of fixed, tangent", True),
    ("trajectory", {"name": "circle", "frame": "platform"}, "frame: must be one of robot, world", True),
    ("trajectory", {"name": "circle", "x0": 5000}, "x0: must be a number between -1000 and 1000", True),
    ("trajectory", {"name": "waypoints", "points": [[0, 0, 0]]}, "points: must be a list of at least 2", True),
    ("params", {}, "give plant, controller or both", False),
    ("params", {"wheels": {"r1": 1}}, "unknown field 'wheels'", True),
    ("params", {"plant": {}}, "plant: give at least one parameter", False),
    ("params", {"plant": 3}, "plant: must be an object, not an integer", True),
    ("params", {"plant": {"m": -22}}, r"plant.m: must be a number between 0.1 and 10000, got -22", True),
    ("params", {"plant": {"m": 1e-300}}, "plant.m: must be a number between 0.1 and 10000", True),
    ("params", {"plant": {"m": math.inf}}, "plant.m: must be a finite number", True),
    ("params", {"plant": {"m": "heavy"}}, "plant.m: must be a number, not a text", True),
    ("params", {"controller": {"mass": 22}}, "controller: unknown field 'mass'", True),
    ("rate", {}, "factor: required", True),
    ("rate", {"factor": -1}, "factor: must be a number between 0 and 1000", True),
    ("rate", {"factor": 1e9}, "factor: must be a number between 0 and 1000", True),
    ("rate", {"factor": 1e-300}, "factor: must be 0 .* or between 0.01 and 1000", True),
    ("rate", {"factor": 1e-6}, "factor: must be 0 .* or between 0.01 and 1000", True),
    ("rate", {"factor": "max"}, "factor: must be a number, not a text", True),
    ("rate", [1], "payload must be a JSON object", None),
    ("model", {}, "give plant, controller or both", False),
    ("model", {"plant": "fast"}, "plant: must be one of exact, paper, got 'fast'", True),
]


@pytest.mark.parametrize(("verb", "payload", "message", "schema"), BAD_COMMANDS)
def test_bad_commands_are_refused_with_a_message_naming_the_field_and_the_range(verb, payload, message, schema):
    with pytest.raises(ProtocolError, match=message):
        decode_command(verb, payload)


@pytest.mark.parametrize(("verb", "payload", "message", "schema"), [c for c in BAD_COMMANDS if c[3] is not None])
def test_the_json_schema_refuses_what_the_decoder_refuses(verb, payload, message, schema):
    """The schemas are made from the same declarations; a rule they cannot state is marked
    False above, and must then be one the schema lets through (so the mark stays honest)."""
    doc = json.loads(json.dumps(payload))  # as it travels: NaN and infinity cannot
    if any(isinstance(v, float) and not math.isfinite(v) for v in _numbers(payload)):
        assert schema, "non-finite numbers cannot be valid JSON at all"
        return
    valid = jsonschema.Draft202012Validator(protocol.SCHEMAS[f"cmd/{verb}"]).is_valid(doc)
    assert valid is (not schema)


def _numbers(value):
    if isinstance(value, dict):
        for v in value.values():
            yield from _numbers(v)
    elif isinstance(value, list):
        for v in value:
            yield from _numbers(v)
    elif isinstance(value, float):
        yield value


def test_raw_bytes_errors_name_the_verb():
    with pytest.raises(ProtocolError, match=r"^gains: payload is not valid JSON"):
        decode_command("gains", b"{kp: 1}")


def test_an_oversized_payload_is_refused_before_it_is_parsed():
    with pytest.raises(ProtocolError, match="gains: payload too large: 200000 bytes, the limit is 65536"):
        decode_command("gains", b" " * 200_000)


# -- replies -----------------------------------------------------------------------------------


def test_replies_encode_and_decode():
    assert protocol.decode_reply(protocol.encode_reply(protocol.ok_reply(k=3))) == {"ok": True, "k": 3}
    assert protocol.decode_reply(protocol.encode_reply(protocol.error_reply("no"))) == {"ok": False, "error": "no"}
    assert protocol.decode_reply(protocol.encode_reply(protocol.busy_reply("wait")))["busy"] is True
    for bad in (b"[]", b'{"ok": "yes"}', b'{"ok": false}', b"{", b'{"ok": true, "error": 3}'):
        with pytest.raises(ProtocolError):
            protocol.decode_reply(bad)
    jsonschema.validate(protocol.ok_reply(k=1), protocol.REPLY_SCHEMA)
    jsonschema.validate(protocol.error_reply("x"), protocol.REPLY_SCHEMA)


# -- state ---------------------------------------------------------------------------------------


SCALARS = dict(seq=7, k=5, t=0.1, wall=1.7e9, period=0.02, running=True, clock="running", mode="ideal", rate=1.0,
               overruns=0, late=1e-4, dropped=0)


def _arrays(rng, n):
    return {name: rng.normal(size=(n, size)) for name, (size, _) in protocol.STATE_ARRAYS.items()}


def test_states_encode_per_robot_and_decode_exactly(rng):
    arrays = _arrays(rng, 3)
    payloads = protocol.encode_states(["a", "b", "c"], arrays, **SCALARS)
    assert len(payloads) == 3
    for i, (rid, raw) in enumerate(zip("abc", payloads)):
        doc = json.loads(raw)
        jsonschema.validate(doc, protocol.STATE_SCHEMA)
        state = protocol.State.from_json(raw)
        assert state.robot == rid and state.seq == 7 and state.k == 5 and state.schema == protocol.SCHEMA_VERSION
        assert state.fault is False and state.fault_reason == ""
        for name in protocol.STATE_ARRAYS:
            assert np.array_equal(getattr(state, name), arrays[name][i])  # repr round trip: bit-exact
        assert protocol.State.from_json(state.to_json()) == state


def test_a_faulted_robot_carries_its_reason(rng):
    raw = protocol.encode_states(["r"], _arrays(rng, 1), per_robot={"fault": [True], "fault_reason": ["diverged"]},
                                 **SCALARS)[0]
    state = protocol.State.from_json(raw)
    assert state.fault and state.fault_reason == "diverged"


def test_a_fleet_message_holds_every_robot_as_its_own_state_would(rng):
    arrays = _arrays(rng, 3)
    fleet = protocol.FleetState.from_json(protocol.encode_fleet_state("twin", ["a", "b", "c"], arrays, **SCALARS))
    jsonschema.validate(json.loads(protocol.encode_fleet_state("twin", ["a"], _arrays(rng, 1), **SCALARS)),
                        protocol.FLEET_STATE_SCHEMA)
    assert fleet.q.shape == (3, 5) and fleet.robots == ("a", "b", "c")
    for i, rid in enumerate("abc"):
        alone = protocol.State.from_json(protocol.encode_states([rid], {k: v[i] for k, v in arrays.items()},
                                                               **SCALARS)[0])
        assert fleet.state(rid) == alone


def test_encode_states_needs_every_scalar(rng):
    with pytest.raises(ValueError, match="scalars must be exactly"):
        protocol.encode_states(["r"], _arrays(rng, 1), seq=1)


@pytest.mark.parametrize(
    ("change", "message"),
    [({"schema": 99}, "schema"), ({"q": [1, 2]}, "q: must be a list of 5"), ({"q": [1, 2, 3, 4, "x"]}, r"q\[4\]"),
     ({"q": [1, 2, 3, 4, None]}, r"q\[4\]: must be a finite number"), ({"t": "x"}, "t: must be a number, not a text"),
     ({"k": 10**30}, "k: must be an integer between 0 and"), ({"k": 2**60}, "k: must be an integer between"),
     ({"seq": -1}, "seq"), ({"xv": [1e300, 0, 0]}, r"xv\[0\]"), ({"robot": None}, "robot"),
     ({"clock": "fast"}, "clock: must be one of paused, running, stepping"), ({"extra": 1}, "unknown field")],
)
def test_bad_state_messages_are_refused(rng, change, message):
    doc = json.loads(protocol.encode_states(["r"], _arrays(rng, 1), **SCALARS)[0])
    doc.update(change)
    with pytest.raises(ProtocolError, match=message):
        protocol.State.from_json(json.dumps(doc))


# -- schemas ----------------------------------------------------------------------------------------


def test_every_schema_is_a_valid_json_schema():
    assert set(protocol.SCHEMAS) == {"state", "fleet/state", "info", "estimate", "reply",
                                     *(f"cmd/{v}" for v in protocol.VERBS)}
    for schema in (*protocol.SCHEMAS.values(), *protocol.HW_SCHEMAS.values(), protocol.COMMAND_RECORD_SCHEMA):
        jsonschema.Draft202012Validator.check_schema(schema)


def test_the_trajectory_schema_lists_every_trajectory_and_its_parameters():
    schema = protocol.SCHEMAS["cmd/trajectory"]
    assert list(schema["discriminator"]["mapping"]) == list(trajectory.TRAJECTORIES)
    for name, ref in schema["discriminator"]["mapping"].items():
        variant = schema["$defs"][ref.rsplit("/", 1)[1]]
        assert set(variant["properties"]) == {"name", "frame", *trajectory.parameters(name)}
    validator = jsonschema.Draft202012Validator(schema)
    assert validator.is_valid({"name": "circle", "radius": 1.0})
    assert not validator.is_valid({"name": "circle", "radius": -1.0})
    assert not validator.is_valid({"name": "circle", "colour": "red"})


def test_docs_hold_the_current_schemas():
    """docs/protocol.md embeds schemas_markdown() and hw_schemas_markdown(); regenerate them
    (scripts/protocol_docs.py) when a declaration changes."""
    text = DOCS.read_text()
    assert protocol.schemas_markdown() in text
    assert protocol.hw_schemas_markdown() in text
