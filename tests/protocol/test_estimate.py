"""The estimate message: one declaration, its bounds, its key, its schema."""

from __future__ import annotations

import json

import jsonschema
import pytest

from twin import protocol
from twin.protocol import EstimateMessage, ProtocolError


def _message(**changes) -> EstimateMessage:
    values = dict(seq=3, k=3, t=0.06, names=["m", "I"], theta=[30.0, 4.0], std=[0.1, 0.2], nominal=[22.0, 3.65],
                  residual=(0.01, -0.02, 0.003), normalised=2.5, diverged=False, updates=3)
    values.update(changes)
    return EstimateMessage(**values)


def test_round_trip_and_schema() -> None:
    msg = _message()
    raw = msg.to_json()
    assert EstimateMessage.from_json(raw) == msg
    jsonschema.validate(json.loads(raw), protocol.SCHEMAS["estimate"])
    assert protocol.estimate_key("robot0") == "omnitwin/robot0/estimate"
    assert protocol.parse_key("omnitwin/robot0/estimate") == protocol.Key("robot0", "estimate")


@pytest.mark.parametrize(("changes", "field"), [
    ({"names": ["m", "weight"]}, "names"),
    ({"std": [-1.0, 0.2]}, "std"),
    ({"theta": [1.0]}, "same length"),
    ({"names": ["m", "m"]}, "at most once"),
])
def test_what_breaks_a_rule_is_refused(changes, field) -> None:
    data = json.loads(_message().to_json())
    data.update(changes)
    with pytest.raises(ProtocolError, match=field):
        EstimateMessage.from_json(json.dumps(data))
