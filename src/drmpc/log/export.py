"""``drmpc export RUN_DIR --mcap FILE``: a run folder as MCAP with ROS 2 messages (the ``mcap`` extra).

Foxglove Studio and the ROS 2 tools (``ros2 bag``'s MCAP storage) open the file. Topics, all in the frame
``map``, stamped with the run's time t·dt:

* ``/drmpc/<agent>/pose``       ``geometry_msgs/PoseStamped``  the head point and heading at every instant
* ``/drmpc/<agent>/body``       ``geometry_msgs/PolygonStamped`` the body polygon at every instant
* ``/drmpc/<agent>/trajectory`` ``nav_msgs/Path``              the path driven so far, at every instant
* ``/drmpc/<agent>/plan``       ``nav_msgs/Path``              the nominal plan applied at each step (when the
  folder has ``plans.csv``, as ``drmpc launch`` writes)
* ``/drmpc/obstacles/<id>``     ``geometry_msgs/PolygonStamped`` every obstacle, at every instant
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import MissingExtra

_HEADER = """builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec"""

_POSE = """geometry_msgs/Point position
geometry_msgs/Quaternion orientation
================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w"""

#: ROS 2 message definitions (the concatenated form MCAP's ``ros2msg`` schema encoding uses)
MSGDEFS: dict[str, str] = {
    "geometry_msgs/msg/PoseStamped": f"""std_msgs/Header header
geometry_msgs/Pose pose
================================================================================
MSG: std_msgs/Header
{_HEADER}
================================================================================
MSG: geometry_msgs/Pose
{_POSE}""",
    "nav_msgs/msg/Path": f"""std_msgs/Header header
geometry_msgs/PoseStamped[] poses
================================================================================
MSG: std_msgs/Header
{_HEADER}
================================================================================
MSG: geometry_msgs/PoseStamped
std_msgs/Header header
geometry_msgs/Pose pose
================================================================================
MSG: geometry_msgs/Pose
{_POSE}""",
    "geometry_msgs/msg/PolygonStamped": f"""std_msgs/Header header
geometry_msgs/Polygon polygon
================================================================================
MSG: std_msgs/Header
{_HEADER}
================================================================================
MSG: geometry_msgs/Polygon
geometry_msgs/Point32[] points
================================================================================
MSG: geometry_msgs/Point32
float32 x
float32 y
float32 z""",
}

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


def _stamp(t: float) -> dict[str, int]:
    sec = int(math.floor(t))
    return {"sec": sec, "nanosec": int(round((t - sec) * 1e9))}


def _pose(x: float, y: float, th: float, t: float) -> dict[str, Any]:
    return {
        "header": {"stamp": _stamp(t), "frame_id": "map"},
        "pose": {
            "position": {"x": float(x), "y": float(y), "z": 0.0},
            "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(th / 2.0), "w": math.cos(th / 2.0)},
        },
    }


def _polygon(vertices: np.ndarray, t: float) -> dict[str, Any]:
    return {
        "header": {"stamp": _stamp(t), "frame_id": "map"},
        "polygon": {"points": [{"x": float(x), "y": float(y), "z": 0.0} for x, y in vertices]},
    }


def _path(states: np.ndarray, times: np.ndarray, t: float) -> dict[str, Any]:
    return {
        "header": {"stamp": _stamp(t), "frame_id": "map"},
        "poses": [_pose(s[0], s[1], s[2], float(tk)) for s, tk in zip(states, times, strict=True)],
    }


def export_mcap(run_dir: str | os.PathLike[str], mcap_file: str | os.PathLike[str]) -> dict[str, Any]:
    """Write the run folder ``run_dir`` as MCAP; returns ``{"messages": n, "topics": {topic: count}}``."""
    try:
        from mcap_ros2.writer import Writer
    except ImportError:
        raise MissingExtra("mcap", "mcap-ros2-support", "drmpc export --mcap") from None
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
    ids, states = traj["agent_ids"], traj["states"]
    bodies = {a.id: a.body for a in sc.agents}
    t0 = 1.0  # stamps start at 1 s (some tools treat a zero stamp as unset)
    times = t0 + np.arange(states.shape[1]) * sc.dt
    counts: dict[str, int] = {}
    out = Path(mcap_file)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "wb") as fh:
        w = Writer(fh)
        schema = {name: w.register_msgdef(name, text) for name, text in MSGDEFS.items()}

        def put(topic: str, kind: str, msg: dict[str, Any], t: float) -> None:
            ns = int(round(t * 1e9))
            w.write_message(topic, schema[kind], msg, log_time=ns, publish_time=ns, sequence=counts.get(topic, 0))
            counts[topic] = counts.get(topic, 0) + 1

        for n, t in enumerate(times):
            for o in sc.obstacles:
                put(f"/drmpc/obstacles/{o.id}", "geometry_msgs/msg/PolygonStamped", _polygon(o.polytope.vertices, t), t)
            for i, aid in enumerate(ids):
                x, y, th = states[i, n]
                put(f"/drmpc/{aid}/pose", "geometry_msgs/msg/PoseStamped", _pose(x, y, th, t), t)
                world = bodies[aid].transform(np.array([x, y]), float(th)).vertices
                put(f"/drmpc/{aid}/body", "geometry_msgs/msg/PolygonStamped", _polygon(world, t), t)
                put(f"/drmpc/{aid}/trajectory", "nav_msgs/msg/Path", _path(states[i, : n + 1], times[: n + 1], t), t)
                plan = plans.get((n, aid))
                if plan is not None:
                    ptimes = t + np.arange(len(plan)) * sc.dt
                    put(f"/drmpc/{aid}/plan", "nav_msgs/msg/Path", _path(plan, ptimes, t), t)
        w.finish()
    return {"messages": sum(counts.values()), "topics": counts}
