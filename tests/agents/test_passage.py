"""Passage steps (docs/formulation.md §9.2, docs/theory.md §15): the narrow-stretch finder, the grants every
agent computes alike, and the pair margins of a solo plan — properties that fail if the argument is wrong."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from builders import ROBOT, make_scenario
from drmpc.agents.passage import PASS_PAD, clearance, find_passage, grants, passage_clear, solo_extra, solo_radius
from drmpc.agents.roadmap import Route
from drmpc.core import box, from_vertices
from drmpc.design import derive_params, hold_distance
from drmpc.exchange import AssumedPlan
from drmpc.scenario import TerminalSpec

WALLS = [
    from_vertices(np.array([[4.85, 0.0], [5.15, 0.0], [5.15, 2.4], [4.85, 2.4]])),
    from_vertices(np.array([[4.85, 3.6], [5.15, 3.6], [5.15, 6.0], [4.85, 6.0]])),
]


def test_find_passage_finds_the_door_and_a_hold_point_past_it():
    route = Route(points=np.array([[1.5, 3.0], [8.5, 3.0]]), inflation=0.2, level=2)
    R = 0.9
    found = find_passage(route, WALLS, R, (0.5, 9.5, 0.5, 5.5), 0.0)
    assert found is not None
    assert clearance(found.entry, WALLS) < R  # the stretch starts where no hold disc fits
    assert clearance(found.q, WALLS) >= R + PASS_PAD - 1e-9 and found.q[0] > 5.15  # q past the wall, clear
    s = np.linspace(found.s_entry, found.s_q, 50)
    assert min(clearance(p, WALLS) for p in route.points_at(s)) < R - 0.05  # a real gap between them
    # a route that keeps R_obs from the walls everywhere has none; nor one with no clear point past the door
    assert find_passage(Route(np.array([[1.0, 1.0], [3.0, 5.0]]), 0.2, 0), WALLS, R, (0, 10, 0, 6), 0.0) is None
    assert find_passage(route, WALLS, R, (0.5, 5.5, 0.5, 5.5), 0.0) is None  # the hold box ends at the door


def _plan(aid: str, p, at, q=None, step=5):
    X = np.tile(np.array([at[0], at[1], 0.0]), (len(p.m), 1))
    return AssumedPlan(aid, step, X, p.s.copy(), p.body, np.asarray(at, float), passage=q)


def _params():
    sc = make_scenario(
        dt=0.2, horizon=20, controller=replace(make_scenario().controller, terminal=TerminalSpec(mode="hold"))
    )
    params, _ = derive_params(sc)
    return sc, params


def test_grants_are_the_same_for_every_agent_and_keep_solo_agents_apart():
    sc, params = _params()
    d_min = sc.controller.d_min
    N, dt = sc.horizon, sc.dt
    far = solo_radius(params[0], params[1], dt, N, d_min)
    D = hold_distance(params[0], params[1], d_min)
    q0, q1 = np.array([0.0, 0.0]), np.array([far + 1.0, 0.0])
    plans = {
        "a1": _plan("a1", params[0], (-1.0, 0.0), q0),
        "a2": _plan("a2", params[1], (far + 1.0, -1.0), q1),
        "a3": _plan("a3", params[2], (0.0, -(D + 1.0)), np.array([0.5, -(D + 1.5)])),
        "a4": _plan("a4", params[3], (-50.0, -50.0)),
    }
    g = grants(plans, params, 5, dt, N, d_min)
    # a1 first; a3 is within a1's solo radius (and its q is within D of a1's hold point): not granted; a2 far
    assert sorted(g) == [0, 1]
    assert grants(dict(reversed(list(plans.items()))), params, 5, dt, N, d_min).keys() == g.keys()  # order-free
    # a request is only for its own step, and never while a hold point sits within D of q
    assert grants(plans, params, 6, dt, N, d_min) == {}
    blocked = dict(plans, a4=_plan("a4", params[3], (0.0, D - 0.1)))
    assert not passage_clear(q0, 0, blocked, params, d_min)
    assert 0 not in grants(blocked, params, 5, dt, N, d_min)


def _mixed_params():
    small = replace(ROBOT, footprint=tuple(map(tuple, box(0.2, 0.2, (-0.05, 0.0)).vertices)), v_max=0.5)
    sc = make_scenario(
        dt=0.2, horizon=20, controller=replace(make_scenario().controller, terminal=TerminalSpec(mode="hold"))
    )
    agents = (sc.agents[0], replace(sc.agents[1], robot=small), sc.agents[2], sc.agents[3])
    params, _ = derive_params(replace(sc, agents=agents))
    return params


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 3), st.integers(0, 3))
def test_the_solo_margins_cover_the_next_steps_candidate_rows(i, j):
    """theory.md §15, step (b): agent i's solo plan x_i keeps, at stage k, d_min + m_i(k) + s_j(k) + extra(k)
    from j's announced pose. j kept its candidate; its candidate at t+1, stage k - 1, grown by its margin
    m_j(k - 1), lies within m_j(k + 1) of that announced pose (two deviation steps; m_j(N+1) = m_j(N) + e_j(N)),
    and i's announced set at t+1, stage k - 1, is x_i(k) grown by s_i(k - 1). So j's row at t+1 holds when the
    solo margin is at least s_i(k-1) + m_j(k+1), and i's own row when it is at least m_i(k) + s_j(k): both
    checked for every ordered pair of a mixed team (the next test shows the plain margin is not enough)."""
    if i == j:
        return
    params = _mixed_params()
    pi, pj = params[i], params[j]
    N = len(pi.m) - 1
    extra = solo_extra(pi, pj)
    k = np.arange(1, N + 1)
    m_next = np.concatenate([pj.m[2:], [pj.m[N] + pj.e[N]]])
    solo = pi.m[k] + pj.s[k] + extra
    assert np.all(solo >= pi.s[k - 1] + m_next - 1e-12)  # j's next row
    assert np.all(solo >= pi.m[k] + pj.s[k] - 1e-12)  # i's own row
    assert np.all(extra >= 0)


def test_the_solo_margins_are_zero_for_one_kind_and_needed_for_mixed_robots():
    _, params = _params()
    assert np.allclose(solo_extra(params[0], params[1]), 0.0)
    mixed = _mixed_params()
    need = max(float(np.max(solo_extra(mixed[a], mixed[b]))) for a in range(4) for b in range(4) if a != b)
    assert need > 1e-4, need  # some pair of the mixed team needs more than the plain margin


@pytest.mark.parametrize("who", [0, 1])
def test_solo_radius_is_symmetric_in_the_reach_and_covers_the_hold_distance(who):
    sc, params = _params()
    r = solo_radius(params[who], params[1 - who], sc.dt, sc.horizon, sc.controller.d_min)
    assert r > hold_distance(params[0], params[1], sc.controller.d_min) + sc.horizon * sc.dt * 2 * params[0].s_bar
