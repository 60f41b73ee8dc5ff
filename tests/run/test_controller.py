"""The distributed controller: built once, constraints met by its solutions, assumed trajectories, fallback."""

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from builders import make_scenario
from drmpc.core import euler_np, stagewise, step_np
from drmpc.core import geometry as geo
from drmpc.design import kappa_np
from drmpc.errors import GuaranteeError
from drmpc.run import DistributedTeam, run
from drmpc.scenario import PlantSpec
from drmpc.solve import SCALED_TOL


@pytest.fixture(scope="module")
def team_t0():
    sc = make_scenario()
    team = DistributedTeam(sc)
    team.plan_initial()
    team.start()
    states = np.array([a.start_array for a in sc.agents])
    plans = team.announced(0)
    results = team.step(0, states)
    return sc, team, plans, results, states


def test_solutions_satisfy_compatibility_and_tightened_constraints(team_t0):
    sc, team, plans, results, states = team_t0
    d_min = sc.controller.d_min
    x0, x1, y0, y1 = sc.workspace
    for ag, r in zip(team.agents, results, strict=True):
        p = ag.p
        assert r.status == "ok", r.detail
        X, U = r.X, r.U
        xhat = plans[ag.id].states
        np.testing.assert_allclose(X[0], states[ag.index], atol=1e-12)
        # dynamics: the agent's prediction model
        for k in range(sc.horizon):
            np.testing.assert_allclose(X[k + 1], step_np(ag.model, X[k], U[k], p.ell, sc.dt), atol=1e-7)
        # stage-wise compatibility, k = 1..N, within the radius itself (checked in metres on acceptance)
        eps_p, eps_th = stagewise(p.eps_p, sc.horizon), stagewise(p.eps_theta, sc.horizon)
        assert np.all(np.linalg.norm(X[1:, :2] - xhat[1:, :2], axis=1) <= eps_p[1:] + SCALED_TOL)
        assert np.all(np.abs(X[1:, 2] - xhat[1:, 2]) <= eps_th[1:] + SCALED_TOL)
        # inputs and tightened workspace
        assert np.all(np.abs(U[:, 0]) <= p.v_max + 1e-9) and np.all(np.abs(U[:, 1]) <= p.omega_max + 1e-9)
        r_p = p.tube.r_p
        assert np.all(X[:, 0] >= x0 + r_p - 1e-7) and np.all(X[:, 0] <= x1 - r_p + 1e-7)
        assert np.all(X[:, 1] >= y0 + r_p - 1e-7) and np.all(X[:, 1] <= y1 - r_p + 1e-7)
        # tightened terminal constraint
        assert np.linalg.norm(X[-1, :2] - p.goal) <= p.beta + SCALED_TOL
        # avoidance with disc growth, checked with exact polygon distances of the UN-GROWN bodies (not the
        # dual rows): d_min + m_i(k) from obstacles, d_min + m_i(k) + s_j(k) from announced neighbours
        for k in range(1, sc.horizon + 1):
            Di = p.body.transform(X[k, :2], X[k, 2])
            for o in sc.obstacles:
                assert geo.polygon_distance(Di, o.polytope) >= d_min + p.m[k] - 1e-6
            for j in ag.neighbours:
                pj = team.params[j]
                xj = plans[pj.id].states[k]
                Qj = pj.body.transform(xj[:2], xj[2])
                assert geo.polygon_distance(Di, Qj) >= d_min + p.m[k] + plans[pj.id].margins[k] - 1e-6


def test_assumed_trajectory_is_the_shifted_plan_with_kappa(team_t0):
    sc, team, plans, results, states = team_t0
    for ag, r in zip(team.agents, results, strict=True):
        np.testing.assert_array_equal(ag.Xhat[:-1], r.X[1:])
        np.testing.assert_array_equal(ag.Uhat[:-1], r.U[1:])
        uN = kappa_np(r.X[-1], ag.p.goal, ag.p.k_f, ag.p.ell)
        np.testing.assert_allclose(ag.Uhat[-1], uN)
        np.testing.assert_allclose(ag.Xhat[-1], step_np(ag.model, r.X[-1], uN, ag.p.ell, sc.dt))
        # what the agent announces next is exactly that, with its margins s(k)
        nxt = ag.assumed_plan(1)
        np.testing.assert_array_equal(nxt.states, ag.Xhat)
        np.testing.assert_array_equal(nxt.margins, ag.p.s)


def test_terminal_controller_contracts_the_head_point(rng):
    for _ in range(20):
        xi = rng.uniform([-1, -1, -np.pi], [1, 1, np.pi])
        goal = rng.uniform(-1, 1, 2)
        kf, ell, dt = 0.5, 0.2, 0.6
        nxt = euler_np(xi, kappa_np(xi, goal, kf, ell), ell, dt)
        np.testing.assert_allclose(nxt[:2] - goal, (1 - dt * kf) * (xi[:2] - goal), atol=1e-12)


