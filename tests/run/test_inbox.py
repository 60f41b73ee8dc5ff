"""An agent's inbox driven directly, without processes or a bus: fresh plans, late ones shifted by the n steps
they missed (states and margins), lost neighbours replaced by the set they can reach, stale and malformed plans
dropped and counted, the newest plan of a step kept; a silent neighbour avoided as both its shifted plan and
its stop set. (The receiver's plausibility checks:
tests/run/test_receiver_checks.py.)

The plans here are plausible ones: each neighbour drives straight at a constant slow speed from its start, so
its plan of step t is its plan of step t-1 shifted by one stage, with the scenario's margins."""

from __future__ import annotations

import time

import numpy as np
import pytest

from drmpc.core import point_polygon_distance
from drmpc.design import derive_params
from drmpc.exchange import AssumedPlan, PlanCheck, cover, encode_plan, reach_per_step
from drmpc.run import Inbox, bad_messages
from drmpc.run.distributed.inbox import HOLD_ALONG
from drmpc.scenario import load_scenario


@pytest.fixture(scope="module")
def setup():
    sc = load_scenario("paper")
    params, _ = derive_params(sc, "robust")
    return sc, params


def make(setup, me: int = 0):
    sc, params = setup
    check = PlanCheck(sc.fingerprint(), sc.horizon, {p.id: p.body for p in params}, sc.steps)
    events: list[dict] = []

    def event(step, kind, detail, **extra):
        events.append({"step": step, "kind": kind, "detail": detail, **extra})

    others = [j for j in range(sc.n_agents) if j != me]
    inbox = Inbox.for_agent(sc, params, me, others, check, event)
    X0 = np.stack([plan_of(setup, j, 0).states for j in range(sc.n_agents)])
    inbox.seed(X0, params)
    return inbox, events, X0


def plan_of(setup, j: int, step: int, seed: int = 0) -> AssumedPlan:
    """Agent j's plan of ``step``: straight from its start at 0.1 m/s (``seed`` > 0: turned by 1e-3 seed rad,
    a different plan that is still compatible with the step before)."""
    sc, params = setup
    x0, y0, th = sc.agents[j].start_array
    th = th + 1e-3 * seed
    d = 0.1 * sc.dt * (step + np.arange(sc.horizon + 1))
    X = np.column_stack([x0 + d * np.cos(th), y0 + d * np.sin(th), np.full(sc.horizon + 1, th)])
    return AssumedPlan(params[j].id, step, X, params[j].s.copy(), params[j].body)


def send(inbox: Inbox, setup, plan: AssumedPlan, t: int) -> None:
    inbox.handle_plan(f"agent/{plan.agent_id}/plan", encode_plan(plan, setup[0].fingerprint()), t)


def own(setup, t: int) -> AssumedPlan:
    return plan_of(setup, 0, t, seed=99)


def test_a_fresh_plan_is_used_as_it_came(setup):
    inbox, events, _ = make(setup)
    p = plan_of(setup, 1, 2)
    send(inbox, setup, p, 2)
    out = inbox.assumed(2, own(setup, 2))
    assert out["a2"].step == 2
    assert np.array_equal(out["a2"].states, p.states) and np.array_equal(out["a2"].margins, p.margins)
    assert inbox.counters["plans_received"] == 1 and inbox.counters["plans_on_time"] == 1
    # a3 and a4 sent nothing for step 2: they are late, a2 is not
    assert inbox.counters["late_plans"] == 2
    assert {e["neighbour"] for e in events if e["kind"] == "late_plan"} == {"a3", "a4"}


