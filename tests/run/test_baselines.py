"""The comparison's methods: nominal is robust without margins, CAPF is unsaturated, centralized is the reference."""

from __future__ import annotations

from dataclasses import fields, replace

import numpy as np
import pytest

from drmpc.agents import Agent, SolverPool
from drmpc.core import head_velocity_to_input, stagewise
from drmpc.design import derive_params, plan_cost
from drmpc.plant import Plant
from drmpc.report import metrics
from drmpc.run import CapfTeam, CentralizedTeam, DistributedTeam, prepare, repulsion_speed, run
from drmpc.scenario import CapfSpec, load_scenario

# fields of AgentParams that the robustness margins may change; everything else must be identical. The
# compatibility radii of the last stage depend on beta (THEORY10 §4: kappa's omega difference), the inter-sample
# margin on the disturbance (its spread over the step), and the terminal weight P (condition 4) on the exact
# model's contraction factor rho_kappa(beta + d)
# "junction" = Delta - L dev depends on beta (L dev = k_f (d + d_theta (beta + d)), design.rate)
MARGIN_FIELDS = {"tube", "m", "s", "alpha", "beta", "sigma", "eps_p", "eps_theta", "e", "p_f", "junction"}


def _announced(p, N: int) -> np.ndarray:
    """CONTRACT10: s(0) = m(0), s(k) = m(1) + e(1) + ... + e(k)."""
    e = stagewise(p.e, N)
    return np.concatenate([[p.m[0]], p.m[1] + np.cumsum(e[1:])])


@pytest.fixture(scope="module")
def paper():
    return load_scenario("paper")


# ------------------------------------------------------------------------------------------------- nominal


def test_nominal_differs_from_robust_only_in_the_margins(paper):
    rob, _ = derive_params(paper, "robust")
    nom, _ = derive_params(paper, "nominal")
    for pr, pn in zip(rob, nom, strict=True):
        for f in fields(pr):
            if f.name in MARGIN_FIELDS:
                continue
            a, b = getattr(pr, f.name), getattr(pn, f.name)
            if isinstance(a, np.ndarray):
                np.testing.assert_array_equal(a, b, err_msg=f.name)
            elif f.name == "body":
                np.testing.assert_array_equal(a.A, b.A)
                np.testing.assert_array_equal(a.b, b.b)
            else:
                assert a == b, f.name
        N = pr.N
        # the same position radii before the last stage; the heading radius is the kappa step's at every stage
        # (it depends on beta, which differs), the same at every stage of each
        np.testing.assert_array_equal(stagewise(pr.eps_p, N)[:N], stagewise(pn.eps_p, N)[:N], "eps_p")
        for q in (pr, pn):
            np.testing.assert_array_equal(q.eps_theta[1:], np.full(N, q.eps_theta[N]))
        sigma = getattr(pn, "sigma", 0.0)  # the inter-sample margin alone: no tube
        assert np.all(pn.m == sigma) and np.all(pn.tube.r_p == 0) and np.all(pn.tube.r_theta == 0)
        assert np.all(pr.m[1:] > pn.m[1:])
        if hasattr(pr, "sigma"):  # announced disc margins (CONTRACT10)
            np.testing.assert_allclose(pr.s, _announced(pr, N), rtol=0, atol=1e-15)
            np.testing.assert_allclose(pn.s, _announced(pn, N), rtol=0, atol=1e-15)
        else:  # the previous design: s(k) = m(k) + k e, the same compatibility part k e for both
            np.testing.assert_allclose(pr.s - pn.s, pr.m, rtol=0, atol=1e-15)
        assert pn.alpha == pn.beta and pr.alpha == pytest.approx(pr.beta + pr.tube.r_p[-1])


