"""Exchange: how plans travel between agents (assumed plans, the codec, in-memory and Zenoh buses, security
configuration)."""

from __future__ import annotations

from .bus import PlanBus, check_run_id, initial_topic, match, plan_topic, record_topic
from .codec import (
    INITIAL,
    KINDS,
    MAGIC,
    MAX_HORIZON,
    MAX_ID,
    MAX_TREE_BYTES,
    MAX_VERTICES,
    PLAN,
    RECORD,
    VERSION,
    CodecError,
    Header,
    PlanCheck,
    decode_header,
    decode_plan,
    decode_tree,
    encode_plan,
    encode_tree,
)
from .memory import MemoryBus, MemoryHub
from .plan import AssumedPlan, cover, reach_per_step
from .security import MESSAGES, acl_rules, config_for, make_pki, tls_transport, write_configs
from .zenoh import ZenohBus, make_config, require_zenoh

__all__ = [
    "AssumedPlan",
    "cover",
    "CodecError",
    "Header",
    "INITIAL",
    "KINDS",
    "MAGIC",
    "MAX_HORIZON",
    "MAX_ID",
    "MAX_TREE_BYTES",
    "MAX_VERTICES",
    "MESSAGES",
    "MemoryBus",
    "MemoryHub",
    "PLAN",
    "PlanBus",
    "PlanCheck",
    "RECORD",
    "VERSION",
    "ZenohBus",
    "acl_rules",
    "check_run_id",
    "config_for",
    "decode_header",
    "decode_plan",
    "decode_tree",
    "encode_plan",
    "encode_tree",
    "initial_topic",
    "make_config",
    "make_pki",
    "match",
    "plan_topic",
    "reach_per_step",
    "record_topic",
    "require_zenoh",
    "tls_transport",
    "write_configs",
]
