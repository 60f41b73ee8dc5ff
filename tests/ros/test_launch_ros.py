"""``drmpc launch paper --ros`` seen by a ROS 2 node on rmw_zenoh (re-implemented in rmw_listener.py) through a
local Zenoh router: the graph from the tokens, every agent's pose, plan and cmd_vel of every step under the
exact keys, each with its attachment, CDR that rosbags decodes, type hashes equal to rosbags'."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("zenoh", reason='needs the zenoh extra: pip install "drmpc[zenoh]"')
pytest.importorskip("rosbags", reason='needs the ros extra: pip install "drmpc[ros]"')

from rmw_listener import TS, RmwListener, dds_name  # noqa: E402

from drmpc.cli import main  # noqa: E402
from drmpc.log import read_plans_csv, read_trajectory_csv  # noqa: E402

POSE, PATH, TWIST = "geometry_msgs/msg/PoseStamped", "nav_msgs/msg/Path", "geometry_msgs/msg/TwistStamped"
MARKERS = "visualization_msgs/msg/MarkerArray"


def yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def test_launch_paper_ros_is_seen_by_an_rmw_zenoh_subscriber(tmp_path, ros_router):
    ep = ros_router
    ros = RmwListener(ep)
    ids = ["a1", "a2", "a3", "a4"]
    try:
        for a in ids:
            ros.subscribe(f"/{a}/pose", POSE)
            ros.subscribe(f"/{a}/plan", PATH)
            ros.subscribe(f"/{a}/cmd_vel", TWIST)
        ros.subscribe("/drmpc/markers", MARKERS, latched=True)
        out = tmp_path / "run"
        code = main(["launch", "paper", "--ros", "--ros-router", ep, "--out", str(out), "--no-figures", "--quiet"])
        assert code == 0
        graph = ros.entities("MP", ever=True)
        nodes = ros.entities("NN", ever=True)
        subs = ros.entities("MS", ever=True)
    finally:
        ros.close()
    traj = read_trajectory_csv(out / "trajectory.csv")
    plans = read_plans_csv(out / "plans.csv")
    states, inputs = traj["states"], traj["inputs"]
    T = inputs.shape[1]
    assert not ros.rejected_tokens
    assert sum(ros.no_attachment.values()) == 0 and sum(ros.bad_attachment.values()) == 0
    gids = set()
    for i, a in enumerate(ids):
        for topic, kind in ((f"/{a}/pose", POSE), (f"/{a}/plan", PATH), (f"/{a}/cmd_vel", TWIST)):
            # the graph (tokens) names the topic with the DDS type and rosbags' hash; its data key is ours
            ent = graph.get(topic)
            assert ent is not None, (topic, sorted(graph))
            assert ent["type"] == dds_name(kind) and ent["hash"] == TS.hash_rihs01(kind)
            assert ent["namespace"] == f"/{a}" and ent["node"] == "drmpc" and ent["depth"] == 10
            assert f"{ent['domain']}/{ent['topic'].strip('/')}/{ent['type']}/{ent['hash']}" == ros.keys[topic]
            got = ros.samples[topic]
            assert sorted(s["seq"] for s in got) == list(range(1, T + 1)), topic  # every step, seq from 1
            assert len({s["gid"] for s in got}) == 1
            gids |= {s["gid"] for s in got}
        by = {s["seq"]: s["msg"] for s in ros.samples[f"/{a}/pose"]}
        for t in range(T):
            pose = by[t + 1]
            assert pose.header.frame_id == "map"
            got = [pose.pose.position.x, pose.pose.position.y, yaw(pose.pose.orientation)]
            assert np.allclose(got, states[i, t], atol=1e-9), (a, t)
        by = {s["seq"]: s["msg"] for s in ros.samples[f"/{a}/plan"]}
        for t in range(T):
            X = np.array([[p.pose.position.x, p.pose.position.y, yaw(p.pose.orientation)] for p in by[t + 1].poses])
            assert np.allclose(X, plans[(t, a)], atol=1e-9), (a, t)
        by = {s["seq"]: s["msg"] for s in ros.samples[f"/{a}/cmd_vel"]}
        for t in range(T):
            tw = by[t + 1].twist
            assert np.allclose([tw.linear.x, tw.angular.z], inputs[i, t], atol=1e-12), (a, t)
    assert len(gids) == 3 * len(ids)  # one GID per publisher
    for a in ids:
        assert f"/{a}/drmpc" in nodes
        assert subs[f"/{a}/goal_pose"]["type"] == dds_name(POSE)
        assert subs[f"/{a}/odom"]["hash"] == TS.hash_rihs01("nav_msgs/msg/Odometry")
    assert graph["/drmpc/markers"]["durability"] == 1 and graph["/drmpc/markers"]["depth"] == 1  # latched
    spaces = {mk.ns for s in ros.samples["/drmpc/markers"] for mk in s["msg"].markers}
    assert spaces == {"obstacles", *(f"{a}/{k}" for a in ids for k in ("body", "announced"))}
    assert len(ros.samples["/drmpc/markers"]) == T * len(ids)
