"""Braking plans (drmpc.run.distributed.brake) and the hung/silent-peer protocol on the in-process bus.

Unit level: a braking plan follows the candidate for m >= 1 steps and then stands (the model keeps the state
exactly under zero input); a certified one keeps, checked here independently with signed distances, every row
of BrakeRows; when the own stage-1 pose is already inside a stopped neighbour's set no braking plan is
certified and the least violating one is reported as such. Protocol level (agents in threads, no Zenoh): a
hung agent (its thread blocks inside a step, its token stays) and an agent whose plans never reach the others
(it runs on, a one-way partition) - both runs are safe by the verdict and by an independent signed-distance
check of every sampled pose, and no braking plan is refused by a receiver's checks."""

from __future__ import annotations

import threading
import time
from dataclasses import replace

import numpy as np
import pytest

from drmpc.agents import Agent, SolverPool
from drmpc.core import signed_distance, stagewise, step_np
from drmpc.exchange import AssumedPlan, MemoryHub, decode_header
from drmpc.report import summarize
from drmpc.run import AgentNode, Recorder, prepare_initial
from drmpc.run.distributed.brake import BRAKE_TOL, BrakeRows, brake_plan, choose_brake
from drmpc.run.distributed.inbox import CONTENT_REASONS
from drmpc.scenario import NetworkSpec, load_scenario


@pytest.fixture(scope="module")
def paper():
    sc = load_scenario("paper")
    prep = prepare_initial(sc, force=True)
    return sc, prep


def agent_at_start(sc, prep, i: int = 0) -> Agent:
    ag = Agent(sc, prep.params, i, SolverPool(sc.controller.solver))
    U = prep.init.U[i] if np.ndim(prep.init.U) == 3 else prep.init.U
    ag.initialise(prep.init.X[i], U)
    return ag


def plans_at_start(prep) -> dict[str, AssumedPlan]:
    return {p.id: AssumedPlan(p.id, 0, prep.init.X[j].copy(), p.s.copy(), p.body) for j, p in enumerate(prep.params)}


def test_a_braking_plan_follows_the_candidate_then_stands(paper):
    sc, prep = paper
    ag = agent_at_start(sc, prep)
    X, U = ag.candidate(prep.init.X[0][0])
    for m in (1, 4, sc.horizon):
        Xb, Ub = brake_plan(X, U, m)
        assert np.array_equal(Xb[: m + 1], X[: m + 1]) and np.all(Xb[m:] == X[m])
        assert np.array_equal(Ub[:m], U[:m]) and np.all(Ub[m:] == 0.0)
        for k in range(sc.horizon):  # a plan of the model: zero input keeps the state exactly
            assert np.allclose(step_np(ag.model, Xb[k], Ub[k], ag.p.ell, sc.dt), Xb[k + 1], atol=1e-12)


def independent_worst(ag: Agent, Xb: np.ndarray, m: int, plans, stops) -> float:
    """need - distance over the rows of BrakeRows, recomputed from scratch with signed distances."""
    N, d_min = ag.N, sc_dmin(ag)
    worst = -np.inf
    for k in range(1, N + 1):
        own = ag.p.body.transform(Xb[k, :2], float(Xb[k, 2]))
        mk = float(ag.m[k]) if k <= m else standing_margin(ag, m)
        for aid, plan in plans.items():
            if aid == ag.id:
                continue
            q = stops.get(aid, plan)
            s = stagewise(q.margins, N)
            if aid in stops:
                ls = [k] if k <= m else range(m, N + 1)
            else:
                ls = range(1, k + 1) if k <= m else range(1, N + 1)
            for l in ls:
                if l < 1:
                    continue
                other = q.body.transform(q.states[l, :2], float(q.states[l, 2]))
                worst = max(worst, d_min + mk + float(s[l]) - signed_distance(own, other))
        for o in ag.scenario.obstacles:
            worst = max(worst, d_min + mk - signed_distance(own, o.polytope))
    return worst


def standing_margin(ag: Agent, m: int) -> float:
    """The own margin of a pose held from stage m: the tube's deviation there (no inter-sample sweep) plus one
    step's disturbance on the body for each of the N - m + 1 steps to the horizon's end, capped by m(N)."""
    dist = ag.scenario.disturbance
    w = dist.position + ag.p.rho * dist.heading
    e = ag.p.tube.r_p[m] + ag.p.rho * ag.p.tube.r_theta[m]
    return min(float(e + (ag.N - m + 1) * w), float(ag.m[ag.N]))


