"""The wire format of the distributed runtime: compact, versioned, no pickle.

Every message starts with the same little-endian header::

    magic b"DRMP" | version u8 | kind u8 | fingerprint 16 ASCII bytes | id length u8 | step i32 | send time f64
    | sender id (UTF-8, 1..64 bytes)

``fingerprint`` is :meth:`Scenario.fingerprint` (agents of different set-ups never mix), ``step`` the
closed-loop step the message is for, ``send time`` the sender's wall clock (seconds since the epoch).

* ``PLAN`` (an :class:`~drmpc.exchange.plan.AssumedPlan`): ``N u16 | vertices u16`` then float64 arrays: assumed states
  ``(N+1, 3)``, announced margins ``(N+1,)``, body vertices ``(V, 2)`` (robot frame), the hold point ``(2,)``;
  then the passage handshake (docs/formulation.md §9.2): ``flags u8`` (bit 0: a passage request follows, bit 1:
  a passage intent follows; other bits 0), the request's point ``(2,)`` f64 and the intent's point ``(2,)`` f64
  when flagged, ``commits u8`` and that many ``id length u8 | id`` (the requesters the sender commits to).
  39 + id + 8 (4N + 6 + 2V) + 2 bytes without the handshake: 539 bytes for N = 12, a four-vertex body and a
  two-letter id.

Version 2 added the hold point, version 3 the passage handshake; an older message (a drmpc build from before)
is refused with a ``version`` error that says so.
* ``RECORD`` and ``INITIAL`` (what an agent reports each step; the t = 0 plan served to the agents): a *tree*,
  ``meta length u32 | meta JSON | arrays``. The JSON holds plain values and ``{"$a": i}`` references to the
  arrays, whose dtypes (float64, int64, bool) and shapes it lists; the arrays follow as raw little-endian bytes.

Decoding never trusts the bytes: every length, shape, dtype and number is checked, and anything wrong raises
:class:`CodecError` (a ``ValueError``) with a short ``reason`` that the runtime counts. Nothing else escapes
:func:`decode_header`, :func:`decode_plan` or :func:`decode_tree`, whatever the input.
"""

from __future__ import annotations

import json
import math
import struct
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core import Polytope
from .plan import AssumedPlan

MAGIC = b"DRMP"
VERSION = 3
#: what each older version lacks (the error a receiver gives for it)
OLD_VERSIONS = {
    1: "version 1 plans carry no hold point (a drmpc build from before the hold terminal mode)",
    2: "version 2 plans carry no passage handshake (a drmpc build from before passage steps in the runtime)",
}
PLAN, RECORD, INITIAL = 1, 2, 3
KINDS = {PLAN: "plan", RECORD: "record", INITIAL: "initial"}
MAX_ID = 64
MAX_HORIZON = 1000
MAX_VERTICES = 64
MAX_TREE_BYTES = 64 * 1024 * 1024

_HEAD = struct.Struct("<4sBB16sBid")
_PLAN = struct.Struct("<HH")
_U32 = struct.Struct("<I")
_DTYPES = {"<f8": np.dtype("<f8"), "<i8": np.dtype("<i8"), "|b1": np.dtype("|b1")}


class CodecError(ValueError):
    """A message that cannot be decoded or fails validation; ``reason`` names the check (for counters)."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(f"{reason}: {message}")
        self.reason = reason


@dataclass(frozen=True)
class Header:
    version: int
    kind: int
    fingerprint: str
    sender: str
    step: int
    send_time: float
    size: int  # header bytes (the body starts there)


def _fingerprint_bytes(fingerprint: str) -> bytes:
    fp = fingerprint.encode("ascii")
    if len(fp) != 16:
        raise ValueError(f"a scenario fingerprint has 16 characters, got {fingerprint!r}")
    return fp


def _header(kind: int, fingerprint: str, sender: str, step: int, send_time: float | None) -> bytes:
    sid = sender.encode("utf-8")
    if not 1 <= len(sid) <= MAX_ID:
        raise ValueError(f"a sender id has 1..{MAX_ID} bytes, got {sender!r}")
    t = time.time() if send_time is None else float(send_time)
    return _HEAD.pack(MAGIC, VERSION, kind, _fingerprint_bytes(fingerprint), len(sid), int(step), t) + sid


def decode_header(data: bytes) -> Header:
    """The header of any message; raises :class:`CodecError` (reasons: truncated, magic, version, kind, sender,
    fingerprint)."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise CodecError("type", f"expected bytes, got {type(data).__name__}")
    data = bytes(data)
    if len(data) < _HEAD.size:
        raise CodecError("truncated", f"{len(data)} bytes is shorter than the {_HEAD.size}-byte header")
    magic, version, kind, fp, nid, step, t = _HEAD.unpack_from(data, 0)
    if magic != MAGIC:
        raise CodecError("magic", f"not a drmpc message (magic {magic!r})")
    if version != VERSION:
        why = f" ({OLD_VERSIONS[version]})" if version in OLD_VERSIONS else ""
        raise CodecError(
            "version",
            f"schema version {version}{why}, this build reads version {VERSION}: run every process of a run with "
            "the same drmpc",
        )
    if kind not in KINDS:
        raise CodecError("kind", f"unknown message kind {kind}")
    if not 1 <= nid <= MAX_ID or len(data) < _HEAD.size + nid:
        raise CodecError("truncated", f"sender id of {nid} bytes does not fit")
    try:
        sender = data[_HEAD.size : _HEAD.size + nid].decode("utf-8")
        fingerprint = fp.decode("ascii")
    except UnicodeDecodeError as exc:
        raise CodecError("sender", f"sender id or fingerprint is not text ({exc.reason})") from None
    if not math.isfinite(t):
        raise CodecError("nonfinite", "send time is not finite")
    return Header(VERSION, kind, fingerprint, sender, int(step), float(t), _HEAD.size + nid)


