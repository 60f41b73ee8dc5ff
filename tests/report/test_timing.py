"""Solve-time statistics of a run (drmpc.report.timing): per-agent percentiles, the team step, budget hits."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from drmpc.report import solve_time_line, solve_time_stats, summarize, team_step_ms
from drmpc.scenario import SOLVE_BUDGET_FRACTION
from synthetic_logs import make_log, stationary


def timed_log(method: str = "robust"):
    states = stationary([(0.0, 0.0, 0.0), (5.0, 0.0, 0.0), (0.0, 5.0, 0.0)], 4)
    ms = np.array([[1.0, 2.0, 3.0, 4.0], [10.0, 20.0, 30.0, 40.0], [0.0, 5.0, 5.0, 5.0]])
    status = np.full((3, 4), "ok", dtype=object)
    status[2, 0] = "fallback"  # an injected failure: no solve ran, 0 ms
    return make_log(states, solve_ms=ms, status=status, method=method, dt=0.5)


def test_percentiles_and_the_team_step_are_what_they_say():
    log = timed_log()
    st = solve_time_stats(log)
    ran = [1, 2, 3, 4, 10, 20, 30, 40, 5, 5, 5]  # the 0 ms entry ran no solve
    assert st["per_agent_ms"]["n"] == 11
    assert st["per_agent_ms"]["p50"] == pytest.approx(np.percentile(ran, 50))
    assert st["per_agent_ms"]["p99"] == pytest.approx(np.percentile(ran, 99))
    assert st["per_agent_ms"]["max"] == 40.0
    sums = [11.0, 27.0, 38.0, 49.0]  # per step, the sum over the agents
    np.testing.assert_array_equal(team_step_ms(log), sums)
    assert st["team_step_ms"]["max"] == 49.0 and st["team_step_2_cores_ms"]["max"] == 24.5
    assert st["team_step_2_cores_ms"]["p50"] == pytest.approx(np.percentile(sums, 50) / 2)
    assert st["budget_ms"] == pytest.approx(SOLVE_BUDGET_FRACTION * 500.0) and st["dt_ms"] == 500.0
    assert st["budget_hits"] == 0
    assert "p99" in solve_time_line(st) and f"budget {SOLVE_BUDGET_FRACTION * 500:.3g} ms" in solve_time_line(st)
    assert summarize(log)["solve_time"] == st


def test_budget_hits_are_counted_from_the_events():
    log = timed_log()
    log = replace(log, events=[{"step": 1, "agent": "r2", "kind": "solve_budget", "detail": "x"}] * 2)
    st = solve_time_stats(log)
    assert st["budget_hits"] == 2 and st["budget_hit_rate"] == pytest.approx(2 / 11)


def test_the_centralised_joint_solve_is_counted_once_per_step():
    states = stationary([(0.0, 0.0, 0.0), (5.0, 0.0, 0.0)], 2)
    log = make_log(states, solve_ms=np.array([[7.0, 9.0], [7.0, 9.0]]), method="centralized")
    np.testing.assert_array_equal(team_step_ms(log), [7.0, 9.0])


def test_the_agent_step_compute_is_reported_when_measured_and_only_then():
    log = timed_log()
    st = solve_time_stats(log)
    assert st["per_agent_compute_ms"]["n"] == 0 and st["per_agent_compute_ms"]["p50"] is None
    assert "all compute" not in solve_time_line(st)
    comp = np.array([[2.0, 3.0, 4.0, 5.0], [11.0, 22.0, 33.0, 44.0], [np.nan, 6.0, 6.0, 6.0]])
    st = solve_time_stats(replace(log, compute_ms=comp))
    assert st["per_agent_compute_ms"]["n"] == 11 and st["per_agent_compute_ms"]["max"] == 44.0
    sums = np.array([13.0, 31.0, 43.0, 55.0])  # per step, the measured agents' sum
    assert st["team_compute_2_cores_ms"]["max"] == 27.5
    assert st["team_compute_2_cores_ms"]["p50"] == pytest.approx(np.percentile(sums / 2, 50))
    assert "all compute" in solve_time_line(st)


def test_a_closed_loop_measures_each_agent_step_whole_and_leaves_solver_builds_out(monkeypatch):
    """On a real run (paper, 4 steps) every agent-step's compute covers its solve, and a step that builds a
    problem for a new shape (made to take 0.5 s here) does not count the build; a baseline records none."""
    import time

    from drmpc.agents import pool as agent_module  # the solver pool builds the problems
    from drmpc.run import run
    from drmpc.scenario import load_scenario

    built = []

    class SlowProblem(agent_module.LocalProblem):
        def __init__(self, shape):
            time.sleep(0.5)
            built.append(shape)
            super().__init__(shape)

    monkeypatch.setattr(agent_module, "LocalProblem", SlowProblem)
    log = run(load_scenario("paper"), steps=4)
    c, s = np.asarray(log.compute_ms, float), np.asarray(log.solve_ms, float)
    assert built  # shapes were built, in the initial plan and in the loop
    assert np.isfinite(c).all() and (c >= s).all()
    assert (c - s).max() < 500.0  # every build took 0.5 s: none is in an agent-step's compute
    cap = run(load_scenario("paper"), steps=2, method="capf")
    assert cap.compute_ms is not None and np.isnan(cap.compute_ms).all()
