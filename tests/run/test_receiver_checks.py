"""What a receiver checks of a plan that decodes (issue #15, item 3): forged plans dropped with their reason,
the newest valid plan of a step kept, a sender failing the checks K times in a row treated as lost, and no
plan of an honest closed loop (fallbacks included) ever dropped."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest

from drmpc.design import derive_params
from drmpc.exchange import AssumedPlan, PlanCheck, cover, encode_plan
from drmpc.plant import Plant
from drmpc.run import DistributedTeam, Inbox, bad_messages
from drmpc.run.distributed.inbox import CONTENT_REASONS, MAX_BAD_PLANS, PlanLimits
from drmpc.scenario import load_scenario


@pytest.fixture(scope="module")
def setup():
    sc = load_scenario("paper")
    params, _ = derive_params(sc, "robust")
    return sc, params


def plan_of(setup, j: int, step: int, turn: float = 0.0) -> AssumedPlan:
    """Agent j's plausible plan of ``step``: straight from its start at 0.1 m/s, heading turned by ``turn``."""
    sc, params = setup
    x0, y0, th = sc.agents[j].start_array
    th = th + turn
    d = 0.1 * sc.dt * (step + np.arange(sc.horizon + 1))
    X = np.column_stack([x0 + d * np.cos(th), y0 + d * np.sin(th), np.full(sc.horizon + 1, th)])
    return AssumedPlan(params[j].id, step, X, params[j].s.copy(), params[j].body)


def small_turn(setup) -> float:
    """The smallest heading bound of a2's compatibility rows: a plan turned by less is compatible with one
    step before (and the position rows, far looser for these slow plans, hold too)."""
    return float(np.min(setup[1][1].eps_theta[1:]))


def make(setup, **kw):
    sc, params = setup
    check = PlanCheck(sc.fingerprint(), sc.horizon, {p.id: p.body for p in params}, sc.steps)
    events: list[dict] = []

    def event(step, kind, detail, **extra):
        events.append({"step": step, "kind": kind, "detail": detail, **extra})

    inbox = Inbox.for_agent(sc, params, 0, [1, 2, 3], check, event, **kw)
    inbox.seed(np.stack([plan_of(setup, j, 0).states for j in range(sc.n_agents)]), params)
    return inbox, events


def send(inbox: Inbox, setup, plan: AssumedPlan, t: int) -> None:
    inbox.handle_plan(f"agent/{plan.agent_id}/plan", encode_plan(plan, setup[0].fingerprint()), t)


def used(inbox: Inbox, setup, t: int) -> AssumedPlan:
    """What agent a1 assumes of a2 at step t."""
    return inbox.assumed(t, plan_of(setup, 0, t))["a2"]


def forgeries(setup, t: int) -> dict[str, tuple[str, AssumedPlan]]:
    """Forged plans of a2 for step t (or another step), each with the reason it must be dropped for."""
    real = plan_of(setup, 1, t)
    X, s = real.states, real.margins
    far = X.copy()
    far[:, 0] += 50.0
    jump = X.copy()
    jump[6:, 1] += 1.5  # inside the workspace, but a jump no input can make in one step
    return {
        "margins 1e6": ("margins", replace(real, margins=s + 1e6)),
        "margins below the scenario's": ("margins", replace(real, margins=0.9 * s)),
        "states of 1e300": ("workspace", replace(real, states=X * 0 + 1e300)),
        "a position 50 m away": ("workspace", replace(real, states=far)),
        "a jump of 1.5 m": ("dynamics", replace(real, states=jump)),
        "incompatible with its last plan": ("incompatible", plan_of(setup, 1, t, turn=0.5)),
        "a future step": ("future", plan_of(setup, 1, t + 3)),
    }


FORGED = [
    "margins 1e6",
    "margins below the scenario's",
    "states of 1e300",
    "a position 50 m away",
    "a jump of 1.5 m",
    "incompatible with its last plan",
    "a future step",
]