# ---------------------------------------------------------------------------------------------------------
# plans


def encode_plan(plan: AssumedPlan, fingerprint: str, send_time: float | None = None) -> bytes:
    """The PLAN message of ``plan``."""
    X = np.ascontiguousarray(plan.states, dtype="<f8")
    s = np.ascontiguousarray(plan.margins, dtype="<f8")
    V = np.ascontiguousarray(plan.body.vertices, dtype="<f8")
    hp = np.ascontiguousarray(plan.hold_point, dtype="<f8").reshape(2)
    N = X.shape[0] - 1
    if X.shape != (N + 1, 3) or s.shape != (N + 1,) or V.ndim != 2 or V.shape[1] != 2:
        raise ValueError(f"plan arrays have shapes {X.shape}, {s.shape}, {V.shape}")
    head = _header(PLAN, fingerprint, plan.agent_id, plan.step, send_time)
    return head + _PLAN.pack(N, V.shape[0]) + X.tobytes() + s.tobytes() + V.tobytes() + hp.tobytes() + _handshake(plan)


def _handshake(plan: AssumedPlan) -> bytes:
    """The passage handshake's bytes of ``plan`` (flags, request, intent, commits)."""
    flags, points = 0, b""
    for bit, q in ((1, plan.passage), (2, plan.passage_intent)):
        if q is not None:
            flags |= bit
            points += np.ascontiguousarray(q, dtype="<f8").reshape(2).tobytes()
    ids = [c.encode("utf-8") for c in plan.commit]
    if len(ids) > 255 or any(not 1 <= len(c) <= MAX_ID for c in ids):
        raise ValueError(f"a plan commits to at most 255 agents with ids of 1..{MAX_ID} bytes, got {plan.commit!r}")
    return bytes([flags]) + points + bytes([len(ids)]) + b"".join(bytes([len(c)]) + c for c in ids)


def _decode_handshake(data: bytes, off: int, sender: str, agents: Any) -> tuple[Any, Any, tuple[str, ...]]:
    """(request, intent, commits) from ``data[off:]``, which must hold exactly them; CodecError otherwise."""
    if len(data) < off + 2:
        raise CodecError("shape", "no room for the passage handshake")
    flags = data[off]
    off += 1
    if flags & ~3:
        raise CodecError("shape", f"unknown passage flags {flags:#x}")
    points = []
    for bit in (1, 2):
        if not flags & bit:
            points.append(None)
            continue
        if len(data) < off + 16:
            raise CodecError("truncated", "a passage point does not fit")
        q = np.frombuffer(data, dtype="<f8", count=2, offset=off).astype(float)
        if not np.all(np.isfinite(q)):
            raise CodecError("nonfinite", "a passage point is not finite")
        points.append(q)
        off += 16
    if len(data) < off + 1:
        raise CodecError("truncated", "no room for the commitments")
    n = data[off]
    off += 1
    commits: list[str] = []
    for _ in range(n):
        if len(data) < off + 1 or not 1 <= data[off] <= MAX_ID or len(data) < off + 1 + data[off]:
            raise CodecError("truncated", "a commitment's id does not fit")
        try:
            c = data[off + 1 : off + 1 + data[off]].decode("utf-8")
        except UnicodeDecodeError:
            raise CodecError("commit", "a commitment's id is not text") from None
        off += 1 + data[off]
        if c not in agents or c == sender or c in commits:
            raise CodecError("commit", f"commitment to {c!r}: not another agent of this scenario, or twice")
        commits.append(c)
    if off != len(data):
        raise CodecError("shape", f"{len(data) - off} trailing bytes after the passage handshake")
    return points[0], points[1], tuple(commits)


