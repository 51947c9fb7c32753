"""The wire protocol: keys, payload limits, every verb's validation, state encoding, schemas."""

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

DOCS = Path(__file__).resolve().parents[2] / "docs" / "protocol.md"


# -- keys ----------------------------------------------------------------------------------


def test_keys_follow_the_documented_layout():
    assert protocol.state_key("robot0") == "omnitwin/robot0/state"
    assert protocol.cmd_key("robot0", "gains") == "omnitwin/robot0/cmd/gains"
    assert protocol.info_key("a-1") == "omnitwin/a-1/info"
    assert protocol.alive_key("r.2") == "omnitwin/r.2/alive"
    assert protocol.parse_key("omnitwin/robot3/cmd/step") == ("robot3", "cmd", "step")
    assert protocol.parse_key("omnitwin/robot3/state") == ("robot3", "state", None)


@pytest.mark.parametrize("bad", ["", "a/b", "*", "**", "robot$", "-lead", "x" * 65, 7])
def test_robot_ids_that_would_break_the_key_space_are_refused(bad):
    with pytest.raises(ProtocolError, match="invalid robot id"):
        protocol.state_key(bad)


@pytest.mark.parametrize("key", ["other/robot0/state", "omnitwin/robot0/nope", "omnitwin/robot0", "omnitwin/r/state/x"])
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
        (b"[1, 2]", "must be a JSON object"),
        (b"3", "must be a JSON object"),
        (b'{"a": NaN}', "NaN is not allowed"),
        (b'{"a": Infinity}', "Infinity is not allowed"),
        (b'{"a": -Infinity}', "-Infinity is not allowed"),
        (b'{"a": 1e400}', "overflows"),
        (b"\xff\xfe{}", "not UTF-8"),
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
        ("params", {"plant": {"m": 30}}, protocol.SetParams(plant={"m": 30.0})),
        ("params", {"controller": {"k1": 1, "k2": 1}}, protocol.SetParams(controller={"k1": 1.0, "k2": 1.0})),
        ("rate", {"factor": 0}, protocol.SetRate(0.0)),
        ("rate", {"factor": 2.5}, protocol.SetRate(2.5)),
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


def test_a_waypoints_trajectory_round_trips_through_json():
    cmd = decode_command("trajectory", {"name": "waypoints", "points": [[0, 0, 0], [1, 0, 0.5], [1, 1, 0]]})
    assert cmd.trajectory.points == ((0.0, 0.0, 0.0), (1.0, 0.0, 0.5), (1.0, 1.0, 0.0))
    assert decode_command("trajectory", json.dumps(cmd.to_payload())) == cmd


BAD_COMMANDS = [
    ("fly", {}, "unknown verb 'fly'"),
    ("gains/extra", {}, "unknown verb"),
    ("pause", {"now": True}, "pause: unknown field 'now'"),
    ("step", {"n": 0}, "between 1 and"),
    ("step", {"n": -3}, "between 1 and"),
    ("step", {"n": 1.5}, "integer"),
    ("step", {"n": True}, "integer"),
    ("step", {"n": "3"}, "integer"),
    ("step", {"n": protocol.MAX_STEPS + 1}, "between 1 and"),
    ("reset", {"q0": [0, 0, 0]}, "q0: must be a list of 5 numbers"),
    ("reset", {"q0": [0, 0, 0, 0, "x"]}, r"q0\[4\]: must be a number"),
    ("reset", {"q0": [0, 0, 0, 0, math.nan]}, r"q0\[4\]: must be finite"),
    ("reset", {"xv0": [[0, 0, 0]]}, "xv0: must be a list of 3 numbers"),
    ("reset", {"q": [0, 0, 0, 0, 0]}, "unknown field 'q'"),
    ("gains", {}, "give kp, kv or both"),
    ("gains", {"kp": [1, 2]}, "kp: must be a list of 3 numbers"),
    ("gains", {"kp": [[1, 2, 3]]}, "kp: must be a list of 3 numbers"),
    ("gains", {"kp": "1"}, "kp: must be a list of 3 numbers"),
    ("gains", {"kv": True}, "kv: must be a list of 3 numbers"),
    ("gains", {"kp": [1, math.inf, 1]}, "must be finite"),
    ("gains", {"kp": [1, math.nan, 1]}, "must be finite"),
    ("gains", {"kp": [0, 1, 1]}, "kp: must be positive"),
    ("gains", {"kv": -2}, "kv: must be positive"),
    ("gains", {"kp": 1, "ki": 1}, "unknown field 'ki'"),
    ("gains", {"kp": 10**400}, "must be finite"),
    ("trajectory", {}, "name: required"),
    ("trajectory", {"name": "loop"}, "unknown trajectory 'loop'"),
    ("trajectory", {"name": 3}, "unknown trajectory 3"),
    ("trajectory", {"name": "circle", "radius": -1}, "circle.radius: must be greater than 0"),
    ("trajectory", {"name": "circle", "radius": "big"}, "circle.radius: must be a number"),
    ("trajectory", {"name": "circle", "radius": math.nan}, "circle.radius: must be finite"),
    ("trajectory", {"name": "circle", "colour": "red"}, "unknown parameter 'colour'"),
    ("trajectory", {"name": "circle", "heading": "up"}, "heading"),
    ("trajectory", {"name": "circle", "frame": "platform"}, "frame: must be one of robot, world"),
    ("trajectory", {"name": "waypoints", "points": [[0, 0, 0]]}, "at least two"),
    ("params", {}, "give plant, controller or both"),
    ("params", {"wheels": {"r1": 1}}, "unknown field 'wheels'"),
    ("params", {"plant": {}}, "plant: must be an object"),
    ("params", {"plant": 3}, "plant: must be an object"),
    ("params", {"plant": {"m": -22}}, "plant.m: must be positive"),
    ("params", {"plant": {"m": math.inf}}, "plant.m: must be finite"),
    ("params", {"plant": {"m": "heavy"}}, "plant.m: must be a number"),
    ("params", {"controller": {"mass": 22}}, "controller.mass: unknown parameter"),
    ("rate", {}, "factor: required"),
    ("rate", {"factor": -1}, "between 0 and"),
    ("rate", {"factor": 1e9}, "between 0 and"),
    ("rate", {"factor": "max"}, "factor: must be a number"),
    ("rate", [1], "payload must be a JSON object"),
]