@pytest.mark.parametrize("name", FORGED)
def test_each_forged_plan_is_dropped_with_its_reason(setup, name):
    inbox, events = make(setup)
    send(inbox, setup, plan_of(setup, 1, 2), 2)
    assert sorted(forgeries(setup, 3)) == sorted(FORGED)
    reason, forged = forgeries(setup, 3)[name]
    send(inbox, setup, forged, 3)
    c = inbox.counters
    assert c["bad_by_reason"] == {reason: 1} and c["bad_messages"] == 1
    bad = [e for e in events if e["kind"] == "bad_message"]
    assert len(bad) == 1 and bad[0]["reason"] == reason and bad[0]["step"] == 3 and "a2" in bad[0]["detail"]
    # not used: a2 is silent at step 3, its plan of step 2 shifted by one (with its stop set) stands in
    out = used(inbox, setup, 3)
    expected = cover(plan_of(setup, 1, 2).shifted(1, reach=inbox.nb["a2"].reach), inbox.stops["a2"])
    assert np.array_equal(out.states, expected.states) and np.array_equal(out.margins, expected.margins)
    assert inbox.nb["a2"].bad_in_row == (1 if reason in CONTENT_REASONS else 0)
    # the real plan still comes through afterwards
    send(inbox, setup, plan_of(setup, 1, 3), 3)
    assert np.array_equal(used(inbox, setup, 3).states, plan_of(setup, 1, 3).states)
    assert inbox.nb["a2"].bad_in_row == 0


def test_the_first_plan_is_checked_against_the_initial_plan(setup):
    inbox, _ = make(setup)
    send(inbox, setup, plan_of(setup, 1, 1, turn=0.5), 1)  # no plan of a2 received yet: its initial plan counts
    assert inbox.counters["bad_by_reason"] == {"incompatible": 1}
    send(inbox, setup, plan_of(setup, 1, 4), 4)  # compatible with the initial plan over four steps
    assert inbox.counters["plans_received"] == 1 and 4 in inbox.nb["a2"].plans


def test_a_forgery_before_the_real_plan_does_not_replace_it_and_the_newest_valid_plan_wins(setup):
    inbox, _ = make(setup)
    send(inbox, setup, plan_of(setup, 1, 2), 2)
    turn = 0.5 * small_turn(setup)
    real, other = plan_of(setup, 1, 3), plan_of(setup, 1, 3, turn=turn)  # both pass every check
    assert inbox.check_plan(inbox.nb["a2"], other) is None
    # published early, for the next step (the old receivers kept the first plan they saw, ahead or not)
    send(inbox, setup, other, 2)
    send(inbox, setup, forgeries(setup, 3)["a position 50 m away"][1], 2)
    send(inbox, setup, real, 2)
    inbox.drain(3, time.time())
    assert np.array_equal(used(inbox, setup, 3).states, real.states)
    assert inbox.counters["bad_by_reason"] == {"workspace": 1} and inbox.counters["replaced_plans"] == 1
    # published in the step itself: a bad one never replaces a good one, a later valid one does
    send(inbox, setup, forgeries(setup, 3)["margins below the scenario's"][1], 3)
    assert np.array_equal(used(inbox, setup, 3).states, real.states)
    send(inbox, setup, other, 3)
    assert np.array_equal(used(inbox, setup, 3).states, other.states)
    assert inbox.counters["replaced_plans"] == 2


def test_only_a_few_early_plans_are_held(setup):
    inbox, _ = make(setup)
    turns = np.linspace(0.0, 0.5 * small_turn(setup), 10)  # all compatible with a2's initial plan
    for turn in turns:
        send(inbox, setup, plan_of(setup, 1, 1, turn=float(turn)), 0)
    assert len(inbox.nb["a2"].held) == 4 and inbox.counters["bad_by_reason"] == {"held_overflow": 6}
    inbox.drain(1, time.time())
    assert inbox.counters["bad_by_reason"] == {"held_overflow": 6} and inbox.counters["replaced_plans"] == 3
    assert np.array_equal(used(inbox, setup, 1).states, plan_of(setup, 1, 1, turn=float(turns[-1])).states)  # newest


@pytest.mark.parametrize("k", [MAX_BAD_PLANS, 1, 5])
def test_k_bad_plans_in_a_row_and_the_sender_is_lost_without_the_stop_cap(setup, k):
    sc, params = setup
    inbox, events = make(setup, max_bad_plans=k)
    send(inbox, setup, plan_of(setup, 1, 2), 2)
    kinds = sorted(forgeries(setup, 3).items())
    content = [f for _, (r, f) in kinds if r in CONTENT_REASONS]
    # malformed messages (anyone can send garbage under any key) and a good plan in between do not count
    for payload in bad_messages(plan_of(setup, 1, 3), sc.fingerprint(), 3).values():
        inbox.handle_plan("agent/a2/plan", payload, 3)
    for f in content[: k - 1]:
        send(inbox, setup, f, 3)
    send(inbox, setup, plan_of(setup, 1, 3), 3)
    assert inbox.nb["a2"].lost_at is None and inbox.nb["a2"].bad_in_row == 0
    for f in content[:k]:
        send(inbox, setup, replace(f, step=4) if f.step == 3 else f, 4)
    lost = [e for e in events if e["kind"] == "neighbour_untrusted"]
    assert [(e["step"], e["neighbour"], e["last_plan_step"]) for e in lost] == [(4, "a2", 3)]
    assert inbox.counters["neighbours_untrusted"] == 1 and inbox.counters["neighbours_lost"] == 1
    # from now on the set it can reach from its last good plan, growing every step (no stop_steps cap: its
    # robot may still be moving); its later plans, good or bad, are ignored
    out = used(inbox, setup, 9)
    nb = inbox.nb["a2"]
    assert np.array_equal(out.margins, plan_of(setup, 1, 3).reachable(9, nb.reach, nb.m1, None, nb.w).margins)
    capped = plan_of(setup, 1, 3).reachable(9, nb.reach, nb.m1, sc.network.stop_steps, nb.w)
    assert out.margins[0] > capped.margins[0]
    send(inbox, setup, plan_of(setup, 1, 9), 9)
    assert inbox.counters["ignored_from_lost"] == 1


