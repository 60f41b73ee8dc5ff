"""drmpc export: a run folder as MCAP with ROS 2 messages, read back with the mcap reader and the ROS 2 decoder."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from drmpc.cli import main
from drmpc.log import read_plans_csv, write_plans_csv
from drmpc.report import save_run
from drmpc.run import run
from drmpc.scenario import load_scenario

pytest.importorskip("mcap_ros2", reason='the MCAP export needs the mcap extra: pip install "drmpc[mcap]"')

from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402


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
    with open(f, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            schemas[channel.topic] = schema.name
            if channel.topic.endswith("/pose"):
                poses[(channel.topic, counts[channel.topic] - 1)] = (decoded, message.log_time)
    A, M = 4, 2
    for aid in log.agent_ids:
        assert counts[f"/drmpc/{aid}/pose"] == T + 1
        assert counts[f"/drmpc/{aid}/body"] == T + 1
        assert counts[f"/drmpc/{aid}/trajectory"] == T + 1
        assert counts[f"/drmpc/{aid}/plan"] == T
        assert schemas[f"/drmpc/{aid}/pose"] == "geometry_msgs/msg/PoseStamped"
        assert schemas[f"/drmpc/{aid}/plan"] == "nav_msgs/msg/Path"
        assert schemas[f"/drmpc/{aid}/body"] == "geometry_msgs/msg/PolygonStamped"
    assert counts["/drmpc/obstacles/O1"] == T + 1
    assert sum(counts.values()) == A * (4 * (T + 1) - 1) + M * (T + 1)
    msg, log_time = poses[("/drmpc/a1/pose", 3)]
    x, y, th = log.states[0, 3]
    assert (msg.pose.position.x, msg.pose.position.y) == (x, y)
    assert 2 * math.atan2(msg.pose.orientation.z, msg.pose.orientation.w) == pytest.approx(th, abs=1e-12)
    assert msg.header.frame_id == "map" and log_time == round((1.0 + 3 * log.dt) * 1e9)


def test_export_of_a_folder_without_a_run_is_a_clear_error(tmp_path, capsys):
    assert main(["export", str(tmp_path), "--mcap", str(tmp_path / "x.mcap")]) == 2
    assert "not found" in capsys.readouterr().err