@pytest.mark.parametrize(("verb", "payload", "message"), BAD_COMMANDS)
def test_bad_commands_are_refused_with_a_clear_message(verb, payload, message):
    with pytest.raises(ProtocolError, match=message):
        decode_command(verb, payload)


def test_raw_bytes_errors_name_the_verb():
    with pytest.raises(ProtocolError, match=r"^gains: payload is not valid JSON"):
        decode_command("gains", b"{kp: 1}")


# -- replies -----------------------------------------------------------------------------------


def test_replies_encode_and_decode():
    assert protocol.decode_reply(protocol.encode_reply(protocol.ok_reply(k=3))) == {"ok": True, "k": 3}
    assert protocol.decode_reply(protocol.encode_reply(protocol.error_reply("no"))) == {"ok": False, "error": "no"}
    for bad in (b"[]", b'{"ok": "yes"}', b'{"ok": false}', b"{"):
        with pytest.raises(ProtocolError):
            protocol.decode_reply(bad)
    jsonschema.validate(protocol.ok_reply(k=1), protocol.REPLY_SCHEMA)
    jsonschema.validate(protocol.error_reply("x"), protocol.REPLY_SCHEMA)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({"ok": False}, protocol.REPLY_SCHEMA)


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
        for name in protocol.STATE_ARRAYS:
            assert np.array_equal(getattr(state, name), arrays[name][i])  # repr round trip: bit-exact
        assert protocol.State.from_json(state.to_json()) == state


def test_a_diverged_value_is_sent_as_null_and_read_back_as_nan(rng):
    arrays = _arrays(rng, 1)
    arrays["q"][0, 0] = math.nan
    raw = protocol.encode_states(["r"], arrays, **SCALARS)[0]
    assert json.loads(raw)["q"][0] is None
    assert math.isnan(protocol.State.from_json(raw).q[0])


def test_encode_states_needs_every_scalar(rng):
    with pytest.raises(ValueError, match="scalars must be exactly"):
        protocol.encode_states(["r"], _arrays(rng, 1), seq=1)


@pytest.mark.parametrize(
    "change", [{"schema": 99}, {"q": [1, 2]}, {"q": [1, 2, 3, 4, "x"]}, {"robot": None, "k": None}],
)
def test_bad_state_messages_are_refused(rng, change):
    doc = json.loads(protocol.encode_states(["r"], _arrays(rng, 1), **SCALARS)[0])
    doc.update(change)
    doc = {k: v for k, v in doc.items() if v is not None}
    with pytest.raises(ProtocolError):
        protocol.State.from_json(json.dumps(doc))


# -- schemas ----------------------------------------------------------------------------------------


def test_every_schema_is_a_valid_json_schema():
    assert set(protocol.SCHEMAS) == {"state", "fleet/state", "info", "reply", *(f"cmd/{v}" for v in protocol.VERBS)}
    for schema in protocol.SCHEMAS.values():
        jsonschema.Draft202012Validator.check_schema(schema)


def test_the_trajectory_schema_lists_every_trajectory_and_its_parameters():
    variants = protocol.SCHEMAS["cmd/trajectory"]["oneOf"]
    assert [v["properties"]["name"]["const"] for v in variants] == list(trajectory.TRAJECTORIES)
    for v in variants:
        name = v["properties"]["name"]["const"]
        assert set(v["properties"]) == {"name", "frame", *trajectory.parameters(name)}
    validator = jsonschema.Draft202012Validator(protocol.SCHEMAS["cmd/trajectory"])
    assert validator.is_valid({"name": "circle", "radius": 1.0})
    assert not validator.is_valid({"name": "circle", "radius": -1.0})
    assert not validator.is_valid({"name": "circle", "colour": "red"})


def test_docs_hold_the_current_schemas():
    """docs/protocol.md embeds schemas_markdown(); regenerate it when a schema changes."""
    assert protocol.schemas_markdown() in DOCS.read_text()
