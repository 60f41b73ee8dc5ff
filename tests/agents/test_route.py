"""Route guidance: the carrot moves forward along the route, blocked routes are planned again, the right-hand
rule turns right, the stall monitor fires on a stalled trajectory and not on a progressing one."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from builders import make_scenario
from drmpc.agents import BIAS_MAX, Agent, ProgressMonitor, Router, SolverPool, blocked, disc_polygon, routing_on
from drmpc.design import derive_params
from drmpc.errors import ScenarioError
from drmpc.exchange import AssumedPlan
from drmpc.scenario import ControllerSpec, load_scenario


@pytest.fixture(scope="module")
def mini():
    sc = make_scenario(controller=ControllerSpec(route="on"))
    return sc, derive_params(sc)[0]


def _still_plan(aid: str, xy: np.ndarray, like: AssumedPlan | None = None, N: int = 12) -> AssumedPlan:
    from drmpc.core import box

    states = np.tile(np.array([xy[0], xy[1], 0.0]), (N + 1, 1))
    return AssumedPlan(aid, 0, states, np.full(N + 1, 0.3), box(0.4, 0.3, (-0.15, 0.0)))


def test_auto_is_on_for_a_far_goal_or_a_blocked_line_without_the_strict_set():
    sc = load_scenario("paper")
    params = derive_params(sc)[0]
    assert sc.controller.route == "auto"
    start, goal = params[1].start[:2], params[1].goal
    # a2's straight line crosses O1, but the strict terminal set keeps its goal within reach: off
    assert blocked(start, goal, [o.polytope for o in sc.obstacles])[0] and params[1].strict
    assert not any(routing_on(sc, p) for p in params)
    relaxed = [dataclasses.replace(p, strict=False) for p in params]
    assert [routing_on(sc, p) for p in relaxed] == [False, True, False, True]  # a1, a3 drive between them
    open_sc = make_scenario(obstacles=())
    open_params = derive_params(open_sc)[0]
    assert not any(routing_on(open_sc, p) for p in open_params)
    far = dataclasses.replace(open_params[0], goal=np.array([40.0, 0.0]))
    assert routing_on(dataclasses.replace(open_sc, workspace=(-1.0, 50.0, -1.0, 6.0)), far)
    off = make_scenario(controller=ControllerSpec(route="off"))
    assert not routing_on(off, dataclasses.replace(far, strict=False))
    assert routing_on(make_scenario(controller=ControllerSpec(route="on")), open_params[0])


def test_the_scenario_field_reads_auto_on_off_and_yaml_booleans():
    base = {"name": "r", "agents": [{"id": "a", "start": [0, 0, 0], "goal": [1, 1]}]}
    for value, want in (("auto", "auto"), ("on", "on"), ("off", "off"), (True, "on"), (False, "off")):
        sc = load_scenario({**base, "controller": {"route": value}})
        assert sc.controller.route == want
        assert load_scenario(sc.to_dict()).controller.route == want
    with pytest.raises(ScenarioError) as err:
        load_scenario({**base, "controller": {"route": "sometimes"}})
    assert "controller.route" in str(err.value) and "'auto'" in str(err.value)


def test_the_carrot_moves_forward_along_the_route_and_stays_in_sight(mini):
    sc, params = mini
    r = Router(sc, params, 0)
    R = r.route
    assert R is not None and R.length > np.linalg.norm(params[0].goal - params[0].start[:2])
    rng = np.random.default_rng(3)
    last_proj = last_carrot = -1.0
    advanced = 0
    for t, s in enumerate(np.linspace(0.0, R.length, 40)):
        # the robot near the route (up to 0.2 m off it), never at the route point itself
        x = R.at(s) + rng.uniform(-0.2, 0.2, 2)
        ref = r.reference(t, np.array([x[0], x[1], 0.0]), {})
        assert r.last["mode"] == "route"
        assert r.s_proj >= last_proj and r.s_carrot >= last_carrot
        assert r.s_carrot <= r.s_proj + r.cfg.lookahead + 1e-9
        assert np.allclose(ref, params[0].goal) or R.distance_to(ref) < 1e-9
        if r.s_carrot > last_carrot and not np.allclose(ref, params[0].goal):
            # a carrot that moved is in sight (one that did not move may leave the sight: it never moves back)
            assert not blocked(x, ref, r.sight_polys(x))[0]
            advanced += 1
        last_proj, last_carrot = r.s_proj, r.s_carrot
    assert np.allclose(ref, params[0].goal)
    assert r.replans == 0 and advanced >= 3


def test_the_goal_is_the_carrot_once_the_rest_of_the_route_is_within_reach():
    sc = make_scenario(obstacles=(), controller=ControllerSpec(route="on"))
    params = derive_params(sc)[0]
    r = Router(sc, params, 0)
    assert np.allclose(r.reference(0, params[0].start, {}), params[0].goal)


def test_a_robot_far_off_its_route_plans_a_new_one_from_where_it_is(mini):
    sc, params = mini
    r = Router(sc, params, 0)
    R = r.route
    d = (R.points[1] - R.points[0]) / np.linalg.norm(R.points[1] - R.points[0])
    x = R.at(1.0) + 2.5 * R.inflation * np.array([d[1], -d[0]])  # 2.5 growth radii to the right of the route
    r.reference(0, np.array([x[0], x[1], 0.0]), {})
    ev = r.pop_events()
    assert [e["kind"] for e in ev] == ["route_replan"] and "off route" in ev[0]["detail"]
    assert np.allclose(r.route.points[0], x)


def test_a_neighbour_sitting_on_the_route_makes_a_new_route_around_it_after_the_block_time(mini):
    sc, params = mini
    r = Router(sc, params, 0)
    R0 = r.route
    x = R0.at(0.2)
    spot = R0.at(2.5)
    plans = {"a2": _still_plan("a2", spot)}
    kinds = []
    for t in range(r.cfg.block_steps):
        r.reference(t, np.array([x[0], x[1], 0.0]), plans)
        kinds.append([e["kind"] for e in r.pop_events()])
    assert kinds[:-1] == [[]] * (r.cfg.block_steps - 1)
    assert kinds[-1] == ["route_replan"]
    R1 = r.route
    assert R1 is not R0
    # the new route clears the neighbour's disc (rho_j + s_j(1)) grown by the route's radius, exactly
    disc = disc_polygon(spot, 0.381 + 0.3 + R1.inflation)
    assert not any(blocked(R1.points[:-1], R1.points[1:], [disc]))
    # a moving neighbour on the route is not a blockage
    r2 = Router(sc, params, 0)
    moving = _still_plan("a2", spot)
    moving.states[:, 0] += np.linspace(0.0, 3.0, moving.states.shape[0])
    for t in range(2 * r2.cfg.block_steps):
        r2.reference(t, np.array([x[0], x[1], 0.0]), {"a2": moving})
    assert r2.replans == 0


def test_the_right_hand_rule_turns_the_reference_to_the_right_of_a_neighbour_ahead():
    """The rule acts on a neighbour earlier in the agent list (a later one yields instead): a4 facing a1, which
    holds at its goal 1.5 m ahead (so a4 does not yield to it), turns right; a1 facing a4 does not turn."""
    sc = make_scenario(obstacles=(), workspace=(-10.0, 15.0, -10.0, 15.0), controller=ControllerSpec(route="on"))
    params = derive_params(sc)[0]
    me = 3
    x = params[me].start[:2]
    to_goal = params[me].goal - x
    ahead = x + 1.5 * to_goal / np.linalg.norm(to_goal)
    params = [dataclasses.replace(params[0], goal=ahead), *params[1:]]
    r = Router(sc, params, me)
    ref = r.reference(0, params[me].start, {"a1": _still_plan("a1", ahead)})
    d = ref - x
    cross = to_goal[0] * d[1] - to_goal[1] * d[0]
    assert cross < 0  # to the right of the line to the goal
    assert np.linalg.norm(d) == pytest.approx(np.linalg.norm(to_goal), rel=1e-9)  # at the carrot's distance
    turn = np.degrees(np.arccos(d @ to_goal / np.linalg.norm(d) / np.linalg.norm(to_goal)))
    assert 0.0 < turn <= BIAS_MAX + 1e-9 and r.last["bias"] == pytest.approx(turn)
    # a neighbour ahead that drives away along the same direction is left alone
    away = _still_plan("a1", ahead)
    away.states[:, :2] += np.outer(np.arange(away.states.shape[0]), to_goal / np.linalg.norm(to_goal)) * 0.5
    r_away = Router(sc, params, me)
    assert np.allclose(r_away.reference(0, params[me].start, {"a1": away}), params[me].goal)
    # nobody ahead: the goal
    behind = x - 1.5 * to_goal / np.linalg.norm(to_goal)
    r2 = Router(sc, [dataclasses.replace(params[0], goal=behind), *params[1:]], me)
    assert np.allclose(r2.reference(0, params[me].start, {"a1": _still_plan("a1", behind)}), params[me].goal)
    # a later neighbour ahead: no turn (it yields)
    x0 = params[0].start[:2]
    g0 = np.array([4.5, 4.5])
    first = [dataclasses.replace(params[0], goal=g0), *params[1:3], dataclasses.replace(params[3], goal=g0 - 0.1)]
    r3 = Router(sc, first, 0)
    near = x0 + 1.5 * (g0 - x0) / np.linalg.norm(g0 - x0)
    assert np.allclose(r3.reference(0, params[0].start, {"a4": _still_plan("a4", near)}), g0)


def test_progress_monitor_fires_on_a_stall_and_not_on_progress():
    m = ProgressMonitor(window=5, min_progress=0.1)
    for v in (5.0, 4.99, 4.98, 4.97, 4.96):
        m.record(v)
        assert not m.stalled()  # no whole window yet
    m.record(4.95)
    assert m.stalled() and m.progress == pytest.approx(0.05)
    m.reset()
    for v in 5.0 - 0.03 * np.arange(20):
        m.record(v)
        assert not m.stalled() or len(m.history) <= m.window


def test_a_stalled_robot_gets_a_free_side_waypoint_and_a_progressing_one_does_not(mini):
    sc, params = mini
    r = Router(sc, params, 0)
    x = r.route.at(0.5)
    state = np.array([x[0], x[1], 0.0])
    modes = [r.reference(t, state, {}) is not None and r.last["mode"] for t in range(r.cfg.window + 1)]
    assert modes[:-1] == ["route"] * r.cfg.window and modes[-1] == "side"
    assert r.stalls == 1
    q = r.last["ref"]
    assert np.linalg.norm(q - x) == pytest.approx(r.cfg.clearance)
    assert not blocked(x, q, r.sight_polys(x))[0]
    assert [e["kind"] for e in r.pop_events()] == ["stall"]
    # the waypoint is kept for one window (the stall's step included), then the route is planned again from
    # where the robot is
    for t in range(r.cfg.window + 1, 2 * r.cfg.window):
        r.reference(t, state, {})
        assert r.last["mode"] == "side"
    r.reference(2 * r.cfg.window, state, {})
    assert r.last["mode"] == "route" and np.allclose(r.route.points[0], x)
    # seeded: the same scenario seed gives the same waypoint, another seed (very likely) another one
    twin = Router(sc, params, 0)
    other = Router(dataclasses.replace(sc, seed=sc.seed + 1), params, 0)
    for t in range(r.cfg.window + 1):
        twin.reference(t, state, {})
        other.reference(t, state, {})
    assert np.array_equal(twin.last["ref"], q) and not np.array_equal(other.last["ref"], q)
    # a robot moving along the route at a third of its top speed never stalls
    go = Router(sc, params, 0)
    step = params[0].s_bar * sc.dt / 3
    for t in range(40):
        y = go.route.at(min(t * step, go.route.length))
        go.reference(t, np.array([y[0], y[1], 0.0]), {})
        if np.linalg.norm(y - params[0].goal) > go.cfg.goal_zone:
            assert go.last["mode"] == "route"
    assert go.stalls == 0


def test_the_agent_hook_returns_the_goal_without_routing_and_the_carrot_with_it(mini):
    sc, params = mini
    ag = Agent(sc, params, 0, SolverPool(sc.controller.solver))
    assert ag.router is not None
    ref = ag.route_reference(0, params[0].start, {})
    assert np.allclose(ref, ag.router.last["ref"])
    off = make_scenario(controller=ControllerSpec(route="off"))
    ag_off = Agent(off, derive_params(off)[0], 0, SolverPool(off.controller.solver))
    assert ag_off.router is None and np.array_equal(ag_off.route_reference(0, params[0].start, {}), ag_off.p.goal)


def test_a_stall_with_a_neighbour_ahead_is_yielded_by_the_later_agent_only():
    """Priority with yielding: a1 (first in the list) keeps its way when stalled facing a2; a2 facing a1 (on
    a1's route) yields at once: its reference is a yield point off a1's route by D + pad, held until a1 passed."""
    sc = make_scenario(obstacles=(), workspace=(-10.0, 15.0, -10.0, 15.0), controller=ControllerSpec(route="on"))
    params = derive_params(sc)[0]
    modes = {}
    routers = {}
    for me, other in ((0, 1), (1, 0)):
        r = Router(sc, params, me)
        x = params[me].start[:2]
        to_goal = (params[me].goal - x) / np.linalg.norm(params[me].goal - x)
        plans = {params[other].id: _still_plan(params[other].id, x + 1.0 * to_goal)}
        for t in range(r.cfg.window + 1):
            r.reference(t, params[me].start, plans)
        modes[me] = (r.last["mode"], [e for e in r.pop_events() if e["kind"] in ("stall", "yield")])
        routers[me] = (r, plans)
    assert modes[0][0] == "route" and "keeps its way" in modes[0][1][0]["detail"]
    assert modes[1][0] == "yield" and modes[1][1][0]["kind"] == "yield" and "to a1" in modes[1][1][0]["detail"]
    assert len(modes[1][1]) == 1  # one yield, held (no stall while yielding)
    # D_ij = 4.4 m here (dt 0.6 s): no point of the rings (up to 3 m) is that far off a1's route, so a2 waits
    # where its plan ends (the yield point's own geometry: tests/agents/test_meeting.py)
    r, plans = routers[1]
    assert r.D["a1"] > 3.0 + 1.0 and "waits" in modes[1][1][0]["detail"]
    assert np.allclose(r.last["ref"], params[1].start[:2])


def test_a_yield_ends_when_the_neighbour_holds_at_its_goal():
    """A yield to a1 ends ("holds at its goal") as soon as a1's plan ends within its goal zone, before a1 has
    'passed' by the geometric test (a neighbour parked on its goal is a still disc, not a route to keep off);
    with a1 still on its way it does not end."""
    sc = make_scenario(obstacles=(), workspace=(-10.0, 15.0, -10.0, 15.0), controller=ControllerSpec(route="on"))
    params = derive_params(sc)[0]
    x = params[1].start[:2]
    to_goal = (params[1].goal - x) / np.linalg.norm(params[1].goal - x)
    ends = {}
    for where in ("on its way", "at its goal"):
        r = Router(sc, params, 1)
        plans = {"a1": _still_plan("a1", x + 1.0 * to_goal)}
        r.reference(0, params[1].start, plans)
        assert r.yielding is not None and r.yielding.jid == "a1"
        r.pop_events()
        if where == "at its goal":
            plans = {"a1": _still_plan("a1", np.asarray(params[0].goal, float))}
        r.reference(1, params[1].start, plans)
        ends[where] = [e["detail"] for e in r.pop_events() if e["kind"] == "yield_end"]
    assert ends["on its way"] == [] and ends["at its goal"] == ["a1: holds at its goal"]


def test_a_roundabout_ring_must_keep_clear_of_a_parked_neighbour():
    """The ring is taken when its corners are free; a still neighbour whose plan ends on the ring (within D + pad
    of a corner) makes it refused (a parked robot would stop the ring turning: measured on doorway4)."""
    from drmpc.agents.meeting import YIELD_PAD, hub_radius

    sc = load_scenario("circle8")
    params = derive_params(sc)[0]
    r = Router(sc, params, 0)
    x = np.asarray(params[0].start[:2], float)
    D = r.D["c4"]
    radius = hub_radius(8, D)
    assert r.hub_route(x, np.zeros(2), radius)
    on_ring = radius * np.array([0.0, 1.0])  # the ring's top, a quarter turn from c0's entry at angle 0
    assert not r.hub_route(x, np.zeros(2), radius, ((on_ring, D),))
    far = (radius + D + YIELD_PAD + 0.01) * np.array([0.0, 1.0])  # just beyond the reach of every corner
    assert r.hub_route(x, np.zeros(2), radius, ((far, D),))


def test_a_stall_on_a_roundabout_ring_keeps_the_ring():
    """circle8 (hold mode): c0 takes the team ring at the start; a stalled plan end on it keeps the ring (no side
    waypoint, which would break the ring for its neighbours); off a ring a stall takes a side waypoint."""
    sc = load_scenario("circle8")
    params = derive_params(sc)[0]
    kinds = {}
    for on_ring in (True, False):
        r = Router(sc, params, 0)
        assert r.hub is not None
        if not on_ring:
            r.hub = None
        start = np.asarray(params[0].start, float)
        for t in range(r.cfg.window + 2):
            r.reference(t, start, {}, lead=start[:2])
        kinds[on_ring] = [e["detail"] for e in r.pop_events() if e["kind"] == "stall"]
    assert kinds[True] and all(d.endswith("keeps the ring") for d in kinds[True])
    assert kinds[False] and "side waypoint" in kinds[False][0]
