"""An agent's inbox driven directly, without processes or a bus: fresh plans, late ones shifted by the n steps
they missed (states and margins), lost neighbours replaced by the set they can reach, stale and malformed plans
dropped and counted, the newest plan of a step kept. (The receiver's plausibility checks:
tests/run/test_receiver_checks.py.)

The plans here are plausible ones: each neighbour drives straight at a constant slow speed from its start, so
its plan of step t is its plan of step t-1 shifted by one stage, with the scenario's margins."""

from __future__ import annotations

import time

import numpy as np
import pytest

from drmpc.design import derive_params
from drmpc.exchange import AssumedPlan, PlanCheck, encode_plan, reach_per_step
from drmpc.run import Inbox, bad_messages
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


def test_missing_steps_shift_the_newest_plan_and_its_margins_by_n(setup):
    sc, params = setup
    inbox, events, _ = make(setup)
    p = plan_of(setup, 1, 2)
    send(inbox, setup, p, 2)
    n, N = 3, sc.horizon
    out = inbox.assumed(2 + n, own(setup, 2 + n))["a2"]
    q = params[1]
    assert out.step == 2 + n
    k = np.arange(N + 1)
    idx = np.minimum(k + n, N)
    assert np.array_equal(out.states, p.states[idx])
    # stage k takes the margin s(k + n) of that plan; past the horizon it grows by reach + s(N) - s(N-1) per step
    reach = reach_per_step(sc.dt, q.s_bar, q.rho, q.omega_max)
    beyond = np.maximum(k + n - N, 0)
    expected = q.s[idx] + beyond * (reach + q.s[N] - q.s[N - 1])
    assert np.allclose(out.margins, expected, rtol=0, atol=1e-12)
    assert np.all(out.margins[k + n > N] > q.s[N])  # past the horizon: grown beyond the last announced margin
    late = [ev for ev in events if ev["kind"] == "late_plan" and ev["neighbour"] == "a2"]
    assert [(ev["step"], ev["missed"]) for ev in late] == [(2 + n, n)]
    assert f"shifted by {n} (stage k takes the margin s(k + {n})" in late[0]["detail"]
    assert inbox.counters["late_plans"] == 3  # a2 late by 3, a3 and a4 late since their initial plans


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
    out = inbox.assumed(7, own(setup, 7))["a2"]
    # held at its last announced pose, margins growing with the steps since that plan (capped at stop_steps)
    assert np.array_equal(out.states, np.repeat(p.states[:1], sc.horizon + 1, axis=0))
    assert out.step == 7 and np.all(np.diff(out.margins) >= 0) and out.margins[0] > 0
    # m(1) + min(n, stop_steps) reach + n w, n = 3 + k steps since its plan of step 4: its motion stops after
    # stop_steps, the disturbance w = gamma_p + rho gamma_theta on its body does not
    q, dist = params[1], sc.disturbance
    reach = reach_per_step(sc.dt, q.s_bar, q.rho, q.omega_max)
    nk = 3.0 + np.arange(sc.horizon + 1)
    w = dist.position + q.rho * dist.heading
    expected = q.m[1] + np.minimum(nk, sc.network.stop_steps) * reach + nk * w
    assert np.allclose(out.margins, expected, rtol=0, atol=1e-12)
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
