"""GoalSteer (docs/formulation.md §4.6): a goal from ROS moves only as far as this step's problem stays feasible.

Properties: condition 5 at the scenario goals passes (as the §8 report says) and fails for a goal in an
obstacle, naming it; a goal jumped straight to a far target leaves the shifted candidate outside the problem
(so the slide is needed), while every goal the steer accepts has a candidate that satisfies every row in
exact geometry, and the solve that follows succeeds; step after step the goal reaches the target."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from drmpc.exchange import MemoryHub
from drmpc.plant import Plant
from drmpc.ros import GoalSteer
from drmpc.run import AgentNode, DistributedTeam
from drmpc.scenario import load_scenario


@pytest.fixture(scope="module")
def paper():
    return replace(load_scenario("paper"), steps=60)  # the goal slides ~4 cm per step: time to arrive


def node_at_start(sc, aid: str) -> AgentNode:
    node = AgentNode(sc, aid, MemoryHub().connect(aid))
    node.initialise(node.compute_initial())
    return node


def test_condition_5_at_the_scenario_goals_and_in_an_obstacle(paper):
    node = node_at_start(paper, "a1")
    steer = GoalSteer(node.agent)
    for i in range(paper.n_agents):
        node.agent.p = node.params[i]
        node.agent.neighbours = [j for j in range(paper.n_agents) if j != i]
        assert steer.clearance(paper.agents[i].goal_array)[0] >= 0
    node.agent.p, node.agent.neighbours = node.params[0], [1, 2, 3]
    slack, what = steer.clearance(np.array([1.5, 2.95]))  # inside O1
    assert slack < 0 and what == "obstacle O1"
    assert "obstacle O1" in steer.request(np.array([1.5, 2.95]))
    assert steer.target is None


def test_the_goal_slides_in_verified_steps_and_each_next_solve_is_feasible(paper):
    team = DistributedTeam(paper)
    team.start()
    plant = Plant(paper)
    agent = team.agents[0]
    steer = GoalSteer(agent)
    target = np.array([3.8, 3.8])  # 0.99 m from a1's goal, beyond beta = 0.81 m
    x = np.array([a.start_array for a in paper.agents], float)
    fractions, jumped_ok = [], []
    for t in range(paper.steps):
        plans = team.announced(t)
        if t == 10:  # a1's plan ends at its scenario goal by now
            assert steer.request(target) is None
        if t >= 10 and steer.target is not None:
            # what jumping straight to the target would do to this step's problem
            old = agent.p
            agent.p = replace(old, goal=target)
            Xc, Uc = agent.candidate(agent.unwrap(x[0]))
            jumped_ok.append(agent.check_plan(Xc, Uc, plans, agent.assign(agent.relevance(plans))).ok)
            agent.p = old
            out = steer.step(x[0], plans)
            assert out is not None
            if out["kind"] != "goal_blocked":
                fractions.append(out["fraction"])
                # the accepted goal's candidate satisfies every row of this step's problem
                Xc, Uc = agent.candidate(agent.unwrap(x[0]))
                assert agent.check_plan(Xc, Uc, plans, agent.assign(agent.relevance(plans))).ok
        res = [ag.step(t, x[i], plans) for i, ag in enumerate(team.agents)]
        assert [r.status for r in res] == ["ok"] * 4, (t, [r.detail for r in res])  # no fallback after a move
        x, _ = plant.step_all(x, np.array([r.u for r in res]))
    team.close()
    assert np.array_equal(agent.p.goal, target), agent.p.goal
    assert not jumped_ok[0]  # jumping at once would leave the problem: the slide is needed
    assert fractions[0] < 1.0 and fractions[-1] == 1.0
    assert np.linalg.norm(x[0, :2] - target) < 0.05  # and a1 gets there
