"""``drmpc launch paper --ros`` seen by a ROS 2 node on rmw_zenoh (re-implemented in rmw_listener.py) through a
local Zenoh router, with mutual TLS and the ROS access rules both ways the launcher sets them up:

* with ``--zenoh-dir`` from ``drmpc zenoh-config --tls --ros`` (the router is the user's, here in process with
  ``ros/router.json5``): the graph from the tokens, every agent's pose, plan and cmd_vel of every step under
  the exact keys, each with its attachment, CDR that rosbags decodes, type hashes equal to rosbags';
* by default (the run's own certificates, the launcher the ROS router), with ``--foxglove``: a ROS node with
  the run's operator configuration sees every agent; agent a2's certificate cannot publish a pose or declare a
  token under a1's ROS keys during the run (its allowed ``/tf`` gets through, so it was connected); live.mcap
  holds every agent's channels of every step; no private key is left in the run folder."""

from __future__ import annotations

import json
import math
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("zenoh", reason='needs the zenoh extra: pip install "drmpc[zenoh]"')
pytest.importorskip("rosbags", reason='needs the ros extra: pip install "drmpc[ros]"')

from rmw_listener import TS, RmwListener, dds_name  # noqa: E402

from builders import free_port_block  # noqa: E402
from drmpc.cli import main  # noqa: E402
from drmpc.log import read_plans_csv, read_trajectory_csv  # noqa: E402
from drmpc.ros import messages, wire  # noqa: E402
from drmpc.ros.xxh3 import gid as xxh3_gid  # noqa: E402
from drmpc.run.distributed.launch import free_ports  # noqa: E402

zenoh = pytest.importorskip("zenoh")
pytest.importorskip("cryptography")

POSE, PATH, TWIST = "geometry_msgs/msg/PoseStamped", "nav_msgs/msg/Path", "geometry_msgs/msg/TwistStamped"
MARKERS = "visualization_msgs/msg/MarkerArray"
TF = "tf2_msgs/msg/TFMessage"
IDS = ["a1", "a2", "a3", "a4"]
T = 10  # steps: every one is checked


def read_json5(path: Path) -> dict:
    return json.loads("\n".join(path.read_text().splitlines()[1:]))  # drmpc's files: one comment line, then JSON


def yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def test_launch_paper_ros_is_seen_by_an_rmw_zenoh_subscriber(tmp_path):
    cfg = tmp_path / "cfg"
    base = free_port_block(6)  # the mesh on base..base+4, the ROS router on base+5
    assert main(["zenoh-config", "paper", "--tls", "--ros", "--out", str(cfg), "--base-port", str(base)]) == 0
    router = zenoh.open(zenoh.Config.from_json5(json.dumps(read_json5(cfg / "ros" / "router.json5"))))
    ros = RmwListener(None, config=str(cfg / "ros" / "client.json5"))
    ids = IDS
    try:
        for a in ids:
            ros.subscribe(f"/{a}/pose", POSE)
            ros.subscribe(f"/{a}/plan", PATH)
            ros.subscribe(f"/{a}/cmd_vel", TWIST)
        ros.subscribe("/drmpc/markers", MARKERS, latched=True)
        out = tmp_path / "run"
        argv = ["launch", "paper", "--ros", "--zenoh-dir", str(cfg), "--run", "default", "--steps", str(T)]
        argv += ["--out", str(out)]  # the run id the access rules of zenoh-config name
        code = main([*argv, "--no-figures", "--quiet"])
        assert code == 0
        graph = ros.entities("MP", ever=True)
        nodes = ros.entities("NN", ever=True)
        subs = ros.entities("MS", ever=True)
    finally:
        ros.close()
        router.close()
    traj = read_trajectory_csv(out / "trajectory.csv")
    plans = read_plans_csv(out / "plans.csv")
    states, inputs = traj["states"], traj["inputs"]
    assert inputs.shape[1] == T
    assert not ros.rejected_tokens
    assert sum(ros.no_attachment.values()) == 0 and sum(ros.bad_attachment.values()) == 0
    gids = set()
    tokens = {e["topic"]: key for key, e in ros.seen.items() if e["kind"] == "MP"}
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
            # one GID per publisher: rmw_zenoh's, the XXH3-128 of its token (what the graph reports as endpoint_gid)
            assert {s["gid"] for s in got} == {xxh3_gid(tokens[topic])}, topic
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


