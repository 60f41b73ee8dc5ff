"""A partial start's initial plan (docs/formulation.md §4.4, theory.md §12 "A partial start"): the missing robots
are parked at their starts, the others' plans are checked against them in exact geometry and made again where
they run through one, and an agent whose goal a parked robot blocks is parked too, with the reason."""

from __future__ import annotations

import numpy as np
import pytest

from drmpc.core import exact_np, signed_distance
from drmpc.run.distributed.initial import parked_margin, plan_around_parked, prepare_initial
from drmpc.scenario import load_scenario


def clearance(sc, params, X: np.ndarray, i: int, j: int) -> float:
    """min over k = 1..N of d(E_i(X(k)), E_j(start_j)) - (d_min + m_i(k) + w_j): >= 0 when agent i's plan keeps
    the row against parked j (independent of the planner: exact polygon distances)."""
    parked = sc.agents[j].body.transform(sc.agents[j].start_array[:2], float(sc.agents[j].start[2]))
    need = sc.controller.d_min + np.asarray(params[i].m, float) + parked_margin(sc, params[j])
    return min(
        signed_distance(sc.agents[i].body.transform(X[k, :2], float(X[k, 2])), parked) - need[k]
        for k in range(1, sc.horizon + 1)
    )


@pytest.fixture(scope="module")
def crossing():
    """a1 drives from (-0.5, 1.5) to (5, 1.5); a2 starts on that line at (2.2, 1.5) and leaves it upwards in the
    joint plan, so a1's joint plan runs through a2's start."""
    doc = load_scenario("paper").to_dict()
    doc["agents"] = [
        {"id": "a1", "start": [-0.5, 1.5, 0.0], "goal": [5.0, 1.5]},
        {"id": "a2", "start": [2.2, 1.5, 1.57], "goal": [2.2, 4.8]},
    ]
    doc["obstacles"] = []
    sc = load_scenario(doc)
    return sc, prepare_initial(sc, "robust")


def test_a_plan_through_a_missing_robot_is_made_again_around_it(crossing):
    sc, prepared = crossing
    assert clearance(sc, prepared.params, prepared.init.X[0], 0, 1) < 0  # the joint plan runs through a2's start
    new = plan_around_parked(sc, prepared, ["a2"])
    assert list(new.parked) == ["a2"] and "re-planned ['a1']" in new.init.status
    X, U, p = new.init.X[0], new.init.U[0], new.params[0]
    assert clearance(sc, new.params, X, 0, 1) >= -1e-6
    for k in range(sc.horizon):  # a plan of the model, inside the input bounds, ending in the terminal set
        np.testing.assert_allclose(X[k + 1], exact_np(X[k], U[k], p.ell, sc.dt), atol=1e-6)
    assert np.all(np.abs(U[:, 0]) <= p.v_max + 1e-9) and np.all(np.abs(U[:, 1]) <= p.omega_max + 1e-9)
    assert np.linalg.norm(X[-1, :2] - np.asarray(p.goal)) <= p.beta + 1e-6
    assert np.all(new.init.X[1] == sc.agents[1].start_array) and np.all(new.init.U[1] == 0.0)
    assert new.init.warm[0] == {}  # a new plan: the joint solve's multipliers are no guide


@pytest.fixture(scope="module")
def paper():
    sc = load_scenario("paper")
    return sc, prepare_initial(sc, "robust")


def test_paper_without_a2_parks_a4_whose_goal_is_a2s_start_and_keeps_the_others_plans(paper):
    sc, prepared = paper
    new = plan_around_parked(sc, prepared, ["a2"])
    assert set(new.parked) == {"a2", "a4"}
    assert new.parked["a4"].startswith("its goal is 0 m from the start of a2")
    for i in (0, 2):  # a1 and a3 already keep clear of both parked robots: their joint plans stay, warm start too
        assert np.array_equal(new.init.X[i], prepared.init.X[i]) and new.init.warm[i] is not prepared.init.warm[i]
        assert new.init.warm[i].keys() == prepared.init.warm[i].keys()
        for j in (1, 3):
            assert clearance(sc, new.params, new.init.X[i], i, j) >= 0.0
    assert "re-planned none" in new.init.status


def test_a_goal_blocked_in_turn_parks_its_agent_too(paper):
    """a1 missing parks a3 (its goal is a1's start): nobody else's goal is a3's start or a1's."""
    sc, prepared = paper
    new = plan_around_parked(sc, prepared, ["a1"])
    assert set(new.parked) == {"a1", "a3"} and "start of a1" in new.parked["a3"]
    assert prepared.parked == {}  # the given plan is not touched