def test_nominal_builds_the_same_problem_with_other_numbers(paper):
    rob, _ = derive_params(paper, "robust")
    nom, _ = derive_params(paper, "nominal")
    pool = SolverPool(paper.controller.solver)
    N = paper.horizon
    table = [[("o", o)] * N for o in range(len(paper.obstacles))]  # the same slots for both
    for i in range(paper.n_agents):
        ar, an = Agent(paper, rob, i, pool), Agent(paper, nom, i, pool)
        assert ar.full_shape == an.full_shape
        x0 = paper.agents[i].start_array
        br, bn = ar.build_inputs(x0, {}, table=table), an.build_inputs(x0, {}, table=table)
        assert br["problem"] is bn["problem"] and br["solver"] is bn["solver"]  # one compiled structure serves both
        prob = br["problem"]
        ir, inn = br["args"], bn["args"]
        # parameters: only the numbers that depend on beta: the terminal radius (beta vs alpha - r_p(N)), the
        # last stage's position radius, the heading radius (the kappa step's, at every stage) and the terminal
        # weight P (the last of the weights q, r_v, r_w, P)
        diff = np.flatnonzero(ir["p"] != inn["p"])
        sl = prob.params.slices
        heading = set(range(sl["inv_eps_theta"][0].start, sl["inv_eps_theta"][0].stop))
        allowed = {sl["inv_beta"][0].start, sl["inv_eps_p"][0].stop - 1} | heading
        allowed.add(sl["weights"][0].stop - 1)
        assert set(diff) <= allowed
        # variable bounds: only the tightened workspace rows of the positions
        pos = {prob.x_slice(k).start + c for k in range(1, paper.horizon + 1) for c in (0, 1)}
        for key in ("lbx", "ubx"):
            d = np.flatnonzero(ir[key] != inn[key])
            assert d.size and set(d) <= pos, key
        # constraint bounds (disc growth): only the distance rows' lower bounds, by the body margin m(k), and the
        # rate junction's bound Delta - L dev (it depends on beta)
        rows = {prob.distance_row(s, k): (s, k) for s in range(len(table)) for k in range(1, N + 1)}
        junction = {prob.n_g - 2, prob.n_g - 1}
        d = np.flatnonzero(ir["lbg"] != inn["lbg"])
        assert d.size and set(d) <= set(rows) | junction
        for r, (_, k) in rows.items():
            assert ir["lbg"][r] - inn["lbg"][r] == pytest.approx(rob[i].m[k] - nom[i].m[k], abs=1e-15)
        assert set(np.flatnonzero(ir["ubg"] != inn["ubg"])) <= junction
        # and the neighbours see each method's announced margins s
        np.testing.assert_array_equal(ar.assumed_plan(0).margins, rob[i].s)
        np.testing.assert_array_equal(an.assumed_plan(0).margins, nom[i].s)
        assert np.all(rob[i].s >= nom[i].s) and np.all(rob[i].s[1:] > nom[i].s[1:])


def test_prepare_knows_every_method(paper):
    assert isinstance(prepare(paper, "nominal"), DistributedTeam)
    assert isinstance(prepare(paper, "capf"), CapfTeam)
    with pytest.raises(ValueError, match="unknown method"):
        prepare(paper, "potential")


# ---------------------------------------------------------------------------------------------------- CAPF


def test_capf_inputs_are_unsaturated_and_flagged(paper):
    sc = replace(paper, steps=8)
    log = run(replace(sc, controller=replace(sc.controller, method="capf")))
    assert log.method == "capf"
    team = CapfTeam(sc)
    plant = Plant(sc)
    for t in range(log.n_steps):
        for i, a in enumerate(sc.agents):
            pdot, _ = team.head_velocity(i, log.states[:, t])
            u = head_velocity_to_input(log.states[i, t, 2], pdot, a.robot.offset)
            np.testing.assert_allclose(log.inputs[i, t], u, rtol=0, atol=1e-12)  # exactly B^-1 pdot, no clipping
            # the plant integrated that very input
            nxt = plant.nominal(i, log.states[i, t], log.inputs[i, t]) + log.disturbance[i, t]
            np.testing.assert_allclose(log.states[i, t + 1], nxt, rtol=0, atol=1e-12)
    iv = metrics.input_violation(log)
    U = log.inputs
    manual = np.maximum(0, np.maximum(np.abs(U[..., 0]) - 1.0, np.abs(U[..., 1]) - 1.5))
    np.testing.assert_allclose(iv, manual)
    m = metrics.summarize(log)
    assert m["max_input_violation"] > 0.1 and not m["inputs_in_bounds"]
    assert m["max_input_violation"] == pytest.approx(float(manual.max()))
    assert log.report["all_pass"] is False  # CAPF claims no guarantee


def test_capf_violation_is_zero_for_a_run_inside_the_bounds():
    doc = {
        "name": "capf-gentle",
        "steps": 15,
        "workspace": [-1, 4, -1, 4],
        "agents": [{"id": "a1", "start": [0.0, 0.0, 0.785], "goal": [2.0, 2.0]}],
        "controller": {"method": "capf", "capf": {"k_a": 0.2, "k_c": 0.0}},
    }
    log = run(load_scenario(doc))
    assert log.method == "capf"
    assert float(metrics.input_index(log).max()) < 1.0
    assert np.all(metrics.input_violation(log) == 0.0)
    assert metrics.summarize(log)["max_input_violation"] == 0.0