def contains(outer: AssumedPlan, inner: AssumedPlan, k: int) -> bool:
    """E(inner(k)) + B(s_inner(k)) inside E(outer(k)) + B(s_outer(k)), checked at its extreme points (every
    vertex pushed out by the inner margin in 24 directions) with exact point-polygon distances."""
    xi, xo = inner.states[k], outer.states[k]
    V = inner.body.transform(xi[:2], float(xi[2])).vertices
    E = outer.body.transform(xo[:2], float(xo[2]))
    ang = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    pts = (V[:, None, :] + inner.margins[k] * np.column_stack([np.cos(ang), np.sin(ang)])[None]).reshape(-1, 2)
    return max(point_polygon_distance(y, E) for y in pts) <= outer.margins[k] + 1e-9


def test_a_silent_neighbour_is_avoided_as_its_shifted_plan_and_its_stop_set(setup):
    """No plan of step 5 from a2 (newest: step 2): it may be running with its plans late (then it is in its plan
    of step 2 shifted by 3, CONTRACT10) or its process may have hung or died (then its robot stopped: the stop
    set, along HOLD_ALONG steps of that plan); the set used holds both."""
    sc, params = setup
    inbox, events, _ = make(setup)
    p = plan_of(setup, 1, 2)
    send(inbox, setup, p, 2)
    n, N = 3, sc.horizon
    now = time.time()
    out = inbox.assumed(2 + n, own(setup, 2 + n), now=now)["a2"]
    assert out.step == 2 + n
    q, nb = params[1], inbox.nb["a2"]
    shifted = p.shifted(n, reach=nb.reach)
    # the shifted plan as formulated: stage k takes the margin s(k + n); past the horizon it grows by
    # reach + s(N) - s(N-1) per step
    k = np.arange(N + 1)
    idx = np.minimum(k + n, N)
    reach = reach_per_step(sc.dt, q.s_bar, q.rho, q.omega_max)
    assert np.array_equal(shifted.states, p.states[idx])
    beyond = np.maximum(k + n - N, 0)
    assert np.allclose(shifted.margins, q.s[idx] + beyond * (reach + q.s[N] - q.s[N - 1]), rtol=0, atol=1e-12)
    stop = inbox.stops["a2"]
    assert np.array_equal(stop.margins, inbox.stop_set(nb, p, 2 + n, now).margins)
    for kk in range(N + 1):
        assert contains(out, shifted, kk) and contains(out, stop, kk), kk
    late = [ev for ev in events if ev["kind"] == "late_plan" and ev["neighbour"] == "a2"]
    assert [(ev["step"], ev["missed"]) for ev in late] == [(2 + n, n)]
    assert f"shifted by {n} (stage k takes the margin s(k + {n})" in late[0]["detail"]
    assert "where its robot can be if it stopped" in late[0]["detail"]
    assert inbox.counters["late_plans"] == 3  # a2 late by 3, a3 and a4 late since their initial plans


def test_cover_holds_both_sets_and_is_smallest_in_between(setup):
    sc, params = setup
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = plan_of(setup, 1, 3)
        b = AssumedPlan(
            "a2",
            3,
            a.states + np.column_stack([rng.normal(0, 0.5, (sc.horizon + 1, 2)), rng.normal(0, 0.5, sc.horizon + 1)]),
            rng.uniform(0.05, 0.9, sc.horizon + 1),
            a.body,
        )
        c = cover(a, b)
        for k in range(sc.horizon + 1):
            assert contains(c, a, k) and contains(c, b, k)
        # never larger than the better of the two end-point centres
        rho = a.body.radius()
        D = np.hypot(*(a.states[:, :2] - b.states[:, :2]).T) + rho * np.abs(a.states[:, 2] - b.states[:, 2])
        ends = np.minimum(np.maximum(a.margins, b.margins + D), np.maximum(b.margins, a.margins + D))
        assert np.all(c.margins <= ends + 1e-12)