def test_max_bad_plans_must_be_positive(setup):
    with pytest.raises(ValueError, match="max_bad_plans"):
        make(setup, max_bad_plans=0)


def honest_run(name: str, steps: int, failures: dict[int, set[int]]):
    """Every agent's announced plans of a closed loop of ``name`` (the simulator's agents and plant), with the
    solves of agent i forced to fail at the steps ``failures[i]``."""
    sc = replace(load_scenario(name), steps=steps)
    team = DistributedTeam(sc)
    team.inject_failures({sc.agent_ids[i]: st for i, st in failures.items()})
    team.start()
    plant = Plant(sc)
    states = np.array([a.start_array for a in sc.agents], float)
    announced, statuses = [], []
    for t in range(steps):
        announced.append(team.announced(t))
        res = team.step(t, states)
        statuses += [r.status for r in res]
        states, _ = plant.step_all(states, np.array([r.u for r in res]))
    return sc, team, announced, statuses


@pytest.mark.parametrize("name", ["paper", "swap", "crossing"])
def test_no_plan_of_an_honest_closed_loop_is_dropped_and_the_checks_take_microseconds(name):
    steps = 25
    failures = {1: {3, 4, 5, 11}, 0: {8}}
    sc, team, announced, statuses = honest_run(name, steps, failures)
    assert statuses.count("fallback") >= 5  # fallbacks included: their plans are the shifted candidate
    params = team.params
    check = PlanCheck(sc.fingerprint(), sc.horizon, {p.id: p.body for p in params}, sc.steps)
    fp = sc.fingerprint()
    elapsed, n = 0.0, 0
    for me in range(sc.n_agents):
        others = [j for j in range(sc.n_agents) if j != me]
        inbox = Inbox.for_agent(sc, params, me, others, check)
        inbox.seed(np.stack([announced[0][p.id].states for p in params]), params)
        for t in range(steps):
            for j in others:
                inbox.handle_plan(f"agent/{params[j].id}/plan", encode_plan(announced[t][params[j].id], fp), t)
            for j in others:
                nb, plan = inbox.nb[params[j].id], announced[t][params[j].id]
                t0 = time.perf_counter()
                assert inbox.check_plan(nb, plan) is None
                elapsed += time.perf_counter() - t0
                n += 1
        assert inbox.counters["bad_messages"] == 0, inbox.counters
        assert inbox.counters["plans_received"] == steps * len(others)
    us = elapsed / n * 1e6
    print(f"{name}: receiver checks {us:.1f} us per plan ({n} plans)")
    assert us < 5000  # far below a step (the tests run on a loaded machine)


def test_limits_follow_the_scenario(setup):
    sc, params = setup
    lim = PlanLimits.of(sc, params[1])
    assert np.array_equal(lim.s, params[1].s)
    assert lim.bound == pytest.approx(sc.horizon * sc.dt * params[1].s_bar)
    assert lim.step_p == pytest.approx(sc.dt * params[1].s_bar) and lim.box == tuple(sc.workspace)
    assert lim.eps_p.shape == (sc.horizon + 1,)


