"""The §8 report: an empty terminal set fails every condition about it (and says why); a slack within the
check's tolerance reads as within the tolerance, never as a negative number on a PASS line."""

import re
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drmpc.design import (
    Report,
    derive_numbers,
    derive_params,
    evaluate,
    format_report,
    initial_feasibility,
    terminal_set_empty,
)
from drmpc.scenario import load_scenario

PAPER = load_scenario("paper")
#: the conditions that are statements about the terminal set
# the conditions about the terminal set (8: paper declares acceleration limits)
TERMINAL = {"1", "2", "3", "4", "5", "6a", "8"}


def paper_with(mutate):
    """paper changed by ``mutate``, in the strict terminal mode (these are the strict conditions; auto would
    take the hold mode where they fail)."""
    doc = PAPER.to_dict()
    doc["controller"]["terminal"]["mode"] = "strict"
    mutate(doc)
    return load_scenario(doc)


def goal(i, xy):
    def mutate(doc):
        doc["agents"][i]["goal"] = list(xy)

    return mutate


def by_agent(report, agent):
    return {c.id: c for c in report.conditions if c.agent == agent}


def negative_numbers(text):
    return re.findall(r"(?<![\w.])-\d+(?:\.\d+)?(?:e[-+]?\d+)?", text)


def test_paper_report_passes_on_positive_radii():
    params, report = derive_params(PAPER)
    assert report.all_pass
    assert all(p.alpha > p.beta > 0 and not p.terminal_empty for p in params)
    assert "empty" not in format_report(report)


def test_goal_next_to_an_obstacle_has_no_terminal_set():
    # a1's goal 0.15 m below obstacle O1: the grown body and d_min do not fit, the auto radius comes out < 0
    sc = paper_with(goal(0, (1.5, 2.55)))
    params, report = derive_params(sc)
    p = params[0]
    assert p.terminal_empty and p.alpha < 0
    a1 = by_agent(report, "a1")
    assert set(a1) == {"0a"} | TERMINAL
    for cid in TERMINAL:
        c = a1[cid]
        assert not c.passed, cid
        if cid == "5":  # the cause: what to move and by how much (tests/design/test_room.py)
            assert c.detail.startswith("terminal set is empty (alpha = ") and "from obstacle `O1`" in c.detail
        else:
            assert c.detail.startswith("terminal set is empty: alpha = ") and " <= 0 because obstacle O1 " in c.detail
    # the old report passed condition 3 on the negative numbers: k_f (beta + d) < 0 <= min(v_max, ell omega_max)
    assert p.k_f * (p.beta + derive_numbers(sc)[0].d) < 0 and "k_f (beta + d)" not in a1["3"].detail
    # agents whose goals are clear keep their ordinary PASS lines
    assert all(c.passed for c in by_agent(report, "a4").values())
    assert not report.all_pass


def test_huge_disturbance_empties_every_terminal_set():
    sc = paper_with(lambda d: d.update(disturbance={"position": 0.05, "heading": 0.02}))
    params, report = derive_params(sc)
    assert all(p.terminal_empty for p in params)
    for c in report.conditions:
        if c.id in TERMINAL:
            # alpha or (disc growth leaves more room) only beta is <= 0
            assert not c.passed and c.detail.startswith(("terminal set is empty", "tightened terminal set is empty"))
        else:
            assert c.passed  # 0a: the plant stays inside the (bigger) W


def test_given_radius_inside_the_tube_empties_the_tightened_set():
    sc = paper_with(lambda d: d["controller"].update(terminal={"radius": 0.01}))
    params, report = derive_params(sc)
    rN = params[0].tube.r_p[-1]
    assert params[0].alpha == pytest.approx(0.01) and params[0].alpha < rN and params[0].beta < 0
    for c in report.conditions:
        if c.id in TERMINAL:
            assert not c.passed
            assert c.detail.startswith("tightened terminal set is empty: beta = alpha - r_p(N) = 0.01 - ")
            assert f"terminal.radius = 0.01 m is not wider than the tube at the horizon, r_p(N) = {rN:.4g} m" in (
                c.detail
            )


def test_slow_turning_leaves_the_terminal_controller_no_admissible_radius():
    def slow(doc):
        for a in doc["agents"]:
            a["omega_max"] = 0.01  # ell omega_max = 2 mm/s: kappa cannot cover the candidate's deviation

    sc = paper_with(slow)
    derived = derive_numbers(sc)
    x = derived[0]
    assert x.radius_from == "admissibility" and x.admissible_beta < 0 and x.params.beta == x.admissible_beta
    why = terminal_set_empty(x)
    assert why is not None and "the terminal controller has no admissible radius" in why
    report = evaluate(sc, "robust", derived)
    lines = [c for c in report.conditions if c.agent == "a1" and c.id in TERMINAL]
    assert all(not c.passed and c.detail == why for c in lines if c.id != "3")
    # condition 3's line (what sized the radius) adds what to raise (tests/design/test_advice_conditions.py)
    three = next(c for c in lines if c.id == "3")
    assert three.detail.startswith(why + "; the terminal controller needs") and "raise omega_max >= " in three.detail


