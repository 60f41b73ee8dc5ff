"""rmw_zenoh's wire format, byte for byte: data keys, liveliness tokens, QoS chunks, the sample attachment.

What a ROS 2 node on ``rmw_zenoh_cpp`` (Jazzy, Kilted) needs to see a publisher, and to take its samples, as
rmw_zenoh's design document (``docs/design.md``) and sources (``liveliness_utils.cpp``, ``qos.cpp``,
``attachment_helpers.cpp``, ``rmw_publisher_data.cpp``, ``rmw_subscription_data.cpp``) define it:

* data key ``<domain>/<topic without the leading slash>/<pkg>::msg::dds_::<Type>_/RIHS01_<64 hex>``: a
  subscriber declares exactly this key for its own type, so the name and the REP-2016 type hash must match;
* liveliness token ``@ros2_lv/<domain>/<zid>/<node id>/<entity id>/<NN|MP|MS>/<enclave>/<namespace>/<node>``
  and, for publishers and subscriptions, ``/<topic>/<type>/<hash>/<qos>``, every ``/`` inside a name mangled
  to ``%`` (an empty namespace or enclave is ``%``); the graph (``ros2 topic list``, RViz) is built from these;
* the QoS chunk: ``reliability:durability:history,depth:deadline_s,deadline_ns:lifespan_s,lifespan_ns:
  liveliness,lease_s,lease_ns``, each field empty when it equals rmw_zenoh's default (reliable, volatile,
  keep last, depth 42, infinite durations, automatic liveliness): depth 10 is ``::,10:,:,:,,``;
* every sample carries a 33-byte attachment (zenoh-ext serialisation): int64 sequence number (from 1 per
  publisher), int64 source time in ns, the length 16 as one LEB128 byte (``0x10``), the 16-byte GID.
  rmw_zenoh's subscriber drops a sample without one.

An entity's GID is rmw_zenoh's: the XXH3-128 hash of its token (:mod:`drmpc.ros.xxh3`). A subscriber copies
the attachment's GID into ``message_info.publisher_gid`` and tracks sequence gaps per GID; the graph reports
the hash of the token as ``endpoint_gid``; with the same hash the two agree, as for a publisher on rmw_zenoh.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from .xxh3 import gid

#: the hermetic admin space of rmw_zenoh's liveliness tokens
ADMIN_SPACE = "@ros2_lv"
NODE, PUBLISHER, SUBSCRIPTION = "NN", "MP", "MS"
ATTACHMENT_SIZE = 33
GID_SIZE = 16

# rmw's enum values (rmw/types.h)
RELIABLE, BEST_EFFORT = 1, 2
TRANSIENT_LOCAL, VOLATILE = 1, 2
KEEP_LAST, KEEP_ALL = 1, 2
AUTOMATIC = 1
#: rmw_zenoh's defaults (qos.cpp): a field equal to its default is left empty in the QoS chunk
DEFAULT_DEPTH = 42


@dataclass(frozen=True)
class Qos:
    """The QoS of one endpoint, in rmw's enum values (durations: infinite unless given)."""

    depth: int = 10
    reliability: int = RELIABLE
    durability: int = VOLATILE
    history: int = KEEP_LAST

    @property
    def latched(self) -> bool:
        return self.durability == TRANSIENT_LOCAL


#: a sensor-style stream (``rclcpp::QoS(10)``) and a latched topic (transient local, depth 1)
STREAM = Qos()
LATCHED = Qos(depth=1, durability=TRANSIENT_LOCAL)


def qos_chunk(qos: Qos) -> str:
    """The QoS part of a liveliness token as ``qos_to_keyexpr`` writes it (durations left infinite)."""
    rel = "" if qos.reliability == RELIABLE else str(qos.reliability)
    dur = "" if qos.durability == VOLATILE else str(qos.durability)
    hist = "" if qos.history == KEEP_LAST else str(qos.history)
    depth = "" if qos.depth == DEFAULT_DEPTH else str(qos.depth)
    return f"{rel}:{dur}:{hist},{depth}:,:,:,,"


def mangle(name: str) -> str:
    """``/`` to ``%`` (rmw_zenoh's ``mangle_name``); an empty name becomes ``%`` as rcl's ``/`` would."""
    return (name or "/").replace("/", "%")


def dds_type(msgtype: str) -> str:
    """``geometry_msgs/msg/PoseStamped`` -> ``geometry_msgs::msg::dds_::PoseStamped_`` (the CDR type name)."""
    pkg, kind, name = msgtype.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


def data_key(domain: int, topic: str, msgtype: str, type_hash: str) -> str:
    """The Zenoh key of a topic's samples (``TopicInfo::topic_keyexpr_``)."""
    return f"{int(domain)}/{topic.strip('/')}/{dds_type(msgtype)}/{type_hash}"


def node_token(domain: int, zid: str, node_id: int, namespace: str, node: str, enclave: str = "/") -> str:
    """The liveliness token of a node (entity id = node id)."""
    return f"{ADMIN_SPACE}/{int(domain)}/{zid}/{node_id}/{node_id}/{NODE}/{mangle(enclave)}/{mangle(namespace)}/{node}"


def entity_token(
    kind: str,
    domain: int,
    zid: str,
    node_id: int,
    entity_id: int,
    namespace: str,
    node: str,
    topic: str,
    msgtype: str,
    type_hash: str,
    qos: Qos,
    enclave: str = "/",
) -> str:
    """The liveliness token of a publisher (``MP``) or subscription (``MS``)."""
    head = f"{ADMIN_SPACE}/{int(domain)}/{zid}/{node_id}/{entity_id}/{kind}/{mangle(enclave)}/{mangle(namespace)}"
    return f"{head}/{node}/{mangle(topic)}/{dds_type(msgtype)}/{type_hash}/{qos_chunk(qos)}"


def entity_gid(token: str) -> bytes:
    """The GID of the entity of ``token``, as rmw_zenoh computes it (see the module docstring)."""
    return gid(token)


def encode_attachment(sequence: int, source_ns: int, gid: bytes) -> bytes:
    """The 33-byte attachment: ``<q`` sequence, ``<q`` source time [ns], ``0x10``, the GID."""
    if len(gid) != GID_SIZE:
        raise ValueError(f"a GID has {GID_SIZE} bytes, not {len(gid)}")
    return struct.pack("<qqB", int(sequence), int(source_ns), GID_SIZE) + bytes(gid)


def decode_attachment(data: bytes) -> tuple[int, int, bytes]:
    """``(sequence, source time ns, gid)`` from an attachment; ``ValueError`` if it is not one."""
    if len(data) != ATTACHMENT_SIZE or data[16] != GID_SIZE:
        raise ValueError(f"not an rmw_zenoh attachment ({len(data)} bytes)")
    seq, ts = struct.unpack_from("<qq", data)
    return int(seq), int(ts), bytes(data[17:])
