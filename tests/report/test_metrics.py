"""Metrics against hand computations and against drmpc.core.geometry itself."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drmpc.core import point_polygon_distance, signed_distance
from drmpc.report import metrics
from drmpc.scenario import RobotSpec
from synthetic_logs import box_robot, four_agent_log, make_log, square, stationary

# ---------------------------------------------------------------------------------------------------------
# distances


def test_two_unit_boxes_one_metre_apart():
    log = make_log(stationary([(0.0, 0.0, 0.0), (2.0, 0.0, 0.0)], 3))
    D = metrics.pairwise_distances(log)
    assert D.shape == (4, 2, 2)
    assert np.allclose(D[:, 0, 1], 1.0, atol=1e-15)
    assert np.array_equal(D[:, 0, 1], D[:, 1, 0])
    assert np.all(np.isinf(D[:, 0, 0])) and np.all(np.isinf(D[:, 1, 1]))


def test_rotated_box_hand_value():
    # a unit box turned by 45 deg reaches sqrt(1/2) along x; the other box's left face is at x = 1.5
    log = make_log(stationary([(0.0, 0.0, np.pi / 4), (2.0, 0.0, 0.0)], 1))
    assert metrics.pairwise_distances(log)[0, 0, 1] == pytest.approx(1.5 - np.sqrt(0.5), abs=1e-14)


def test_overlap_is_negative_and_a_collision():
    X = stationary([(0.0, 0.0, 0.0), (3.0, 0.0, 0.0)], 4)
    X[1, 2:4, 0] = 0.8  # overlap by 0.2 at instants 2 and 3
    log = make_log(X)
    D = metrics.pairwise_distances(log)
    assert D[2, 0, 1] == pytest.approx(-0.2, abs=1e-14)
    s = metrics.summarize(log)
    assert s["collisions"] == 2
    assert s["safe_distance_violations"] == 2
    assert s["verdict"] == "unsafe"
    assert s["min_agent_distance"]["value"] == pytest.approx(-0.2, abs=1e-14)
    assert s["min_agent_distance"]["step"] == 2
    assert s["min_agent_distance"]["agents"] == ["r1", "r2"]
    assert s["min_agent_distance"]["time"] == pytest.approx(2 * log.dt)


def test_touching_counts_as_collision():
    log = make_log(stationary([(0.0, 0.0, 0.0), (1.0, 0.0, 0.0)], 1))
    assert metrics.pairwise_distances(log)[0, 0, 1] == 0.0
    assert metrics.summarize(log)["collisions"] == 2


def test_obstacle_distances_hand_values():
    X = stationary([(0.0, 0.0, 0.0), (0.0, 5.0, 0.0)], 2)
    X[0, 2, 0] = 2.7  # box [2.2, 3.2] overlaps the obstacle [3, 4] by 0.2
    log = make_log(X, obstacles=[square(3.5, 0.0), ((0.0, 7.0), (1.0, 7.0), (0.5, 8.0))])
    O = metrics.obstacle_distances(log)  # noqa: E741
    assert O.shape == (3, 2, 2)
    assert O[0, 0, 0] == pytest.approx(2.5, abs=1e-14)
    assert O[2, 0, 0] == pytest.approx(-0.2, abs=1e-14)
    assert O[0, 1, 1] == pytest.approx(1.5, abs=1e-14)  # top face y = 5.5 to the triangle's base y = 7
    s = metrics.summarize(log)
    assert s["min_obstacle_distance"] == {
        "value": pytest.approx(-0.2, abs=1e-14),
        "step": 2,
        "time": pytest.approx(1.0),
        "agent": "r1",
        "obstacle": "o1",
    }
    assert s["collisions"] == 1 and s["verdict"] == "unsafe"


def test_no_obstacles_and_single_agent():
    log = make_log(stationary([(0.0, 0.0, 0.3)], 3))
    assert metrics.pairwise_distances(log).shape == (4, 1, 1)
    assert metrics.obstacle_distances(log).shape == (4, 1, 0)
    s = metrics.summarize(log)
    assert s["min_agent_distance"]["value"] is None
    assert s["min_obstacle_distance"]["value"] is None
    assert s["collisions"] == 0 and s["verdict"] == "safe"
    json.dumps(s, allow_nan=False)


def test_centre_and_vertex_distances():
    log = make_log(stationary([(0.0, 0.0, 0.0), (3.0, 4.0, 1.0), (0.0, -2.0, 0.0)], 2), obstacles=[square(5, 5)])
    C = metrics.centre_distances(log, 0)
    assert C.shape == (3, 3)
    assert np.all(np.isinf(C[:, 0]))
    assert np.allclose(C[:, 1], 5.0) and np.allclose(C[:, 2], 2.0)
    assert np.array_equal(metrics.centre_distances(log, "r2")[:, 0], C[:, 1])
    V = metrics.vertex_distances(log, 0, "o1")
    assert V.shape == (3, 4)
    expected = np.hypot([4.5, 5.5, 5.5, 4.5], [4.5, 4.5, 5.5, 5.5])
    assert np.allclose(V[0], expected)
    with pytest.raises(KeyError):
        metrics.vertex_distances(log, 0, "nope")


def _regular(n: int, r: float, phase: float, cx: float = 0.0, cy: float = 0.0) -> tuple:
    a = phase + 2 * np.pi * np.arange(n) / n
    return tuple(zip((cx + r * np.cos(a)).tolist(), (cy + r * np.sin(a)).tolist(), strict=True))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_batch_distances_equal_geometry(seed):
    """The vectorised kernel and the refined values agree with geometry.signed_distance on the bodies."""
    rng = np.random.default_rng(seed)
    A, T = 4, 3
    robots = [
        RobotSpec(footprint=_regular(int(rng.integers(3, 8)), float(rng.uniform(0.2, 0.8)), rng.uniform(0, 1)))
        for _ in range(A)
    ]
    obstacles = [_regular(int(rng.integers(3, 7)), 0.7, rng.uniform(0, 1), *rng.uniform(-2, 2, 2)) for _ in range(2)]
    X = np.concatenate([rng.uniform(-2.5, 2.5, (A, T + 1, 2)), rng.uniform(-4, 4, (A, T + 1, 1))], axis=-1)
    log = make_log(X, robots=robots, obstacles=obstacles)
    fast = metrics.pairwise_distances(log, exact_below=-np.inf)
    mixed = metrics.pairwise_distances(log)
    ofast = metrics.obstacle_distances(log, exact_below=-np.inf)
    omixed = metrics.obstacle_distances(log)
    for t in range(T + 1):
        bodies = [log.scenario.agents[i].body.transform(X[i, t, :2], X[i, t, 2]) for i in range(A)]
        for i in range(A):
            for j in range(A):
                if i != j:
                    ref = signed_distance(bodies[i], bodies[j])
                    assert fast[t, i, j] == pytest.approx(ref, abs=1e-12)
                    assert mixed[t, i, j] == pytest.approx(ref, abs=1e-12)
            for m, o in enumerate(log.scenario.obstacles):
                ref = signed_distance(bodies[i], o.polytope)
                assert ofast[t, i, m] == pytest.approx(ref, abs=1e-12)
                assert omixed[t, i, m] == pytest.approx(ref, abs=1e-12)


def test_distances_for_64_agents_take_seconds():
    rng = np.random.default_rng(1)
    A, T = 64, 100
    X = np.zeros((A, T + 1, 3))
    X[:, 0, :2] = rng.uniform(-8, 8, (A, 2))
    X[:, 1:] = rng.normal(0, 0.1, (A, T, 3))
    X = np.cumsum(X, axis=1)
    log = make_log(X, robots=[RobotSpec()] * A, obstacles=[square(0, 0, 2.0)])
    t0 = time.perf_counter()
    D = metrics.pairwise_distances(log)
    O = metrics.obstacle_distances(log)  # noqa: E741
    elapsed = time.perf_counter() - t0
    assert D.shape == (T + 1, A, A) and O.shape == (T + 1, A, 1)
    assert elapsed < 20.0, elapsed
    # spot checks against geometry
    for t, i, j in [(0, 0, 1), (50, 10, 20), (100, 62, 63)]:
        bi = log.scenario.agents[i].body.transform(X[i, t, :2], X[i, t, 2])
        bj = log.scenario.agents[j].body.transform(X[j, t, :2], X[j, t, 2])
        assert D[t, i, j] == pytest.approx(signed_distance(bi, bj), abs=1e-12)


# ---------------------------------------------------------------------------------------------------------
# constraints


def test_input_violation_zero_inside_and_flags_outside():
    robots = [box_robot(v_max=1.0, omega_max=1.5), box_robot(v_max=2.0, omega_max=0.5)]
    X = stationary([(0.0, 0.0, 0.0), (5.0, 0.0, 0.0)], 3)
    U = np.array(
        [
            [[1.0, -1.5], [-0.3, 0.2], [1.3, 0.0]],  # at the bound, inside, v beyond by 0.3
            [
                [1.3, 0.5],
                [-2.0, -0.5],
                [0.0, -0.9],
            ],  # inside its own (wider) v bound, at bounds, omega beyond
        ]
    )
    log = make_log(X, U, robots=robots)
    iv = metrics.input_violation(log)
    assert iv.shape == (2, 3)
    assert np.array_equal(iv[0, :2], [0.0, 0.0]) and np.array_equal(iv[1, :2], [0.0, 0.0])
    assert iv[0, 2] == pytest.approx(0.3) and iv[1, 2] == pytest.approx(0.4)
    idx = metrics.input_index(log)
    assert np.allclose(idx, [[1.0, 0.3, 1.3], [1.0, 1.0, 1.8]])
    s = metrics.summarize(log)
    assert s["max_input_violation"] == pytest.approx(0.4)
    assert s["inputs_in_bounds"] is False
    assert s["verdict"] == "safe"  # inputs are reported separately


def test_inputs_inside_give_exactly_zero():
    rng = np.random.default_rng(3)
    X = stationary([(0.0, 0.0, 0.0), (5.0, 0.0, 0.0)], 20)
    U = np.stack([rng.uniform(-1, 1, (2, 20)), rng.uniform(-1.5, 1.5, (2, 20))], axis=-1)
    log = make_log(X, U, robots=[RobotSpec(), RobotSpec()])
    assert np.array_equal(metrics.input_violation(log), np.zeros((2, 20)))
    assert np.all(metrics.input_index(log) <= 1.0)
    assert metrics.summarize(log)["inputs_in_bounds"] is True


def test_state_violation():
    X = stationary([(0.0, 0.0, 0.0), (5.0, 5.0, 0.0)], 2)
    X[0, 1, :2] = (11.0, 0.0)
    X[1, 2, :2] = (-11.0, 12.0)
    log = make_log(X)
    sv = metrics.state_violation(log)
    assert sv.shape == (2, 3)
    assert sv[0, 1] == pytest.approx(1.0) and sv[1, 2] == pytest.approx(np.hypot(1.0, 2.0))
    assert sv[0, 0] == 0.0 and sv[1, 1] == 0.0
    s = metrics.summarize(log)
    assert s["max_state_violation"] == pytest.approx(np.hypot(1.0, 2.0))
    assert s["verdict"] == "unsafe"


# ---------------------------------------------------------------------------------------------------------
# cost


def test_total_cost_hand_computation():
    X = np.array(
        [
            [[1.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.0, 0.0]],
            [[3.0, 4.0, 0.0], [3.0, 3.0, 0.0], [3.0, 2.0, 0.0]],
        ]
    )
    U = np.array([[[0.5, 0.2], [0.4, -1.0]], [[1.0, 0.0], [-1.0, 1.0]]])
    log = make_log(X, U, goals=[(0.0, 0.0), (3.0, 2.0)], Q=2.0, R=(0.5, 0.25))
    # agent 1: t0: 2*1 + 0.5*0.25 + 0.25*0.04 = 2.135; t1: 2*0.25 + 0.5*0.16 + 0.25*1 = 0.83
    # agent 2: t0: 2*4 + 0.5*1 = 8.5; t1: 2*1 + 0.5*1 + 0.25*1 = 2.75   (the final states are not charged)
    assert np.allclose(metrics.cost_per_agent(log), [2.135 + 0.83, 8.5 + 2.75])
    assert metrics.total_cost(log) == pytest.approx(2.135 + 0.83 + 8.5 + 2.75)
    s = metrics.summarize(log)
    assert s["total_cost"] == pytest.approx(14.215)
    assert s["cost_per_agent"] == {"r1": pytest.approx(2.965), "r2": pytest.approx(11.25)}


# ---------------------------------------------------------------------------------------------------------
# summary


def test_summary_of_a_safe_run():
    log = four_agent_log()
    s = metrics.summarize(log)
    json.dumps(s, allow_nan=False)
    assert s["verdict"] == "safe", s
    assert s["collisions"] == 0 and s["safe_distance_violations"] == 0
    assert s["guarantees_hold"] is True
    assert s["d_min"] == 1e-4  # from params, not the scenario default
    assert s["within_terminal_radius"] == {f"r{i}": True for i in range(1, 5)}
    assert set(s["final_goal_distance"]) == {"r1", "r2", "r3", "r4"}
    assert s["steps_to_goal"] == 12  # the synthetic paths arrive exactly at the last instant
    assert s["fallbacks"] == 0
    assert s["solve_ms"] == {"median": 2.0, "p95": 2.0, "max": 2.0, "mean": 2.0}
    assert s["iterations"] == {"median": 7.0, "max": 7}
    D = metrics.pairwise_distances(log)
    assert s["min_agent_distance"]["value"] == pytest.approx(float(D.min()))


def test_steps_to_goal_and_missing_terminal_radius():
    X = stationary([(0.0, 0.0, 0.0), (5.0, 0.0, 0.0)], 5)
    X[0, :3, 0] = [3.0, 1.0, 0.05]  # inside alpha = 0.1 from step 2 on
    X[1, 1, 0] = 6.0  # leaves and comes back at step 2
    params = {"agents": {"r1": {"alpha": 0.1}, "r2": {"alpha": 0.1}}}
    log = make_log(X, goals=[(0.0, 0.0), (5.0, 0.0)], params=params)
    s = metrics.summarize(log)
    assert s["steps_to_goal"] == 2
    assert s["within_terminal_radius"] == {"r1": True, "r2": True}
    assert s["final_goal_distance"] == {"r1": 0.0, "r2": 0.0}
    # one agent without a reported radius: its entry and steps_to_goal are null
    log.params = {"agents": {"r1": {"alpha": 0.1}, "r2": {}}}
    s = metrics.summarize(log)
    assert s["within_terminal_radius"] == {"r1": True, "r2": None}
    assert s["steps_to_goal"] is None
    log.params = {}
    s = metrics.summarize(log)
    assert s["within_terminal_radius"] == {"r1": None, "r2": None}
    assert s["guarantees_hold"] is None


def test_goal_not_reached_gives_null_steps():
    X = stationary([(0.0, 0.0, 0.0)], 3)
    log = make_log(X, goals=[(1.0, 0.0)], params={"agents": {"r1": {"alpha": 0.5}}})
    s = metrics.summarize(log)
    assert s["steps_to_goal"] is None and s["within_terminal_radius"] == {"r1": False}


def test_safe_distance_violation_without_collision():
    log = make_log(stationary([(0.0, 0.0, 0.0), (1.01, 0.0, 0.0)], 2), d_min=0.05)
    s = metrics.summarize(log)
    assert s["collisions"] == 0
    assert s["safe_distance_violations"] == 3
    assert s["verdict"] == "unsafe"
    # exactly at d_min (within 1e-9) is not a violation
    log = make_log(stationary([(0.0, 0.0, 0.0), (1.05, 0.0, 0.0)], 2), d_min=0.05)
    assert metrics.summarize(log)["safe_distance_violations"] == 0


def test_solver_statistics_use_ok_and_fallback_only():
    X = stationary([(0.0, 0.0, 0.0), (5.0, 0.0, 0.0)], 3)
    status = np.array([["ok", "fallback", "ok"], ["ok", "skipped", "fallback"]], dtype=object)
    ms = np.array([[1.0, 2.0, 3.0], [4.0, 1000.0, 5.0]])
    its = np.array([[3, 4, 5], [6, 99, 8]])
    log = make_log(X, status=status, solve_ms=ms, iterations=its)
    s = metrics.summarize(log)
    assert s["fallbacks"] == 2
    # the "skipped" agent-step (1000 ms, 99 iterations) is left out: values 1, 2, 3, 4, 5
    assert s["solve_ms"]["max"] == 5.0 and s["solve_ms"]["median"] == 3.0 and s["solve_ms"]["mean"] == 3.0
    assert s["solve_ms"]["p95"] == pytest.approx(np.percentile([1, 2, 3, 4, 5], 95))
    assert s["iterations"] == {"median": 5.0, "max": 8}


def test_guarantees_hold_copied_from_report():
    log = make_log(stationary([(0.0, 0.0, 0.0)], 1), report={"all_pass": np.bool_(False)})
    s = metrics.summarize(log)
    assert s["guarantees_hold"] is False
    json.dumps(s, allow_nan=False)


def test_point_polygon_consistency_of_vertex_distances():
    # vertex distances are >= the head point's distance to the obstacle polygon
    log = four_agent_log()
    poly = log.scenario.obstacles[0].polytope
    V = metrics.vertex_distances(log, 0, 0)
    for t in range(V.shape[0]):
        assert V[t].min() >= point_polygon_distance(log.states[0, t, :2], poly) - 1e-12
