"""The wire format: bit-exact round trips, every corruption rejected with its reason, fuzzing never escapes."""

from __future__ import annotations

import struct
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drmpc.core import box
from drmpc.exchange import (
    INITIAL,
    PLAN,
    RECORD,
    AssumedPlan,
    CodecError,
    PlanCheck,
    decode_header,
    decode_plan,
    decode_tree,
    encode_plan,
    encode_tree,
    match,
)
from drmpc.run import bad_messages

FP = "cc6d50c363dfbbdc"
N = 12
BODY = box(0.4, 0.3, (-0.15, 0.0))


def _plan(step: int = 3, agent: str = "a2", seed: int = 0) -> AssumedPlan:
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(N + 1, 3)) * 3
    s = np.cumsum(rng.random(N + 1)) * 0.01
    return AssumedPlan(agent, step, X, s, BODY)


CHECK = PlanCheck(FP, N, {"a1": BODY, "a2": BODY}, 40)


def test_plan_round_trip_is_bit_exact():
    p = _plan()
    data = encode_plan(p, FP, send_time=1234.5)
    q, h = decode_plan(data, CHECK, "a2")
    assert np.array_equal(q.states, p.states) and np.array_equal(q.margins, p.margins)
    assert q.states.tobytes() == p.states.tobytes()
    assert (q.agent_id, q.step, h.step, h.send_time, h.fingerprint, h.kind) == ("a2", 3, 3, 1234.5, FP, PLAN)
    assert q.body is BODY  # the receiver's own copy of the body
    assert np.array_equal(q.hold_point, p.hold_point)
    assert len(data) == 35 + 2 + 4 + 8 * (3 * (N + 1) + (N + 1) + 2 * 4 + 2) + 2  # 539 bytes
    assert q.passage is None and q.passage_intent is None and q.commit == ()


def test_the_passage_handshake_round_trips_and_every_corruption_of_it_is_refused():
    """formulation §9.2: a request, an intent and the commitments travel with the plan, bit for bit; a flag,
    a point, an id or a length that is wrong is refused with a reason, never decoded into something else."""
    p = replace(_plan(), passage=np.array([1.25, -3.5]), passage_intent=np.array([0.5, 2.0]), commit=("a1",))
    data = encode_plan(p, FP)
    q, _ = decode_plan(data, CHECK, "a2")
    assert q.passage.tobytes() == p.passage.tobytes() and q.passage_intent.tobytes() == p.passage_intent.tobytes()
    assert q.commit == ("a1",)
    only_intent = decode_plan(encode_plan(replace(p, passage=None, commit=()), FP), CHECK, "a2")[0]
    assert only_intent.passage is None and np.array_equal(only_intent.passage_intent, p.passage_intent)
    tail = 8 * (3 * (N + 1) + (N + 1) + 2 * 4 + 2) + 4 + 35 + 2  # where the handshake starts
    assert data[tail] == 3 and data[-4] == 1  # both flags; one commitment ("a1": length 2)
    cases = {
        "flags": data[:tail] + bytes([4]) + data[tail + 1 :],
        "cut point": data[: tail + 9],
        "cut commits": data[:-1],
        "trailing": data + b"x",
        "unknown agent": encode_plan(replace(p, commit=("zz",)), FP),
        "twice": encode_plan(replace(p, commit=("a1", "a1")), FP),
        "nan point": encode_plan(replace(p, passage=np.array([np.nan, 0.0])), FP),
    }
    reasons = {}
    for name, bad in cases.items():
        with pytest.raises(CodecError) as exc:
            decode_plan(bad, CHECK, "a2")
        reasons[name] = exc.value.reason
    assert reasons == {
        "flags": "shape",
        "cut point": "truncated",
        "cut commits": "truncated",
        "trailing": "shape",
        "unknown agent": "commit",
        "twice": "commit",
        "nan point": "nonfinite",
    }
    with pytest.raises(CodecError, match="version 2 plans carry no passage handshake"):
        decode_plan(data[:4] + b"\x02" + data[5:], CHECK, "a2")  # a build from before


@pytest.mark.parametrize("kind", sorted(bad_messages(_plan(), FP, 3)))
def test_every_corruption_is_rejected_with_its_reason(kind):
    data = bad_messages(_plan(), FP, 3)[kind]
    with pytest.raises(CodecError) as exc:
        decode_plan(data, CHECK, "a2")
    expected = {"garbage": "magic", "truncated": "shape"}.get(kind, kind)
    assert exc.value.reason == expected