def test_the_stop_set_grows_with_the_wall_clock_time_since_the_plan(setup):
    """Steps paced slower than dt (or a hung sender): the time since its plan, not the step count, says how long
    the disturbance has acted on its robot."""
    sc, _ = setup
    inbox, _, _ = make(setup)
    p = plan_of(setup, 1, 2)
    t_plan = time.time()
    inbox.handle_plan("agent/a2/plan", encode_plan(p, sc.fingerprint()), 2, at=t_plan)
    nb = inbox.nb["a2"]
    soon = inbox.stop_set(nb, p, 3, t_plan + 0.1)
    later = inbox.stop_set(nb, p, 3, t_plan + 10 * sc.dt)
    assert np.array_equal(soon.margins, p.reachable(3, nb.reach, nb.m1, 1, nb.w, along=HOLD_ALONG).margins)
    assert np.allclose(later.margins, p.reachable(3, nb.reach, nb.m1, 1, nb.w, along=HOLD_ALONG, elapsed=10).margins)
    assert np.all(later.margins > soon.margins)


def test_at_step_0_the_initial_plan_stands_in_and_nothing_counts_as_late(setup):
    inbox, events, X0 = make(setup)
    out = inbox.assumed(0, own(setup, 0))
    assert set(out) == {"a1", "a2", "a3", "a4"}
    assert np.array_equal(out["a3"].states, X0[2]) and out["a3"].step == 0
    assert inbox.counters["late_plans"] == 0
    assert sorted((e["neighbour"], e["missed"]) for e in events) == [("a2", 0), ("a3", 0), ("a4", 0)]


def test_a_lost_neighbour_becomes_the_set_it_can_reach(setup):
    sc, params = setup
    inbox, events, _ = make(setup)
    p = plan_of(setup, 1, 4)
    send(inbox, setup, p, 4)
    inbox.handle_alive("a2", True, 4)
    inbox.handle_alive("a2", False, 5)
    lost = [e for e in events if e["kind"] == "neighbour_lost"]
    assert [(e["step"], e["neighbour"], e["last_plan_step"]) for e in lost] == [(5, "a2", 4)]
    assert inbox.counters["neighbours_lost"] == 1
    now = time.time()
    out = inbox.assumed(7, own(setup, 7), now=now)["a2"]
    # where its robot can be if it stopped after that plan (its process is gone): the stop set along
    # HOLD_ALONG steps of its plan of step 4, 3 + k steps later (docs/formulation.md §4.4)
    nb = inbox.nb["a2"]
    expected = p.reachable(7, nb.reach, nb.m1, sc.network.stop_steps, nb.w, along=HOLD_ALONG)
    assert out.step == 7 and np.allclose(out.margins, expected.margins, rtol=0, atol=1e-9)
    assert np.array_equal(out.states, expected.states) and np.all(np.diff(out.margins) >= 0)
    assert inbox.stops["a2"] is out
    # its later plans are ignored, and no late-plan event is raised for it
    send(inbox, setup, plan_of(setup, 1, 7), 7)
    assert inbox.counters["ignored_from_lost"] == 1
    assert not [e for e in events if e["kind"] == "late_plan" and e["neighbour"] == "a2"]


def test_a_neighbour_never_seen_is_missing_after_the_first_deadline(setup):
    inbox, events, _ = make(setup)
    send(inbox, setup, plan_of(setup, 1, 0), 0)
    inbox.handle_alive("a3", True, 0)
    inbox.lose_unseen()
    assert [(e["kind"], e["neighbour"]) for e in events] == [("neighbour_missing", "a4")]


def test_older_plans_are_stale_and_the_newest_plan_of_the_step_wins(setup):
    inbox, events, _ = make(setup)
    send(inbox, setup, plan_of(setup, 1, 3), 3)
    send(inbox, setup, plan_of(setup, 1, 3, seed=1), 3)  # a second (valid) plan of the same step: it wins
    send(inbox, setup, plan_of(setup, 1, 2), 3)  # of a step already past
    c = inbox.counters
    assert (c["plans_received"], c["replaced_plans"], c["stale_plans"], c["bad_messages"]) == (1, 1, 1, 0)
    assert np.array_equal(inbox.assumed(3, own(setup, 3))["a2"].states, plan_of(setup, 1, 3, seed=1).states)
    assert not [e for e in events if e["kind"] == "bad_message"]
    # a plan of the next step is held until that step, then checked and kept; only the plan of the current
    # step and the newest one before it survive
    send(inbox, setup, plan_of(setup, 1, 4), 3)
    assert 4 not in inbox.nb["a2"].plans and len(inbox.nb["a2"].held) == 1
    inbox.drain(4, time.time())
    assert 4 in inbox.nb["a2"].plans and not inbox.nb["a2"].held
    send(inbox, setup, plan_of(setup, 1, 5), 5)
    assert sorted(inbox.nb["a2"].plans) == [4, 5]


