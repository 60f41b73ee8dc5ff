"""``drmpc export RUN_DIR --mcap FILE``: a run folder as MCAP with ROS 2 messages (the ``mcap`` extra).

The file follows rosbag2's MCAP layout (profile ``ros2``, schemas ``ros2msg``, messages ``cdr``), so Foxglove
and ``ros2 bag info|play`` (the MCAP storage plugin) take it: each channel carries rosbag2's metadata,
``offered_qos_profiles`` (YAML, Jazzy's form: reliable, volatile, keep last 10, infinite durations) and
``topic_type_hash`` (REP-2016 ``RIHS01_...``). Message definitions, hashes and CDR come from ``rosbags``
(its Jazzy type store), not from copies kept here. Topics, in the frame ``map`` (``cmd_vel``: the robot's),
the names the live ``--ros`` interface uses:

* ``/<agent>/pose``       ``geometry_msgs/PoseStamped``    the head point and heading at every instant
* ``/<agent>/body``       ``geometry_msgs/PolygonStamped`` the body polygon at every instant
* ``/<agent>/trajectory`` ``nav_msgs/Path``                the path driven so far, at every instant
* ``/<agent>/cmd_vel``    ``geometry_msgs/TwistStamped``   the input applied at each step (frame ``<agent>/base_link``)
* ``/<agent>/plan``       ``nav_msgs/Path``                the nominal plan applied at each step (when the
  folder has ``plans.csv``, as ``drmpc run`` and ``drmpc launch`` write)
* ``/drmpc/obstacles/<id>`` ``geometry_msgs/PolygonStamped`` every obstacle, at every instant

**Time**: the run's own clock. Step t is stamped (header and MCAP log time) ``t * dt`` after the run's
start, which is time 0: the first messages are at 0 ns. (Earlier versions started at 1 s; a player that
treats a zero stamp as unset can shift the bag with ``ros2 bag play --start-offset``.)
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import MissingExtra

POSE = "geometry_msgs/msg/PoseStamped"
PATH = "nav_msgs/msg/Path"
POLYGON = "geometry_msgs/msg/PolygonStamped"
TWIST = "geometry_msgs/msg/TwistStamped"
#: the message types of the export
MSGTYPES = (POSE, PATH, POLYGON, TWIST)
#: ``offered_qos_profiles`` of every channel: rosbag2's YAML (version 9, Jazzy) of a reliable, volatile,
#: keep-last-10 publisher with infinite deadline, lifespan and lease (RMW_DURATION_INFINITE)
OFFERED_QOS = """- history: keep_last
  depth: 10
  reliability: reliable
  durability: volatile
  deadline:
    sec: 9223372036
    nsec: 854775807
  lifespan:
    sec: 9223372036
    nsec: 854775807
  liveliness: automatic
  liveliness_lease_duration:
    sec: 9223372036
    nsec: 854775807
  avoid_ros_namespace_conventions: false"""


def _typestore() -> Any:
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise MissingExtra("mcap", "rosbags", "drmpc export --mcap") from None
    return get_typestore(Stores.ROS2_JAZZY)


def msgdefs() -> dict[str, str]:
    """The ``ros2msg`` definitions (concatenated, as rosbag2 writes them) of the exported types, from rosbags."""
    ts = _typestore()
    return {t: str(ts.generate_msgdef(t, ros_version=2)[0]) for t in MSGTYPES}


PLAN_COLUMNS = ("step", "agent", "k", "x", "y", "theta")


def write_plans_csv(path: str | os.PathLike[str], agent_ids: tuple[str, ...], plans: np.ndarray) -> Path:
    """``plans.csv``: the nominal plan xi_bar*(k|t) applied at every step (``plans`` is ``(A, T, N+1, 3)``)."""
    from ..core import write_text_atomic

    lines = [",".join(PLAN_COLUMNS)]
    A, T, K, _ = plans.shape
    for t in range(T):
        for i in range(A):
            if not np.all(np.isfinite(plans[i, t])):
                continue
            for k in range(K):
                x, y, th = (repr(float(v)) for v in plans[i, t, k])
                lines.append(f"{t},{agent_ids[i]},{k},{x},{y},{th}")
    return write_text_atomic(Path(path), "\n".join(lines) + "\n")


def read_plans_csv(path: str | os.PathLike[str]) -> dict[tuple[int, str], np.ndarray]:
    """``(step, agent) -> (N+1, 3)`` from a ``plans.csv``."""
    out: dict[tuple[int, str], list[list[float]]] = {}
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    if not rows or tuple(rows[0]) != PLAN_COLUMNS:
        raise ValueError(f"{path}: expected the header {','.join(PLAN_COLUMNS)}")
    for r in rows[1:]:
        out.setdefault((int(r[0]), r[1]), []).append([float(r[3]), float(r[4]), float(r[5])])
    return {k: np.asarray(v, float) for k, v in out.items()}


class _Messages:
    """rosbags message objects of the exported types."""

    def __init__(self, ts: Any) -> None:
        self.ts, T = ts, ts.types
        self.T = T

    def stamp(self, ns: int) -> Any:
        return self.T["builtin_interfaces/msg/Time"](sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))

    def header(self, ns: int, frame: str = "map") -> Any:
        return self.T["std_msgs/msg/Header"](stamp=self.stamp(ns), frame_id=frame)

    def pose(self, x: float, y: float, th: float, ns: int) -> Any:
        T = self.T
        pose = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(th / 2.0), w=math.cos(th / 2.0)),
        )
        return T[POSE](header=self.header(ns), pose=pose)

    def polygon(self, vertices: np.ndarray, ns: int) -> Any:
        T = self.T
        pts = [T["geometry_msgs/msg/Point32"](x=float(x), y=float(y), z=0.0) for x, y in vertices]
        return T[POLYGON](header=self.header(ns), polygon=T["geometry_msgs/msg/Polygon"](points=pts))

    def path(self, states: np.ndarray, stamps: list[int], ns: int) -> Any:
        poses = [self.pose(s[0], s[1], s[2], tk) for s, tk in zip(states, stamps, strict=True)]
        return self.T[PATH](header=self.header(ns), poses=poses)

    def twist(self, v: float, w: float, ns: int, frame: str) -> Any:
        T = self.T
        V3 = T["geometry_msgs/msg/Vector3"]
        tw = T["geometry_msgs/msg/Twist"](linear=V3(x=float(v), y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=float(w)))
        return T[TWIST](header=self.header(ns, frame), twist=tw)


def export_mcap(run_dir: str | os.PathLike[str], mcap_file: str | os.PathLike[str]) -> dict[str, Any]:
    """Write the run folder ``run_dir`` as MCAP; returns ``{"messages": n, "topics": {topic: count}}``."""
    ts = _typestore()
    try:
        from mcap.writer import Writer
    except ImportError:
        raise MissingExtra("mcap", "mcap", "drmpc export --mcap") from None
    from ..errors import ScenarioError
    from ..scenario import load_scenario
    from .runlog import read_trajectory_csv

    run = Path(run_dir)
    for name in ("scenario.yaml", "trajectory.csv"):
        if not (run / name).is_file():
            raise ScenarioError("RUN_DIR", f"{run / name} not found; expected a run folder of drmpc run or launch")
    sc = load_scenario(run / "scenario.yaml")
    traj = read_trajectory_csv(run / "trajectory.csv")
    plans = read_plans_csv(run / "plans.csv") if (run / "plans.csv").is_file() else {}
    ids, states, inputs = traj["agent_ids"], traj["states"], traj["inputs"]
    bodies = {a.id: a.body for a in sc.agents}
    dt_ns = int(round(sc.dt * 1e9))
    M = _Messages(ts)
    defs = msgdefs()
    counts: dict[str, int] = {}
    out = Path(mcap_file)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2", library="drmpc")
        schema = {t: w.register_schema(name=t, encoding="ros2msg", data=defs[t].encode()) for t in MSGTYPES}
        channels: dict[str, int] = {}

        def put(topic: str, kind: str, msg: Any, ns: int) -> None:
            if topic not in channels:
                meta = {"offered_qos_profiles": OFFERED_QOS, "topic_type_hash": str(ts.hash_rihs01(kind))}
                channels[topic] = w.register_channel(topic, "cdr", schema[kind], meta)
            n = counts.get(topic, 0)
            w.add_message(channels[topic], ns, bytes(ts.serialize_cdr(msg, kind)), ns, sequence=n)
            counts[topic] = n + 1

        T1 = states.shape[1]
        for n in range(T1):
            ns = n * dt_ns  # the run's clock: step 0 at 0
            for o in sc.obstacles:
                put(f"/drmpc/obstacles/{o.id}", POLYGON, M.polygon(o.polytope.vertices, ns), ns)
            for i, aid in enumerate(ids):
                x, y, th = states[i, n]
                put(f"/{aid}/pose", POSE, M.pose(x, y, th, ns), ns)
                world = bodies[aid].transform(np.array([x, y]), float(th)).vertices
                put(f"/{aid}/body", POLYGON, M.polygon(world, ns), ns)
                put(f"/{aid}/trajectory", PATH, M.path(states[i, : n + 1], [k * dt_ns for k in range(n + 1)], ns), ns)
                if n < inputs.shape[1]:
                    cmd = M.twist(inputs[i, n, 0], inputs[i, n, 1], ns, f"{aid}/base_link")
                    put(f"/{aid}/cmd_vel", TWIST, cmd, ns)
                plan = plans.get((n, aid))
                if plan is not None:
                    put(f"/{aid}/plan", PATH, M.path(plan, [ns + k * dt_ns for k in range(len(plan))], ns), ns)
        w.finish()
    return {"messages": sum(counts.values()), "topics": counts}
