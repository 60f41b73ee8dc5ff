"""``drmpc compare`` with the peers: the rate-independent columns and the same draws per sampling period."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from builders import HEAD_ON
from drmpc.scenario import load_scenario
from drmpc.studies import compare
from drmpc.studies.compare import TABLE_COLUMNS, deadlocked_agents, path_lengths, table_markdown

needs_pyrvo = pytest.mark.skipif(
    importlib.util.find_spec("pyrvo") is None, reason='pyrvo is not installed: pip install "drmpc[peers]"'
)


def test_deadlock_is_standing_still_away_from_the_goal():
    dt, T = 0.1, 100
    goals = np.array([[5.0, 0.0], [0.0, 0.0], [3.0, 0.0]])
    X = np.zeros((3, T + 1, 3))
    X[0, :, 0] = np.linspace(0, 2, T + 1).clip(max=1.0)  # stops at 1 m, 4 m from its goal: deadlocked
    X[1, :, 0] = 0.0  # at its goal all along: not deadlocked
    X[2, :, 0] = np.linspace(0, 2.5, T + 1)  # still moving (0.25 m/s): not deadlocked
    assert deadlocked_agents(X, goals, [0.1, 0.1, 0.1], dt, window=5.0) == 1
    assert deadlocked_agents(X, goals, [0.1, 0.1, 0.1], dt, window=5.0, distance=1e-3) == 1
    assert deadlocked_agents(X, goals, [5.0, 0.1, 0.1], dt) == 0  # the first is "at its goal" with radius 5


class _Log:
    """Just what path_lengths reads."""

    def __init__(self, U, dt, scenario):
        self.inputs, self.dt, self.scenario = U, dt, scenario


def test_path_length_is_the_head_point_arc_and_does_not_depend_on_the_rate():
    sc = load_scenario("swap")
    ell = sc.agents[0].robot.offset
    U = np.zeros((2, 10, 2))
    U[0] = [0.5, 0.0]  # straight: 0.5 m/s for 1 s
    U[1] = [0.0, 1.0]  # turning on the spot: the head point runs a circle of radius ell at ell rad/s
    np.testing.assert_allclose(path_lengths(_Log(U, 0.1, sc)), [0.5, ell * 1.0])
    fine = np.repeat(U, 4, axis=1)
    np.testing.assert_allclose(path_lengths(_Log(fine, 0.025, sc)), path_lengths(_Log(U, 0.1, sc)))


@needs_pyrvo
def test_compare_with_the_peers_on_the_same_draws(tmp_path):
    sc = load_scenario("crossing")
    res = compare(sc, ["capf", "orca", "cbf"], seeds=1, out=tmp_path, figures=False)
    rows = {r["method"]: r for r in res.rows}
    assert all(r["status"] == "ok" for r in rows.values())
    assert len({r["disturbance_crc32"] for r in rows.values()}) == 1  # the same w(0), w(1), ... per period
    assert rows["capf"]["control_period"] == pytest.approx(0.6)
    assert rows["orca"]["control_period"] == pytest.approx(0.1)
    assert rows["cbf"]["control_period"] == pytest.approx(0.05)
    for r in rows.values():
        if r["steps_to_goal"] is None:
            assert r["time_to_goal"] is None and r["success"] == 0
        else:
            assert r["time_to_goal"] == pytest.approx(r["steps_to_goal"] * r["control_period"])
        clean = r["collision_instants"] == 0 and r["collisions_continuous"] == 0
        assert r["success"] == int(r["steps_to_goal"] is not None and clean)
        assert r["max_input_violation_before_clipping"] >= r["max_input_violation"]
        assert r["path_length"] > 4.5  # every robot drives at least most of its 5 m
    # ORCA and CBF apply inputs inside U (clipped), CAPF does not saturate
    assert rows["orca"]["max_input_violation"] == 0 and rows["cbf"]["max_input_violation"] == 0
    text = table_markdown(res)
    for header in ("successes", "deadlocked agents", "time to goal [s]", "cost ∫ dt", "before clipping"):
        assert header in text
    assert "time_to_goal_worst" in TABLE_COLUMNS and (tmp_path / "table1.csv").exists()


def test_unsafe_runs_count_a_collision_seen_only_between_samples():
    # two robots driving straight at each other under CAPF with every repulsion gain zero: at 0.6 s samples
    # they jump past each other, so only the continuous-time verdict sees the collision; the table's unsafe
    # runs are that verdict, whatever the method
    doc = HEAD_ON
    res = compare(load_scenario(doc), ["capf"], seeds=1, figures=False)
    (row,) = res.rows
    assert row["collision_instants"] == 0 and row["collisions_continuous"] > 0
    assert row["verdict"] == "unsafe" and row["success"] == 0
    assert res.table[0]["unsafe_runs"] == 1