@dataclass(frozen=True)
class PlanCheck:
    """What a receiver expects of a plan: the run's fingerprint and horizon, every agent's body vertices, and
    the range of plausible step numbers ``[0, steps]``."""

    fingerprint: str
    horizon: int
    bodies: dict[str, Polytope]
    steps: int


def decode_plan(data: bytes, check: PlanCheck, key_sender: str | None = None) -> tuple[AssumedPlan, Header]:
    """Decode and validate a PLAN message. ``key_sender``: the agent id in the key it arrived under, which the
    header's sender must equal. The plan's body is the receiver's own copy of the sender's body (the
    message's vertices must equal it exactly). Raises :class:`CodecError` (reasons: the header's, fingerprint,
    kind, sender, step, shape, nonfinite, margins, body, commit).

    These are the checks of the format; what a receiver can check further against the scenario (the step it
    is at, the sender's margins s_j(k), the workspace's reach, one step's motion, compatibility with the
    sender's previous plan) is done by the runtime's inbox (``drmpc.run.distributed.inbox``)."""
    h = decode_header(data)
    data = bytes(data)
    if h.kind != PLAN:
        raise CodecError("kind", f"expected a plan, got a {KINDS[h.kind]}")
    if h.fingerprint != check.fingerprint:
        raise CodecError("fingerprint", f"scenario fingerprint {h.fingerprint!r}, this run is {check.fingerprint!r}")
    if key_sender is not None and h.sender != key_sender:
        raise CodecError("sender", f"sender {h.sender!r} published under the key of {key_sender!r}")
    body = check.bodies.get(h.sender)
    if body is None:
        raise CodecError("sender", f"{h.sender!r} is not an agent of this scenario")
    if not 0 <= h.step <= check.steps:
        raise CodecError("step", f"step {h.step} outside 0..{check.steps}")
    if len(data) < h.size + _PLAN.size:
        raise CodecError("truncated", "no room for the plan's sizes")
    N, nv = _PLAN.unpack_from(data, h.size)
    if N != check.horizon:
        raise CodecError("shape", f"horizon {N}, this run has N = {check.horizon}")
    if not 3 <= nv <= MAX_VERTICES:
        raise CodecError("shape", f"{nv} body vertices")
    n_float = 3 * (N + 1) + (N + 1) + 2 * nv + 2
    off = h.size + _PLAN.size
    if len(data) < off + 8 * n_float + 2:
        raise CodecError(
            "shape", f"{len(data)} bytes, a plan of N = {N} with {nv} vertices has at least {off + 8 * n_float + 2}"
        )
    arr = np.frombuffer(data, dtype="<f8", count=n_float, offset=off).astype(float)
    if not np.all(np.isfinite(arr)):
        raise CodecError("nonfinite", "the plan holds NaN or infinite values")
    X = arr[: 3 * (N + 1)].reshape(N + 1, 3)
    s = arr[3 * (N + 1) : 4 * (N + 1)].copy()
    V = arr[4 * (N + 1) : 4 * (N + 1) + 2 * nv].reshape(nv, 2)
    hp = arr[-2:].copy()
    if np.any(s < 0):
        raise CodecError("margins", "negative announced margins")
    if V.shape != body.vertices.shape or not np.array_equal(V, body.vertices):
        raise CodecError("body", f"the body of {h.sender!r} differs from the scenario's")
    passage, intent, commits = _decode_handshake(data, off + 8 * n_float, h.sender, check.bodies)
    plan = AssumedPlan(h.sender, h.step, X.copy(), s, body, hp, passage=passage, passage_intent=intent, commit=commits)
    return plan, h


# ---------------------------------------------------------------------------------------------------------
# trees: records and initial plans


def _flatten(value: Any, arrays: list[np.ndarray], depth: int = 0) -> Any:
    if depth > 32:
        raise ValueError("tree too deep")
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return int(value)
    if isinstance(value, (float, np.floating)):
        x = float(value)
        return x if math.isfinite(x) else {"$f": repr(x)}
    if isinstance(value, np.ndarray):
        a = np.asarray(value)
        if a.dtype.kind == "f":
            a = a.astype("<f8")
        elif a.dtype.kind in "iu":
            a = a.astype("<i8")
        elif a.dtype.kind == "b":
            a = a.astype("|b1")
        else:
            raise ValueError(f"arrays of dtype {a.dtype} are not encodable")
        arrays.append(np.ascontiguousarray(a))
        return {"$a": len(arrays) - 1}
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str) or k.startswith("$"):
                raise ValueError(f"tree keys are strings not starting with '$', got {k!r}")
            out[k] = _flatten(v, arrays, depth + 1)
        return out
    if isinstance(value, (list, tuple)):
        return [_flatten(v, arrays, depth + 1) for v in value]
    raise ValueError(f"{type(value).__name__} is not encodable")


