"""Safety on states aligned by wall-clock time (a distributed run): a late agent's state is compared with where the
others were at the same time, not at the same step index."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from drmpc.core import exact_np, signed_distance
from drmpc.report import check_safety, metrics
from drmpc.report.timealigned import time_aligned, wall_times
from synthetic_logs import box_robot, make_log


def _late_log(delay: float | None):
    """r2 leaves the origin along y during step 0 (2 m/s, dt 1 s); r1 waits at (-1, 0) and crosses the origin
    along x during step 1. By step index they never meet; with r2's records ``delay`` seconds late (it hung
    before moving) r1 crosses the origin while r2 is still there."""
    robot = box_robot(0.2)
    ell = robot.offset
    X = np.zeros((2, 3, 3))
    U = np.zeros((2, 2, 2))
    X[0, 0] = X[0, 1] = (-1.0, 0.0, 0.0)
    U[0, 1] = (2.0, 0.0)
    X[0, 2] = exact_np(X[0, 1], U[0, 1], ell, 1.0)
    X[1, 0] = (0.0, 0.0, math.pi / 2)
    U[1, 0] = (2.0, 0.0)
    X[1, 1] = exact_np(X[1, 0], U[1, 0], ell, 1.0)
    X[1, 2] = X[1, 1]
    log = make_log(X, U, robots=[robot, robot], dt=1.0, d_min=0.05)
    if delay is not None:
        log.meta["network"] = {"times": {"r1": [0.0, 1.0, 2.0], "r2": [delay, 1.0 + delay, 2.0 + delay]}}
    return log


def test_a_late_agent_is_caught_by_the_time_aligned_check_and_not_by_the_step_index():
    on_time, late = _late_log(0.0), _late_log(1.5)
    s = metrics.summarize(late)
    json.dumps(s, allow_nan=False)
    # by step index (sampled and between samples) the two never come near each other
    assert s["collisions"] == 0 and s["safety_events"]["continuous"]["collisions"] == 0
    assert s["min_agent_distance_continuous"]["value"] > 0.5
    ta = s["time_aligned"]
    assert ta["checked"] and ta["verdict"] == "unsafe" and ta["collisions"] > 0
    # at 1.5 s r1 is half-way through its step 1 (at the origin), r2 has not left it yet
    assert ta["first"]["metric"] == "collision" and ta["first"]["agents"] == ["r1", "r2"]
    assert ta["first"]["steps"] == [1, 0] and 1.0 < ta["first"]["time"] <= 1.5
    assert ta["min_distance"] == pytest.approx(-0.2, abs=1e-9)  # the same square at the same place
    assert s["verdict"] == "unsafe"
    brk = check_safety(late)["first_break"]["collision"]
    assert brk["step"] == 0 and "same wall-clock time" in brk["detail"]
    # on time the time-aligned check agrees with the step-indexed one
    s0 = metrics.summarize(on_time)
    assert s0["time_aligned"]["verdict"] == "safe" and s0["verdict"] == "safe"
    assert s0["time_aligned"]["min_distance"] >= s0["min_agent_distance_continuous"]["value"] - 1e-12
    assert s0["time_aligned"]["lower_bound"] <= s0["min_agent_distance_continuous"]["value"]


def test_the_sampled_distances_and_the_lower_bound_are_exact_geometry_and_a_bound():
    """Every sample is an exact signed distance of the bodies where the time law puts them, and the certified
    lower bound is below every distance on a fine independent grid of wall-clock times."""
    log = _late_log(0.7)
    ta = time_aligned(log, substeps=8)
    tau = wall_times(log)
    robot = log.scenario.agents[0].robot
    fine = np.linspace(-0.5, 3.5, 2001)
    dists = []
    for g in fine:
        poses = []
        for i in range(2):
            k = int(np.clip(np.searchsorted(tau[i], g, side="right") - 1, 0, 1))
            f = float(np.clip((g - tau[i, k]) / (tau[i, k + 1] - tau[i, k]), 0.0, 1.0))
            poses.append(exact_np(log.states[i, k], log.inputs[i, k], robot.offset, f * log.dt))
        b = [log.scenario.agents[i].body.transform(p[:2], float(p[2])) for i, p in enumerate(poses)]
        dists.append(signed_distance(b[0], b[1]))
    assert ta["lower_bound"] <= min(dists) + 1e-12
    assert ta["min_distance"] >= min(dists) - 1e-12  # samples are a subset of the motion
    assert min(dists) >= ta["min_distance"] - 2 * ta["bound"]


def test_a_log_without_times_is_not_time_aligned():
    assert time_aligned(_late_log(None)) == {
        "checked": False,
        "reason": "no wall-clock times in the log (not a distributed run)",
    }
