"""The derived numbers: stage-wise compatibility, disc margins with sigma, the exact model's contraction, the
auto gain scan (a fixed point per gain, the smallest s(N) kept) and derive_params = derive_numbers + evaluate."""

import numpy as np
import pytest

from drmpc.core import speed_bound
from drmpc.design import (
    FIXED_POINT_TOL,
    KF_MIN,
    ROOM_FRACTION,
    SCAN_TIE,
    agent_tubes,
    announced_margins,
    auto_radius,
    choice_miss,
    compatibility,
    compatibility_min,
    derive_numbers,
    derive_params,
    evaluate,
    gain_grid,
    goal_room,
    terminal_contraction,
    terminal_fixed_point,
    terminal_stage_need,
    workspace_room,
)
from drmpc.scenario import load_scenario, neighbour_graph

SCENARIOS = ["paper", "swap", "crossing", "stress"]
EULER = {"controller.model": "euler", "controller.intersample": False, "plant.integrator": "euler"}


def modified(name: str, **changes):
    doc = load_scenario(name).to_dict()
    for path, value in changes.items():
        node = doc
        *head, last = path.split(".")
        for key in head:
            node = node[key]
        node[last] = value
    return load_scenario(doc)


@pytest.mark.parametrize("name", SCENARIOS)
@pytest.mark.parametrize("method", ["robust", "nominal"])
def test_derive_params_is_derive_numbers_then_evaluate(name, method):
    sc = load_scenario(name)
    params, report = derive_params(sc, method)
    assert {p.mode for p in params} == {"strict"}  # auto resolves the built-ins to strict
    derived = derive_numbers(sc, method, "strict")
    assert [p.as_dict() for p in params] == [x.params.as_dict() for x in derived]
    expected = evaluate(sc, method, derived).as_dict()
    expected["notes"].append("terminal.mode = auto: every strict condition passes, so the strict mode (ISS too)")
    assert report.as_dict() == expected


@pytest.mark.parametrize("name", SCENARIOS)
def test_contract_shapes_and_margin_recursions(name):
    sc = load_scenario(name)
    N = sc.horizon
    for p in derive_params(sc)[0]:
        for arr in (p.m, p.eps_p, p.eps_theta, p.e, p.s):
            assert isinstance(arr, np.ndarray) and arr.dtype == np.float64 and arr.shape == (N + 1,)
        assert p.model == sc.controller.model == "exact"
        assert p.m[0] == p.sigma > 0 and p.s[0] == p.m[0]
        np.testing.assert_allclose(p.m, p.tube.r_p + p.rho * p.tube.r_theta + p.sigma, rtol=0, atol=1e-15)
        np.testing.assert_allclose(p.e[1:], p.eps_p[1:] + p.rho * p.eps_theta[1:], rtol=0, atol=1e-15)
        assert p.e[0] == 0.0 and p.eps_p[0] == 0.0 and p.eps_theta[0] == 0.0
        np.testing.assert_allclose(np.diff(p.s)[1:], p.e[2:], rtol=0, atol=1e-12)  # s(k+1) = s(k) + e(k+1)
        assert p.s[1] == pytest.approx(p.m[1] + p.e[1])
        # the announced disc always covers the own tube's disc (the safety chain needs s(k) >= m(k))
        assert np.all(p.s >= p.m - 1e-15)


def test_sigma_is_half_a_step_of_the_fastest_body_point():
    sc = load_scenario("paper")
    dt, gp, gt = sc.dt, sc.disturbance.position, sc.disturbance.heading
    for a in agent_tubes(sc, "robust"):
        rb = a.spec.robot
        c = speed_bound(rb.v_max, rb.omega_max, rb.offset) + a.rho * rb.omega_max
        assert a.sigma == pytest.approx((dt * c + gp + a.rho * gt) / 2)
    # nominal: the motion between samples only; intersample off: no sigma at all
    assert [a.sigma for a in agent_tubes(sc, "nominal")] == pytest.approx(
        [dt * (a.s_bar + a.rho * a.spec.robot.omega_max) / 2 for a in agent_tubes(sc, "nominal")]
    )
    off = modified("paper", **{"controller.intersample": False})
    assert all(p.sigma == 0 and p.m[0] == 0 for p in derive_params(off)[0])
    assert any("sampling instants only" in n for n in derive_params(off)[1].notes)


@pytest.mark.parametrize("name", SCENARIOS)
def test_stagewise_eps_is_the_factor_times_the_candidate_deviation(name):
    sc = load_scenario(name)
    c = sc.controller.compatibility.factor
    for x, a in zip(derive_numbers(sc), agent_tubes(sc, "robust"), strict=True):
        p, N = x.params, sc.horizon
        tt = a.true_tube
        np.testing.assert_allclose(p.eps_p[1:N], c * tt.d_p[1:N], rtol=1e-15)
        need = terminal_stage_need(x.d, x.d_theta, p.k_f, p.beta, sc.dt, p.ell, p.model, p.omega_max)
        assert (p.eps_p[N], p.eps_theta[N]) == pytest.approx((c * need[0], c * need[1]), rel=1e-15)
        # the heading bound is the kappa step's at every stage (assumption A2 needs the terminal controller's
        # rollout admissible near the goal); it covers the candidate's heading deviation there too
        np.testing.assert_allclose(p.eps_theta[1:N], p.eps_theta[N], rtol=1e-15)
        assert np.all(p.eps_theta[1:N] >= c * tt.d_theta[1:N])
        # the position bound stays stage-wise: much tighter before the terminal stage
        assert p.eps_p[1] < p.eps_p[N]