def test_problem_is_built_once_per_shape(monkeypatch):
    calls = []
    real = ca.nlpsol

    def counting(*args, **kwargs):
        calls.append(args[0])
        return real(*args, **kwargs)

    monkeypatch.setattr(ca, "nlpsol", counting)
    log = run(make_scenario(), steps=20)
    assert log.n_steps == 20
    # the joint initial solve once, and each slot count's solver once, shared by all four agents; the closed
    # loop's solves use a second nlpsol of the same problem with the solve budget (max_wall_time), also once
    assert calls.count("joint") == 1
    local = [c for c in calls if c != "joint"]
    assert len(local) == len(set(local)) and all(c.startswith("agent_s") for c in local)
    plain = [c for c in local if not c.endswith("_budget")]
    assert len(plain) <= 6  # slot counts 0..5 at most (2 obstacles + 3 neighbours)
    assert {c.removesuffix("_budget") for c in local if c.endswith("_budget")} <= set(plain) | {
        f"agent_s{s}" for s in range(6)
    }


def test_closed_loop_collision_free_with_inputs_in_bounds():
    sc = make_scenario(steps=40)
    log = run(sc)
    assert log.fallbacks == 0
    d_min = sc.controller.d_min
    bodies = [a.body for a in sc.agents]
    for t in range(log.n_steps + 1):
        world = [b.transform(log.states[i, t, :2], log.states[i, t, 2]) for i, b in enumerate(bodies)]
        for i in range(4):
            for j in range(i + 1, 4):
                assert geo.polygon_distance(world[i], world[j]) >= d_min
            for o in sc.obstacles:
                assert geo.polygon_distance(world[i], o.polytope) >= d_min
    assert np.all(np.abs(log.inputs[..., 0]) <= 1.0 + 1e-12)
    assert np.all(np.abs(log.inputs[..., 1]) <= 1.5 + 1e-12)
    # every agent ends inside its terminal radius
    for i, a in enumerate(sc.agents):
        alpha = log.params["agents"][a.id]["alpha"]
        assert np.linalg.norm(log.states[i, -1, :2] - a.goal_array) <= alpha


def test_injected_failure_falls_back_to_the_shifted_plan():
    sc = make_scenario(steps=8)
    log = run(sc, failures={"a2": {2, 3, 4}, "a3": {3}})
    st = log.status
    assert st[1, 2] == st[1, 3] == st[1, 4] == "fallback" and st[2, 3] == "fallback"
    assert log.fallbacks == 4
    kinds = {(e["agent"], e["step"]) for e in log.events if e["kind"] == "fallback"}
    assert kinds == {("a2", 2), ("a2", 3), ("a2", 4), ("a3", 3)}
    # the fallback input is the assumed input: the second input of the plan applied the step before, and the
    # plan announced is that shifted plan rolled out from the measured state
    assert log.fallbacks == 4
    bodies = [a.body for a in sc.agents]
    for t in range(log.n_steps + 1):
        world = [b.transform(log.states[i, t, :2], log.states[i, t, 2]) for i, b in enumerate(bodies)]
        assert min(geo.polygon_distance(world[i], world[j]) for i in range(4) for j in range(i + 1, 4)) > 0


def test_same_seed_same_trajectories_other_seed_differs():
    a = run(make_scenario(steps=5))
    b = run(make_scenario(steps=5))
    c = run(make_scenario(steps=5, seed=7))
    np.testing.assert_array_equal(a.states, b.states)
    assert not np.array_equal(a.states, c.states)


def test_workers_give_identical_trajectories():
    sc = make_scenario(steps=5)
    a = run(sc)
    b = run(sc, workers=2)
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.inputs, b.inputs)


def test_failed_conditions_refuse_to_run_unless_forced():
    sc = make_scenario(steps=2, plant=PlantSpec(scale=2.0))
    with pytest.raises(GuaranteeError, match="0a"):
        run(sc)
    log = run(sc, force=True)
    assert log.n_steps == 2 and not log.report["all_pass"]


def test_nominal_method_has_zero_margins():
    sc = make_scenario(steps=2)
    team = DistributedTeam(replace(sc), "nominal")
    N = sc.horizon
    for p in team.params:
        # no tube: the disc margins are the inter-sample margin alone (0 without one)
        assert np.all(p.m == getattr(p, "sigma", 0.0)) and np.all(p.tube.r_p == 0)
        # announced margins (CONTRACT10): s(0) = m(0), s(k) = m(1) + e(1) + ... + e(k)
        e = stagewise(p.e, N)
        np.testing.assert_allclose(p.s, np.concatenate([[p.m[0]], p.m[1] + np.cumsum(e[1:])]))


