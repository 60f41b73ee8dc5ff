"""What an rmw_zenoh subscription (and publisher) does, re-implemented from rmw_zenoh's documented behaviour,
independently of drmpc.ros: the tests receive drmpc's topics through it as a ROS 2 node on rmw_zenoh would.

From rmw_zenoh's docs/design.md and sources (liveliness_utils.cpp, qos.cpp, attachment_helpers.cpp,
rmw_subscription_data.cpp, rmw_publisher_data.cpp):

* graph: liveliness tokens under ``@ros2_lv/<domain>/**`` (history on: tokens declared before we came too),
  ``@ros2_lv/<domain>/<zid>/<nid>/<id>/<NN|MP|MS|SS|SC>/<enclave>/<ns>/<node>[/<topic>/<type>/<hash>/<qos>]``,
  no empty chunk, ``%`` standing for ``/``, a QoS chunk of six ``:``-separated fields;
* a subscription declares the key ``<domain>/<topic without leading slash>/<type>/<hash>`` of *its own* type
  (the DDS type name ``pkg::msg::dds_::Type_`` and rosidl's RIHS01 hash, here rosbags'), and a transient
  local one an advanced subscriber that fetches the publishers' caches;
* a sample without an attachment is dropped ("Unable to obtain attachment"); the attachment is zenoh-ext
  serialised: int64 sequence number, int64 source timestamp, then the 16-byte GID as a sequence (length 16
  as one LEB128 byte, then the bytes);
* the payload is CDR with its encapsulation header, deserialised by the type support (here rosbags).
"""

from __future__ import annotations

import json
import struct
import threading
import time
from collections import Counter, defaultdict
from typing import Any

import zenoh
from rosbags.typesys import Stores, get_typestore

TS = get_typestore(Stores.ROS2_JAZZY)
KINDS = {"NN", "MP", "MS", "SS", "SC"}


def router(endpoint: str) -> Any:
    """An in-process Zenoh router (what ``ros2 run rmw_zenoh_cpp rmw_zenohd`` runs) on ``endpoint``."""
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"router"')
    cfg.insert_json5("listen/endpoints", json.dumps([endpoint]))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(cfg)


def dds_name(msgtype: str) -> str:
    pkg, sub, name = msgtype.split("/")
    return f"{pkg}::{sub}::dds_::{name}_"


def parse_token(key: str) -> dict[str, Any] | None:
    """An entity from a liveliness token (Entity::make(keyexpr)), or None when rmw_zenoh would reject it."""
    parts = key.split("/")
    if len(parts) < 9 or any(not p for p in parts) or parts[0] != "@ros2_lv" or parts[5] not in KINDS:
        return None
    ent = {
        "domain": int(parts[1]),
        "zid": parts[2],
        "nid": parts[3],
        "id": parts[4],
        "kind": parts[5],
        "enclave": parts[6].replace("%", "/"),
        "namespace": parts[7].replace("%", "/"),
        "node": parts[8].replace("%", "/"),
    }
    if ent["kind"] != "NN":
        if len(parts) < 13:
            return None
        qos = parts[12].split(":")
        if len(qos) < 6 or len(qos[2].split(",")) < 2 or len(qos[5].split(",")) < 3:
            return None
        depth = qos[2].split(",")[1]
        ent.update(
            topic=parts[9].replace("%", "/"),
            type=parts[10].replace("%", "/"),
            hash=parts[11].replace("%", "/"),
            qos=parts[12],
            reliability=int(qos[0]) if qos[0] else 1,
            durability=int(qos[1]) if qos[1] else 2,
            depth=int(depth) if depth else 42,
        )
    return ent