def test_launch_ros_under_the_runs_tls_with_foxglove(tmp_path):
    pytest.importorskip("foxglove", reason='needs the foxglove extra: pip install "drmpc[foxglove]"')
    from mcap.reader import make_reader

    out = tmp_path / "run"
    ep = f"tls/127.0.0.1:{free_ports(1)[0]}"
    argv = ["launch", "paper", "--ros", "--ros-router", ep, "--foxglove", "--foxglove-port", "0", "--steps", str(T)]
    codes: list[int] = []
    runner = threading.Thread(target=lambda: codes.append(main([*argv, "--out", str(out), "--no-figures", "--quiet"])))
    runner.start()
    ros_dir = out / "ros"
    t_end = time.time() + 60
    # the launcher writes the keys, then the configurations (the agents' last), deletes the CA's key, then listens
    while not ((ros_dir / "a4.json5").is_file() and not (ros_dir / "ca.key").exists()) and time.time() < t_end:
        time.sleep(0.05)
    assert (ros_dir / "client.json5").is_file() and not (ros_dir / "ca.key").exists()  # nothing more is signed
    ros = None
    while ros is None and time.time() < t_end:  # a Zenoh client fails to open until its router listens
        try:
            ros = RmwListener(None, config=str(ros_dir / "client.json5"))  # the operator's ROS 2 node
        except zenoh.ZError:
            time.sleep(0.1)
    assert ros is not None and runner.is_alive()
    rogue = zenoh.open(zenoh.Config.from_file(str(ros_dir / "a2.json5")))  # agent a2's credentials
    forged = 0
    try:
        for a in IDS:
            ros.subscribe(f"/{a}/pose", POSE)
        ros.subscribe("/tf", TF)
        assert list(rogue.info.routers_zid()), "a2's configuration reaches the run's ROS router"
        zid = str(rogue.info.zid())
        token = rogue.liveliness().declare_token(wire.node_token(0, zid, 7, "/a1", "forged"))
        pose_key = wire.data_key(0, "/a1/pose", POSE, TS.hash_rihs01(POSE))
        tf_key = wire.data_key(0, "/tf", TF, TS.hash_rihs01(TF))
        while runner.is_alive():  # during the whole run: a2 forges a1's pose, and sends a (permitted) transform
            now = time.time_ns()
            att = wire.encode_attachment(forged + 1, now, bytes(16))
            rogue.put(pose_key, messages.encode(messages.pose_stamped(9.0, 9.0, 0.0, now)), attachment=att)
            rogue.put(tf_key, messages.encode(messages.tf_message(9.0, 9.0, 0.0, now, "rogue")), attachment=att)
            forged += 1
            time.sleep(0.1)
        runner.join()
        nodes = ros.entities("NN", ever=True)
        token.undeclare()
    finally:
        ros.close()
        rogue.close()
    assert codes == [0]
    assert forged >= 10
    states = read_trajectory_csv(out / "trajectory.csv")["states"]
    for i, a in enumerate(IDS):
        got = ros.samples[f"/{a}/pose"]
        assert T in {s["seq"] for s in got}, a  # the operator's node sees every agent (at least its last step)
        for s in got:  # and only what the agent published: step seq - 1 of the run folder, never a forgery
            p = s["msg"].pose
            assert np.allclose([p.position.x, p.position.y], states[i, s["seq"] - 1, :2], atol=1e-9), (a, s["seq"])
        assert f"/{a}/drmpc" in nodes
    assert "/a1/forged" not in nodes  # a2 cannot announce a node in a1's namespace
    frames = {tr.child_frame_id for s in ros.samples["/tf"] for tr in s["msg"].transforms}
    assert "rogue" in frames  # a2's session was connected: what the rules allow it got through
    assert not list(ros_dir.glob("*.key"))  # no credential of the run is left
    # the Foxglove channels of every agent, every step, in live.mcap (the live server's by-product)
    counts: dict[str, list[int]] = {}
    with open(out / "live.mcap", "rb") as fh:
        for _schema, channel, message in make_reader(fh).iter_messages():
            counts.setdefault(channel.topic, []).append(message.log_time)
    for a in IDS:
        for topic in (f"/{a}/pose", f"/{a}/plan", f"/{a}/body", f"/{a}/cmd_vel"):
            assert sorted(counts[topic]) == [round(k * 0.6e9) for k in range(T)], topic
    assert len(counts["/tf"]) == len(counts["/drmpc/markers"]) == T * len(IDS)
