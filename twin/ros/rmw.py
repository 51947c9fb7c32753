"""rmw_zenoh's wire format: how a ROS 2 node on Zenoh names its data, announces itself and
stamps what it publishes, so ``ros2 topic list`` and subscribers on an rmw_zenoh machine see the
twin's topics (ROS 2 Jazzy and later with ``RMW_IMPLEMENTATION=rmw_zenoh_cpp``).

Followed from the sources of ros2/rmw_zenoh (docs/ros2.md names the commits):

- data key expression of a topic: ``<domain>/<topic without its outer slashes>/<DDS type
  name>/<type hash>``, e.g. ``0/robot0/odom/nav_msgs::msg::dds_::Odometry_/RIHS01_<hex>``;
- liveliness token of an entity: ``@ros2_lv/<domain>/<session zid>/<node id>/<entity
  id>/<kind>/<enclave>/<namespace>/<node name>`` and, for a publisher (``MP``) or a subscription
  (``MS``), ``/<topic>/<DDS type name>/<type hash>/<QoS>``; a node is ``NN``; names are
  *mangled*: every ``/`` becomes ``%`` (so ``/robot0`` is ``%robot0`` and the root ``%``);
- the QoS part: reliability, durability, history kind ``,`` depth, deadline s ``,`` ns,
  lifespan s ``,`` ns, liveliness kind ``,`` lease s ``,`` ns, the groups joined by ``:``, each
  value written only where it differs from rmw_zenoh's default (reliable, volatile, keep last
  42, durations unset, automatic liveliness), e.g. ``::,10:,:,:,,`` for keep last 10;
- the session id as rmw_zenoh prints it: the id's bytes from the most significant, each in hex
  without a leading zero;
- the publisher's GID: XXH3-128 of its liveliness key, the low 64 bits then the high 64 bits,
  little endian (16 bytes);
- every publication's attachment, in Zenoh's serialization (``zenoh.ext``): the sequence
  number (int64, from 1), the source timestamp (int64 ns since the Unix epoch), then the GID
  (a sequence of 16 bytes).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import xxhash
import zenoh
import zenoh.ext

from twin.ros.messages import dds_type_name, type_hash

__all__ = [
    "ADMIN_SPACE",
    "DEFAULT_QOS",
    "Attachment",
    "Entity",
    "QoS",
    "demangle",
    "gid",
    "mangle",
    "topic_key",
    "zid_string",
]

ADMIN_SPACE = "@ros2_lv"

# rmw's enums (rmw/types.h)
RELIABLE, BEST_EFFORT = 1, 2
TRANSIENT_LOCAL, VOLATILE = 1, 2
KEEP_LAST, KEEP_ALL = 1, 2
AUTOMATIC = 1


def mangle(name: str) -> str:
    return name.replace("/", "%")


def demangle(name: str) -> str:
    return name.replace("%", "/")


def topic_key(domain: int, topic: str, typename: str) -> str:
    """The data key expression of ``topic`` (a ROS name, e.g. ``/robot0/odom``) of type ``typename``."""
    return f"{domain}/{topic.strip('/')}/{dds_type_name(typename)}/{type_hash(typename)}"


def zid_string(zid: object) -> str:
    """A Zenoh session id (as ``str(session.info.zid())`` prints it) the way rmw_zenoh writes it
    into liveliness tokens: its bytes from the most significant, each without a leading zero."""
    value = int(str(zid), 16)
    return "".join(format(b, "x") for b in value.to_bytes(16, "big"))


def gid(liveliness_key: str) -> bytes:
    """The 16-byte GID rmw_zenoh gives the entity with this liveliness key."""
    value = xxhash.xxh3_128(liveliness_key.encode()).intdigest()
    return (value & (2**64 - 1)).to_bytes(8, "little") + (value >> 64).to_bytes(8, "little")


@dataclass(frozen=True)
class QoS:
    """A ROS 2 QoS profile, as rmw_zenoh writes it into a liveliness token (durations as (s, ns))."""

    reliability: int = RELIABLE
    durability: int = VOLATILE
    history: int = KEEP_LAST
    depth: int = 42
    deadline: tuple[int, int] = (0, 0)
    lifespan: tuple[int, int] = (0, 0)
    liveliness: int = AUTOMATIC
    lease: tuple[int, int] = (0, 0)

    def __str__(self) -> str:
        d = DEFAULT_QOS

        def part(value: object, default: object) -> str:
            return "" if value == default else str(value)

        return ":".join([
            part(self.reliability, d.reliability),
            part(self.durability, d.durability),
            f"{part(self.history, d.history)},{part(self.depth, d.depth)}",
            ",".join(part(v, dv) for v, dv in zip(self.deadline, d.deadline, strict=True)),
            ",".join(part(v, dv) for v, dv in zip(self.lifespan, d.lifespan, strict=True)),
            ",".join([part(self.liveliness, d.liveliness),
                      *(part(v, dv) for v, dv in zip(self.lease, d.lease, strict=True))]),
        ])

    @classmethod
    def parse(cls, text: str) -> QoS:
        """The profile a token's QoS part names (ValueError if it is not one)."""
        groups = text.split(":")
        if len(groups) != 6:
            raise ValueError(f"QoS {text!r}: 6 groups separated by ':' expected")
        d = DEFAULT_QOS

        def value(s: str, default: int) -> int:
            return default if s == "" else int(s)

        def pair(s: str, default: tuple[int, int]) -> tuple[int, int]:
            a, b = s.split(",")
            return value(a, default[0]), value(b, default[1])

        history, depth = groups[2].split(",")
        kind, lease_s, lease_ns = groups[5].split(",")
        return cls(reliability=value(groups[0], d.reliability), durability=value(groups[1], d.durability),
                   history=value(history, d.history), depth=value(depth, d.depth),
                   deadline=pair(groups[3], d.deadline), lifespan=pair(groups[4], d.lifespan),
                   liveliness=value(kind, d.liveliness),
                   lease=(value(lease_s, d.lease[0]), value(lease_ns, d.lease[1])))


