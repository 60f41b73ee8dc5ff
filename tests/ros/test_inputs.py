"""Inputs from ROS 2 during a run (agents in threads on the in-process bus, their ROS side through a local Zenoh
router): a goal on /<id>/goal_pose moves that robot's goal safely; malformed goals are dropped and counted by
reason and change nothing; odometry on /<id>/odom is the measured state; cmd_vel carries the applied input."""

from __future__ import annotations

import math
import threading
import time
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("zenoh", reason='needs the zenoh extra: pip install "drmpc[zenoh]"')
pytest.importorskip("rosbags", reason='needs the ros extra: pip install "drmpc[ros]"')

from rmw_listener import TS, RmwListener  # noqa: E402

from builders import ROBOT  # noqa: E402
from drmpc.core import step_np  # noqa: E402
from drmpc.exchange import MemoryHub  # noqa: E402
from drmpc.report import summarize  # noqa: E402
from drmpc.ros import RosBridge  # noqa: E402
from drmpc.run import AgentNode, Recorder, prepare_initial  # noqa: E402
from drmpc.scenario import (  # noqa: E402
    AgentSpec,
    ControllerSpec,
    DisturbanceSpec,
    ObstacleSpec,
    Scenario,
    TerminalSpec,
    load_scenario,
)

POSE, ODOM, TWIST = "geometry_msgs/msg/PoseStamped", "nav_msgs/msg/Odometry", "geometry_msgs/msg/TwistStamped"
T_ = TS.types


