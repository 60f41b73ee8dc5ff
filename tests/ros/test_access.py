"""drmpc zenoh-config --tls --ros: the ROS 2 side through a router with mutual TLS and access rules. An agent's
pose and its graph tokens reach a ROS node; a pose forged under that agent's key by a ROS node or by another
agent does not, nor a token another agent declares in its namespace; a goal from a ROS node reaches the agent;
a session without a certificate of the ROS CA cannot connect. The control (the same without the rules) lets
every forgery through."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

zenoh = pytest.importorskip("zenoh", reason='needs the zenoh extra: pip install "drmpc[zenoh]"')
pytest.importorskip("rosbags", reason='needs the ros extra: pip install "drmpc[ros]"')
pytest.importorskip("cryptography")

from rmw_listener import TS, RmwListener  # noqa: E402

from builders import free_port_block  # noqa: E402
from drmpc.cli import main  # noqa: E402
from drmpc.exchange import MemoryHub  # noqa: E402
from drmpc.ros import RosBridge, messages, wire  # noqa: E402
from drmpc.run import AgentNode  # noqa: E402
from drmpc.scenario import load_scenario  # noqa: E402

POSE = "geometry_msgs/msg/PoseStamped"


@pytest.mark.parametrize("rules", [True, False], ids=["with-access-rules", "control-without"])
def test_ros_access_rules(tmp_path, rules):
    base = free_port_block(6)
    out = tmp_path / "cfg"
    assert main(["zenoh-config", "paper", "--tls", "--ros", "--out", str(out), "--base-port", str(base)]) == 0
    ros = out / "ros"
    router_cfg = json.loads("\n".join(Path(ros / "router.json5").read_text().splitlines()[1:]))
    assert router_cfg["listen"]["endpoints"] == [f"tls/127.0.0.1:{base + 5}"]
    if not rules:  # the control: the same set-up without the router's access rules lets the forgeries through
        router_cfg.pop("access_control")
    router = zenoh.open(zenoh.Config.from_json5(json.dumps(router_cfg)))
    sc = load_scenario("paper")
    node = None
    client = rogue = forger = None
    try:
        node = AgentNode(sc, "a1", MemoryHub().connect("a1"), ros=RosBridge("a1", config=str(ros / "a1.json5")))
        assert node.ros.connected
        node.initialise(node.compute_initial())
        client = RmwListener(None, config=str(ros / "client.json5"))
        client.subscribe("/a1/pose", POSE)
        client.subscribe("/drmpc/markers", "visualization_msgs/msg/MarkerArray", latched=True)
        time.sleep(1.0)
        x = sc.agents[0].start_array
        node.ros.publish_step(0, x, np.zeros(2), node.agent.Xhat)
        assert client.wait(lambda: len(client.samples["/a1/pose"]) == 1, 10.0)
        assert client.wait(lambda: len(client.samples["/drmpc/markers"]) == 1, 10.0)  # the latched topic too
        # forgeries under a1's key: from the ROS node's certificate, and from agent a2's
        forged = messages.pose_stamped(9.0, 9.0, 0.0, time.time_ns())
        forger = RmwListener(None, config=str(ros / "client.json5"))  # another ROS node (its own session)
        forger.publisher("/a1/pose", POSE)(forged)
        rogue = zenoh.open(zenoh.Config.from_file(str(ros / "a2.json5")))
        key = wire.data_key(0, "/a1/pose", POSE, TS.hash_rihs01(POSE))
        rogue.put(key, messages.encode(forged), attachment=wire.encode_attachment(1, time.time_ns(), bytes(16)))
        # tokens: a2 announces a node in its own namespace (allowed) and one in a1's (refused by the rules)
        rz = str(rogue.info.zid())
        own = rogue.liveliness().declare_token(wire.node_token(0, rz, 0, "/a2", "drmpc"))
        fake = rogue.liveliness().declare_token(wire.node_token(0, rz, 1, "/a1", "forged"))
        # a goal from the ROS node reaches a1 (counted on arrival)
        forger.publisher("/a1/goal_pose", POSE)(messages.pose_stamped(4.0, 4.5, 0.0, time.time_ns()))
        assert client.wait(lambda: node.ros.received["goal"] == 1, 10.0)
        node.ros.publish_step(1, x, np.zeros(2), node.agent.Xhat)
        assert client.wait(lambda: len(client.samples["/a1/pose"]) >= (2 if rules else 4), 10.0)
        time.sleep(0.5)
        xs = sorted(s["msg"].pose.position.x for s in client.samples["/a1/pose"])
        assert xs == ([x[0], x[0]] if rules else [x[0], x[0], 9.0, 9.0]), xs  # with the rules: neither forgery
        nodes = client.entities("NN", ever=True)
        assert "/a1/drmpc" in nodes and "/a2/drmpc" in nodes  # the graph passes the router (its @ros2_lv keys)
        assert ("/a1/forged" in nodes) is (not rules), sorted(nodes)
        assert "/a1/pose" in client.entities("MP", ever=True)
        own.undeclare()
        fake.undeclare()
        # without a certificate of the ROS CA nothing connects
        plain = zenoh.Config()
        plain.insert_json5("mode", '"peer"')
        plain.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{base + 5}"]))
        plain.insert_json5("scouting/multicast/enabled", "false")
        intruder = zenoh.open(plain)
        assert list(intruder.info.routers_zid()) == []
        intruder.close()
    finally:
        for s in (client, rogue, forger):
            if s is not None:
                s.close()
        if node is not None:
            node.close()
        router.close()


def test_zenoh_config_ros_needs_tls_and_a_valid_domain(tmp_path, capsys):
    assert main(["zenoh-config", "paper", "--ros", "--out", str(tmp_path)]) == 2
    assert "add --tls" in capsys.readouterr().err
    assert main(["zenoh-config", "paper", "--tls", "--ros", "--ros-domain", "999", "--out", str(tmp_path)]) == 2
    assert "--ros-domain" in capsys.readouterr().err