def test_malformed_echoed_and_foreign_messages(setup):
    sc, params = setup
    inbox, events, _ = make(setup)
    good = plan_of(setup, 1, 2)
    bad = bad_messages(good, sc.fingerprint(), 2)
    for payload in bad.values():
        inbox.handle_plan("agent/a2/plan", payload, 2)
    inbox.handle_plan("agent/a2/other", encode_plan(good, sc.fingerprint()), 2)
    assert inbox.counters["bad_messages"] == len(bad) + 1
    assert inbox.counters["bad_by_reason"]["topic"] == 1
    assert sum(inbox.counters["bad_by_reason"].values()) == len(bad) + 1
    assert [e["kind"] for e in events] == ["bad_message"] * (len(bad) + 1)
    send(inbox, setup, own(setup, 2), 2)  # our own plan, echoed back by the bus
    assert inbox.counters["plans_received"] == 0 and inbox.counters["bad_messages"] == len(bad) + 1
    assert not inbox.nb["a2"].plans


def test_drain_returns_as_soon_as_every_plan_of_the_step_is_in(setup):
    sc, _ = setup
    inbox, _, _ = make(setup)
    for j in (1, 2, 3):
        p = plan_of(setup, j, 1)
        inbox.on_plan(f"agent/{p.agent_id}/plan", encode_plan(p, sc.fingerprint()))
    t0 = time.time()
    inbox.drain(1, t0 + 30.0)
    assert time.time() - t0 < 5.0
    assert all(1 in nb.plans for nb in inbox.nb.values())
    # a plan still missing: drain waits until the deadline, then the plan counts as late
    t0 = time.time()
    inbox.drain(2, t0 + 0.2)
    assert time.time() - t0 >= 0.2
    assert inbox.assumed(2, own(setup, 2))["a2"].step == 2 and inbox.counters["late_plans"] == 3


def test_a_stop_is_accepted_where_the_plan_had_the_robot_and_refused_elsewhere(setup):
    """A braking plan (stages q..N-1 hold one state) is compared before its stop as usual, and its held state
    with where the sender's previous plan had it (at most one step short, plus one step's disturbance); a stop
    somewhere else is implausible (docs/formulation.md §4.4)."""
    sc, _ = setup
    inbox, events, _ = make(setup)
    send(inbox, setup, plan_of(setup, 1, 2), 2)
    prev = plan_of(setup, 1, 2)
    for m in (0, 1, 3):  # stop now (held: its stage 0 of step 2), or after m steps of its plan
        X = plan_of(setup, 1, 3).states.copy()
        X[max(m - 1, 0) : sc.horizon] = prev.states[m]
        stop = AssumedPlan("a2", 3, X, prev.margins.copy(), prev.body)
        assert inbox.nb["a2"].limits.compatible(stop, prev) is None, m
    for q, msg in ((2, "stage 2 is 0.5 m"), (0, "a stop at stage 0")):  # half a metre off its plan
        X = plan_of(setup, 1, 3).states.copy()
        X[q : sc.horizon] = prev.states[q + 1] + np.array([0.0, 0.5, 0.0])
        far = AssumedPlan("a2", 3, X, prev.margins.copy(), prev.body)
        failed = inbox.nb["a2"].limits.compatible(far, prev)
        assert failed is not None and failed[0] == "incompatible" and msg in failed[1], failed
