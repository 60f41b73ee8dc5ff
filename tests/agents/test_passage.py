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


def test_the_handshake_jumps_only_with_every_near_agents_commitment():
    """formulation §9.2, the handshake: a requester solves alone only when every agent within its solo radius
    committed in its plan of this step to keep its candidate; a commitment binds while the requester may jump
    (its plan of the step still requests, or is missing) and is released once its fresh plan requests no more;
    a late plan is no commitment; agents beyond the solo radius (plus a late one's margin) need none."""
    from drmpc.agents import Agent, SolverPool
    from drmpc.agents.passage_steps import commitments, role

    sc, params = _params()
    d_min, N, dt = sc.controller.d_min, sc.horizon, sc.dt
    pool = SolverPool(sc.controller.solver)
    a1, a2, a3 = (Agent(sc, params, i, pool) for i in range(3))
    a1.passages = True  # no router in this open scene: the request is put into its plan by hand
    far = solo_radius(params[0], params[2], dt, N, d_min)
    D = hold_distance(params[0], params[1], d_min)
    moved = dt * (params[0].s_bar + params[2].s_bar)  # one step's motion of both
    q = np.array([1.0, 0.0])
    base = {
        "a1": _plan("a1", params[0], (-1.0, 0.0), q),
        "a2": _plan("a2", params[1], (-1.0, -(D + 0.5))),
        "a3": _plan("a3", params[2], (-1.0, far + 0.5 * moved)),
        "a4": _plan("a4", params[3], (-1.0, -(far + 30.0))),
    }
    # step 5: a2 is near and has not committed yet: a1 solves as usual; a2 commits for step 6, a3 (beyond the
    # radius, but within it plus one step's motion) too, a4 does not
    assert role(a1, 5, base)[0] == "solve"
    assert commitments(a2, 5, base) == ("a1",) and commitments(a3, 5, base) == ("a1",)
    assert commitments(Agent(sc, params, 3, pool), 5, base) == ()
    committed = dict(base, a2=replace(base["a2"], commit=("a1",)))
    assert role(a1, 5, committed) == ("solo", pytest.approx(q), "a1")
    assert role(a2, 5, committed)[0] == "keep"  # bound while a1's plan requests
    # a late plan of a2 (shifted from step 4) commits nobody for step 5, whatever it says
    late = dict(committed, a2=replace(committed["a2"], step=4, hold_spread=0.1))
    assert role(a1, 5, late)[0] == "solve"
    # a2 keeps while a1's plan of the step is missing (a1 may have jumped), and is released by a fresh plan of
    # a1 that requests no more
    gone = dict(committed, a1=replace(base["a1"], step=4, hold_spread=0.1))
    assert role(a2, 5, gone)[0] == "keep"
    # ... and at the next step too while a1 stays silent, though a2 could not commit again (it did not see a
    # fresh request): a1 may have jumped at step 5; a fresh plan of a1 releases it
    step6 = {k: replace(v, step=6) for k, v in base.items()}
    assert role(a2, 6, dict(step6, a1=replace(base["a1"], step=5, hold_spread=0.1)))[0] == "keep"
    assert role(a2, 6, dict(step6, a1=replace(step6["a1"], passage=None)))[0] == "solve"
    assert role(a2, 6, dict(step6, a1=replace(base["a1"], step=5, hold_spread=0.1)))[0] == "solve"  # released
    # kept again for at most a horizon of silence (a requester that crashed does not freeze it for good)
    assert role(a2, 5, gone)[0] == "keep"
    later = [role(a2, 6 + k, dict(step6, a1=replace(base["a1"], step=5, hold_spread=0.1)))[0] for k in range(N + 1)]
    assert later == ["keep"] * (N - 1) + ["solve", "solve"], later
    assert role(a2, 5, dict(committed, a1=replace(base["a1"], passage=None)))[0] == "solve"
    # a committed agent never solves alone in that step, even with a granted request of its own
    a2.passages = True
    both = dict(committed, a2=replace(committed["a2"], passage=np.array([3.0, 40.0])))
    assert role(a2, 5, both)[0] == "keep"
    # an agent without a plan of the step counts as near by its margin m(0): a3's plan, late, blocks the jump
    # once its margin reaches the gap, not before
    gap = float(np.linalg.norm(base["a3"].states[0, :2] - base["a1"].states[0, :2]))
    s3 = base["a3"].margins.copy()
    s3[0] = gap - far - 0.1
    ok = dict(committed, a3=replace(base["a3"], step=4, hold_spread=0.1, margins=s3))
    assert role(a1, 5, ok)[0] == "solo"
    s3[0] = gap - far + 0.1
    assert role(a1, 5, dict(ok, a3=replace(ok["a3"], margins=s3.copy())))[0] == "solve"
