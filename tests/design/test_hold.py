"""Hold sets (docs/theory.md §8): properties that would fail if the argument were wrong.

* the half-gap, spread and obstacle rows hold at the announced hold point (the candidate is feasible);
* any two hold points that satisfy their own half-gap rows are D_ij apart (simultaneous updates);
* a hold point satisfying an obstacle row keeps R_obs from the obstacle (exact polygon distance);
* a spread row keeps D_ij from every point the late neighbour can have chosen;
* culling: a row whose slack at h_hat exceeds Delta cannot bind within Delta of h_hat;
* D_ij and R_obs cover the stage-N rows of any two holding plans; the hold-mode parameters and the modes.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from builders import make_scenario, random_convex
from drmpc.core import point_polygon_distance, polygon_distance, step_np
from drmpc.design import (
    HOLD_PAD,
    closest_point,
    derive_params,
    hold_box,
    hold_distance,
    hold_rows,
    hold_size,
    hold_step,
    kappa_np,
    obstacle_clearance,
    obstacle_row,
    pack_rows,
    pair_row,
    spread_row,
    start_clearance,
)
from drmpc.design.hold import HOLD_TAIL, tail_radius
from drmpc.design.params import agent_tubes
from drmpc.scenario import ObstacleSpec, TerminalSpec

coord = st.floats(-5.0, 5.0, allow_nan=False)
seeds = st.integers(0, 2**31 - 1)


def _project(h: np.ndarray, a: np.ndarray, c: float) -> np.ndarray:
    """h moved onto {a . y >= c} when it is outside (a unit)."""
    v = float(a @ h) - c
    return h if v >= 0 else h - v * a


def _hold_params(**over):
    sc = make_scenario(controller=replace(make_scenario().controller, terminal=TerminalSpec(mode="hold")), **over)
    params, report = derive_params(sc)
    return sc, params, report


@settings(max_examples=200, deadline=None)
@given(seeds, st.floats(0.1, 3.0))
def test_simultaneous_half_gap_rows_keep_the_hold_distance(seed, D):
    rng = np.random.default_rng(seed)
    hi = rng.uniform(-5, 5, 2)
    direction = rng.normal(size=2)
    direction /= np.linalg.norm(direction)
    hj = hi + direction * (D + HOLD_PAD + rng.uniform(0, 2.0))  # the invariant: announced points D + pad apart
    ri, rj = pair_row(hi, hj, D, "j"), pair_row(hj, hi, D, "i")
    # (a) the candidate (h = h_hat) satisfies its row
    assert ri.a @ hi - ri.c >= -1e-12 and rj.a @ hj - rj.c >= -1e-12
    # (b) any two points that satisfy their own rows (each moved at random, then onto its half-plane) are D apart
    for _ in range(20):
        a = _project(hi + rng.normal(size=2) * rng.uniform(0, 3), ri.a, ri.c)
        b = _project(hj + rng.normal(size=2) * rng.uniform(0, 3), rj.a, rj.c)
        assert np.linalg.norm(a - b) >= D + HOLD_PAD - 1e-9
        # and each is D + gap / 2 from the other's ANNOUNCED point (a fallback keeping h_hat stays separated)
        assert np.linalg.norm(a - hj) >= D - 1e-9


@settings(max_examples=150, deadline=None)
@given(seeds, st.floats(0.05, 2.0))
def test_obstacle_row_keeps_the_clearance_exactly(seed, R):
    rng = np.random.default_rng(seed)
    O = random_convex(rng, 7, 1.0)
    direction = rng.normal(size=2)
    direction /= np.linalg.norm(direction)
    h_hat = O.vertices.mean(axis=0) + direction * 5.0
    d0 = point_polygon_distance(h_hat, O)
    if d0 < R + HOLD_PAD:
        h_hat = h_hat + direction * (R + HOLD_PAD - d0 + 0.01)
    row = obstacle_row(h_hat, O, R, "O")
    assert row.a @ h_hat - row.c >= -1e-9  # the candidate satisfies it (by the invariant)
    for _ in range(20):
        h = _project(h_hat + rng.normal(size=2) * rng.uniform(0, 4), row.a, row.c)
        assert point_polygon_distance(h, O) >= R + HOLD_PAD - 1e-9


@settings(max_examples=150, deadline=None)
@given(seeds, st.floats(0.1, 2.0), st.floats(0.0, 1.5))
def test_spread_row_is_sound_whatever_the_neighbour_chose(seed, D, spread):
    rng = np.random.default_rng(seed)
    centre = rng.uniform(-3, 3, 2)
    direction = rng.normal(size=2)
    direction /= np.linalg.norm(direction)
    h_hat = centre + direction * (D + spread + HOLD_PAD + rng.uniform(0, 1.0))
    row = spread_row(h_hat, centre, D, spread, "j")
    assert row.a @ h_hat - row.c >= -1e-12
    for _ in range(20):
        hi = _project(h_hat + rng.normal(size=2) * rng.uniform(0, 2), row.a, row.c)
        r = spread * np.sqrt(rng.uniform())
        ang = rng.uniform(0, 2 * np.pi)
        hj = centre + r * np.array([np.cos(ang), np.sin(ang)])
        assert np.linalg.norm(hi - hj) >= D - 1e-9


@settings(max_examples=100, deadline=None)
@given(seeds)
def test_culled_rows_cannot_bind(seed):
    rng = np.random.default_rng(seed)
    h_hat = rng.uniform(-2, 2, 2)
    step = rng.uniform(0.05, 0.5)
    pairs = [(rng.uniform(-6, 6, 2), rng.uniform(0.1, 1.0), 0.0, f"a{k}") for k in range(6)]
    pairs = [(c, D, s, n) for c, D, s, n in pairs if np.linalg.norm(c - h_hat) >= D + HOLD_PAD]
    obstacles = [(random_convex(rng, 6, 0.5, rng.uniform(-6, 6, 2)), f"O{k}") for k in range(4)]
    R = 0.3
    obstacles = [(O, n) for O, n in obstacles if point_polygon_distance(h_hat, O) >= R + HOLD_PAD]
    kept = {r.what for r in hold_rows(h_hat, step, pairs, obstacles, R)}
    every = [pair_row(h_hat, c, D, n) for c, D, _, n in pairs] + [obstacle_row(h_hat, O, R, n) for O, n in obstacles]
    for r in every:
        assert r.slack >= -1e-12
        if r.what in kept:
            continue
        # a culled row holds at every point within step of h_hat
        for ang in np.linspace(0, 2 * np.pi, 16, endpoint=False):
            h = h_hat + step * np.array([np.cos(ang), np.sin(ang)])
            assert r.a @ h - r.c >= -1e-9


@settings(max_examples=100, deadline=None)
@given(seeds)
def test_closest_point_matches_the_exact_distance(seed):
    rng = np.random.default_rng(seed)
    O = random_convex(rng, 8, 1.0)
    x = rng.uniform(-3, 3, 2)
    d, c = closest_point(x, O.vertices)
    assert d == pytest.approx(point_polygon_distance(x, O), abs=1e-12)
    assert np.linalg.norm(x - c) == pytest.approx(d, abs=1e-12)


def test_pack_rows_pads_with_inert_rows_and_refuses_overflow():
    rows = [pair_row(np.zeros(2), np.array([3.0, 0.0]), 1.0, "j")]
    A, c = pack_rows(rows, hold_size(1))
    assert A.shape == (4, 2) and np.all(A[1:] == 0) and np.all(c[1:] == -1)
    with pytest.raises(ValueError):
        pack_rows(rows * 5, 4)
    assert hold_size(0) == 4 and hold_size(5) == 8 and hold_size(129) == 256


@settings(max_examples=40, deadline=None)
@given(seeds)
def test_hold_distances_cover_the_stage_n_rows_of_two_holding_plans(seed):
    """Two robots with stage-N head points anywhere within beta of hold points D_ij apart, any headings: the
    exact body distance is >= d_min + m_i(N) + s_j(N) (and the obstacle row with R_obs)."""
    sc, params, _ = _hold_params()
    pi, pj = params[0], params[1]
    d_min = sc.controller.d_min
    D = hold_distance(pi, pj, d_min)
    rng = np.random.default_rng(seed)
    hi = np.zeros(2)
    ang = rng.uniform(0, 2 * np.pi)
    hj = (D + rng.uniform(0, 0.05)) * np.array([np.cos(ang), np.sin(ang)])
    for _ in range(10):
        qi = hi + pi.beta * np.sqrt(rng.uniform()) * _unit(rng)
        qj = hj + pj.beta * np.sqrt(rng.uniform()) * _unit(rng)
        Ei = pi.body.transform(qi, rng.uniform(-np.pi, np.pi))
        Ej = pj.body.transform(qj, rng.uniform(-np.pi, np.pi))
        assert polygon_distance(Ei, Ej) >= d_min + pi.m[-1] + pj.s[-1] - 1e-9
        assert polygon_distance(Ei, Ej) >= d_min + pj.m[-1] + pi.s[-1] - 1e-9
    R = obstacle_clearance(pi, d_min)
    O = random_convex(rng, 6, 0.5)
    h = O.vertices.mean(axis=0) + (R + 2.0) * _unit(rng)
    while point_polygon_distance(h, O) < R:
        h = h + 0.1 * (h - O.vertices.mean(axis=0))
    for _ in range(10):
        q = h + pi.beta * np.sqrt(rng.uniform()) * _unit(rng)
        assert polygon_distance(pi.body.transform(q, rng.uniform(-np.pi, np.pi)), O) >= d_min + pi.m[-1] - 1e-9


def _unit(rng: np.random.Generator) -> np.ndarray:
    a = rng.uniform(0, 2 * np.pi)
    return np.array([np.cos(a), np.sin(a)])


def test_hold_mode_parameters_pass_conditions_1_to_4_and_5h():
    sc, params, report = _hold_params()
    assert all(p.mode == "hold" and not p.strict for p in params)
    ids = {c.id for c in report.conditions}
    assert "5" not in ids and "6a" not in ids and "5h" in ids
    assert report.all_pass, [c.detail for c in report.failed()]
    assert report.as_dict()["mode"] == "hold" and not report.as_dict()["iss"]
    for p in params:
        assert 0 < p.beta <= p.ell * p.omega_max / p.k_f  # admissible
        assert hold_step(p) == pytest.approx(2 * p.beta + p.eps_p[-1], abs=2e-6)
        x0, x1, y0, y1 = hold_box(p, sc.workspace)
        assert x0 == pytest.approx(sc.workspace[0] + p.tube.r_p[-1] + p.beta)


def test_auto_takes_strict_when_it_passes_and_hold_when_reach_fails():
    params, report = derive_params(make_scenario())
    assert all(p.mode == "strict" for p in params) and report.mode == "strict"
    far = make_scenario(
        agents=tuple(replace(a, goal=(a.goal[0] * 3.0, a.goal[1] * 3.0)) for a in make_scenario().agents),
        workspace=(-1.0, 15.0, -1.0, 15.0),
    )
    params, report = derive_params(far)
    assert all(p.mode == "hold" for p in params)
    assert any("auto: the hold mode" in n for n in report.notes)


def test_start_clearance_names_the_pair_and_the_numbers():
    sc, params, _ = _hold_params()
    D = hold_distance(params[0], params[1], sc.controller.d_min)
    heads = np.array([p.start[:2] for p in params])
    heads[1] = heads[0] + np.array([D * 0.5, 0.0])
    rows = start_clearance(params, heads, [], sc.workspace, [[1], [0], [], []], sc.controller.d_min)
    aid, slack, what = rows[0]
    assert slack == pytest.approx(-D * 0.5)
    assert "agent a2" in what and f"{D:.4g}" in what
    assert rows[2][1] > 0  # a3 has nothing near


def test_relaxed_is_refused_by_the_loader_with_advice():
    from drmpc.errors import ScenarioError
    from drmpc.scenario import load_scenario

    doc = load_scenario("paper").to_dict()
    doc["controller"]["terminal"] = {"mode": "relaxed"}
    with pytest.raises(ScenarioError) as exc:
        load_scenario(doc)
    msg = str(exc.value)
    assert "controller.terminal.mode" in msg and "'hold'" in msg and "'auto'" in msg


def test_an_obstacle_on_the_start_is_refused():
    obstacles = make_scenario().obstacles + (
        ObstacleSpec(id="near", vertices=((0.3, -0.2), (0.6, -0.2), (0.6, 0.2), (0.3, 0.2))),
    )
    sc, params, report = _hold_params(obstacles=obstacles)
    bad = [c for c in report.failed() if c.id == "5h"]
    assert [c.agent for c in bad] == ["a1"] and "obstacle near" in bad[0].detail


@settings(max_examples=60, deadline=None)
@given(seeds)
def test_the_tail_radius_lets_the_tail_advance_and_keeps_the_hold_step(seed):
    """theory.md §8, "The tail's speed": with the hold mode's eps_p(N) >= tail_radius, a new last head point
    within eps_p(N) of the candidate's exact kappa step (from any stage-N state within beta + d of h, any
    heading) can lie dt HOLD_TAIL v_max ahead of the old one when h is ahead, and a new hold point within
    beta of it is within Delta_i (hold_step) of h: the culling argument holds at the faster tail. And s(N) is
    m(1) + sum e(l) with the larger e(N) (the margins the neighbours use grow with it)."""
    sc, params, _ = _hold_params()
    p = params[0]
    dt = sc.dt
    d = float(agent_tubes(sc, "robust")[0].true_tube.d_p[-1])  # the candidate's deviation at stage N
    assert p.eps_p[-1] >= tail_radius(p.v_max, p.k_f, p.beta, d, dt) - 1e-12
    assert p.eps_p[-1] > p.eps_p[-2]  # the tail radius is stage N's only
    e = np.asarray(p.eps_p, float) + p.rho * np.asarray(p.eps_theta, float)
    e[0] = 0.0
    assert p.s[-1] == pytest.approx(p.m[1] + float(np.sum(e[1:])), abs=1e-9)
    rng = np.random.default_rng(seed)
    h = rng.uniform(-3, 3, 2)
    t = _unit(rng)  # direction of travel
    # the old last state: beta + d behind h along t, heading along t (h ahead): the fastest kappa step
    X = np.array([*(h - (p.beta + d) * t), float(np.arctan2(t[1], t[0]))])
    Xk = step_np(p.model, X, kappa_np(X, h, p.k_f, p.ell), p.ell, dt)
    ahead = float((Xk[:2] - X[:2]) @ t) + p.eps_p[-1]  # the farthest compatible new tail along t
    assert ahead >= dt * HOLD_TAIL * p.v_max - 1e-9
    assert ahead <= dt * p.v_max + 1e-9  # and an input in U reaches it: dt v_max per step at most
    # any state within beta + d of h, any heading: kappa step, then a compatible tail, then a hold point
    for _ in range(20):
        X = np.array([*(h + (p.beta + d) * np.sqrt(rng.uniform()) * _unit(rng)), rng.uniform(-np.pi, np.pi)])
        Xk = step_np(p.model, X, kappa_np(X, h, p.k_f, p.ell), p.ell, dt)
        assert np.linalg.norm(Xk[:2] - h) <= p.beta + 1e-9  # condition 2: the candidate's tail is in the disc
        tail = Xk[:2] + p.eps_p[-1] * np.sqrt(rng.uniform()) * _unit(rng)
        h_new = tail + p.beta * np.sqrt(rng.uniform()) * _unit(rng)
        assert np.linalg.norm(h_new - h) <= hold_step(p) + 1e-9


def _translated(p, dt: float, N: int, caps: np.ndarray, a: float):
    """A straight plan (heading 0, omega 0) whose inputs run at min(tail v_max, caps[k]) ending beta behind its
    hold point, and the same plan a metres further on: (old positions, new positions, old hold point)."""
    v = np.minimum(HOLD_TAIL * p.v_max, caps)
    x = np.concatenate([[0.0], np.cumsum(v * dt)])
    h = x[-1] + p.beta
    return x, x + a, h, v


@pytest.mark.parametrize("a_max", [0.5, 1.5, 4.0])
def test_the_stage_tail_radii_let_an_accelerating_robot_plan_translate_at_the_tail_speed(a_max):
    """theory.md §8, "The tail's speed" with acceleration limits: the junction row keeps a hold plan's last input
    within Delta - L dev of kappa's, so its last stages must be slow; with the hold mode's auto radii (stages < N
    as well as N) a plan translated by dt HOLD_TAIL v_max per step — its inputs within the limits and its
    junction row satisfied — is compatible with the old plan's candidate at every stage (exact kappa step at the
    end). With condition 1's radii at the stages < N (the tail radius at N only), the same translation is not:
    the test catches a stage-wise radius that is too small."""
    rb = replace(make_scenario().robot, a_max=a_max)
    agents = tuple(replace(ag, robot=rb) for ag in make_scenario().agents)
    sc = make_scenario(
        dt=0.2,
        horizon=20,
        robot=rb,
        agents=agents,
        controller=replace(make_scenario().controller, terminal=TerminalSpec(mode="hold")),
    )
    params, _ = derive_params(sc)
    p = params[0]
    dt, N = float(sc.dt), int(sc.horizon)
    dv = a_max * dt
    assert p.delta[0] == pytest.approx(dv)
    # the fastest inputs the junction row and the limits allow: |v(N-1)| <= k_f beta + junction, dv more a stage
    caps = p.k_f * p.beta + p.junction[0] + (N - 1 - np.arange(N)) * dv
    a = dt * HOLD_TAIL * p.v_max
    x, x_new, h, v = _translated(p, dt, N, caps, a)
    assert np.all(np.abs(np.diff(v)) <= dv + 1e-12) and np.all(v <= p.v_max)
    X = np.array([x[-1], 0.0, 0.0])
    kap = kappa_np(X, np.array([h, 0.0]), p.k_f, p.ell)
    assert abs(kap[0] - v[-1]) <= p.junction[0] + 1e-12  # the junction row
    cand = np.concatenate([x[2:], [step_np(p.model, X, kap, p.ell, dt)[0]]])  # stages 1..N of the candidate
    dev = np.abs(x_new[1:] - cand)
    # stage N: tail_radius reaches the tail speed from the candidate's worst end state (beta + d from h); from
    # this nominal one (beta from h) kappa's step is dt k_f d shorter
    d = float(agent_tubes(sc, "robust")[0].true_tube.d_p[-1])
    room = np.asarray(p.eps_p[1:], float).copy()
    room[-1] += dt * p.k_f * d
    assert np.all(dev <= room + 1e-9), (dev - room).max()
    need = dt * HOLD_TAIL * p.v_max - v[:-1] * dt  # what each stage < N needs, > 0 on the slow stages
    if np.any(need > 1e-6):
        lower = np.asarray(p.eps_p[1:N], float).copy()
        lower[need > 1e-6] = 0.0  # condition 1's radii only there: c d_p(k) is far below
        c1 = 1.7 * np.asarray(agent_tubes(sc, "robust")[0].true_tube.d_p[1:N], float)
        assert np.any(dev[:-1] > np.maximum(lower, c1) + 1e-6)
    # and the radii cost what they say: s(N) = m(1) + sum e(l)
    e = np.asarray(p.eps_p, float) + p.rho * np.asarray(p.eps_theta, float)
    assert p.s[-1] == pytest.approx(p.m[1] + float(np.sum(e[1:])), abs=1e-9)
