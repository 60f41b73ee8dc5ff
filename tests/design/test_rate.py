"""Acceleration limits (design.rate, docs/theory.md §13): the kappa chain bound, kappa's change under the
candidate's deviation, the junction argument, condition 8 in the report and in the gain scan."""

from dataclasses import replace

import numpy as np
import pytest

from builders import ROBOT, make_scenario
from drmpc.core import step_np
from drmpc.design import (
    derive_params,
    kappa_chain,
    kappa_change,
    kappa_np,
    plan_rate_excess,
    rate_limits,
    rate_numbers,
    rate_violations,
)
from drmpc.design.params import agent_tubes
from drmpc.design.scan import agent_rate, choice_miss, terminal_fixed_point
from drmpc.scenario import TerminalSpec, WeightsSpec, neighbour_graph


def _limited(a_max=1.5, alpha_max=1.0, **over):
    robot = replace(ROBOT, a_max=a_max, alpha_max=alpha_max)
    base = make_scenario(robot=robot, **over)
    agents = tuple(replace(a, robot=robot) for a in base.agents)
    return replace(base, agents=agents)


def _in_disc(rng, r):
    ang = rng.uniform(-np.pi, np.pi)
    return r * np.sqrt(rng.uniform()) * np.array([np.cos(ang), np.sin(ang)])


def _w(rng, gp, gt):
    """w in W, on its boundary half of the time (the worst case)."""
    if rng.uniform() < 0.5:
        a = rng.uniform(-np.pi, np.pi)
        return np.r_[gp * np.cos(a), gp * np.sin(a), gt * np.sign(rng.normal())]
    return np.r_[_in_disc(rng, gp), gt * rng.uniform(-1, 1)]


@pytest.mark.parametrize("model", ["exact", "euler"])
def test_successive_kappa_inputs_along_disturbed_rollouts_stay_within_the_chain_bound(model):
    """Random states in the terminal disc (||e|| <= beta + d) and w in W: kappa at the next, disturbed state
    differs from kappa now by at most the chain bound, at every step of the rollout (condition 2 keeps it in
    the disc). The largest observed change comes within a factor 2 of the bound (it is not vacuous)."""
    rng = np.random.default_rng(7)
    sc = _limited(controller=replace(make_scenario().controller, model=model))
    params, _ = derive_params(sc)
    gp, gt = sc.disturbance.position, sc.disturbance.heading
    for p in params:
        d = float(p.tube.d_p[-1]) if p.tube.d_p[-1] > 0 else gp
        r = p.beta + d
        bound = kappa_chain(p.k_f, p.ell, sc.dt, p.omega_max, r, gp, gt)
        worst = np.zeros(2)
        for _ in range(300):
            x = np.r_[p.goal + _in_disc(rng, r), rng.uniform(-np.pi, np.pi)]
            for _ in range(8):
                u = kappa_np(x, p.goal, p.k_f, p.ell)
                x1 = step_np(model, x, u, p.ell, sc.dt) + _w(rng, gp, gt)
                assert np.linalg.norm(x1[:2] - p.goal) <= r + 1e-12  # stays in the disc (condition 2)
                du = np.abs(kappa_np(x1, p.goal, p.k_f, p.ell) - u)
                assert np.all(du <= bound + 1e-12), (du, bound)
                worst = np.maximum(worst, du)
                x = x1
        assert np.all(worst >= 0.5 * bound), (worst, bound)


def test_the_chain_bound_needs_its_heading_term():
    """The bound without the heading's contribution r (dt k_f r / ell + gamma_theta) is violated: the
    property test above has teeth."""
    rng = np.random.default_rng(3)
    k_f, ell, dt, r = 0.5, 0.2, 0.6, 0.5
    without = k_f * (dt * k_f * r)  # the head-point term only
    seen = 0.0
    for _ in range(500):
        goal = np.zeros(2)
        x = np.r_[_in_disc(rng, r), rng.uniform(-np.pi, np.pi)]
        u = kappa_np(x, goal, k_f, ell)
        x1 = step_np("exact", x, u, ell, dt)
        seen = max(seen, abs(kappa_np(x1, goal, k_f, ell)[0] - u[0]))
    assert seen > without
    assert seen <= kappa_chain(k_f, ell, dt, 1.5, r)[0] + 1e-12


def test_kappa_moves_by_at_most_L_dev_when_its_state_moves_by_the_deviation():
    rng = np.random.default_rng(11)
    k_f, ell = 0.4, 0.2
    for _ in range(2000):
        r = rng.uniform(0.0, 1.0)
        dp, dth = rng.uniform(0, 0.05), rng.uniform(0, 0.02)
        x2 = np.r_[_in_disc(rng, r), rng.uniform(-np.pi, np.pi)]
        x1 = x2 + np.r_[_in_disc(rng, dp), rng.uniform(-dth, dth)]
        du = np.abs(kappa_np(x1, np.zeros(2), k_f, ell) - kappa_np(x2, np.zeros(2), k_f, ell))
        assert np.all(du <= kappa_change(k_f, ell, dp, dth, r) + 1e-12)


