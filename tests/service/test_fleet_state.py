"""The fleet state topic: every robot of a server in one message per tick."""

from __future__ import annotations

import json

import jsonschema
import numpy as np
import pytest

from tests.serving import running_server
from tests.waiting import wait_for
from twin import protocol
from twin.infra import open_session
from twin.protocol import FleetState, ProtocolError, State
from twin.service.client import TwinClient
from twin.service.config import ServerConfig
from twin.service.server import TwinServer

pytestmark = pytest.mark.timeout(60)

SCALARS = dict(seq=7, k=5, t=0.1, wall=1.5e9, period=0.02, running=True, clock="running", mode="ideal", rate=1.0,
               overruns=2, late=1e-4, dropped=0)


def _arrays(rng, n):
    return {name: rng.normal(size=(n, size)) for name, (size, _) in protocol.STATE_ARRAYS.items()}


def test_a_fleet_message_holds_exactly_what_the_robot_messages_hold():
    rng = np.random.default_rng(5)
    ids, arrays = ["a", "b", "c"], _arrays(rng, 3)
    per_robot = {"resets": [0, 3, 1], "bridge": ["ok", "late", "lost"], "fault": [False, False, True],
                 "missed": [0, 2, 9]}
    raw = protocol.encode_fleet_state("lab", ids, arrays, per_robot=per_robot, lockstep=True, **SCALARS)
    jsonschema.validate(json.loads(raw), protocol.FLEET_STATE_SCHEMA)
    fleet = FleetState.from_json(raw)
    assert fleet.server == "lab" and fleet.robots == tuple(ids) and fleet.q.shape == (3, 5)
    singles = [State.from_json(r) for r in protocol.encode_states(ids, arrays, per_robot=per_robot, lockstep=True,
                                                                  **SCALARS)]
    for rid, single in zip(ids, singles):
        got = fleet.state(rid)
        assert got == single
    assert fleet.bridge == ("ok", "late", "lost")


def test_a_non_finite_number_is_refused_not_believed():
    """A diverged twin stops its robot (a fault) instead of publishing NaN; a message that
    carries one anyway (null on the wire) is refused."""
    arrays = _arrays(np.random.default_rng(5), 2)
    arrays["e"][1, 2] = np.nan
    with pytest.raises(ProtocolError, match=r"fleet state: e\[1\]\[2\]: must be a finite number"):
        FleetState.from_json(protocol.encode_fleet_state("lab", ["a", "b"], arrays, **SCALARS))


def test_ideal_mode_fields_are_lists_too():
    raw = protocol.encode_fleet_state("twin", ["a", "b"], _arrays(np.random.default_rng(0), 2), **SCALARS)
    doc = json.loads(raw)
    assert doc["resets"] == [0, 0] and doc["bridge"] == ["none", "none"] and doc["lockstep"] is False
    jsonschema.validate(doc, protocol.FLEET_STATE_SCHEMA)


@pytest.mark.parametrize("change", [
    {"q": [[0.0] * 5]},  # one row for two robots
    {"xv": [[0.0] * 2, [0.0] * 3]},  # a short row
    {"u": [[0.0, 0.0, "x", 0.0]] * 2},
    {"robots": "ab"},
    {"resets": [0]},
    {"schema": 99},
    {"seq": None},  # missing
])
def test_bad_fleet_messages_are_refused(change):
    doc = json.loads(protocol.encode_fleet_state("twin", ["a", "b"], _arrays(np.random.default_rng(1), 2),
                                                 **SCALARS))
    doc.update(change)
    doc = {k: v for k, v in doc.items() if v is not None}
    with pytest.raises(ProtocolError, match="fleet state"):
        FleetState.from_json(json.dumps(doc))
    with pytest.raises(ProtocolError, match="not valid JSON"):
        FleetState.from_json(b"{nope")


def test_keys_and_names():
    assert protocol.fleet_state_key("lab-1") == "omnitwin/@fleet/lab-1/state"
    with pytest.raises(ProtocolError, match="invalid server name"):
        protocol.fleet_state_key("a/b")
    fleet = FleetState.from_json(protocol.encode_fleet_state("twin", ["a"], _arrays(np.random.default_rng(2), 1),
                                                             **SCALARS))
    with pytest.raises(ProtocolError, match="not in this fleet"):
        fleet.state("zz")
    with pytest.raises(ValueError, match="state_topics"):
        TwinServer(ServerConfig(state_topics="some", zenoh=False))
    with pytest.raises(ValueError, match="fleet_encoding must be one of json, binary"):
        TwinServer(ServerConfig(fleet_encoding="xml", zenoh=False))
    with pytest.raises(ValueError, match="invalid server name"):
        TwinServer(ServerConfig(name="no/slash", zenoh=False))


@pytest.mark.parametrize("encoding", protocol.FLEET_ENCODINGS)
def test_both_topics_carry_the_same_states(encoding):
    ids = ["r0", "r1", "r2"]
    with running_server(robot_ids=ids, spacing=2.0, rate=0.0, state_topics="both", name="lab",
                        fleet_encoding=encoding) as server:
        with TwinClient(connect=server.config.listen[0], robot="r1") as client:
            fleets = client.subscribe_fleet()
            robots = client.subscribe(robot="*")
            first = fleets.get(timeout=10)
            assert first.server == "lab" and first.robots == tuple(ids)
            wait_for(lambda: len(robots._buffer) > 30, what="robot states")
            singles = {(s.robot, s.seq): s for s in robots.drain()}
            fleet_msgs = [first, *fleets.drain()]
            info = client.info()
    matched = 0
    for fleet in fleet_msgs:
        for rid in ids:
            single = singles.get((rid, fleet.seq))
            if single is not None:
                assert fleet.state(rid) == single
                matched += 1
    assert matched >= 10
    q = fleet_msgs[-1].q
    assert min(np.hypot(*(q[i, :2] - q[j, :2])) for i, j in ((0, 1), (0, 2), (1, 2))) > 1.5  # on a 2 m grid
    assert info["server"] == "lab" and info["state_topics"] == "both"
    assert info["keys"]["fleet_state"] == "omnitwin/@fleet/lab/state" and info["keys"]["state"] == "omnitwin/r1/state"


def test_fleet_only_publishes_no_robot_topics():
    with running_server(robots=4, rate=0.0, state_topics="fleet") as server:
        received: list[str] = []
        with open_session(connect=server.config.listen) as z:
            z.declare_subscriber("omnitwin/**", lambda s: received.append(str(s.key_expr)))
            fleet_keys: list[str] = []
            z.declare_subscriber(protocol.FLEET_STATE_ALL, lambda s: fleet_keys.append(str(s.key_expr)))
            # A robot state of a tick would go out before the next tick's fleet state, on the same
            # link, to the "**" subscriber declared first: twenty fleet states in, any robot state
            # of the ticks before them would be in too.
            wait_for(lambda: len(fleet_keys) >= 20, what="fleet states")
            with TwinClient(connect=server.config.listen[0]) as client:
                info = client.info()
                assert client.pause()["ok"]  # commands stay per robot
    assert set(fleet_keys) == {"omnitwin/@fleet/twin/state"}
    assert not any(key.endswith("/state") for key in received)  # no robot state; ** does not match @fleet
    assert "state" not in info["keys"] and info["keys"]["fleet_state"] == "omnitwin/@fleet/twin/state"