def test_wrong_key_negative_step_unknown_sender_and_negative_margins():
    p = _plan()
    with pytest.raises(CodecError, match="sender"):
        decode_plan(encode_plan(p, FP), CHECK, "a1")  # a2's plan under a1's key
    with pytest.raises(CodecError) as e1:
        decode_plan(encode_plan(AssumedPlan("a2", -1, p.states, p.margins, BODY), FP), CHECK, "a2")
    assert e1.value.reason == "step"
    with pytest.raises(CodecError) as e2:
        decode_plan(encode_plan(AssumedPlan("zz", 1, p.states, p.margins, BODY), FP), CHECK, "zz")
    assert e2.value.reason == "sender"
    with pytest.raises(CodecError) as e3:
        decode_plan(encode_plan(AssumedPlan("a2", 1, p.states, -p.margins - 1, BODY), FP), CHECK, "a2")
    assert e3.value.reason == "margins"
    tree = encode_tree(RECORD, FP, "a2", 1, {"x": np.zeros(3)})
    with pytest.raises(CodecError) as e4:
        decode_plan(tree, CHECK, "a2")
    assert e4.value.reason == "kind"


def test_tree_round_trip_keeps_dtypes_shapes_and_special_floats():
    tree = {
        "X": np.arange(24, dtype=float).reshape(2, 3, 4),
        "i": np.arange(5),
        "b": np.array([True, False]),
        "none": None,
        "nan": float("nan"),
        "inf": float("-inf"),
        "nested": {"list": [1, "two", 3.5, np.ones(2)], "flag": True},
        "empty": np.zeros((0, 3)),
    }
    data = encode_tree(INITIAL, FP, "recorder", 0, tree, send_time=7.0)
    out, h = decode_tree(data, FP, INITIAL)
    assert h.kind == INITIAL and h.sender == "recorder"
    assert np.array_equal(out["X"], tree["X"]) and out["X"].dtype == np.float64
    assert out["i"].dtype == np.int64 and out["b"].dtype == np.bool_
    assert out["none"] is None and np.isnan(out["nan"]) and out["inf"] == float("-inf")
    assert out["nested"]["list"][:3] == [1, "two", 3.5] and np.array_equal(out["nested"]["list"][3], np.ones(2))
    assert out["empty"].shape == (0, 3)
    with pytest.raises(CodecError) as exc:
        decode_tree(data, "0" * 16)
    assert exc.value.reason == "fingerprint"
    with pytest.raises(CodecError):
        decode_tree(data, FP, RECORD)
    with pytest.raises(CodecError):
        decode_tree(data + b"\x00", FP)


def test_header_checks():
    data = encode_plan(_plan(), FP)
    assert decode_header(data).sender == "a2"
    for bad, reason in [
        (data[:10], "truncated"),
        (b"DRMQ" + data[4:], "magic"),
        (data[:4] + b"\x07" + data[5:], "version"),
        (data[:5] + b"\x09" + data[6:], "kind"),
    ]:
        with pytest.raises(CodecError) as exc:
            decode_header(bad)
        assert exc.value.reason == reason
    nan_time = bytearray(data)
    struct.pack_into("<d", nan_time, 27, float("nan"))
    with pytest.raises(CodecError):
        decode_header(bytes(nan_time))


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=700))
def test_random_bytes_only_raise_codec_errors(data):
    for fn in (lambda: decode_plan(data, CHECK), lambda: decode_tree(data, FP), lambda: decode_header(data)):
        try:
            fn()
        except CodecError:
            pass


@settings(max_examples=400, deadline=None)
@given(st.integers(0, 520), st.integers(0, 255), st.booleans())
def test_mutated_messages_only_raise_codec_errors(pos, value, tree):
    good = encode_tree(RECORD, FP, "a1", 2, {"x": np.ones(3), "s": "ok"}) if tree else encode_plan(_plan(), FP)
    data = bytearray(good)
    data[pos % len(data)] = value
    try:
        if tree:
            decode_tree(bytes(data), FP)
        else:
            decode_plan(bytes(data), CHECK)
    except CodecError:
        pass


@settings(max_examples=200, deadline=None)
@given(st.binary(min_size=4, max_size=200))
def test_random_bodies_behind_a_valid_header_only_raise_codec_errors(tail):
    head = encode_tree(RECORD, FP, "a1", 2, {})[:37]
    for extra in (tail, struct.pack("<I", len(tail)) + tail):
        try:
            decode_tree(head + extra, FP)
        except CodecError:
            pass


def test_key_matching():
    assert match("agent/*/plan", "agent/a1/plan") and not match("agent/*/plan", "agent/a1/record")
    assert match("**", "a/b/c") and match("agent/**", "agent/a1/plan") and not match("initial/*", "initial/a/b")


def test_hold_point_travels_and_old_versions_are_refused_with_the_reason():
    p = _plan()
    held = AssumedPlan(p.agent_id, p.step, p.states, p.margins, p.body, np.array([1.25, -0.5]))
    q, _ = decode_plan(encode_plan(held, FP), CHECK, "a2")
    assert q.hold_point.tolist() == [1.25, -0.5] and q.hold_spread == 0.0
    # a plan built without a hold point announces its last head point
    q, _ = decode_plan(encode_plan(p, FP), CHECK, "a2")
    assert np.array_equal(q.hold_point, p.states[-1, :2])
    old = bytearray(encode_plan(held, FP))
    old[4] = 1
    with pytest.raises(CodecError) as exc:
        decode_plan(bytes(old), CHECK, "a2")
    assert exc.value.reason == "version" and "no hold point" in str(exc.value)