def stamp(ns: int):
    return T_["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)


def pose_msg(x: float, y: float, ns: int, frame: str = "map", qz: float = 0.0):
    P = T_["geometry_msgs/msg/Pose"](
        position=T_["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
        orientation=T_["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=qz, w=math.sqrt(1 - qz * qz)),
    )
    return T_[POSE](header=T_["std_msgs/msg/Header"](stamp=stamp(ns), frame_id=frame), pose=P)


def odom_msg(axle: np.ndarray, theta: float, ns: int):
    V3 = T_["geometry_msgs/msg/Vector3"]
    pose = T_["geometry_msgs/msg/Pose"](
        position=T_["geometry_msgs/msg/Point"](x=float(axle[0]), y=float(axle[1]), z=0.0),
        orientation=T_["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(theta / 2), w=math.cos(theta / 2)),
    )
    tw = T_["geometry_msgs/msg/Twist"](linear=V3(x=0.0, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=0.0))
    return T_[ODOM](
        header=T_["std_msgs/msg/Header"](stamp=stamp(ns), frame_id="map"),
        child_frame_id="a3/base_link",
        pose=T_["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
        twist=T_["geometry_msgs/msg/TwistWithCovariance"](twist=tw, covariance=np.zeros(36)),
    )


def run_team(sc, router: str, helpers: list) -> tuple[list[AgentNode], object]:
    """Every agent of ``sc`` in a thread (in-process bus, each with its ROS side on ``router``), the recorder
    here, and the ``helpers`` (ROS 2 nodes) in threads; returns the nodes and the run's log."""
    hub = MemoryHub()
    rec = Recorder(sc, hub.connect("recorder"), prepare_initial(sc), run_id="ros")
    rec.start()
    nodes = [AgentNode(sc, a, hub.connect(a), ros=RosBridge(a, router=router)) for a in sc.agent_ids]
    errors: list[BaseException] = []

    def go(node: AgentNode) -> None:
        try:
            node.start()
            node.run()
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)
        finally:
            node.close()

    threads = [threading.Thread(target=go, args=(n,), daemon=True) for n in nodes]
    threads += [threading.Thread(target=f, daemon=True) for f in helpers]
    for th in threads:
        th.start()
    rec.collect(240)
    for th in threads:
        th.join(timeout=30)
    assert not errors, errors
    return nodes, rec.runlog()


def test_goal_pose_moves_the_goal_safely_bad_ones_are_dropped_and_odometry_is_the_measured_state(ros_router):
    sc = replace(load_scenario("paper"), steps=60)  # the goal slides about 4 cm per step: time to arrive
    ell, dt = sc.agents[2].robot.offset, sc.dt
    ros = RmwListener(ros_router)
    for a in ("a1", "a3"):
        ros.subscribe(f"/{a}/pose", POSE)
        ros.subscribe(f"/{a}/cmd_vel", TWIST)
    goal1 = ros.publisher("/a1/goal_pose", POSE)
    goal2 = ros.publisher("/a2/goal_pose", POSE)
    wrong_type = ros.publisher("/a2/goal_pose", ODOM)  # another type: another key, never delivered
    odom3 = ros.publisher("/a3/odom", ODOM)
    sent_odom: list[np.ndarray] = []
    new_goal = np.array([3.8, 3.8])

    # a robot base for a3: integrates each applied cmd_vel from the pose it came with, 3 mm off in x (a
    # biased sensor), and publishes that as odometry (the axle centre, REP-105 base_link)
    def base() -> None:
        done = set()
        while len(done) < sc.steps:
            with ros.lock:
                poses = {s["seq"]: s["msg"] for s in ros.samples["/a3/pose"]}
                cmds = {s["seq"]: s["msg"] for s in ros.samples["/a3/cmd_vel"]}
            for seq in sorted(set(poses) & set(cmds) - done):
                p, c = poses[seq], cmds[seq]
                q = p.pose.orientation
                th = math.atan2(2 * q.w * q.z, 1 - 2 * q.z * q.z)
                x = np.array([p.pose.position.x, p.pose.position.y, th])
                nxt = step_np("exact", x, np.array([c.twist.linear.x, c.twist.angular.z]), ell, dt)
                nxt[0] += 0.003
                sent_odom.append(nxt)
                axle = nxt[:2] - ell * np.array([math.cos(nxt[2]), math.sin(nxt[2])])
                odom3(odom_msg(axle, float(nxt[2]), time.time_ns()))
                done.add(seq)
            time.sleep(0.002)

    def operator() -> None:  # once a1 is at step 3: one good goal for a1, only bad ones for a2
        ros.wait(lambda: len(ros.samples["/a1/pose"]) >= 3, 60)
        now = time.time_ns()
        goal1(pose_msg(*new_goal, now))
        goal2(pose_msg(float("nan"), 1.0, now))  # not finite
        goal2(pose_msg(1.0, 1.0, now, frame="odom"))  # another frame
        goal2(pose_msg(1.0, 1.0, 0))  # stale (a zero stamp)
        goal2(pose_msg(1.5, 2.95, now))  # inside obstacle O1
        goal2(pose_msg(1.0, 1.0, now), attachment=False)  # no attachment: rmw_zenoh drops it too
        goal2(b"\x00\x01\x00\x00\x01\x02")  # truncated CDR
        goal2(b"\x00\x00\x00\x00" + bytes(100))  # big-endian CDR header
        wrong_type(odom_msg(np.zeros(2), 0.0, now))

    nodes, log = run_team(sc, ros_router, [base, operator])
    ros.close()
    summary = summarize(log)
    assert summary["verdict"] == "safe"
    kinds = [(e["agent"], e["kind"]) for e in log.events]
    assert ("a1", "ros_goal") in kinds and ("a1", "goal_applied") in kinds
    assert not [k for k in kinds if k[1] in ("fallback", "fallback_infeasible", "odom_late")], kinds
    # a1 went to the new goal (0.99 m from its scenario goal), the others to theirs
    final = log.states[:, -1, :2]
    assert np.linalg.norm(final[0] - new_goal) < 0.05, final[0]
    for i in (1, 3):
        assert np.linalg.norm(final[i] - sc.agents[i].goal_array) < 0.05
    # a2: every bad goal dropped with its reason, none applied (its goal is the scenario's)
    n2 = nodes[1].ros
    reasons = {k.split(":", 1)[1] for k in n2.dropped}
    assert {"not_finite", "frame", "stale", "clearance", "no_attachment", "malformed"} <= reasons, n2.dropped
    assert np.array_equal(nodes[1].agent.p.goal, sc.agents[1].goal_array)
    assert n2.received["goal"] == 7  # the Odometry on its own key never reached the PoseStamped subscription
    assert np.linalg.norm(final[1] - sc.agents[1].goal_array) < 0.05
    # a3: from step 1 on, the measured state is the odometry sent (never the simulated plant's)
    n3 = nodes[2].ros
    assert n3.odom_used >= sc.steps - 3, n3.odom_used
    sent = np.array(sent_odom)
    used = 0
    for t in range(1, sc.steps):
        diff = sent - log.states[2, t]
        diff[:, 2] = (diff[:, 2] + np.pi) % (2 * np.pi) - np.pi  # the heading comes back from a quaternion
        used += np.min(np.linalg.norm(diff, axis=1)) < 1e-9
    assert used == n3.odom_used
    # cmd_vel is the applied input, step by step
    for i, a in ((0, "a1"), (2, "a3")):
        by = {s["seq"]: s["msg"].twist for s in ros.samples[f"/{a}/cmd_vel"]}
        got = np.array([[by[t + 1].linear.x, by[t + 1].angular.z] for t in range(sc.steps)])
        assert np.allclose(got, log.inputs[i], atol=1e-12)


def hold_scene(steps: int) -> Scenario:
    """Two robots with goals 12 m away (beyond the horizon's reach: the hold mode, routing on by auto)."""
    return Scenario(
        name="hold-ros",
        dt=0.2,
        horizon=20,
        steps=steps,
        seed=3,
        workspace=(-8.0, 8.0, -8.0, 8.0),
        disturbance=DisturbanceSpec(position=0.0016667, heading=0.00066667),
        robot=ROBOT,
        agents=(
            AgentSpec(id="a", start=(-6.0, 0.0, 0.0), goal=(6.0, 0.0), robot=ROBOT),
            AgentSpec(id="b", start=(0.0, -6.0, 1.5708), goal=(0.0, 6.0), robot=ROBOT),
        ),
        obstacles=(ObstacleSpec(id="pillar", vertices=((2.5, 1.0), (3.5, 1.0), (3.5, 2.0), (2.5, 2.0))),),
        controller=ControllerSpec(terminal=TerminalSpec(mode="hold"), solve_budget=None),
    )


def test_in_the_hold_mode_a_goal_over_ros_moves_the_reference_and_the_run_stays_safe(ros_router):
    sc = hold_scene(steps=25)
    new_goal = np.array([-3.0, -4.0])  # a starts at (-6, 0) heading east to (6, 0): this one is to its right
    ros = RmwListener(ros_router)
    ros.subscribe("/a/pose", POSE)
    goal = ros.publisher("/a/goal_pose", POSE)

    def operator() -> None:
        ros.wait(lambda: len(ros.samples["/a/pose"]) >= 2, 60)
        goal(pose_msg(*new_goal, time.time_ns()))

    nodes, log = run_team(sc, ros_router, [operator])
    ros.close()
    a = nodes[0].agent
    assert a.hold_mode and a.router is not None
    kinds = [(e["kind"], e["step"]) for e in log.events if e["agent"] == "a"]
    t_goal = next(t for k, t in kinds if k == "ros_goal")
    assert [t for k, t in kinds if k == "goal_applied"] == [t_goal], kinds  # at once: the candidate ignores goals
    assert np.array_equal(a.p.goal, new_goal) and np.array_equal(a.router.goal, new_goal)
    route = a.router.route  # the route to the new goal: the cost's reference follows it
    assert route is not None and np.allclose(route.at(route.length), new_goal, atol=1e-9)
    summary = summarize(log)
    assert summary["verdict"] == "safe" and summary["fallbacks"] == 0, summary
    # a turned toward the new goal: closer to it at the end than when it came, and off its old course, right
    x = log.states[0]
    assert np.linalg.norm(x[-1, :2] - new_goal) < np.linalg.norm(x[t_goal, :2] - new_goal) - 0.3, x[-1]
    assert x[-1, 1] < x[t_goal, 1] - 0.1, x[-1]