def test_the_junction_row_makes_the_candidates_junction_meet_the_limit():
    """The plan at t meets |kappa(x_N) - u(N-1)| <= Delta - L dev; the candidate at t+1 evaluates kappa at a
    state within the deviation (d, d_theta) of x_N: its change from u(N-1) is within Delta."""
    rng = np.random.default_rng(5)
    sc = _limited()
    params, _ = derive_params(sc)
    p = params[0]
    d, dth = float(p.tube.d_p[-1]), float(p.tube.d_theta[-1])
    delta, junction = np.array(p.delta), np.array(p.junction)
    assert np.all(junction > 0) and np.all(junction < delta)
    for _ in range(2000):
        xN = np.r_[p.goal + _in_disc(rng, p.beta), rng.uniform(-np.pi, np.pi)]
        uN1 = kappa_np(xN, p.goal, p.k_f, p.ell) - junction * rng.uniform(-1, 1, 2)
        xc = xN + np.r_[_in_disc(rng, d), rng.uniform(-dth, dth)]
        assert np.all(np.abs(kappa_np(xc, p.goal, p.k_f, p.ell) - uN1) <= delta + 1e-12)


def test_condition_8_passes_on_the_limited_paper_setup_and_fails_with_a_fix_when_too_tight():
    params, rep = derive_params(_limited())
    c8 = [c for c in rep.conditions if c.id == "8"]
    assert len(c8) == 4 and all(c.passed for c in c8), [c.detail for c in c8]
    assert rep.all_pass
    # a given terminal radius too wide for alpha_max: kappa's chain needs more than 0.3 rad/s per step
    tight = _limited(alpha_max=0.5, controller=replace(make_scenario().controller, terminal=TerminalSpec(radius=1.0)))
    _, rep = derive_params(tight)
    bad = [c for c in rep.conditions if c.id == "8" and not c.passed]
    assert bad and "alpha_max >=" in bad[0].detail and "terminal.gain" in bad[0].detail
    # no limits: no condition 8, Delta infinite
    params, rep = derive_params(make_scenario())
    assert not [c for c in rep.conditions if c.id == "8"]
    assert params[0].delta == (np.inf, np.inf)


def test_the_auto_radius_shrinks_until_condition_8_holds():
    from drmpc.design import derive_numbers

    loose = derive_numbers(_limited(alpha_max=5.0))
    tight = derive_numbers(_limited(alpha_max=0.5))
    assert tight[0].params.beta < loose[0].params.beta
    assert tight[0].radius_from == "acceleration limits"
    assert tight[0].rate.miss() <= 1e-9 and tight[0].rate.miss() > -1e-6  # at the limit (bisection)


def test_the_gain_scan_fails_a_gain_whose_kappa_chain_breaks_the_limits():
    # a given radius: the gain is what the scan can change, and condition 8 is one of the ways it misses
    sc = _limited(alpha_max=0.5, controller=replace(make_scenario().controller, terminal=TerminalSpec(radius=1.0)))
    agents = agent_tubes(sc, "robust")
    nb = neighbour_graph(sc)
    choices = terminal_fixed_point(sc, agents, nb, 0.4)
    miss, what = choice_miss(sc, agents, choices)
    assert miss > 0 and "condition 8" in what
    # auto radius: the scan's choice passes condition 8 for every agent
    sc = _limited(alpha_max=0.5)
    agents = agent_tubes(sc, "robust")
    params, rep = derive_params(sc)
    assert rep.all_pass, [c.detail for c in rep.failed()]
    assert all(agent_rate(sc, a, p.k_f, p.beta).miss() <= 1e-12 for a, p in zip(agents, params, strict=True))


def test_rate_weights_enter_condition_4_and_the_terminal_weight():
    sc = _limited()
    sc2 = replace(sc, controller=replace(sc.controller, weights=WeightsSpec(rate=(5.0, 5.0))))
    p1, _ = derive_params(sc)
    p2, rep = derive_params(sc2)
    assert p2[0].p_f > p1[0].p_f and rep.all_pass
    assert (p2[0].r_dv, p2[0].r_dw) == (5.0, 5.0)


def test_rate_helpers():
    assert np.array_equal(rate_limits(None, 2.0, 0.5), [np.inf, 1.0])
    U = np.array([[0.5, 0.0], [1.0, 0.3], [0.2, 0.3]])
    assert rate_violations(U, np.array([0.6, 0.5])) == 1  # 1.0 -> 0.2
    assert rate_violations(U, np.array([np.inf, np.inf])) == 0
    assert rate_violations(U, np.array([0.4, np.inf])) == 3  # 0 -> 0.5 (from rest), 0.5 -> 1.0, 1.0 -> 0.2
    goal = np.zeros(2)
    x = np.array([0.3, 0.0, 0.0])
    k = kappa_np(x, goal, 0.5, 0.2)
    U2 = np.array([[0.1, 0.0], [k[0] + 0.05, k[1]]])
    assert plan_rate_excess(U2, x, goal, 0.5, 0.2, np.array([0.2, 0.2]), np.array([0.1, 0.1])) == pytest.approx(
        max(0.1 - 0.2, abs(k[0] + 0.05 - 0.1) - 0.2, 0.05 - 0.1, abs(k[1]) - 0.2)
    )
    n = rate_numbers(
        a_max=1.0,
        alpha_max=None,
        dt=0.5,
        k_f=0.2,
        ell=0.2,
        omega_max=1.5,
        beta=0.5,
        d=0.01,
        d_theta=0.002,
        gamma_p=0.005,
        gamma_theta=0.002,
    )
    assert n.limited and np.isinf(n.junction[1]) and n.junction[0] == pytest.approx(0.5 - n.dev[0])
