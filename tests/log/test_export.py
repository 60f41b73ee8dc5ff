"""drmpc export: a run folder as MCAP with ROS 2 messages, read back with the mcap reader and the ROS 2 decoder."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import yaml

from drmpc.cli import main
from drmpc.log import read_plans_csv, write_plans_csv
from drmpc.report import save_run
from drmpc.run import run
from drmpc.scenario import load_scenario

pytest.importorskip("mcap_ros2", reason='the MCAP export test needs the test extra: pip install "drmpc[test]"')
pytest.importorskip("rosbags", reason='the MCAP export needs the mcap extra: pip install "drmpc[mcap]"')

from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

TS = get_typestore(Stores.ROS2_JAZZY)


def test_mcap_round_trip(tmp_path):
    T = 5
    log = run(replace(load_scenario("paper"), steps=T))
    out = tmp_path / "run"
    save_run(log, out, figures=False)
    write_plans_csv(out / "plans.csv", log.agent_ids, log.plans)
    plans = read_plans_csv(out / "plans.csv")
    assert np.array_equal(plans[(2, "a3")], log.plans[2, 2])
    f = tmp_path / "run.mcap"
    assert main(["export", str(out), "--mcap", str(f)]) == 0
    counts: dict[str, int] = {}
    schemas: dict[str, str] = {}
    poses: dict[tuple[str, int], object] = {}
    first_time = None
    with open(f, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            schemas[channel.topic] = schema.name
            first_time = message.log_time if first_time is None else min(first_time, message.log_time)
            # rosbag2's channel metadata; the schema is rosbags' definition; rosbags reads the CDR back
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            assert schema.data.decode() == TS.generate_msgdef(schema.name, ros_version=2)[0]
            assert channel.metadata["topic_type_hash"] == TS.hash_rihs01(schema.name)
            (qos,) = yaml.safe_load(channel.metadata["offered_qos_profiles"])
            assert qos["reliability"] == "reliable" and qos["durability"] == "volatile" and qos["depth"] == 10
            frame = TS.deserialize_cdr(message.data, schema.name).header.frame_id
            assert frame == (channel.topic.split("/")[1] + "/base_link" if channel.topic.endswith("cmd_vel") else "map")
            if channel.topic.endswith("/pose"):
                poses[(channel.topic, counts[channel.topic] - 1)] = (decoded, message.log_time)
    A, M = 4, 2
    for aid in log.agent_ids:
        assert counts[f"/{aid}/pose"] == T + 1
        assert counts[f"/{aid}/body"] == T + 1
        assert counts[f"/{aid}/trajectory"] == T + 1
        assert counts[f"/{aid}/plan"] == T
        assert counts[f"/{aid}/cmd_vel"] == T
        assert schemas[f"/{aid}/pose"] == "geometry_msgs/msg/PoseStamped"
        assert schemas[f"/{aid}/plan"] == "nav_msgs/msg/Path"
        assert schemas[f"/{aid}/body"] == "geometry_msgs/msg/PolygonStamped"
        assert schemas[f"/{aid}/cmd_vel"] == "geometry_msgs/msg/TwistStamped"
    assert counts["/drmpc/obstacles/O1"] == T + 1
    assert sum(counts.values()) == A * (5 * (T + 1) - 2) + M * (T + 1)
    # the pose is the head point; time is the run's: step 0 at 0 ns, step t at t dt
    msg, log_time = poses[("/a1/pose", 3)]
    x, y, th = log.states[0, 3]
    assert (msg.pose.position.x, msg.pose.position.y) == (x, y)
    assert 2 * math.atan2(msg.pose.orientation.z, msg.pose.orientation.w) == pytest.approx(th, abs=1e-12)
    assert msg.header.frame_id == "map" and log_time == round(3 * log.dt * 1e9)
    assert first_time == 0 and (msg.header.stamp.sec, msg.header.stamp.nanosec) == divmod(log_time, 10**9)


def test_export_of_a_folder_without_a_run_is_a_clear_error(tmp_path, capsys):
    assert main(["export", str(tmp_path), "--mcap", str(tmp_path / "x.mcap")]) == 2
    assert "not found" in capsys.readouterr().err
