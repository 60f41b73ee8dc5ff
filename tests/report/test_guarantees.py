"""The ISS region of docs/theory.md: its formula, the candidate-cost theorem it rests on, its checks on runs."""

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drmpc.core import rollout_np, step_np
from drmpc.design import derive_params, iss_region, plan_cost
from drmpc.report import check_run, longest_run, recover_inputs
from drmpc.report.guarantees import _candidate
from drmpc.run import run
from drmpc.scenario import PlantSpec, load_scenario

PAPER = load_scenario("paper")
PARAMS, _ = derive_params(PAPER)


def test_upsilon_formula_for_the_paper_scenario():
    p = PARAMS[0]
    reg = iss_region(PAPER, p)
    N, dt = PAPER.horizon, PAPER.dt
    gp, gt = PAPER.disturbance.position, PAPER.disturbance.heading
    d = [gp + k * dt * p.s_bar * gt for k in range(N)]
    b = p.q * sum(x * x for x in d[: N - 1]) + p.p_f * d[N - 1] ** 2
    # the candidate's junction rate term (docs/theory.md Part I §8): kappa moved by the deviation (d, gamma_theta)
    b += max(p.r_dv, p.r_dw / p.ell**2) * (p.k_f * (d[N - 1] + gt * (p.beta + d[N - 1]))) ** 2
    assert p.r_dv > 0 and p.r_dw > 0  # paper declares rate weights, so the term is tested
    lam = math.sqrt(1 - p.q / p.p_f)
    v_inf = math.sqrt(b) / (1 - lam)
    assert reg.b == pytest.approx(b, rel=1e-12)
    assert reg.upsilon == pytest.approx(lam * v_inf / math.sqrt(p.q) + gp, rel=1e-12)
    # never looser than the plain level-set bound sqrt(V_inf^2 / q), and it grows with the disturbance
    assert reg.upsilon <= v_inf / math.sqrt(p.q)
    big = replace(PAPER, disturbance=replace(PAPER.disturbance, position=2 * gp, heading=2 * gt))
    assert iss_region(big, p).upsilon > 1.9 * reg.upsilon


def test_fallback_runs_widen_the_region_linearly():
    reg = iss_region(PAPER, PARAMS[0])
    assert reg.upsilon_with(0) == reg.upsilon
    for m in (1, 2, 5):
        assert reg.upsilon_with(m) == pytest.approx((m + 1) * reg.V_inf / math.sqrt(reg.q))
        assert reg.level_with(m) == pytest.approx(((m + 1) * reg.V_inf) ** 2)
    assert longest_run(np.array([0, 1, 1, 0, 1, 1, 1, 0], bool)) == 3 and longest_run(np.zeros(4, bool)) == 0


@settings(max_examples=200, deadline=None)
@given(st.lists(st.booleans(), min_size=1, max_size=60), st.floats(0.0, 1.0))
def test_the_fallback_envelope_is_invariant(pattern, start):
    """Any sequence obeying V+ <= lam V + sqrt(b) (solved) and V+ <= V + sqrt(b) (fallback), with runs of at
    most m fallbacks, stays below (m+1) V_inf once a solved step starts there (docs/theory.md)."""
    reg = iss_region(PAPER, PARAMS[0])
    fb = np.array([False, *pattern])
    m = longest_run(fb)
    top = (m + 1) * reg.V_inf
    V = top * start
    for f in fb:  # the worst case: every inequality holds with equality
        V = (V if f else reg.lam * V) + math.sqrt(reg.b)
        assert V <= top * (1 + 1e-12)


def test_recovered_inputs_reproduce_an_euler_plan(rng):
    p = PARAMS[0]
    U = rng.uniform([-1, -1.5], [1, 1.5], (12, 2))
    X = rollout_np(np.array([0.3, -0.2, 0.4]), U, p.ell, PAPER.dt)
    np.testing.assert_allclose(recover_inputs(X, p.ell, PAPER.dt), U, atol=1e-12)