def test_terminal_stage_need_for_both_models():
    d, dth, k_f, beta, dt, ell, w = 0.02, 0.002, 0.4, 0.6, 0.6, 0.2, 1.5
    dw = (k_f / ell) * (d + dth * (beta + d))
    p_e, t_e = terminal_stage_need(d, dth, k_f, beta, dt, ell, "euler", w)
    assert p_e == pytest.approx(abs(1 - dt * k_f) * d) and t_e == pytest.approx(dth + dt * dw)
    p_x, t_x = terminal_stage_need(d, dth, k_f, beta, dt, ell, "exact", w)
    rk = terminal_contraction("exact", dt, k_f, ell, w, beta + d)
    assert t_x == t_e and p_x == pytest.approx(rk * d + dt * k_f * (beta + d) / 2 * dt * dw)


def test_exact_contraction_bounds_the_held_kappa_step(rng):
    """rho_kappa(r) bounds ||e+|| / ||e|| of the exact kappa step for every pose with ||e|| <= r."""
    from drmpc.core import exact_np
    from drmpc.design import kappa_np

    for _ in range(10):
        dt, ell = rng.uniform(0.1, 0.8), rng.uniform(0.1, 0.4)
        k_f = rng.uniform(0.2, 1.0 / dt)
        w_max, r = rng.uniform(0.5, 2.0), rng.uniform(0.1, 1.5)
        rk = terminal_contraction("exact", dt, k_f, ell, w_max, r)
        assert abs(1 - dt * k_f) <= rk + 1e-12 <= 1.0 + 1e-12  # the turn only makes it worse, never > 1
        worst = 0.0
        for _ in range(300):
            e = rng.normal(size=2)
            e *= r * rng.uniform(0.05, 1.0) / np.linalg.norm(e)
            xi = np.array([*e, rng.uniform(-np.pi, np.pi)])
            u = kappa_np(xi, np.zeros(2), k_f, ell)
            if abs(u[1]) > w_max:  # kappa is only used where it is admissible (condition 3)
                continue
            worst = max(worst, np.linalg.norm(exact_np(xi, u, ell, dt)[:2]) / np.linalg.norm(e))
        assert worst <= rk + 1e-12
        assert worst >= rk - 0.05  # and it is nearly reached
    assert terminal_contraction("euler", 0.6, 0.5, 0.2, 1.5, 1.0) == pytest.approx(0.7)


@pytest.mark.parametrize("name", SCENARIOS)
def test_terminal_fixed_point_is_a_fixed_point(name):
    sc = load_scenario(name)
    dt = float(sc.dt)
    derived = derive_numbers(sc)
    agents = agent_tubes(sc, sc.controller.method)
    eps = [(x.params.eps_p, x.params.eps_theta) for x in derived]
    nb = neighbour_graph(sc)
    for i, x in enumerate(derived):
        p = x.params
        # eps is the compatibility bound of the final (k_f, beta) ...
        lp, lt = compatibility(sc.controller.compatibility, compatibility_min(agents[i], p.k_f, p.beta, dt))
        np.testing.assert_array_equal(lp, p.eps_p)
        np.testing.assert_array_equal(lt, p.eps_theta)
        # ... and one more round would choose the same radius
        beta, _ = auto_radius(goal_room(sc, agents, eps, i, nb).value, x.c_adm, p.k_f, x.d)
        assert beta == pytest.approx(p.beta, abs=10 * FIXED_POINT_TOL)
        assert p.alpha == p.beta + p.tube.r_p[-1]
        assert x.k_min == p.k_f


@pytest.mark.parametrize("name", SCENARIOS)
def test_the_scan_keeps_the_passing_gain_with_the_smallest_announced_margin(name):
    sc = load_scenario(name)
    dt = float(sc.dt)
    agents = agent_tubes(sc, "robust")
    nb = neighbour_graph(sc)
    chosen = derive_numbers(sc)
    k_chosen = chosen[0].params.k_f
    s_chosen = max(x.params.s[-1] for x in chosen)
    grid = gain_grid(dt)
    assert grid[0] == pytest.approx(KF_MIN) and grid[-1] == pytest.approx(1 / dt) and k_chosen in grid
    n_pass = 0
    for k_f in grid:
        choices = terminal_fixed_point(sc, agents, nb, float(k_f))
        if choice_miss(sc, agents, choices)[0] <= 0:
            n_pass += 1
            s_N = max(announced_margins(a, (c.eps_p, c.eps_theta))[-1] for a, c in zip(agents, choices, strict=True))
            assert s_N >= s_chosen - SCAN_TIE - 1e-12
    assert n_pass >= 1 and all(x.params.k_f == k_chosen for x in chosen)


