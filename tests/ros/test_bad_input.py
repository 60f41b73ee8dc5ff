"""Bad input from ROS 2 (issue #14, "Bad input"): every malformed goal or odometry message is dropped and counted
with its reason, never applied, the last valid one kept. Fed straight into the bridge's subscription handler
(the bytes a Zenoh sample would carry), one case per reason: wrong type (another message's CDR under the key),
truncated or big-endian CDR, no or a short attachment, another frame, NaN, a stale or future stamp, odometry
outside the workspace, a goal inside an obstacle (condition 5)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

pytest.importorskip("zenoh", reason='needs the zenoh extra: pip install "drmpc[zenoh]"')
pytest.importorskip("rosbags", reason='needs the ros extra: pip install "drmpc[ros]"')

from drmpc.exchange import MemoryHub  # noqa: E402
from drmpc.ros import RosBridge, messages, wire  # noqa: E402
from drmpc.run import AgentNode  # noqa: E402
from drmpc.run.distributed.launch import free_ports  # noqa: E402
from drmpc.scenario import load_scenario  # noqa: E402

T_ = messages.typestore().types


class Sample:
    """What the handler reads of a Zenoh sample: ``payload.to_bytes()`` and ``attachment`` (or None)."""

    class _B:
        def __init__(self, b: bytes) -> None:
            self.b = b

        def to_bytes(self) -> bytes:
            return self.b

    def __init__(self, payload: bytes, attachment: bytes | None) -> None:
        self.payload = self._B(payload)
        self.attachment = None if attachment is None else self._B(attachment)


def odom(x: float, y: float, theta: float, ns: int, frame: str = "map") -> bytes:
    V3, P = T_["geometry_msgs/msg/Vector3"], T_["geometry_msgs/msg/Pose"]
    pose = P(
        position=T_["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
        orientation=T_["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(theta / 2), w=math.cos(theta / 2)),
    )
    tw = T_["geometry_msgs/msg/Twist"](linear=V3(x=0.0, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=0.0))
    sec, nsec = divmod(ns, 10**9)
    stamp = T_["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
    msg = T_[messages.ODOMETRY](
        header=T_["std_msgs/msg/Header"](stamp=stamp, frame_id=frame),
        child_frame_id="a1/base_link",
        pose=T_["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
        twist=T_["geometry_msgs/msg/TwistWithCovariance"](twist=tw, covariance=np.zeros(36)),
    )
    return messages.encode(msg)


def pose(x: float, y: float, ns: int, frame: str = "map", qz: float = 0.0) -> bytes:
    msg = messages.pose_stamped(x, y, 0.0, ns)
    msg.header.frame_id = frame
    msg.pose.orientation.z = qz
    return messages.encode(msg)


@pytest.fixture(scope="module")
def node():
    sc = load_scenario("paper")
    ep = f"tcp/127.0.0.1:{free_ports(1)[0]}"  # no router: the handler is fed directly
    n = AgentNode(sc, "a1", MemoryHub().connect("a1"), ros=RosBridge("a1", router=ep))
    n.initialise(n.compute_initial())
    yield n
    n.close()


ATT = wire.encode_attachment(1, 0, bytes(16))


def test_bad_odometry_is_dropped_by_reason_and_the_last_valid_one_kept(node):
    br = node.ros
    now = time.time_ns()
    good = np.array([0.5, 0.5, 0.3])
    br._on_sample("odom", messages.ODOMETRY, Sample(odom(*good, now), ATT))
    assert br.dropped == {} and br._odom is not None
    kept = br._odom
    cases = {
        "wrong type": (pose(1.0, 1.0, now), ATT, "malformed"),  # a PoseStamped's CDR under the odom key
        "truncated": (odom(1.0, 1.0, 0.0, now)[:40], ATT, "malformed"),
        "big-endian": (b"\x00\x00\x00\x00" + odom(1.0, 1.0, 0.0, now)[4:], ATT, "malformed"),
        "no attachment": (odom(1.0, 1.0, 0.0, now), None, "no_attachment"),
        "short attachment": (odom(1.0, 1.0, 0.0, now), ATT[:20], "malformed"),
        "frame": (odom(1.0, 1.0, 0.0, now, frame="odom"), ATT, "frame"),
        "NaN position": (odom(float("nan"), 1.0, 0.0, now), ATT, "not_finite"),
        "NaN heading": (odom(1.0, 1.0, float("nan"), now), ATT, "not_finite"),
        "stale": (odom(1.0, 1.0, 0.0, now - 2 * 10**9), ATT, "stale"),
        "zero stamp": (odom(1.0, 1.0, 0.0, 0), ATT, "stale"),
        "future": (odom(1.0, 1.0, 0.0, now + 5 * 10**9), ATT, "future"),
        "outside": (odom(-50.0, 1.0, 0.0, now), ATT, "outside_workspace"),
    }
    expected: dict[str, int] = {}
    for name, (payload, att, reason) in cases.items():
        br._on_sample("odom", messages.ODOMETRY, Sample(payload, att))
        expected[f"odom:{reason}"] = expected.get(f"odom:{reason}", 0) + 1
        assert br.dropped == expected, name
        assert br._odom is kept, name  # never applied
    assert br.received["odom"] == 1 + len(cases)
    kinds = {(k, r) for k, _, r in br._pending}
    assert kinds == {("ros_odom_dropped", k.split(":")[1]) for k in expected}  # each with its reason, for the log
    ell = float(node.agent.p.ell)  # odometry is the axle centre (base_link), the state the head point
    head = good[:2] + ell * np.array([math.cos(good[2]), math.sin(good[2])])
    assert np.allclose(br.measure(0, np.zeros(3)), [*head, good[2]])  # the measured state: the valid odometry


def test_bad_goals_are_dropped_by_reason_and_the_goal_is_unchanged(node):
    br = node.ros
    br.dropped.clear()
    br._pending.clear()
    goal0 = node.agent.p.goal.copy()
    now = time.time_ns()
    x0 = node.scenario.agents[0].start_array
    cases = {
        "wrong type": (odom(1.0, 1.0, 0.0, now), ATT, "malformed"),  # an Odometry's CDR under the goal key
        "truncated": (pose(1.0, 1.0, now)[:30], ATT, "malformed"),
        "no attachment": (pose(1.0, 1.0, now), None, "no_attachment"),
        "frame": (pose(1.0, 1.0, now, frame="base_link"), ATT, "frame"),
        "NaN": (pose(1.0, float("inf"), now), ATT, "not_finite"),
        "NaN orientation": (pose(1.0, 1.0, now, qz=float("nan")), ATT, "not_finite"),
        "stale": (pose(1.0, 1.0, now - 6 * 10**9), ATT, "stale"),
        "future": (pose(1.0, 1.0, now + 5 * 10**9), ATT, "future"),
        "inside an obstacle": (pose(1.5, 2.95, now), ATT, "clearance"),  # in O1: condition 5 fails
    }
    expected: dict[str, int] = {}
    for name, (payload, att, reason) in cases.items():
        br._on_sample("goal", messages.POSE, Sample(payload, att))
        br.steer(0, x0, {})  # where a goal that passed the message checks is tried against condition 5
        expected[f"goal:{reason}"] = expected.get(f"goal:{reason}", 0) + 1
        assert br.dropped == expected, name
        assert np.array_equal(node.agent.p.goal, goal0) and br.steer_.target is None, name
    br.steer(1, x0, {})  # the drops of the last step go to the log with the next one
    logged = [e for e in node.events if e["kind"] == "ros_goal_dropped"]
    assert sorted(e["reason"] for e in logged) == sorted(r for _, _, r in cases.values())
    assert "obstacle O1" in next(e["detail"] for e in logged if e["reason"] == "clearance")