@settings(max_examples=15, deadline=None)
@given(st.floats(-0.9, 5.4), st.floats(-0.9, 5.4))
def test_no_pass_line_rests_on_an_empty_terminal_set(x, y):
    """Wherever a1's goal lands (close to obstacles, walls and other goals too), a PASS line about the
    terminal set has positive radii, and a negative alpha or beta appears only to say the set is empty."""
    try:
        sc = paper_with(goal(0, (x, y)))
    except Exception:  # inside an obstacle, or on another agent's goal: not a scenario
        return
    params, report = derive_params(sc)
    for p in params:
        mine = by_agent(report, p.id)
        if p.terminal_empty:
            assert not any(mine[cid].passed for cid in TERMINAL)
            assert all("terminal set is empty" in mine[cid].detail for cid in TERMINAL)
        else:
            assert p.alpha > 0 and p.beta > 0
    for line in format_report(report).splitlines():
        if line.startswith("  PASS"):
            assert not negative_numbers(line), line


def initial_at_goals(params, N):
    """A t = 0 plan that sits at every goal: inside every terminal set, inputs zero."""
    states = np.stack([np.tile([*p.goal, 0.0], (N + 1, 1)) for p in params])
    return states, np.zeros((len(params), N, 2))


def condition_6(scenario, params, states, inputs, tol=1e-6):
    report = Report()
    initial_feasibility(scenario, params, states, inputs, report, tol=tol)
    assert [c.id for c in report.conditions] == ["6"] * len(params)
    return report.conditions


def with_slack(params, states, inputs, slack):
    """PAPER with d_min moved so that the tightest separation slack of the plan is ``slack``."""
    worst = min(c.values["separation_slack"] for c in condition_6(PAPER, params, states, inputs))
    ctrl = PAPER.controller
    return replace(PAPER, controller=replace(ctrl, d_min=ctrl.d_min + worst - slack))


def test_a_slack_within_the_tolerance_is_not_shown_as_negative():
    params, _ = derive_params(PAPER)
    states, inputs = initial_at_goals(params, PAPER.horizon)
    conds = condition_6(PAPER, params, states, inputs)
    assert all(c.passed and c.values["separation_slack"] > 0 for c in conds)
    assert all(f"separation slack {c.values['separation_slack']:.4g} m" in c.detail for c in conds)

    sc = with_slack(params, states, inputs, -4e-8)
    conds = condition_6(sc, params, states, inputs)
    tight = [c for c in conds if c.values["separation_slack"] < 0]
    assert tight and all(c.values["separation_slack"] == pytest.approx(-4e-8, abs=1e-12) for c in tight)
    for c in tight:
        assert c.passed
        assert c.detail.startswith("separation slack within the tolerance 1e-06 m (tightest: ")
        assert not negative_numbers(c.detail.split(";")[0]), c.detail  # (an excess < 0 is fine)
    # the tolerance named is the one the check used
    conds = condition_6(sc, params, states, inputs, tol=1e-7)
    assert all("within the tolerance 1e-07 m" in c.detail for c in conds if c.values["separation_slack"] < 0)

    # beyond the tolerance it is a violation: FAIL with the number
    sc = with_slack(params, states, inputs, -2e-6)
    conds = condition_6(sc, params, states, inputs)
    bad = [c for c in conds if c.values["separation_slack"] < -1e-6]
    assert bad and all(not c.passed and "separation slack -2e-06 m" in c.detail for c in bad)


def _no_limits(doc):
    for a in doc["agents"]:
        a["a_max"] = a["alpha_max"] = "none"


def test_condition_6_checks_the_rates_from_rest():
    params, _ = derive_params(PAPER)
    states, inputs = initial_at_goals(params, PAPER.horizon)
    assert condition_6(PAPER, params, states, inputs)[0].passed
    inputs[0, 0, 1] = params[0].delta[1] + 1e-3  # the first turn rate exceeds alpha_max dt from rest
    c = condition_6(PAPER, params, states, inputs)[0]
    assert not c.passed and "input-rate excess" in c.detail and c.values["rate_excess"] == pytest.approx(1e-3)


def test_input_excess_within_the_tolerance():
    sc = paper_with(_no_limits)  # a jump from rest to v_max is not what this test is about
    params, _ = derive_params(sc)
    states, inputs = initial_at_goals(params, sc.horizon)
    inputs[0, 3, 0] = params[0].v_max + 5e-7
    c = condition_6(sc, params, states, inputs)[0]
    assert c.passed and "input excess within the tolerance 1e-06" in c.detail
    inputs[0, 3, 0] = params[0].v_max + 5e-6
    c = condition_6(PAPER, params, states, inputs)[0]
    assert not c.passed and "input excess 5e-06" in c.detail


