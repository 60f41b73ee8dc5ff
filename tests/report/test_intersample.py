"""The continuous-time verdict: exact arcs plus the blend between the instants, sub-sampled with a stated bound."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from drmpc.core import arc_poses, exact_np, signed_distance
from drmpc.report import metrics
from drmpc.report.intersample import (
    MAX_SUBSTEPS,
    blends,
    body_speeds,
    continuous_distances,
    default_target,
)
from drmpc.scenario import RobotSpec
from synthetic_logs import box_robot, four_agent_log, make_log, square, stationary


def _continuous(log, **kw):
    D = metrics.pairwise_distances(log)
    O = metrics.obstacle_distances(log)  # noqa: E741
    return continuous_distances(log, D, O, d_min=metrics.d_min(log), **kw), D, O


def _driven(starts, inputs, ells, dt, steps=1):
    """States ``(A, steps+1, 3)`` of the exact unicycle under held inputs (no blend)."""
    X = np.zeros((len(starts), steps + 1, 3))
    for i, (x0, u, ell) in enumerate(zip(starts, inputs, ells, strict=True)):
        X[i, 0] = x0
        for t in range(steps):
            X[i, t + 1] = exact_np(X[i, t], u, ell, dt)
    return X


def crossing_log(second_start=(0.0, -1.0, math.pi / 2), second_speed=2.0):
    """Two 0.2 m squares on crossing paths, one step of 1 s: r1 along x through the origin, r2 along y."""
    starts = [(-1.0, 0.0, 0.0), second_start]
    U = np.array([[[2.0, 0.0]], [[second_speed, 0.0]]])
    robot = box_robot(0.2)
    X = _driven(starts, U[:, 0], [robot.offset] * 2, 1.0)
    return make_log(X, U, robots=[robot, robot], dt=1.0, d_min=0.05)


def test_bodies_overlapping_only_between_samples_are_caught_by_the_continuous_check():
    log = crossing_log()
    s = metrics.summarize(log, substeps=8)
    json.dumps(s, allow_nan=False)
    # at the instants the squares are 1 m (t = 0) and more apart: the sampled check sees nothing
    assert s["collisions"] == 0 and s["safe_distance_violations"] == 0
    assert s["safety_events"]["sampled"] == {"collisions": 0, "d_min_violations": 0}
    assert s["min_agent_distance"]["value"] > 1.0
    # half-way both are at the origin: the same square, overlapping by its full side
    c = s["min_agent_distance_continuous"]
    assert c["value"] == pytest.approx(-0.2, abs=1e-12)
    assert (c["step"], c["fraction"], c["time"], c["agents"]) == (0, 0.5, 0.5, ["r1", "r2"])
    assert s["safety_events"]["continuous"]["collisions"] == 1  # one (step, pair) event
    assert s["safety_events"]["continuous"]["d_min_violations"] == 1
    assert s["verdict"] == "unsafe"


def test_the_same_paths_without_meeting_are_safe():
    log = crossing_log(second_start=(0.0, -1.0, math.pi / 2), second_speed=0.0)  # r2 waits below the crossing
    s = metrics.summarize(log)
    assert s["safety_events"]["continuous"] == {
        "collisions": 0,
        "d_min_violations": 0,
        "possible_collisions": 0,
        "possible_d_min_violations": 0,
    }
    # r1 passes 0.8 m above r2's square (gap between the faces): the continuous minimum is that gap
    assert s["min_agent_distance_continuous"]["value"] == pytest.approx(0.8, abs=1e-12)
    assert s["verdict"] == "safe"


def _diagonal_pass(driven: bool, a: float = 0.3, f_star: float = 0.37, vdt: float = 2.0):
    """An axis-aligned 0.2 m square whose lower-left corner passes the obstacle's upper-right corner (0.1, 0.1)
    on the line of direction (1, -1), closest (``a`` metres) at fraction ``f_star``; moved by the arc
    (``driven``: heading -pi/4, footprint turned by +pi/4 so the body is axis-aligned) or by the blend alone
    (zero input, heading 0)."""
    d = np.array([1.0, -1.0]) / math.sqrt(2.0)
    corner = np.array([0.1, 0.1]) + a * np.array([1.0, 1.0]) / math.sqrt(2.0)
    p0 = corner + 0.1 - f_star * vdt * d
    p1 = p0 + vdt * d
    if driven:
        c, s_ = math.cos(math.pi / 4), math.sin(math.pi / 4)
        foot = tuple((c * x - s_ * y, s_ * x + c * y) for x, y in square(0.0, 0.0, 0.2))
        robot = RobotSpec(footprint=foot)
        th = -math.pi / 4
        X = np.array([[[*p0, th], [*p1, th]]])
        U = np.array([[[vdt, 0.0]]])
    else:
        robot = box_robot(0.2)
        X = np.array([[[*p0, 0.0], [*p1, 0.0]]])
        U = np.zeros((1, 1, 2))
    log = make_log(X, U, robots=[robot], obstacles=[square(0.0, 0.0, 0.2)], dt=1.0, d_min=0.05)

    def exact(f: np.ndarray) -> np.ndarray:
        """Closed form of the box-box distance along the pass (both gaps positive near the closest point)."""
        rel = (corner - np.array([0.1, 0.1]))[None, :] + (np.asarray(f)[:, None] - f_star) * vdt * d[None, :]
        gx, gy = rel[:, 0], rel[:, 1]
        return np.hypot(np.maximum(gx, 0.0), np.maximum(gy, 0.0))

    return log, exact


@pytest.mark.parametrize("driven", [True, False], ids=["arc", "blend"])
@pytest.mark.parametrize("n", [5, 8, 37])
def test_straight_pass_matches_the_closed_form(driven, n):
    a, f_star = 0.3, 0.37
    log, exact = _diagonal_pass(driven, a, f_star)
    if driven:
        np.testing.assert_allclose(blends(log), 0.0, atol=1e-15)  # the arc explains the motion
    cont, _, O = _continuous(log, substeps=n, cull=False)
    grid = np.arange(n + 1) / n
    want = exact(grid)
    k = int(np.argmin(want))
    assert cont.obstacles[0, 0, 0] == pytest.approx(want[k], abs=1e-12)
    assert cont.obstacle_fraction[0, 0, 0] == pytest.approx(grid[k])
    # what sub-sampling can miss: the true minimum a lies within the stated bound, L = 2 m/s here
    assert cont.speeds[0, 0] == pytest.approx(2.0, rel=1e-12)
    assert cont.obstacle_bound[0, 0, 0] == pytest.approx(2.0 / (2 * n))
    assert a <= cont.obstacles[0, 0, 0] + 1e-12 <= a + cont.obstacle_bound[0, 0, 0] + 1e-12
    # the instants alone see far less of the dip
    assert O[:, 0, 0].min() > a + 0.2


def test_default_sub_sampling_meets_the_target_and_finds_the_minimum():
    a = 0.3
    log, _ = _diagonal_pass(True, a, 0.37)
    s = metrics.summarize(log)
    info = s["intersample"]
    assert info["target_m"] == default_target(0.05) == pytest.approx(0.005)
    assert info["bound_obstacles_m"] <= info["target_m"] and not info["capped"]
    assert info["substeps_max"] == math.ceil(2.0 / (2 * 0.005))
    m = s["min_obstacle_distance_continuous"]
    assert a <= m["value"] + 1e-12 <= a + m["bound"] + 1e-12
    assert (m["agent"], m["obstacle"], m["step"]) == ("r1", "o1", 0)
    assert "(L_i + L_j) dt / (2 n)" in info["bound"] and "blend" in info["motion"]


def test_a_capped_sub_sampling_states_its_larger_bound():
    log, _ = _diagonal_pass(True)
    cont, _, _ = _continuous(log, target=1e-9)
    assert cont.obstacle_substeps.max() == MAX_SUBSTEPS
    assert cont.obstacle_bound.max() == pytest.approx(2.0 / (2 * MAX_SUBSTEPS))
    from drmpc.report.intersample import intersample_info

    info = intersample_info(cont)
    assert info["capped"] is True and info["bound_obstacles_m"] > info["target_m"]


@pytest.mark.parametrize("blend_only", [False, True], ids=["inputs", "blend-only"])
@pytest.mark.parametrize("coarse", [1, 2, 3, 7])
def test_finer_sub_sampling_never_finds_less_than_coarse_minus_the_bound(coarse, blend_only):
    """On a log whose inputs do not explain its states (large blends; with ``blend_only`` the inputs are zero
    and the blend is all the motion), every step and pair: a much finer sub-sampling (itself an upper bound
    of the true minimum) stays above coarse minus the coarse bound, and the coarse values are real distances
    of the motion (never below the fine minimum by more than rounding when the grids nest)."""
    log = four_agent_log()
    if blend_only:
        log.inputs = np.zeros_like(log.inputs)
    assert np.abs(blends(log)[..., :2]).max() > 0.1
    c, _, _ = _continuous(log, substeps=coarse, cull=False)
    fine, _, _ = _continuous(log, substeps=coarse * 96, cull=False)
    iu = np.triu_indices(4, k=1)
    for got, ref, bound in (
        (c.pairs[:, iu[0], iu[1]], fine.pairs[:, iu[0], iu[1]], c.pair_bound[:, iu[0], iu[1]]),
        (c.obstacles, fine.obstacles, c.obstacle_bound),
    ):
        assert np.all(ref >= got - bound - 1e-12)
        assert np.all(ref <= got + 1e-12)  # the fine grid holds the coarse one
        assert np.any(ref < got - 1e-6)  # and does find lower values in between: the test can fail


def test_one_substep_is_the_sampled_distances_exactly():
    log = four_agent_log()
    c, D, O = _continuous(log, substeps=1, cull=False)
    iu = np.triu_indices(4, k=1)
    # the same batch kernel, to rounding (its sums run in another order on other array shapes)
    np.testing.assert_allclose(c.pairs[:, iu[0], iu[1]], np.minimum(D[:-1], D[1:])[:, iu[0], iu[1]], rtol=0, atol=1e-12)
    np.testing.assert_allclose(c.obstacles, np.minimum(O[:-1], O[1:]), rtol=0, atol=1e-12)
    assert np.all(c.pair_fraction[:, iu[0], iu[1]] <= 1.0) and np.all(c.pair_bound[:, iu[0], iu[1]] > 0.0)


def test_culling_keeps_the_minima_and_every_event():
    log = four_agent_log()
    full, D, O = _continuous(log, cull=False)
    kept, _, _ = _continuous(log)
    assert np.isfinite(kept.obstacles).sum() < np.isfinite(full.obstacles).sum()
    assert kept.pairs.min() == full.pairs.min() and kept.obstacles.min() == full.obstacles.min()
    ev = np.isfinite(kept.pairs)
    np.testing.assert_array_equal(kept.pairs[ev], full.pairs[ev])
    # every culled step is provably clear of d_min + bound and of the minimum
    dmin = metrics.d_min(log)
    culled = ~np.isfinite(kept.obstacles)
    assert np.all(full.obstacles[culled] > np.maximum(dmin + full.obstacle_bound[culled], full.obstacles.min()))


def test_arc_rows_equal_one_call_per_row_and_the_speeds_bound_the_motion():
    log = four_agent_log()
    b = blends(log)
    X, U = log.states, log.inputs
    ell = log.scenario.agents[0].robot.offset
    for i, t in [(0, 0), (2, 5), (3, 11)]:
        end = arc_poses(X[i, t], U[i, t], ell, log.dt, np.array([1.0]))[0]
        np.testing.assert_array_equal(b[i, t], X[i, t + 1] - end)
    # L_i bounds the speed of every body vertex along the blended motion (finite differences)
    L = body_speeds(log)
    f = np.linspace(0.0, 1.0, 401)
    i, t = 1, 4
    pose = arc_poses(X[i, t], U[i, t], ell, log.dt, f) + f[:, None] * b[i, t]
    verts = np.array([log.scenario.agents[i].body.transform(p[:2], p[2]).vertices for p in pose])
    speed = np.linalg.norm(np.diff(verts, axis=0), axis=-1).max() / (log.dt / 400)
    assert speed <= L[i, t] + 1e-9 and speed > 0.5 * L[i, t]


def test_no_steps_no_obstacles_one_agent():
    s = metrics.summarize(make_log(stationary([(0.0, 0.0, 0.0)], 0)))
    assert s["min_agent_distance_continuous"]["value"] is None
    assert s["min_obstacle_distance_continuous"]["value"] is None
    assert s["safety_events"]["continuous"]["collisions"] == 0 and s["verdict"] == "safe"
    json.dumps(s, allow_nan=False)


def test_exact_geometry_decides_the_reported_minimum():
    log = crossing_log()
    cont, _, _ = _continuous(log, substeps=8)
    assert cont.pair_fraction[0, 0, 1] == 0.5
    # r1 and r2 half-way along their motions, placed and measured by the geometry module itself
    b = blends(log)
    bodies = []
    for i in range(2):
        ell = log.scenario.agents[i].robot.offset
        pose = arc_poses(log.states[i, 0], log.inputs[i, 0], ell, 1.0, np.array([0.5]))[0] + 0.5 * b[i, 0]
        bodies.append(log.scenario.agents[i].body.transform(pose[:2], pose[2]))
    assert cont.pairs[0, 0, 1] == cont.pairs[0, 1, 0] == signed_distance(*bodies)