@pytest.mark.parametrize(("model", "rate"), [("euler", False), ("euler", True), ("exact", True)])
@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_candidate_cost_bound_holds_for_every_disturbance_in_W(model, rate, data):
    """(C) of docs/theory.md, independent of any solver: any plan of the agent's model, any w in W.

    Euler without rate weights: any goal (kappa contracts by |1 - dt k_f| everywhere). Exact, or with rate
    weights (paper's): any goal the plan ends within beta of (its terminal constraint, which the closed loop
    guarantees): kappa's contraction rho_kappa(beta + d), the junction's kappa change and the kappa step's
    rate cost are bounded there only (see the next test; theory.md Part I §8).
    """
    p = replace(PARAMS[0], model=model)
    if not rate:
        p = replace(p, r_dv=0.0, r_dw=0.0)
    reg = iss_region(PAPER, p)
    N, dt = PAPER.horizon, PAPER.dt
    gp, gt = PAPER.disturbance.position, PAPER.disturbance.heading
    f = st.floats(-1.0, 1.0)
    U = np.array([[data.draw(f) * p.v_max, data.draw(f) * p.omega_max] for _ in range(N)])
    x0 = np.array([data.draw(st.floats(-3, 3)), data.draw(st.floats(-3, 3)), data.draw(st.floats(-4, 4))])
    X = _rollout(model, x0, U, p.ell, dt)
    if model == "euler" and not rate:
        goal = np.array([data.draw(st.floats(-3, 3)), data.draw(st.floats(-3, 3))])
    else:
        phi, rad = data.draw(st.floats(0, 2 * np.pi)), p.beta * data.draw(st.floats(0, 1))
        goal = X[N, :2] - rad * np.array([np.cos(phi), np.sin(phi)])
    p = replace(p, goal=goal)
    J = plan_cost(p, X, U, goal)
    e0 = X[0, :2] - goal
    stage = p.q * e0 @ e0 + p.r_v * U[0, 0] ** 2 + p.r_w * U[0, 1] ** 2
    ang, r = data.draw(st.floats(0, 2 * np.pi)), gp * data.draw(st.floats(0, 1))
    w = np.array([r * np.cos(ang), r * np.sin(ang), gt * data.draw(f)])
    Xc, Uc = _candidate(X[1] + w, U, p, dt)
    assert plan_cost(p, Xc, Uc, goal) <= (math.sqrt(max(J - stage, 0.0)) + math.sqrt(reg.b)) ** 2 * (1 + 1e-12)


def _rollout(model: str, x0: np.ndarray, U: np.ndarray, ell: float, dt: float) -> np.ndarray:
    X = np.empty((len(U) + 1, 3))
    X[0] = x0
    for k, u in enumerate(U):
        X[k + 1] = step_np(model, X[k], u, ell, dt)
    return X


@pytest.mark.parametrize(
    ("model", "lateral", "holds"), [("euler", 3.0, True), ("exact", 0.8, True), ("exact", 3.0, False)]
)
def test_exact_candidate_bound_needs_the_terminal_region(model, lateral, holds):
    """A robot standing still with its goal ``lateral`` m to its left: kappa's held turn contracts the error
    enough for condition 4 on ||e|| <= beta + d (0.83 m for paper) only; 3 m away the exact model's arc breaks
    (C), the Euler step does not (docs/theory.md Part II, Step 2). Without rate weights: their terms need the
    terminal region for either model (theory.md Part I §8)."""
    N, dt = PAPER.horizon, PAPER.dt
    p = replace(PARAMS[0], model=model, goal=np.array([0.0, lateral]), r_dv=0.0, r_dw=0.0)
    reg = iss_region(PAPER, p)
    U, X = np.zeros((N, 2)), np.zeros((N + 1, 3))
    bound = (math.sqrt(plan_cost(p, X, U) - p.q * lateral**2) + math.sqrt(reg.b)) ** 2
    Xc, Uc = _candidate(X[1], U, p, dt)
    assert (plan_cost(p, Xc, Uc) <= bound) is holds


@pytest.fixture(scope="module")
def adversarial_run():
    sc = replace(PAPER, plant=PlantSpec(draw="adversarial", jitter=0.0))
    Us = []
    log = run(sc, progress=lambda done, total, res: Us.append([r.U for r in res]))
    return sc, log, np.array(Us).transpose(1, 0, 2, 3)


def test_every_promise_holds_on_a_worst_direction_run(adversarial_run):
    sc, log, U = adversarial_run
    chk = check_run(log, PARAMS, plan_inputs=U)
    assert chk["first"] is None and chk["first_theory"] is None, chk["first_break"]
    assert chk["iss_ok"]
    c = chk["counts"]
    assert c["candidate_bound"] == c["solver_optimality"] == c["upper_bound"] == 0
    assert c["upper_bound_checked"] > 50  # A2 was actually exercised near the goal
    for a in chk["agents"].values():
        assert a["entry_step"] is not None and a["final_error"] <= a["tail_max_error"] + 1e-15
        assert a["tail_max_error"] <= a["upsilon"]
    # the recovered inputs give the same verdicts as the plans' own inputs
    assert check_run(log, PARAMS)["counts"] == c


def test_check_run_names_the_step_where_the_goal_error_leaves_upsilon(adversarial_run):
    sc, log, U = adversarial_run
    upsilon = check_run(log, PARAMS, plan_inputs=U)["agents"]["a3"]["upsilon"]  # the final state does not set it
    moved = replace(log, states=log.states.copy())
    moved.states[2, -1, :2] += [upsilon + 0.5, 0.0]  # agent a3 ends at least 0.5 m beyond its Upsilon
    chk = check_run(moved, PARAMS, plan_inputs=U)
    assert not chk["iss_ok"] and not chk["agents"]["a3"]["iss_ok"]
    assert chk["first_break"]["iss"]["step"] == log.n_steps and "a3" in chk["first_break"]["iss"]["detail"]