def test_initial_plan_into_an_empty_terminal_set_fails():
    sc = paper_with(goal(0, (1.5, 2.55)))
    params, _ = derive_params(sc)
    states, inputs = initial_at_goals(params, sc.horizon)
    c = condition_6(sc, params, states, inputs)[0]
    assert params[0].terminal_empty and not c.passed
    assert c.detail.startswith(f"terminal set is empty (beta = {params[0].beta:.4g} <= 0")


def test_condition_6_is_the_exact_distance_of_un_grown_bodies_minus_the_disc_margins():
    from drmpc.core import polygon_distance

    params, _ = derive_params(PAPER)
    states, inputs = initial_at_goals(params, PAPER.horizon)
    conds = condition_6(PAPER, params, states, inputs)
    d_min = PAPER.controller.d_min
    for i, (p, c) in enumerate(zip(params, conds, strict=True)):
        Ei = p.body.transform(states[i, 0, :2], states[i, 0, 2])
        slacks = [polygon_distance(Ei, o.polytope) - d_min - p.m[k] for o in PAPER.obstacles for k in range(len(p.m))]
        for j, q in enumerate(params):
            if j != i:
                Ej = q.body.transform(states[j, 0, :2], states[j, 0, 2])
                slacks += [polygon_distance(Ei, Ej) - d_min - p.m[k] - q.s[k] for k in range(len(p.m))]
        assert c.values["separation_slack"] == pytest.approx(min(slacks), abs=1e-12)


def test_condition_6_checks_the_starts_with_the_inter_sample_margins():
    params, _ = derive_params(PAPER)
    N = PAPER.horizon
    states, inputs = initial_at_goals(params, N)
    # a1 starts next to a2's goal, at a distance between d_min and d_min + sigma_1 + sigma_2, then leaves
    from drmpc.core import polygon_distance

    gap = PAPER.controller.d_min + 0.5 * (params[0].sigma + params[1].sigma)
    E2 = params[1].body.transform(states[1, 0, :2], 0.0)
    lo, hi = 0.0, 5.0  # bisection on the x offset: the un-grown bodies exactly gap apart
    for _ in range(60):
        mid = (lo + hi) / 2
        near = polygon_distance(params[0].body.transform(params[1].goal + [mid, 0.0], 0.0), E2) < gap
        lo, hi = (mid, hi) if near else (lo, mid)
    states[0, 0, :2] = params[1].goal + [hi, 0.0]
    c = condition_6(PAPER, params, states, inputs)[0]
    assert not c.passed and "(tightest: agent a2 at k=0)" in c.detail
    want = gap - PAPER.controller.d_min - params[0].sigma - params[1].sigma
    assert c.values["separation_slack"] == pytest.approx(want, abs=1e-9)
    off = replace(PAPER, controller=replace(PAPER.controller, intersample=False))
    p_off, _ = derive_params(off)
    assert all(p.m[0] == 0 for p in p_off)


def test_condition_1_is_checked_at_every_stage():
    # explicit bounds that cover stages 1..N-1 but not the terminal controller's heading step at N
    x = derive_numbers(PAPER)[0]
    ep, et = float(np.max(x.eps_p_min)), float(x.eps_theta_min[1]) * 1.5
    sc = paper_with(lambda d: d["controller"].update(compatibility={"position": ep, "heading": et}))
    params, report = derive_params(sc)
    assert np.all(params[0].eps_p[1:] == ep) and np.all(params[0].eps_theta[1:] == et)
    c1 = by_agent(report, "a1")["1"]
    assert not c1.passed and c1.values["slack_theta"] < 0 and c1.values["slack_p"] >= 0
    assert "at k = N: eps_p = " in c1.detail


def test_a_5h_slack_within_the_tolerance_is_not_shown_as_negative():
    """Two starts D_ij - 5e-10 m apart in the hold mode: 5h passes (tolerance 1e-9) and says so, not "-5e-10"."""
    from drmpc.design import hold_distance

    def doc(gap):
        return {
            "name": "pair",
            "dt": 0.6,
            "horizon": 8,
            "workspace": [-10.0, 10.0, -10.0, 10.0],
            "agents": [
                {"id": "a1", "start": [0.0, 0.0, 0.0], "goal": [5.0, 0.0]},
                {"id": "a2", "start": [0.0, gap, 0.0], "goal": [5.0, gap]},
            ],
            "controller": {"terminal": {"mode": "hold"}},
        }

    params, _ = derive_params(load_scenario(doc(3.0)))
    D = hold_distance(params[0], params[1], 0.05)
    for gap, passed in ((D - 5e-10, True), (D - 1e-6, False), (D + 1e-3, True)):
        _, report = derive_params(load_scenario(doc(gap)))
        lines = [c for c in report.conditions if c.id == "5h"]
        assert len(lines) == 2 and all(c.passed == passed for c in lines), [c.detail for c in lines]
        for c in lines:
            head = c.detail.split(" (tightest")[0]
            if passed:
                assert not negative_numbers(head), c.detail
            if gap == D - 5e-10:
                assert head == "slack within the tolerance 1e-09 m"