def encode_tree(
    kind: int, fingerprint: str, sender: str, step: int, tree: dict[str, Any], send_time: float | None = None
) -> bytes:
    """A RECORD or INITIAL message holding ``tree``: dicts with string keys, lists, str, int, float (also
    non-finite), bool, None and numpy arrays (float, int, bool)."""
    if kind not in (RECORD, INITIAL):
        raise ValueError("trees travel as RECORD or INITIAL messages")
    arrays: list[np.ndarray] = []
    doc = _flatten(tree, arrays)
    meta = {"tree": doc, "arrays": [{"dtype": a.dtype.str, "shape": list(a.shape)} for a in arrays]}
    mj = json.dumps(meta, separators=(",", ":"), allow_nan=False).encode("utf-8")
    head = _header(kind, fingerprint, sender, step, send_time)
    return head + _U32.pack(len(mj)) + mj + b"".join(a.tobytes() for a in arrays)


def _rebuild(doc: Any, arrays: list[np.ndarray], depth: int = 0) -> Any:
    if depth > 32:
        raise CodecError("tree", "tree too deep")
    if doc is None or isinstance(doc, (bool, str, int, float)):
        return doc
    if isinstance(doc, list):
        return [_rebuild(v, arrays, depth + 1) for v in doc]
    if isinstance(doc, dict):
        if set(doc) == {"$a"}:
            i = doc["$a"]
            if not isinstance(i, int) or isinstance(i, bool) or not 0 <= i < len(arrays):
                raise CodecError("tree", f"bad array reference {i!r}")
            return arrays[i]
        if set(doc) == {"$f"}:
            if doc["$f"] not in ("nan", "inf", "-inf"):
                raise CodecError("tree", f"bad float {doc['$f']!r}")
            return float(doc["$f"])
        out = {}
        for k, v in doc.items():
            if k.startswith("$"):
                raise CodecError("tree", f"bad key {k!r}")
            out[k] = _rebuild(v, arrays, depth + 1)
        return out
    raise CodecError("tree", f"unexpected {type(doc).__name__}")


def decode_tree(data: bytes, fingerprint: str, kind: int | None = None) -> tuple[dict[str, Any], Header]:
    """Decode a RECORD or INITIAL message (of ``kind`` when given) of the run ``fingerprint``."""
    h = decode_header(data)
    data = bytes(data)
    if h.kind not in (RECORD, INITIAL) or (kind is not None and h.kind != kind):
        raise CodecError("kind", f"unexpected {KINDS[h.kind]} message")
    if h.fingerprint != fingerprint:
        raise CodecError("fingerprint", f"scenario fingerprint {h.fingerprint!r}, this run is {fingerprint!r}")
    if len(data) > MAX_TREE_BYTES:
        raise CodecError("length", f"{len(data)} bytes")
    off = h.size
    if len(data) < off + 4:
        raise CodecError("truncated", "no room for the meta length")
    (n,) = _U32.unpack_from(data, off)
    off += 4
    if len(data) < off + n:
        raise CodecError("truncated", "meta longer than the message")
    try:
        meta = json.loads(data[off : off + n].decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise CodecError("tree", f"meta is not JSON ({type(exc).__name__})") from None
    off += n
    if not isinstance(meta, dict) or set(meta) != {"tree", "arrays"} or not isinstance(meta["arrays"], list):
        raise CodecError("tree", "meta must be {tree, arrays}")
    arrays: list[np.ndarray] = []
    for spec in meta["arrays"]:
        if not isinstance(spec, dict) or spec.get("dtype") not in _DTYPES or not isinstance(spec.get("shape"), list):
            raise CodecError("tree", f"bad array spec {str(spec)[:60]}")
        shape = spec["shape"]
        if len(shape) > 8 or not all(isinstance(d, int) and not isinstance(d, bool) and 0 <= d < 2**31 for d in shape):
            raise CodecError("shape", f"bad shape {str(shape)[:60]}")
        dt = _DTYPES[spec["dtype"]]
        count = math.prod(shape)
        nbytes = count * dt.itemsize
        if off + nbytes > len(data):
            raise CodecError("truncated", "arrays longer than the message")
        arrays.append(np.frombuffer(data, dtype=dt, count=count, offset=off).reshape(shape).copy())
        off += nbytes
    if off != len(data):
        raise CodecError("length", f"{len(data) - off} trailing bytes")
    tree = _rebuild(meta["tree"], arrays)
    if not isinstance(tree, dict):
        raise CodecError("tree", "the tree must be a mapping")
    return tree, h
