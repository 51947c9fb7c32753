"""Every record of a served twin's recording is valid against its own channel's schema."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import pytest
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader

from tests.serving import running_server, wait_for
from twin.io.recorder import record_server
from twin.service import ServerConfig, TwinClient

pytestmark = pytest.mark.timeout(60)


def test_every_recorded_message_matches_its_channel_schema(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    config = ServerConfig(scenario="table3", rate=0.0, paused=True)
    with running_server(config) as server:
        recorder = record_server(server, path)
        with TwinClient(connect=server.config.listen[0]) as client:
            for verb, payload in [("pause", None), ("resume", b""), ("pause", {}), ("gains", {"kp": 2.0}),
                                  ("gains", {"kp": -1}), ("gains", b"{not json"), ("fly", {}), ("gains/extra", {}),
                                  ("rate", {"factor": 1e-6}), ("reset", {}), ("trajectory", {"name": "circle"}),
                                  ("step", {"n": 3})]:
                client.request(verb, payload)
            wait_for(lambda: recorder.pending == 0, what="the recorder to catch up")
        recorder.close()
    schemas, channels, checked, other = {}, {}, 0, set()
    with open(path, "rb") as fh:
        for record in StreamReader(fh).records:
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = (record.topic, record.message_encoding, schemas[record.schema_id])
            elif isinstance(record, Message):
                topic, encoding, schema = channels[record.channel_id]
                if encoding != "json":  # the Foxglove channels: protobuf, decoded in test_foxglove.py
                    assert (encoding, schema.encoding) == ("protobuf", "protobuf")
                    other.add(topic)
                    continue
                assert schema.encoding == "jsonschema"
                jsonschema.validate(json.loads(record.data), json.loads(schema.data))  # raises, naming it, if not
                checked += 1
    kinds = {topic.split("/", 2)[2] for topic, _, _ in channels.values() if topic.startswith("omnitwin/")}
    assert {"state", "info", "cmd/pause", "cmd/gains", "cmd/fly", "cmd/gains/extra", "cmd/step"} <= kinds
    assert {"/robot0/tracking"} <= {topic for topic, _, _ in channels.values()}
    # the Foxglove channels (decoded in test_foxglove.py); /trails once the twin has moved for a second
    assert {"/tf", "/scene"} <= other <= {"/tf", "/scene", "/trails"}
    assert checked >= 14  # 12 commands, their infos and states