def test_a_standing_body_moves_only_by_the_disturbance(paper):
    """The argument for the held pose's margin: with zero input the model keeps the state, so after n steps of
    disturbances in W every body point is within n (gamma_p + rho gamma_theta) of where it stood."""
    sc, prep = paper
    ag = agent_at_start(sc, prep)
    rng = np.random.default_rng(sc.seed)
    dist = sc.disturbance
    x0 = np.array(prep.init.X[0][3])
    V0 = ag.p.body.transform(x0[:2], float(x0[2])).vertices
    x = x0.copy()
    for n in range(1, sc.horizon + 2):
        x = step_np(ag.model, x, np.zeros(2), ag.p.ell, sc.dt)
        a = rng.uniform(0, 2 * np.pi)
        x = x + np.array([dist.position * np.cos(a), dist.position * np.sin(a), dist.heading * rng.choice([-1, 1])])
        V = ag.p.body.transform(x[:2], float(x[2])).vertices
        assert np.max(np.linalg.norm(V - V0, axis=1)) <= n * (dist.position + ag.p.rho * dist.heading) + 1e-12
    assert standing_margin(ag, 1) < float(ag.m[1])  # far smaller than a moving pose's (no sweep sigma)


def sc_dmin(ag: Agent) -> float:
    return float(ag.scenario.controller.d_min)


def test_a_certified_braking_plan_keeps_every_row(paper):
    """a1 at its start; a3 (coming the other way) is treated as stopped at its start: the first m whose plan
    keeps every row is certified, and the rows hold when recomputed independently."""
    sc, prep = paper
    ag = agent_at_start(sc, prep)
    plans = plans_at_start(prep)
    nb3 = prep.params[2]
    stops = {"a3": plans["a3"].reachable(1, 0.97, float(nb3.m[1]), 1, 0.006, along=2)}
    X, U = ag.candidate(prep.init.X[0][0])
    b = choose_brake(ag, X, U, plans, stops)
    assert b.m >= 1 and np.array_equal(b.X, brake_plan(X, U, b.m)[0])
    worst = independent_worst(ag, b.X, b.m, plans, stops)
    if b.ok:
        assert worst <= BRAKE_TOL, (b, worst)
    else:  # reported, not certified: then no smaller violation exists among m = 1..N
        assert worst == pytest.approx(b.violation, abs=1e-9)
    for m in range(1, b.m):  # every earlier stop breaks a row
        Xb, _ = brake_plan(X, U, m)
        assert independent_worst(ag, Xb, m, plans, stops) > BRAKE_TOL


def test_inside_a_stopped_neighbours_set_nothing_is_certified(paper):
    sc, prep = paper
    ag = agent_at_start(sc, prep)
    plans = plans_at_start(prep)
    X, U = ag.candidate(prep.init.X[0][0])
    # a2 stopped right where a1's shifted plan is one step on: no plan that completes that step is clear of it
    here = AssumedPlan("a2", 0, np.repeat(X[1:2], sc.horizon + 1, axis=0), prep.params[1].s.copy(), ag.p.body)
    b = choose_brake(ag, X, U, plans, {"a2": here})
    assert not b.ok and b.violation > 0.5 and "a2" in b.worst
    assert "NOT certified" in b.describe()
    rows = BrakeRows(ag, X, plans, {"a2": here})
    assert rows.moving(1)[1] > 0.5  # the own stage-1 pose is inside it


def team(sc, tap=None, adjust=None, absent=()):
    hub = MemoryHub()
    hub.tap = tap
    rec = Recorder(sc, hub.connect("recorder"), prepare_initial(sc), run_id="mem")
    rec.start()
    nodes = [AgentNode(sc, a, hub.connect(a)) for a in sc.agent_ids if a not in absent]
    for node in nodes:
        if adjust is not None:
            adjust(node)
    errors: list[BaseException] = []

    def go(node: AgentNode) -> None:
        try:
            node.start()
            node.run()
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)
        finally:
            node.close()

    threads = [threading.Thread(target=go, args=(n,), daemon=True) for n in nodes]
    for th in threads:
        th.start()
    rec.collect(300)
    for th in threads:
        th.join(timeout=60)
    assert not errors, errors
    return rec.runlog(), nodes


def smallest_distance(sc, states: np.ndarray) -> float:
    A, T1 = states.shape[0], states.shape[1]
    out = np.inf
    for t in range(T1):
        bodies = [sc.agents[i].body.transform(states[i, t, :2], float(states[i, t, 2])) for i in range(A)]
        for i in range(A):
            for j in range(i + 1, A):
                out = min(out, signed_distance(bodies[i], bodies[j]))
            for o in sc.obstacles:
                out = min(out, signed_distance(bodies[i], o.polytope))
    return float(out)