def test_hold_mode_senders_hold_point_may_move_at_most_delta_per_step():
    """Hold mode (docs/formulation.md §4.4): a plan whose hold point moved more than n Delta_j since the sender's
    plan n steps before is dropped (reason ``hold``); within it, kept; a late plan's hold point keeps its spread."""
    sc = replace(load_scenario("paper"), controller=replace(load_scenario("paper").controller))
    doc = sc.to_dict()
    doc["controller"]["terminal"]["mode"] = "hold"
    sc = load_scenario(doc)
    params, _ = derive_params(sc, "robust")
    assert params[1].mode == "hold"
    hold_setup = (sc, params)
    inbox, events = make(hold_setup)
    lim = inbox.nb[params[1].id].limits
    seed_hold = inbox.nb[params[1].id].seed.hold_point
    base = plan_of(hold_setup, 1, 1)
    far = replace(base, hold=seed_hold + np.array([lim.hold_step * 1.5, 0.0]))
    send(inbox, hold_setup, far, 1)
    assert inbox.counters["bad_by_reason"].get("hold") == 1
    near = replace(base, hold=seed_hold + np.array([lim.hold_step * 0.9, 0.0]))
    send(inbox, hold_setup, near, 1)
    assert inbox.nb[params[1].id].plans[1].hold_point.tolist() == near.hold_point.tolist()
    # two steps later with no plan in between: 2 Delta allowed
    two = replace(plan_of(hold_setup, 1, 3), hold=near.hold_point + np.array([0.0, lim.hold_step * 1.9]))
    send(inbox, hold_setup, two, 3)
    assert 3 in inbox.nb[params[1].id].plans
    # a late neighbour: its newest plan shifted, the hold point kept with the spread n Delta
    out = inbox.assumed(5, AssumedPlan(params[0].id, 5, base.states, params[0].s.copy(), params[0].body))
    late = out[params[1].id]
    # (covered together with its stop set, docs/formulation.md §4.4: the disc about the hold point holds both)
    assert late.hold_point.tolist() == two.hold_point.tolist()
    assert late.hold_spread >= 2 * lim.hold_step - 1e-12
    stop = inbox.stops[params[1].id]
    assert np.linalg.norm(stop.hold_point - late.hold_point) + stop.hold_spread <= late.hold_spread + 1e-12


def test_only_a_plausible_plan_counts_as_a_neighbour_being_ahead(setup):
    """The lockstep overrun rule (an agent stops its robot when every live neighbour announced a plan two or more
    steps ahead) reads only plans that pass the receiver's checks against the newest plan it holds: a replay of
    a2's initial plan with a future step in its header (what anyone can send without TLS) does not move a1's
    view of a2's step; a2's consistent plan of that step does; a1's own forgeries under a2's key are ignored."""
    from drmpc.exchange import MemoryHub
    from drmpc.run import AgentNode, forged_plans

    sc, params = setup
    node = AgentNode(sc, "a1", MemoryHub().connect("a1"))
    X0 = np.stack([plan_of(setup, j, 0).states for j in range(sc.n_agents)])
    node.initialise({"X": X0, "U": np.zeros((sc.horizon, 2)), "warm": {}, "start_time": time.time()})
    fp = sc.fingerprint()
    for fake in forged_plans(sc, params[1], X0[1], 5, sc.steps):
        node._on_plan("agent/a2/plan", fake)
    assert node.team_step.get("a2", -1) == -1  # header steps 5..9, none plausible
    node._on_plan("agent/a2/plan", encode_plan(plan_of(setup, 1, 5), fp))
    assert node.team_step["a2"] == 5
    node._forged.update(forged_plans(sc, params[1], plan_of(setup, 1, 7).states, 7, sc.steps))
    for fake in node._forged:
        node._on_plan("agent/a2/plan", fake)
    assert node.team_step["a2"] == 5 and node.inbox.queue.qsize() == 6  # a1's own lies never reach its inbox


