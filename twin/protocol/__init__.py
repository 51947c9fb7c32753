"""The twin's wire protocol: key space, messages, validation, JSON schemas. Pure: no I/O.

Everything a Zenoh message carries is parsed and checked here, in one place, so the server,
the client library, the viewer, the recorder and the bridge agree on it:

- :mod:`twin.protocol.keys`: the key space, built and parsed;
- :mod:`twin.protocol.values`: the rules every value follows (:class:`ProtocolError`);
- :mod:`twin.protocol.commands`: the command verbs and their payloads;
- :mod:`twin.protocol.replies`: the replies to commands;
- :mod:`twin.protocol.state`: state messages, one robot or a whole fleet;
- :mod:`twin.protocol.info`: the info message;
- :mod:`twin.protocol.hardware`: hardware-mode messages (D/A, counts, torques);
- :mod:`twin.protocol.schemas`: every JSON schema, for docs/protocol.md.

Values are SI: m, rad, s, N m; frames as in docs/model.md section 1 (world Xw-Yw).
"""

from twin.protocol.commands import (
    CLOCK_VERBS,
    FRAMES,
    MAX_RATE,
    MAX_STEPS,
    VERBS,
    Command,
    Pause,
    Reset,
    Resume,
    SetGains,
    SetModel,
    SetParams,
    SetRate,
    SetTrajectory,
    Step,
    decode_command,
)
from twin.protocol.hardware import HW_SCHEMAS, HW_STATUSES, MAX_HW_PAYLOAD, CountsMessage, DacMessage, TorqueMessage
from twin.protocol.info import INFO_SCHEMA, decode_info
from twin.protocol.keys import (
    ALIVE_ALL,
    FLEET,
    FLEET_STATE_ALL,
    INFO_ALL,
    PREFIX,
    STATE_ALL,
    STATE_TOPICS,
    alive_key,
    bridge_alive_key,
    check_robot_id,
    cmd_key,
    counts_key,
    dac_key,
    fleet_state_key,
    info_key,
    parse_key,
    state_key,
    torque_key,
)
from twin.protocol.replies import REPLY_SCHEMA, decode_reply, encode_reply, error_reply, ok_reply
from twin.protocol.schemas import SCHEMAS, hw_schemas_markdown, schemas_markdown
from twin.protocol.state import (
    FLEET_STATE_SCHEMA,
    STATE_ARRAYS,
    STATE_SCHEMA,
    FleetState,
    State,
    encode_fleet_state,
    encode_states,
)
from twin.protocol.values import ENCODING, MAX_PAYLOAD, SCHEMA_VERSION, ProtocolError, parse_payload

__all__ = [
    "ALIVE_ALL",
    "CLOCK_VERBS",
    "ENCODING",
    "FLEET",
    "FLEET_STATE_ALL",
    "FLEET_STATE_SCHEMA",
    "FRAMES",
    "HW_SCHEMAS",
    "HW_STATUSES",
    "INFO_ALL",
    "INFO_SCHEMA",
    "MAX_HW_PAYLOAD",
    "MAX_PAYLOAD",
    "MAX_RATE",
    "MAX_STEPS",
    "PREFIX",
    "REPLY_SCHEMA",
    "SCHEMAS",
    "SCHEMA_VERSION",
    "STATE_ALL",
    "STATE_ARRAYS",
    "STATE_SCHEMA",
    "STATE_TOPICS",
    "VERBS",
    "Command",
    "CountsMessage",
    "DacMessage",
    "FleetState",
    "Pause",
    "ProtocolError",
    "Reset",
    "Resume",
    "SetGains",
    "SetModel",
    "SetParams",
    "SetRate",
    "SetTrajectory",
    "State",
    "Step",
    "TorqueMessage",
    "alive_key",
    "bridge_alive_key",
    "check_robot_id",
    "cmd_key",
    "counts_key",
    "dac_key",
    "decode_command",
    "decode_info",
    "decode_reply",
    "encode_fleet_state",
    "encode_reply",
    "encode_states",
    "error_reply",
    "fleet_state_key",
    "hw_schemas_markdown",
    "info_key",
    "ok_reply",
    "parse_key",
    "parse_payload",
    "schemas_markdown",
    "state_key",
    "torque_key",
]