def test_repulsion_grows_as_the_distance_falls_below_the_influence():
    g = CapfSpec(k_r=2.0, influence=0.5)
    assert repulsion_speed(0.5, g) == 0.0 and repulsion_speed(0.9, g) == 0.0
    vals = [repulsion_speed(d, g) for d in (0.4, 0.2, 0.0)]
    assert vals == sorted(vals) and vals[-1] == pytest.approx(1.0)


# --------------------------------------------------------------------------------------------- centralized


def test_centralized_initial_cost_is_no_higher_than_the_distributed_plans(paper):
    cen = CentralizedTeam(paper)
    init = cen.plan_initial()
    dist_cost = sum(plan_cost(p, init.X[i], init.U[i]) for i, p in enumerate(cen.params))
    cen.start()
    starts = np.array([a.start_array for a in paper.agents])
    steps = cen.step(0, starts)
    assert all(s.status == "ok" for s in steps)
    cen_cost = sum(s.cost for s in steps)
    # the initial plan is feasible for the centralised problem (s_j >= m_j), so its optimum is no higher; the
    # comparison is at IPOPT's tolerance (1e-6 on the scaled KKT conditions): an interior-point solve started
    # at that plan may end a hair above it (measured: 1.6e-9 relative)
    assert cen_cost <= dist_cost * (1 + 1e-6)
    # and no higher than the distributed agents' own first solves from the same plan
    team = DistributedTeam(paper, "robust")
    team.plan_initial()
    team.start()
    first = team.step(0, starts)
    assert all(s.status == "ok" for s in first)
    assert cen_cost <= sum(s.cost for s in first) * (1 + 1e-6)  # same tolerance as above
    # every agent's plan keeps the tightened constraints: inputs in U, terminal set reached
    for i, s in enumerate(steps):
        p = cen.params[i]
        assert np.all(np.abs(s.U[:, 0]) <= p.v_max + 1e-7) and np.all(np.abs(s.U[:, 1]) <= p.omega_max + 1e-7)
        assert np.linalg.norm(s.X[-1, :2] - p.goal) <= p.beta + 1e-6
        assert s.solve_ms == steps[0].solve_ms  # the joint solve's time, recorded for every agent


def test_centralized_failure_falls_back_to_the_shifted_plan_and_is_recorded(paper):
    sc = replace(paper, steps=3)
    cen = CentralizedTeam(sc)
    cen.force_failure({1})
    log = run(sc, controller=cen)
    assert log.method == "centralized"
    assert list(log.status[:, 1]) == ["fallback"] * sc.n_agents
    assert list(log.status[:, 0]) == ["ok"] * sc.n_agents and list(log.status[:, 2]) == ["ok"] * sc.n_agents
    assert [e["step"] for e in log.events if e["kind"] == "fallback"] == [1] * sc.n_agents
    # the fallback plan is the previous plan shifted, re-simulated from the measured state: it starts there and
    # stays within the error tube r_p(k) of the previous plan
    for i, p in enumerate(cen.params):
        np.testing.assert_allclose(log.plans[i, 1, 0], log.states[i, 1])
        gap = np.linalg.norm(log.plans[i, 1, :-1, :2] - log.plans[i, 0, 1:, :2], axis=1)
        assert np.all(gap <= p.tube.r_p[1:] + 1e-9)
    assert metrics.summarize(log)["fallbacks"] == sc.n_agents


def test_centralized_rate_rows_start_from_the_previously_applied_input(paper):
    """Before: the joint problem's u_prev was rest at every step, so |v| <= Delta_v = 0.9 m/s for ever (and two
    applied inputs could differ by 2 Delta). Now the rows start from the input applied at the previous step:
    every applied change is within Delta and the robots pass 0.9 m/s on the way to v_max = 1."""
    sc = replace(paper, steps=5)
    log = run(sc, method="centralized")
    U = np.asarray(log.inputs, float)
    du = np.abs(np.diff(np.concatenate([np.zeros((U.shape[0], 1, 2)), U], axis=1), axis=1))
    params, _ = derive_params(sc, "robust")
    for i, p in enumerate(params):
        assert np.all(du[i] <= np.asarray(p.delta) + 1e-6), (p.id, du[i].max(axis=0), p.delta)
    assert np.all(log.status == "ok")
    assert float(np.max(np.abs(U[:, :, 0]))) > params[0].delta[0] + 1e-3