def test_a_hung_agent_in_process_is_avoided_and_the_run_is_safe():
    """a3's thread blocks for 4 s inside its step 4 (its liveliness stays: a hung process). Its neighbours
    avoid both its shifted plan and its stop set and brake where their shifted plans enter that. (Whether a3
    is then two steps behind and stops depends on how fast the others' infeasible solves are: not asserted.)"""
    sc = replace(load_scenario("paper"), steps=7, network=NetworkSpec(deadline=0.3))

    def hang_a3(node: AgentNode) -> None:
        if node.id != "a3":
            return
        step = node.agent.step

        def hung(t, x, plans):
            if t == 4:
                time.sleep(4.0)
            return step(t, x, plans)

        node.agent.step = hung

    log, nodes = team(sc, adjust=hang_a3)
    silent = [e for e in log.events if e["kind"] == "late_plan" and e.get("neighbour") == "a3" and e["step"] > 0]
    assert silent and all("where its robot can be if it stopped" in e["detail"] for e in silent)
    assert any(e["kind"] in ("brake", "brake_infeasible") for e in log.events)
    assert summarize(log)["verdict"] == "safe"
    assert smallest_distance(sc, log.states) >= sc.controller.d_min
    for node in nodes:  # no braking plan was refused as implausible
        assert not set(node.counters["bad_by_reason"]) & CONTENT_REASONS, (node.id, node.counters)


def test_an_agent_nobody_hears_runs_on_and_the_run_is_safe():
    """From step 3 on a3's plans reach nobody (a one-way partition: it hears the others and runs on along its
    plans): its neighbours avoid its shifted plan and its stop set together, and brake; a3 receives their
    braking plans and accepts them."""
    sc = replace(load_scenario("paper"), steps=7, network=NetworkSpec(deadline=0.3))

    def drop_a3(sender: str, topic: str, payload: bytes) -> bytes | None:
        if topic == "agent/a3/plan" and decode_header(payload).step >= 3:
            return None
        return payload

    log, nodes = team(sc, tap=drop_a3)
    late = {e["agent"] for e in log.events if e["kind"] == "late_plan" and e.get("neighbour") == "a3"}
    assert late == {"a1", "a2", "a4"}
    assert summarize(log)["verdict"] == "safe"
    assert smallest_distance(sc, log.states) >= sc.controller.d_min
    a3 = next(n for n in nodes if n.id == "a3")  # a3 accepted its neighbours' braking plans (timing drops aside)
    assert not set(a3.counters["bad_by_reason"]) & CONTENT_REASONS, a3.counters


def test_a_partial_start_parks_the_missing_robot_and_the_others_keep_clear():
    """network.start: partial and a2 never starts: after first_deadline the recorder parks a2 at its start and
    makes the initial plan around it (docs/formulation.md §4.4); a4's goal is a2's start, so a4 is parked too
    (it does not start, and says why); a1 and a3 start, nobody brakes or falls back, and the run is safe."""
    sc = load_scenario("paper")
    sc = replace(sc, steps=6, network=replace(sc.network, deadline=0.3, first_deadline=2.0, start="partial"))
    log, nodes = team(sc, absent=("a2",))
    missing = [(e["agent"], e["neighbour"]) for e in log.events if e["kind"] == "neighbour_missing"]
    assert sorted(missing) == [("a1", "a2"), ("a1", "a4"), ("a3", "a2"), ("a3", "a4"), ("a4", "a2")]
    kinds = {(e["agent"], e["kind"]) for e in log.events}
    assert {("a4", "goal_blocked"), ("a4", "agent_parked"), ("recorder", "partial_start")} <= kinds
    assert not {k for _, k in kinds} & {"brake", "brake_infeasible", "fallback"}, kinds
    assert log.meta["network"]["lost_agents"] == ["a2"]
    for i in (1, 3):  # never commanded: exactly at the start
        assert np.all(log.states[i] == np.asarray(sc.agents[i].start_array))
    s = summarize(log)
    assert s["verdict"] == "safe" and s["time_aligned"]["checked"] and s["time_aligned"]["verdict"] == "safe"
    assert smallest_distance(sc, log.states) >= sc.controller.d_min
    for node in nodes:
        if node.id != "a4":
            assert node.inbox.nb["a2"].parked and node.inbox.nb["a4"].parked
