"""Condition 7 for a communication radius (drmpc.design.comm, docs/theory.md §10): its numbers, the coupling rule,
and the reach argument checked in exact geometry on rollouts of the prediction model."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from drmpc.core import polygon_distance, step_np
from drmpc.design import coupled, derive_params, in_range, pair_need, plan_reach, radius_check
from drmpc.scenario import CommunicationSpec, load_scenario


def with_radius(sc, r):
    return replace(sc, communication=CommunicationSpec(mode="radius", radius=r))


def condition7(report):
    found = [c for c in report.conditions if c.id == "7"]
    assert len(found) == 1
    return found[0]


def test_a_small_radius_fails_condition_7_with_the_numbers_and_the_field():
    sc = with_radius(load_scenario("paper"), 0.01)
    params, report = derive_params(sc)
    c = condition7(report)
    assert not c.passed and not report.all_pass
    assert "communication.radius = 0.01 m <" in c.detail and "raise communication.radius" in c.detail
    # the need, recomputed here from its parts: (N+1) dt (s_i + s_j) + 3 gamma_p + rho_i + rho_j + max m_i + s_j
    N, dt, g = sc.horizon, sc.dt, sc.disturbance.position
    want = max(
        (N + 1) * dt * (a.s_bar + b.s_bar) + 3 * g + a.rho + b.rho + float(np.max(a.m + b.s)) + sc.controller.d_min
        for a in params
        for b in params
        if a is not b
    )
    assert c.values["needed"] == pytest.approx(want, rel=1e-12)
    assert f"{want:.4g} m needed" in c.detail
    # the misleading note about a radius nothing checked is gone
    assert not any("communication radius" in n for n in report.notes)


def test_condition_7_passes_from_the_needed_radius_on_and_not_below():
    sc = load_scenario("paper")
    need = radius_check(with_radius(sc, 1.0), derive_params(with_radius(sc, 1.0))[0]).worst.need
    _, at = derive_params(with_radius(sc, need))
    _, below = derive_params(with_radius(sc, need * (1 - 1e-9)))
    assert condition7(at).passed and not condition7(below).passed
    assert all(c.passed for c in at.conditions if c.id != "6")


def test_coupling_is_symmetric_inclusive_and_never_self():
    P = np.array([[0.0, 0.0], [3.0, 4.0], [10.0, 0.0]])
    C = coupled(P, 5.0)
    assert C[0, 1] and C[1, 0] and not C[0, 2] and not C[1, 2] and not C.diagonal().any()
    assert np.array_equal(C, C.T)
    for i in range(3):
        for j in range(3):
            if i != j:
                assert C[i, j] == in_range(P[i], P[j], 5.0)
    assert not coupled(P, 5.0 - 1e-12)[0, 1]


def test_the_reach_is_the_dynamics_bound_whatever_the_terminal_mode():
    assert plan_reach(12, 0.6, 1.044) == pytest.approx(12 * 0.6 * 1.044)
    sc = load_scenario("paper")
    params, _ = derive_params(sc)
    n = pair_need(params[0], params[1], N=sc.horizon, dt=sc.dt, gamma_p=0.0, d_min=0.0)
    assert n.reach_i == pytest.approx(plan_reach(sc.horizon + 1, sc.dt, params[0].s_bar))


def _rollout(x0, inputs, p, dt):
    X = [np.asarray(x0, float)]
    for u in inputs:
        X.append(step_np(p.model, X[-1], u, p.ell, dt))
    return np.array(X)


def _worst_stage_gap(pi, pj, Xi, Xj, d_min):
    """min over stages k = 1..N of dist(E_i(Xi[k]), E_j(Xj[k])) - (d_min + m_i(k) + s_j(k)), exact geometry."""
    gaps = []
    for k in range(1, len(Xi)):
        Ei = pi.body.transform(Xi[k, :2], Xi[k, 2])
        Ej = pj.body.transform(Xj[k, :2], Xj[k, 2])
        gaps.append(polygon_distance(Ei, Ej) - (d_min + pi.m[k] + pj.s[k]))
    return min(gaps)


def test_an_uncoupled_pair_meets_every_row_at_the_next_step_on_random_and_head_on_rollouts():
    """The argument of theory.md §10 in exact geometry: i's candidate of t+1 (stages 0..N, starting one applied
    step and a disturbance away from i's state at t) against j's announced plan of t+1 (j's plan of t shifted,
    stage k = its stage k+1), from announced positions just beyond the radius, keep every row."""
    sc = load_scenario("paper")
    params, _ = derive_params(sc)
    pi, pj = params[0], params[1]
    N, dt, g = sc.horizon, sc.dt, sc.disturbance.position
    r = radius_check(with_radius(sc, 1.0), params).worst.need
    rng = np.random.default_rng(3)
    worst = np.inf
    for trial in range(60):
        heading = rng.uniform(-np.pi, np.pi)
        direction = np.array([np.cos(heading), np.sin(heading)])
        pi_hat = np.zeros(2)
        pj_hat = pi_hat + (r + 1e-6) * direction
        w_i = rng.normal(size=2)
        w_i *= g / np.linalg.norm(w_i)
        w_j = rng.normal(size=2)
        w_j *= g / np.linalg.norm(w_j)
        if trial < 20:  # head-on at full forward speed: the closest the two can get
            ui = np.tile([pi.v_max, 0.0], (N + 1, 1))
            uj = np.tile([pj.v_max, 0.0], (N + 1, 1))
            thi, thj = heading, heading + np.pi
        else:
            ui = np.column_stack([rng.uniform(-1, 1, N + 1) * pi.v_max, rng.uniform(-1, 1, N + 1) * pi.omega_max])
            uj = np.column_stack([rng.uniform(-1, 1, N + 1) * pj.v_max, rng.uniform(-1, 1, N + 1) * pj.omega_max])
            thi, thj = rng.uniform(-np.pi, np.pi, 2)
        xi_t = np.array([*(pi_hat + w_i), thi])  # measured at t: within gamma_p of the announced position
        xj_t = np.array([*(pj_hat + w_j), thj])
        # i: one applied step, a disturbance, then the candidate's N steps; j: its plan of t, N+1 steps
        x1 = step_np(pi.model, xi_t, ui[0], pi.ell, dt)
        w1 = rng.normal(size=2)
        x1[:2] += g * w1 / np.linalg.norm(w1)
        cand = _rollout(x1, ui[1:], pi, dt)  # stages 0..N of t+1
        plan_j = _rollout(xj_t, uj, pj, dt)  # stages 0..N+1 of t; announced at t+1: stages 1..N+1
        worst = min(worst, _worst_stage_gap(pi, pj, cand, plan_j[1:], sc.controller.d_min))
    assert worst >= 0.0, worst


def test_a_radius_that_counts_one_horizon_only_is_beaten_head_on():
    """The (N+1): with N dt s_bar per agent instead, driving straight at each other at v_max breaks a row (robots
    whose body reaches rho straight ahead and whose head point barely moves sideways, so s_bar ~ v_max)."""
    doc = load_scenario("paper").to_dict()
    doc["robot"] = {"offset": 0.05, "omega_max": 1.0, "footprint": {"box": {"length": 0.4, "width": 0.02}}}
    for a in doc["agents"]:
        for key in ("offset", "footprint", "v_max", "omega_max"):
            a.pop(key, None)
    sc = load_scenario(doc)
    params, _ = derive_params(sc)
    pi, pj = params[0], params[1]
    N, dt = sc.horizon, sc.dt
    need = pair_need(pi, pj, N=N, dt=dt, gamma_p=sc.disturbance.position, d_min=sc.controller.d_min)
    short = need.need - dt * (pi.s_bar + pj.s_bar)  # one step of reach less per agent
    xi = np.array([0.0, 0.0, 0.0])
    xj = np.array([short + 1e-6, 0.0, np.pi])
    cand = _rollout(step_np(pi.model, xi, [pi.v_max, 0.0], pi.ell, dt), np.tile([pi.v_max, 0.0], (N, 1)), pi, dt)
    plan_j = _rollout(xj, np.tile([pj.v_max, 0.0], (N + 1, 1)), pj, dt)
    assert _worst_stage_gap(pi, pj, cand, plan_j[1:], sc.controller.d_min) < 0.0