def test_fallback_applies_the_assumed_input_from_the_measured_state():
    sc = make_scenario()
    team = DistributedTeam(sc)
    team.plan_initial()
    team.start()
    states = np.array([a.start_array for a in sc.agents])
    r0 = team.step(0, states)
    team.agents[0].force_failure({1})
    nxt = np.array([step_np(ag.model, states[i], r0[i].u, ag.p.ell, sc.dt) for i, ag in enumerate(team.agents)])
    r1 = team.step(1, nxt)
    assert r1[0].status == "fallback" and r1[0].detail == "injected failure"
    np.testing.assert_array_equal(r1[0].u, r0[0].U[1])
    # the plan it announces is the shifted one, rolled out from the measured state
    np.testing.assert_array_equal(r1[0].X[0], nxt[0])
    np.testing.assert_array_equal(r1[0].U[:-1], r0[0].U[1:])
    assert all(r.status == "ok" for r in r1[1:])


def test_culled_constraints_hold_anyway_over_several_steps():
    """Left-out obstacles and neighbours (by the compatibility bound) are satisfied by every plan."""
    sc = make_scenario()
    team = DistributedTeam(sc)
    team.plan_initial()
    team.start()
    states = np.array([a.start_array for a in sc.agents])
    d_min = sc.controller.d_min
    slots_used = []
    for t in range(10):
        plans = team.announced(t)
        res = team.step(t, states)
        for ag, r in zip(team.agents, res, strict=True):
            assert r.status == "ok"
            slots_used.append(r.slots)
            p = ag.p
            for k in range(1, sc.horizon + 1):
                Di = p.body.transform(r.X[k, :2], r.X[k, 2])
                for o in sc.obstacles:
                    assert geo.polygon_distance(Di, o.polytope) >= d_min + p.m[k] - 1e-6
                for j in ag.neighbours:
                    pj, plan = team.params[j], plans[team.params[j].id]
                    xj = plan.states[k]
                    need = d_min + p.m[k] + plan.margins[k]
                    assert geo.polygon_distance(Di, pj.body.transform(xj[:2], xj[2])) >= need - 1e-6
        states = np.array([step_np(ag.model, states[i], res[i].u, ag.p.ell, sc.dt) for i, ag in enumerate(team.agents)])
    # culling really removed work: fewer slots than the 2 obstacles + 3 neighbours on average
    assert np.mean(slots_used) < 5


def test_culling_does_not_change_the_closed_loop():
    # solved tightly, so what differs is the problem, not IPOPT's stopping point (with the default tol = 1e-6
    # the two loops drift apart by up to 2.5e-4 after 10 steps on the exact model, culled or not; 1e-6 here)
    base = make_scenario(steps=10)
    sc = replace(base, controller=replace(base.controller, solver=replace(base.controller.solver, tol=1e-8)))
    a = run(sc)
    team = DistributedTeam(sc)
    for ag in team.agents:
        ag.cull = False
    b = run(sc, controller=team)
    np.testing.assert_allclose(a.states, b.states, atol=1e-5)


def _bound_to_bound_jumps(log) -> list[int]:
    """Per agent: steps where omega jumps from near one bound to near the other (|delta omega| > 0.9 * 2 w_max)."""
    out = []
    for i, a in enumerate(log.scenario.agents):
        w = log.inputs[i, :, 1]
        out.append(int(np.sum(np.abs(np.diff(w)) > 0.9 * 2 * a.robot.omega_max)))
    return out


@pytest.mark.slow
def test_inputs_a_drive_can_follow_on_paper():
    """With the exact model the optimiser cannot exploit the Euler step (issue #10: omega flipped between
    +-1.5 rad/s every step whenever v saturated, 5-6 times per agent on paper): at most two bound-to-bound jumps
    per agent (measured: 0; the Euler set-up paper-euler: 1 per agent)."""
    from types import SimpleNamespace

    from drmpc.scenario import load_scenario

    sc = load_scenario("paper")
    jumps = _bound_to_bound_jumps(run(sc))
    assert max(jumps) <= 2, jumps
    # the counter sees a zig-zag: +-w_max alternating over 6 steps is 5 jumps
    zigzag = np.zeros((1, 6, 2))
    zigzag[0, :, 1] = [1.5, -1.5, 1.5, -1.5, 1.5, -1.5]
    fake = SimpleNamespace(scenario=SimpleNamespace(agents=sc.agents[:1]), inputs=zigzag)
    assert _bound_to_bound_jumps(fake) == [5]
