"""The derived numbers: the terminal fixed point is a fixed point, each auto choice is the one its condition
admits, and derive_params is derive_numbers judged by evaluate."""

import numpy as np
import pytest

from drmpc.design import (
    FIXED_POINT_TOL,
    KF_MIN_DT,
    ROOM_FRACTION,
    agent_tubes,
    auto_gain,
    auto_radius,
    compatibility,
    compatibility_min,
    derive_numbers,
    derive_params,
    evaluate,
    goal_room,
    workspace_room,
)
from drmpc.scenario import load_scenario, neighbour_graph

SCENARIOS = ["paper", "swap", "crossing", "stress"]


@pytest.mark.parametrize("name", SCENARIOS)
@pytest.mark.parametrize("method", ["robust", "nominal"])
def test_derive_params_is_derive_numbers_then_evaluate(name, method):
    sc = load_scenario(name)
    params, report = derive_params(sc, method)
    derived = derive_numbers(sc, method)
    assert [p.as_dict() for p in params] == [x.params.as_dict() for x in derived]
    assert report.as_dict() == evaluate(sc, method, derived).as_dict()


@pytest.mark.parametrize("name", SCENARIOS)
def test_terminal_fixed_point_is_a_fixed_point(name):
    sc = load_scenario(name)
    dt = float(sc.dt)
    derived = derive_numbers(sc)
    agents = agent_tubes(sc, sc.controller.method)
    eps = [(x.params.eps_p, x.params.eps_theta) for x in derived]
    nb = neighbour_graph(sc)
    for i, x in enumerate(derived):
        p = x.params
        # eps is the compatibility bound of the final (k_f, beta) ...
        assert (p.eps_p, p.eps_theta) == compatibility(
            sc.controller.compatibility, compatibility_min(x.d, x.d_theta, p.k_f, p.beta, dt, p.ell)
        )
        # ... and one more round would choose the same radius and gain
        beta, _ = auto_radius(goal_room(sc, agents, eps, i, nb).value, x.c_adm, x.k_min, x.d)
        assert beta == pytest.approx(p.beta, abs=10 * FIXED_POINT_TOL)
        assert auto_gain(x.d, p.beta, dt) == pytest.approx(p.k_f, abs=10 * FIXED_POINT_TOL)
        assert p.alpha == p.beta + p.tube.r_p[-1]


def test_auto_choices_meet_their_conditions_with_equality_where_they_bind():
    sc = load_scenario("paper")
    dt = float(sc.dt)
    for x in derive_numbers(sc):
        p = x.params
        if x.radius_from == "room":
            assert p.beta == pytest.approx(ROOM_FRACTION * x.room.value)
        else:  # condition 3 binds: k_f (beta + d) = min(v_max, ell omega_max) at the smallest gain
            assert x.radius_from == "admissibility"
            assert x.k_min * (p.beta + x.d) == pytest.approx(x.c_adm)
        assert KF_MIN_DT / dt <= p.k_f <= 1 / dt
        assert p.p_f == pytest.approx(x.p_min * (1 + 1e-9)) and p.p_f * (1 - (1 - dt * p.k_f) ** 2) >= x.stage_bound


def test_room_is_the_tightest_of_walls_obstacles_and_neighbours():
    sc = load_scenario("paper")
    doc = sc.to_dict()
    doc["agents"][0]["goal"] = [1.5, 2.55]  # 0.15 m below obstacle O1
    near = load_scenario(doc)
    x = derive_numbers(near)[0]
    labels = [lab for lab, _ in x.room.limits]
    assert labels[0] == "the workspace boundary" and "obstacle O1" in labels and "obstacle O2" in labels
    assert sum(lab.startswith("the terminal region of agent ") for lab in labels) == near.n_agents - 1
    assert x.room.tightest == "obstacle O1" and x.room.value == min(v for _, v in x.room.limits) < 0
    goal = x.params.goal
    assert dict(x.room.limits)["the workspace boundary"] == pytest.approx(
        workspace_room(goal, near.workspace) - x.r_p_N
    )
    assert workspace_room(np.array([0.0, 1.0]), (-1.0, 5.5, -1.0, 5.5)) == 1.0