def test_auto_choices_meet_their_conditions_with_equality_where_they_bind():
    sc = load_scenario("paper")
    dt = float(sc.dt)
    for x in derive_numbers(sc):
        p = x.params
        if x.radius_from == "room":
            assert p.beta == pytest.approx(ROOM_FRACTION * x.room.value)
        else:  # condition 3 binds: k_f (beta + d) = min(v_max, ell omega_max)
            assert x.radius_from == "admissibility"
            assert x.k_min * (p.beta + x.d) == pytest.approx(x.c_adm)
        assert KF_MIN <= p.k_f + 1e-12 and dt * p.k_f <= 1 + 1e-12
        assert p.p_f == pytest.approx(x.p_min * (1 + 1e-9)) and p.p_f * (1 - x.rho_kappa**2) >= x.stage_bound


@pytest.mark.parametrize("N", [17, 18, 20])
def test_auto_passes_the_paper_at_long_horizons(N):
    """Review B3: auto used to collapse (k_f = 1/dt, beta < 0) from N = 17 while k_f = 0.417 fixed passes."""
    for model in (EULER, {}):
        sc = modified("paper", horizon=N, **model)
        params, report = derive_params(sc)
        assert report.all_pass, [c.detail for c in report.failed()]
        assert all(p.beta > 0.3 and p.k_f < 1 / sc.dt for p in params)
        fixed = modified("paper", horizon=N, **model, **{"controller.terminal": {"gain": 0.25 / 0.6}})
        fixed_params, fixed_report = derive_params(fixed)
        assert fixed_report.all_pass
        assert max(p.s[-1] for p in params) <= max(p.s[-1] for p in fixed_params) + SCAN_TIE


def test_no_passing_gain_is_reported_after_the_scan():
    sc = modified("paper", disturbance={"position": 0.05, "heading": 0.02}, **{"controller.terminal.mode": "strict"})
    _, report = derive_params(sc)
    assert not report.all_pass
    notes = [n for n in report.notes if n.startswith("auto terminal gain: no passing parameters")]
    assert len(notes) == 1 and f"any of {len(gain_grid(sc.dt))} gains" in notes[0] and "closest miss" in notes[0]


def test_gain_grid_has_a_per_second_floor():
    for dt in (0.1, 0.2, 0.6):
        g = gain_grid(dt)
        assert g[0] == pytest.approx(KF_MIN) and g[-1] == pytest.approx(1 / dt) and np.all(np.diff(g) > 0)
    assert gain_grid(10.0).tolist() == [0.1]  # 1/dt below the floor: the only gain with dt k_f <= 1
    assert gain_grid(0.6, 0.5).tolist() == [0.5]


def test_model_mismatch_is_zero_only_when_plant_and_model_agree():
    from drmpc.core import euler_mismatch_bound
    from drmpc.design import model_mismatch

    for model in ("exact", "euler"):
        for integ in ("exact", "euler", "rk4"):
            sc = modified("paper", **{"controller.model": model, "plant.integrator": integ})
            ag = sc.agents[0]
            rb = ag.robot
            expect = 0.0 if model == integ else euler_mismatch_bound(rb.v_max, rb.omega_max, rb.offset, sc.dt)
            assert model_mismatch(sc, ag) == expect
            _, report = derive_params(sc)
            c0 = [c for c in report.conditions if c.id == "0a"]
            assert all(c.passed == (expect == 0.0) for c in c0)  # paper has no room for the Euler mismatch


def test_room_is_the_tightest_of_walls_obstacles_and_neighbours():
    sc = load_scenario("paper")
    doc = sc.to_dict()
    doc["agents"][0]["goal"] = [1.5, 2.55]  # 0.15 m below obstacle O1
    near = load_scenario(doc)
    x = derive_numbers(near)[0]
    labels = [lab for lab, _ in x.room.limits]
    assert labels[0] == "the workspace boundary" and "obstacle O1" in labels and "obstacle O2" in labels
    assert sum(lab.startswith("the terminal region of agent ") for lab in labels) == near.n_agents - 1
    assert x.room.tightest == "obstacle O1" and x.room.value == min(v for _, v in x.room.limits) < 0
    goal = x.params.goal
    assert dict(x.room.limits)["the workspace boundary"] == pytest.approx(
        workspace_room(goal, near.workspace) - x.r_p_N
    )
    # disc growth: the obstacle's limit is dist(goal, O) - rho - m(N) - d_min
    p = x.params
    o1 = next(o for o in near.obstacles if o.id == "O1")
    from drmpc.core import point_polygon_distance

    assert dict(x.room.limits)["obstacle O1"] == pytest.approx(
        point_polygon_distance(goal, o1.polytope) - p.rho - p.m[-1] - near.controller.d_min
    )
    assert workspace_room(np.array([0.0, 1.0]), (-1.0, 5.5, -1.0, 5.5)) == 1.0
