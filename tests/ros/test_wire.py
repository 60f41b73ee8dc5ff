"""rmw_zenoh's wire format against the examples of its design document (docs/design.md of ros2/rmw_zenoh)."""

from __future__ import annotations

import math
import struct

import pytest

pytest.importorskip("rosbags", reason='needs the ros extra: pip install "drmpc[ros]"')

from drmpc.ros import messages, wire  # noqa: E402

CHATTER_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"


def test_data_keys_and_type_hashes_match_the_design_document():
    assert messages.type_hash("std_msgs/msg/String") == CHATTER_HASH  # rosbags computes rosidl's hash
    assert (
        wire.data_key(0, "chatter", "std_msgs/msg/String", CHATTER_HASH)
        == "0/chatter/std_msgs::msg::dds_::String_/" + CHATTER_HASH
    )
    assert wire.data_key(0, "/robot1/chatter", "std_msgs/msg/String", CHATTER_HASH).startswith("0/robot1/chatter/")


def test_liveliness_tokens_and_qos_chunks_match_the_design_document():
    zid = "aac3178e146ba6f1fc6e6a4085e77f21"
    assert wire.node_token(2, zid, 0, "/", "listener") == f"@ros2_lv/2/{zid}/0/0/NN/%/%/listener"
    tok = wire.entity_token(
        wire.SUBSCRIPTION, 2, zid, 0, 10, "/", "listener", "/chatter", "std_msgs/msg/String", CHATTER_HASH, wire.Qos(10)
    )
    assert tok == (
        f"@ros2_lv/2/{zid}/0/10/MS/%/%/listener/%chatter/std_msgs::msg::dds_::String_/{CHATTER_HASH}/::,10:,:,:,,"
    )
    assert wire.qos_chunk(wire.Qos(depth=7)) == "::,7:,:,:,,"
    assert wire.qos_chunk(wire.Qos(depth=42)) == "::,:,:,:,,"  # rmw_zenoh's default depth is left empty
    assert wire.qos_chunk(wire.LATCHED) == ":1:,1:,:,:,,"  # transient local (1), depth 1
    assert wire.qos_chunk(wire.Qos(reliability=wire.BEST_EFFORT)) == "2::,10:,:,:,,"
    assert wire.mangle("/a1/pose") == "%a1%pose" and wire.mangle("") == "%"


def test_attachment_is_33_bytes_seq_time_length_gid():
    gid = bytes(range(16))
    att = wire.encode_attachment(7, 1_700_000_000_123_456_789, gid)
    assert len(att) == 33 and att[16] == 0x10 and att[17:] == gid
    assert struct.unpack_from("<qq", att) == (7, 1_700_000_000_123_456_789)
    assert wire.decode_attachment(att) == (7, 1_700_000_000_123_456_789, gid)
    for bad in (att[:-1], att[:16] + b"\x0f" + att[17:], b""):
        with pytest.raises(ValueError):
            wire.decode_attachment(bad)
    with pytest.raises(ValueError):
        wire.encode_attachment(1, 0, b"short")
    tok = "@ros2_lv/0/x/0/1/MP/%/%/n/%t/a::msg::dds_::B_/RIHS01_0/::,10:,:,:,,"
    assert len(wire.entity_gid(tok)) == 16 and wire.entity_gid(tok) != wire.entity_gid(tok + "x")


def test_cdr_is_little_endian_with_the_encapsulation_header_and_round_trips():
    msg = messages.pose_stamped(1.5, -2.0, 0.3, 1_234_567_890_123)
    data = messages.encode(msg)
    assert data[:4] == b"\x00\x01\x00\x00"
    back = messages.decode(data, messages.POSE)
    assert (back.pose.position.x, back.pose.position.y) == (1.5, -2.0)
    assert messages.yaw_of(back.pose.orientation) == pytest.approx(0.3, abs=1e-15)
    assert messages.stamp_ns(back.header.stamp) == 1_234_567_890_123 and back.header.frame_id == "map"
    with pytest.raises(ValueError):
        messages.decode(b"\x00\x00\x00\x00" + data[4:], messages.POSE)  # big-endian header
    with pytest.raises(ValueError):
        messages.decode(data[:10], messages.POSE)


def test_odometry_is_the_axle_and_the_state_is_the_head_point():
    ell, th = 0.2, 0.7
    head = (1.0, 2.0)
    axle = (head[0] - ell * math.cos(th), head[1] - ell * math.sin(th))
    msg = messages.decode(messages.encode(messages.odometry(*axle, th, 5, "a1/base_link")), messages.ODOMETRY)
    x, frame, ns = messages.state_from_odometry(msg, ell)
    assert x == pytest.approx([*head, th], abs=1e-12) and frame == "map" and ns == 5


def test_latched_markers_reach_a_subscriber_that_joins_later(ros_router):
    pytest.importorskip("zenoh")
    from rmw_listener import RmwListener

    from drmpc.exchange import MemoryHub
    from drmpc.ros import RosBridge
    from drmpc.run import AgentNode
    from drmpc.scenario import load_scenario

    sc = load_scenario("paper")
    node = AgentNode(sc, "a2", MemoryHub().connect("a2"), ros=RosBridge("a2", router=ros_router))
    node.initialise(node.compute_initial())
    x = sc.agents[1].start_array
    node.ros.publish_step(0, x, [0.0, 0.0], node.agent.Xhat)
    late = RmwListener(ros_router)
    try:
        late.subscribe("/drmpc/markers", "visualization_msgs/msg/MarkerArray", latched=True)
        assert late.wait(lambda: len(late.samples["/drmpc/markers"]) == 1, 10.0)
        (got,) = late.samples["/drmpc/markers"]
        assert {mk.ns for mk in got["msg"].markers} == {"a2/body", "a2/announced", "obstacles"}
        assert got["seq"] == 1
    finally:
        late.close()
        node.close()