DEFAULT_QOS = QoS()
"""rmw_zenoh's default profile (rmw_zenoh_cpp/src/detail/qos.cpp; volatile since its releases of
2025, where the commit of 2024 had transient local: tokens captured from ROS 2 Jazzy write
``::,10:,:,:,,`` for a volatile keep-last-10 topic and ``:1:,1:,:,:,,`` for ``/tf_static``)."""


@dataclass(frozen=True)
class Entity:
    """A node (``NN``), publisher (``MP``) or subscription (``MS``) as its liveliness token names it."""

    domain: int
    zid: str
    node_id: int
    entity_id: int
    kind: str
    namespace: str
    node: str
    enclave: str = "/"
    topic: str | None = None
    typename: str | None = None  # the ROS name, e.g. nav_msgs/msg/Odometry
    qos: QoS = field(default_factory=QoS)

    @property
    def key(self) -> str:
        parts = [ADMIN_SPACE, str(self.domain), self.zid, str(self.node_id), str(self.entity_id), self.kind,
                 mangle(self.enclave), mangle(self.namespace), mangle(self.node)]
        if self.kind != "NN":
            assert self.topic is not None and self.typename is not None
            parts += [mangle(self.topic), dds_type_name(self.typename), type_hash(self.typename), str(self.qos)]
        return "/".join(parts)

    @property
    def gid(self) -> bytes:
        return gid(self.key)

    @classmethod
    def parse(cls, key: str) -> Entity:
        """The entity of a liveliness token (ValueError if it is not one of rmw_zenoh's)."""
        parts = key.split("/")
        if len(parts) not in (9, 13) or parts[0] != ADMIN_SPACE or parts[5] not in ("NN", "MP", "MS", "SS", "SC"):
            raise ValueError(f"not an rmw_zenoh liveliness token: {key!r}")
        entity = cls(domain=int(parts[1]), zid=parts[2], node_id=int(parts[3]), entity_id=int(parts[4]),
                     kind=parts[5], enclave=demangle(parts[6]), namespace=demangle(parts[7]), node=demangle(parts[8]))
        if len(parts) == 13:
            words = parts[10].split("::")
            if len(words) != 4 or words[2] != "dds_" or not words[3].endswith("_"):
                raise ValueError(f"{key!r}: {parts[10]!r} is not a DDS type name")
            entity = replace(entity, topic=demangle(parts[9]), typename=f"{words[0]}/{words[1]}/{words[3][:-1]}",
                             qos=QoS.parse(parts[12]))
            if type_hash(entity.typename) != parts[11]:
                raise ValueError(f"{key!r}: type hash {parts[11]} is not that of {entity.typename}")
        return entity


@dataclass(frozen=True)
class Attachment:
    """What rmw_zenoh attaches to every publication."""

    sequence_number: int
    source_timestamp: int  # ns since the Unix epoch
    gid: bytes

    def to_bytes(self) -> bytes:
        return zenoh.ext.z_serialize((zenoh.ext.Int64(self.sequence_number), zenoh.ext.Int64(self.source_timestamp),
                                      self.gid)).to_bytes()

    @classmethod
    def parse(cls, raw: bytes) -> Attachment:
        """ValueError if ``raw`` is not such an attachment."""
        try:
            seq, ts, source = zenoh.ext.z_deserialize(tuple[zenoh.ext.Int64, zenoh.ext.Int64, bytes],
                                                     zenoh.ZBytes(raw))
        except zenoh.ext.ZDeserializeError as exc:
            raise ValueError(f"not an rmw_zenoh attachment: {exc}") from None
        if len(source) != 16:
            raise ValueError(f"attachment GID of {len(source)} bytes, not 16")
        return cls(int(seq), int(ts), bytes(source))