class RmwListener:
    """A ROS 2 process on rmw_zenoh: a peer connected to the router, its graph cache, subscriptions."""

    def __init__(self, endpoint: str | None, domain: int = 0, config: str | None = None) -> None:
        """A session connected to the router at ``endpoint``, or configured by the file ``config``
        (what ``ZENOH_SESSION_CONFIG_URI`` gives rmw_zenoh)."""
        if config is not None:
            cfg = zenoh.Config.from_file(str(config))
        else:
            cfg = zenoh.Config()
            cfg.insert_json5("mode", '"peer"')
            cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
            cfg.insert_json5("listen/endpoints", json.dumps(["tcp/127.0.0.1:0"]))
            cfg.insert_json5("scouting/multicast/enabled", "false")
        cfg.insert_json5("timestamping/enabled", "true")
        self.session = zenoh.open(cfg)
        self.zid = str(self.session.info.zid())
        self.domain = domain
        self.lock = threading.Lock()
        self.graph: dict[str, dict[str, Any]] = {}
        self.seen: dict[str, dict[str, Any]] = {}  # every entity ever announced (the graph forgets the gone)
        self.rejected_tokens: list[str] = []
        self.samples: dict[str, list[dict[str, Any]]] = defaultdict(list)
        self.no_attachment: Counter[str] = Counter()
        self.bad_attachment: Counter[str] = Counter()
        self.keys: dict[str, str] = {}
        self._keep: list[Any] = []
        self._ids = 0
        self._keep.append(self.session.liveliness().declare_token(f"@ros2_lv/{domain}/{self.zid}/0/0/NN/%/%/listener"))
        self._keep.append(
            self.session.liveliness().declare_subscriber(f"@ros2_lv/{domain}/**", self._on_token, history=True)
        )

    def _on_token(self, sample: Any) -> None:
        key = str(sample.key_expr)
        with self.lock:
            if sample.kind == zenoh.SampleKind.PUT:
                ent = parse_token(key)
                if ent is None:
                    self.rejected_tokens.append(key)
                else:
                    self.graph[key] = self.seen[key] = ent
            else:
                self.graph.pop(key, None)

    def key(self, topic: str, msgtype: str) -> str:
        return f"{self.domain}/{topic.strip('/')}/{dds_name(msgtype)}/{TS.hash_rihs01(msgtype)}"

    def subscribe(self, topic: str, msgtype: str, latched: bool = False) -> None:
        """A subscription of ``msgtype`` on ``topic`` (depth 10; transient local when ``latched``)."""
        key = self.key(topic, msgtype)
        self.keys[topic] = key

        def on_sample(sample: Any) -> None:
            att = sample.attachment
            if att is None:
                with self.lock:
                    self.no_attachment[topic] += 1
                return
            raw = att.to_bytes()
            if len(raw) != 33 or raw[16] != 16:
                with self.lock:
                    self.bad_attachment[topic] += 1
                return
            seq, ts = struct.unpack_from("<qq", raw)
            data = sample.payload.to_bytes()
            assert data[:4] == b"\x00\x01\x00\x00", data[:4]
            msg = TS.deserialize_cdr(data, msgtype)
            with self.lock:
                self.samples[topic].append({"seq": seq, "ts": ts, "gid": raw[17:], "msg": msg})

        if latched:
            hist = zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=1)
            sub = zenoh.ext.declare_advanced_subscriber(self.session, key, on_sample, history=hist)
        else:
            sub = self.session.declare_subscriber(key, on_sample)
        self._keep.append(sub)
        self._ids += 1
        qos = ":1:,1:,:,:,," if latched else "::,10:,:,:,,"
        tok = (
            f"@ros2_lv/{self.domain}/{self.zid}/0/{self._ids}/MS/%/%/listener/{topic.replace('/', '%')}/"
            f"{dds_name(msgtype)}/{TS.hash_rihs01(msgtype)}/{qos}"
        )
        self._keep.append(self.session.liveliness().declare_token(tok))

    def publisher(self, topic: str, msgtype: str) -> Any:
        """A publisher (depth 10) on ``topic``: returns ``put(msg_or_bytes, attachment=True)``."""
        key = self.key(topic, msgtype)
        self._ids += 1
        tok = (
            f"@ros2_lv/{self.domain}/{self.zid}/0/{self._ids}/MP/%/%/listener/{topic.replace('/', '%')}/"
            f"{dds_name(msgtype)}/{TS.hash_rihs01(msgtype)}/::,10:,:,:,,"
        )
        gid = (self._ids.to_bytes(2, "little") + self.zid.encode())[:16].ljust(16, b"\0")
        pub = self.session.declare_publisher(key, reliability=zenoh.Reliability.RELIABLE)
        self._keep += [pub, self.session.liveliness().declare_token(tok)]
        seq = [0]

        def put(msg: Any, attachment: bool = True) -> None:
            data = msg if isinstance(msg, bytes) else bytes(TS.serialize_cdr(msg, msgtype))
            seq[0] += 1
            att = struct.pack("<qqB", seq[0], time.time_ns(), 16) + gid
            pub.put(data, attachment=att if attachment else None)

        return put

    def entities(self, kind: str, ever: bool = False) -> dict[str, dict[str, Any]]:
        """Topic (or node name for NN) -> the entity of that kind in the graph (``ever``: also the gone)."""
        with self.lock:
            src = self.seen if ever else self.graph
            return {e.get("topic", e["namespace"] + "/" + e["node"]): e for e in src.values() if e["kind"] == kind}

    def wait(self, cond: Any, timeout: float) -> bool:
        t_end = time.time() + timeout
        while time.time() < t_end:
            with self.lock:
                if cond():
                    return True
            time.sleep(0.02)
        with self.lock:
            return bool(cond())

    def close(self) -> None:
        self.session.close()
