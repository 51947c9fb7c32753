"""The twin's wire protocol: key space, messages, validation, JSON schemas. Pure: no I/O.

Every message is declared once, as a :class:`msgspec.Struct` with its types and bounds, and
its validation, decoding and JSON schema all come from that declaration; so the server, the
client library, the viewer, the recorder and the bridge agree on it:

- :mod:`twin.protocol.keys`: the key space, built and parsed;
- :mod:`twin.protocol.wire`: decoding and encoding, errors that name the field (:class:`ProtocolError`);
- :mod:`twin.protocol.commands`: the command verbs and their payloads;
- :mod:`twin.protocol.replies`: the replies to commands;
- :mod:`twin.protocol.state`: state messages, one robot or a whole fleet;
- :mod:`twin.protocol.fleet_binary`: the fleet message in a compact binary encoding, and the
  decoder of either encoding;
- :mod:`twin.protocol.info`: the info message;
- :mod:`twin.protocol.hardware`: hardware-mode messages (D/A, counts, torques);
- :mod:`twin.protocol.estimate`: the online estimate and the twin-vs-machine residual;
- :mod:`twin.protocol.records`: what recordings hold beside the messages (a command and its reply);
- :mod:`twin.protocol.schemas`: every JSON schema, for docs/protocol.md.

Values are SI: m, rad, s, N m; frames as in docs/model.md section 1 (world Xw-Yw).
"""

from twin.protocol.commands import (
    CLOCK_VERBS,
    DEFAULT_FRAME,
    FRAMES,
    MAX_RATE,
    MAX_STEPS,
    MIN_RATE,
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
    SetVelocity,
    Step,
    decode_command,
)
from twin.protocol.estimate import ESTIMATE_NAMES, EstimateMessage
from twin.protocol.fleet_binary import FLEET_ENCODINGS, FleetHeader, decode_fleet_state, encode_fleet_state_binary
from twin.protocol.hardware import HW_STATUSES, MAX_HW_PAYLOAD, CountsMessage, DacMessage, TorqueMessage
from twin.protocol.info import Info, decode_info
from twin.protocol.keys import (
    ALIVE_ALL,
    CMD_ALL,
    ESTIMATE_ALL,
    FLEET,
    FLEET_STATE,
    FLEET_STATE_ALL,
    INFO_ALL,
    KINDS,
    PREFIX,
    STATE_ALL,
    STATE_TOPICS,
    Key,
    alive_key,
    bridge_alive_key,
    check_robot_id,
    cmd_key,
    counts_key,
    dac_key,
    estimate_key,
    fleet_state_key,
    info_key,
    parse_key,
    robot_key,
    robot_order,
    state_key,
    torque_key,
    verb_of,
)
from twin.protocol.records import CommandRecord
from twin.protocol.replies import Reply, busy_reply, decode_reply, encode_reply, error_reply, ok_reply
from twin.protocol.schemas import (
    COMMAND_RECORD_SCHEMA,
    FLEET_STATE_SCHEMA,
    HW_SCHEMAS,
    INFO_SCHEMA,
    REPLY_SCHEMA,
    SCHEMAS,
    STATE_SCHEMA,
    command_record_schema,
    hw_schemas_markdown,
    schemas_markdown,
)
from twin.protocol.state import (
    FLEET_PER_ROBOT,
    SCALARS,
    STATE_ARRAYS,
    FleetState,
    FleetStateMessage,
    State,
    encode_fleet_state,
    encode_states,
)
from twin.protocol.wire import ENCODING, MAX_PAYLOAD, SCHEMA_VERSION, ProtocolError, decode, encode, parse_payload

__all__ = [
    "ALIVE_ALL",
    "CLOCK_VERBS",
    "CMD_ALL",
    "COMMAND_RECORD_SCHEMA",
    "DEFAULT_FRAME",
    "ENCODING",
    "ESTIMATE_ALL",
    "ESTIMATE_NAMES",
    "FLEET",
    "FLEET_ENCODINGS",
    "FLEET_PER_ROBOT",
    "FLEET_STATE",
    "FLEET_STATE_ALL",
    "FLEET_STATE_SCHEMA",
    "FRAMES",
    "HW_SCHEMAS",
    "HW_STATUSES",
    "INFO_ALL",
    "INFO_SCHEMA",
    "KINDS",
    "MAX_HW_PAYLOAD",
    "MAX_PAYLOAD",
    "MAX_RATE",
    "MAX_STEPS",
    "MIN_RATE",
    "PREFIX",
    "REPLY_SCHEMA",
    "SCALARS",
    "SCHEMAS",
    "SCHEMA_VERSION",
    "STATE_ALL",
    "STATE_ARRAYS",
    "STATE_SCHEMA",
    "STATE_TOPICS",
    "VERBS",
    "Command",
    "CommandRecord",
    "CountsMessage",
    "DacMessage",
    "EstimateMessage",
    "FleetHeader",
    "FleetState",
    "FleetStateMessage",
    "Info",
    "Key",
    "Pause",
    "ProtocolError",
    "Reply",
    "Reset",
    "Resume",
    "SetGains",
    "SetModel",
    "SetParams",
    "SetRate",
    "SetTrajectory",
    "SetVelocity",
    "State",
    "Step",
    "TorqueMessage",
    "alive_key",
    "bridge_alive_key",
    "busy_reply",
    "check_robot_id",
    "cmd_key",
    "command_record_schema",
    "counts_key",
    "dac_key",
    "decode",
    "decode_command",
    "decode_fleet_state",
    "decode_info",
    "decode_reply",
    "encode",
    "encode_fleet_state",
    "encode_fleet_state_binary",
    "encode_reply",
    "encode_states",
    "error_reply",
    "estimate_key",
    "fleet_state_key",
    "hw_schemas_markdown",
    "info_key",
    "ok_reply",
    "parse_key",
    "parse_payload",
    "robot_key",
    "robot_order",
    "schemas_markdown",
    "state_key",
    "torque_key",
    "verb_of",
]