def test_a_passage_jump_is_accepted_only_after_its_request_and_a_requester_gone_silent_may_have_jumped():
    """formulation §9.2 on the receiver: a plan that left the sender's announced sets (incompatible, its hold
    point moved far) is a passage step's when the sender's plan before requested q and the new hold point lies
    in the passage box about q: kept. The same plan without the request, or landing outside the box, is
    dropped. A requester whose plan of the step is missing may have jumped: its stop set is not capped."""
    doc = load_scenario("paper").to_dict()
    doc["controller"]["terminal"]["mode"] = "hold"
    sc = load_scenario(doc)
    params, _ = derive_params(sc, "robust")
    hold_setup = (sc, params)
    inbox, events = make(hold_setup)
    a2 = params[1].id
    lim = inbox.nb[a2].limits
    seed_hold = inbox.nb[a2].seed.hold_point
    q = seed_hold + np.array([1.0, 0.0])
    asks = replace(plan_of(hold_setup, 1, 1), hold=seed_hold, passage=q)
    send(inbox, hold_setup, asks, 1)
    assert 1 in inbox.nb[a2].plans
    # the jump: stage k moved by 0.05 k m sideways (incompatible), the hold point near q (moved 1 m >> Delta)
    X = plan_of(hold_setup, 1, 2).states.copy()
    X[:, 1] += 0.05 * np.arange(sc.horizon + 1)
    jump = AssumedPlan(a2, 2, X, params[1].s.copy(), params[1].body, q + np.array([0.0, 0.5 * lim.passage_box]))
    assert lim.compatible(jump, asks) is not None and lim.hold_moved(jump, asks) is not None  # a jump indeed
    send(inbox, hold_setup, jump, 2)
    assert 2 in inbox.nb[a2].plans and not inbox.counters["bad_by_reason"]
    # the same jump after a plan without a request, or outside the box: dropped
    inbox2, _ = make(hold_setup)
    send(inbox2, hold_setup, replace(asks, passage=None), 1)
    send(inbox2, hold_setup, jump, 2)
    assert 2 not in inbox2.nb[a2].plans and sum(inbox2.counters["bad_by_reason"].values()) == 1
    inbox3, _ = make(hold_setup)
    send(inbox3, hold_setup, asks, 1)
    send(inbox3, hold_setup, replace(jump, hold=q + np.array([0.0, 1.01 * lim.passage_box])), 2)
    assert 2 not in inbox3.nb[a2].plans
    # silent at step 2 after requesting at step 1: the stop set grows without the stop cap (it may have jumped)
    inbox4, _ = make(hold_setup)
    send(inbox4, hold_setup, asks, 1)
    own2 = AssumedPlan(params[0].id, 6, plan_of(hold_setup, 0, 6).states, params[0].s.copy(), params[0].body)
    inbox4.assumed(6, own2)
    inbox5, _ = make(hold_setup)
    send(inbox5, hold_setup, replace(asks, passage=None), 1)
    inbox5.assumed(6, own2)
    asked, plain = inbox4.stops[a2], inbox5.stops[a2]
    nb = inbox4.nb[a2]
    uncapped = asks.reachable(6, nb.reach, nb.m1, None, nb.w)
    assert np.allclose(asked.margins, uncapped.margins, atol=1e-9)
    assert asked.margins[-1] > plain.margins[-1] + nb.reach  # the capped one stops growing with the motion


def test_a_jump_without_the_receivers_commitment_is_dropped():
    """formulation §9.2: a receiver within the requester's solo radius that had not committed (its own plan of
    the jump step commits to nobody) drops the jump plan (reason ``passage``, a content reason: repeated, the
    sender is no longer trusted); with its commitment, or from beyond the solo radius, it keeps it."""
    doc = load_scenario("paper").to_dict()
    doc["controller"]["terminal"]["mode"] = "hold"
    sc = load_scenario(doc)
    params, _ = derive_params(sc, "robust")
    hold_setup = (sc, params)
    a1, a2 = params[0], params[1]

    def case(commit: tuple[str, ...], far: float = 0.0):
        inbox, _ = make(hold_setup)
        seed_hold = inbox.nb[a2.id].seed.hold_point
        q = seed_hold + np.array([1.0, 0.0])
        asks = replace(plan_of(hold_setup, 1, 1), hold=seed_hold, passage=q)
        send(inbox, hold_setup, asks, 1)
        X1 = plan_of(hold_setup, 0, 1).states.copy()
        away = X1[0, :2] - plan_of(hold_setup, 1, 1).states[0, :2]
        X1[:, :2] += far * away / np.linalg.norm(away)  # moved that much farther from a2
        inbox.assumed(1, AssumedPlan(a1.id, 1, X1, a1.s.copy(), a1.body, commit=commit))
        X = plan_of(hold_setup, 1, 2).states.copy()
        X[:, 1] += 0.05 * np.arange(sc.horizon + 1)
        send(inbox, hold_setup, AssumedPlan(a2.id, 2, X, a2.s.copy(), a2.body, q), 2)
        return inbox

    gap = float(np.linalg.norm(plan_of(hold_setup, 0, 1).states[0, :2] - plan_of(hold_setup, 1, 1).states[0, :2]))
    solo = make(hold_setup)[0].nb[a2.id].solo
    assert gap < solo  # the two start within the solo radius of each other
    assert 2 in case((a2.id,)).nb[a2.id].plans  # committed: kept
    dropped = case(())
    assert 2 not in dropped.nb[a2.id].plans and dropped.counters["bad_by_reason"] == {"passage": 1}
    assert 2 in case((), far=solo + 1.0).nb[a2.id].plans  # beyond the solo radius: no commitment needed
