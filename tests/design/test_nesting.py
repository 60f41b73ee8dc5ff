"""Property tests of the recursive-feasibility step with disc growth (docs/theory.md, nesting and candidate).

For convex polygons A, C and radii r <= R: A + B(r) lies in C + B(R) iff every vertex v of A has
dist(v, C) <= R - r (the farthest point of A + B(r) from C is a vertex pushed outward by r). Every check below
is that exact test, on the numbers :func:`drmpc.design.derive_params` derives, for random bodies, random
assumed plans, random compatible new plans (on the boundary of eps(k), the worst case) and random w in W.
The last test shows the same check FAILS for the face-wise growth the code used before (review B1), so the
checks can fail.
"""

import numpy as np
import pytest

from drmpc.core import Polytope, convex_hull, point_polygon_distance, polygon_distance, speed_bound, step_np
from drmpc.design import derive_params, tube_radii
from drmpc.scenario import load_scenario

#: rounding allowance of the exact checks [m]
TOL = 1e-9


def disc_inside(A: Polytope, r: float, C: Polytope, R: float) -> float:
    """R - r - max_v dist(v, C): >= 0 iff A + B(r) lies in C + B(R)."""
    return R - r - max(point_polygon_distance(v, C) for v in A.vertices)


def random_footprint(rng: np.random.Generator) -> list[list[float]]:
    """A random convex polygon containing the head point (origin), mostly behind it like a robot body."""
    n = int(rng.integers(3, 9))
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    rad = rng.uniform(0.05, 0.35, n)
    pts = np.column_stack([rad * np.cos(ang) - rng.uniform(0.0, 0.2), rad * np.sin(ang)])
    pts = np.vstack([pts, [[0.02, 0.02], [0.02, -0.02], [-0.02, 0.0]]])  # keep the head point inside
    return convex_hull(pts).tolist()


def scenario_with_body(rng: np.random.Generator, name: str = "paper"):
    doc = load_scenario(name).to_dict()
    fp = {"polygon": random_footprint(rng)}
    doc["robot"]["footprint"] = fp
    for a in doc["agents"]:
        a["footprint"] = fp
    return load_scenario(doc)


def compatible_move(rng: np.random.Generator, pose: np.ndarray, eps_p: float, eps_theta: float) -> np.ndarray:
    """A pose eps-compatible with ``pose``, usually on the boundary (the worst case)."""
    u = rng.uniform(0.7, 1.0) if rng.random() < 0.5 else 1.0
    ang = rng.uniform(0, 2 * np.pi)
    th = eps_theta * rng.choice([-1.0, 1.0]) * (1.0 if rng.random() < 0.7 else rng.random())
    return pose + np.array([u * eps_p * np.cos(ang), u * eps_p * np.sin(ang), th])


def placed(p, pose) -> Polytope:
    return p.body.transform(pose[:2], pose[2])


def random_plan(rng, p, dt, N):
    """An exact-model plan of N steps with admissible random inputs, and its inputs."""
    U = np.column_stack([rng.uniform(-p.v_max, p.v_max, N), rng.uniform(-p.omega_max, p.omega_max, N)])
    X = [rng.uniform([-2, -2, -np.pi], [2, 2, np.pi])]
    for u in U:
        X.append(step_np(p.model, X[-1], u, p.ell, dt))
    return np.array(X), U


def random_w(rng, gp, gt):
    a, r = rng.uniform(0, 2 * np.pi), gp * np.sqrt(rng.uniform(0.5, 1.0))
    return np.array([r * np.cos(a), r * np.sin(a), gt * rng.choice([-1.0, 1.0])])


@pytest.mark.parametrize("seed", range(4))
def test_neighbour_sets_nest_with_disc_growth(seed):
    """(a) Q_j(k|t+1) = E_j(xi*(k+1|t)) + B(s(k)) lies in Q_j(k+1|t) = E_j(xi_hat(k+1|t)) + B(s(k+1))."""
    rng = np.random.default_rng(seed)
    sc = scenario_with_body(rng)
    p = derive_params(sc)[0][0]
    worst = np.inf
    for _ in range(60):
        k = int(rng.integers(0, p.N))  # the stage at t+1; the old stage is k + 1
        hat = rng.uniform([-3, -3, -np.pi], [3, 3, np.pi])
        new = compatible_move(rng, hat, p.eps_p[k + 1], p.eps_theta[k + 1])
        slack = disc_inside(placed(p, new), p.s[k], placed(p, hat), p.s[k + 1])
        worst = min(worst, slack)
        assert slack >= -TOL, (k, slack)
    # moves on the eps boundary nearly reach the bound: it is tight (within 11 % on these bodies since the
    # heading bound is the kappa step's at every stage: a rotation moves a vertex partly along the boundary)
    assert worst < 0.15 * np.min(p.e[1:])


@pytest.mark.parametrize("seed", range(4))
def test_own_candidate_nests_in_the_plan_with_disc_growth(seed):
    """(b) the shifted candidate (old inputs from the disturbed state) satisfies
    E(xi_cand(k)) + B(m(k)) inside E(xi*(k+1|t)) + B(m(k+1)) for every k = 0..N-1."""
    rng = np.random.default_rng(100 + seed)
    sc = scenario_with_body(rng)
    p = derive_params(sc)[0][0]
    dt, gp, gt = sc.dt, sc.disturbance.position, sc.disturbance.heading
    for _ in range(8):
        X, U = random_plan(rng, p, dt, p.N)
        x = X[1] + random_w(rng, gp, gt)
        for k in range(p.N):  # candidate stage k from old stage k + 1, with the old inputs U[k + 1] (k < N-1)
            if k > 0:
                x = step_np(p.model, x, U[k], p.ell, dt)
            assert disc_inside(placed(p, x), p.m[k], placed(p, X[k + 1]), p.m[k + 1]) >= -TOL, k


def tight_pair(rng, pi, pj, need: float) -> tuple[np.ndarray, np.ndarray]:
    """Poses of i and j whose un-grown bodies are exactly ``need`` apart (a row that is tight at t)."""
    xi = np.array([0.0, 0.0, rng.uniform(-np.pi, np.pi)])
    ang, thj = rng.uniform(0, 2 * np.pi), rng.uniform(-np.pi, np.pi)
    Ei = placed(pi, xi)
    lo, hi = 0.0, need + pi.rho + pj.rho + 1.0
    for _ in range(80):
        mid = (lo + hi) / 2
        near = polygon_distance(Ei, placed(pj, [mid * np.cos(ang), mid * np.sin(ang), thj])) < need
        lo, hi = (mid, hi) if near else (lo, mid)
    return xi, np.array([hi * np.cos(ang), hi * np.sin(ang), thj])


@pytest.mark.parametrize("seed", range(4))
def test_candidate_row_follows_from_the_row_at_t(seed):
    """(c) dist(E_i(xi_cand(k)), E_j(xi_hat_j(k|t+1))) >= d_min + m_i(k) + s_j(k) whenever the stage-k+1 row
    held (tight) at t: i's candidate deviates by the tube, j's new plan by eps_j(k+1)."""
    rng = np.random.default_rng(200 + seed)
    sc = scenario_with_body(rng)
    params = derive_params(sc)[0]
    pi, pj = params[0], params[1]
    d_min, gp, gt = sc.controller.d_min, sc.disturbance.position, sc.disturbance.heading
    tube = tube_radii(pi.N, gp, gt, sc.dt, pi.s_bar)
    worst = np.inf
    for _ in range(60):
        k = int(rng.integers(0, pi.N))
        xi_old, xj_hat = tight_pair(rng, pi, pj, d_min + pi.m[k + 1] + pj.s[k + 1])
        # i's candidate: the tube deviation of one step's disturbance propagated k steps
        xi_cand = compatible_move(rng, xi_old, tube.d_p[k], tube.d_theta[k])
        # j's plan at t (what j announces at t+1): any eps_j(k+1)-compatible pose
        xj_new = compatible_move(rng, xj_hat, pj.eps_p[k + 1], pj.eps_theta[k + 1])
        slack = polygon_distance(placed(pi, xi_cand), placed(pj, xj_new)) - (d_min + pi.m[k] + pj.s[k])
        worst = min(worst, slack)
        assert slack >= -TOL, (k, slack)
    assert worst < 0.02  # some moves come close: the rows are not trivially slack


def test_safety_chain_the_true_body_is_inside_the_first_announced_set(rng):
    """j's true body at t+1 lies in E_j(xi*(1|t)) + B(m(1)), which lies in Q_j(1|t) = E_j(xi_hat(1|t)) + B(s(1))."""
    sc = load_scenario("paper")
    p = derive_params(sc)[0][0]
    dt, gp, gt = sc.dt, sc.disturbance.position, sc.disturbance.heading
    for _ in range(50):
        X, U = random_plan(rng, p, dt, 1)
        true = X[1] + random_w(rng, gp, gt)
        # sigma covers the motion between samples, not the sampled deviation: inside the tube's disc alone
        assert disc_inside(placed(p, true), 0.0, placed(p, X[1]), p.m[1] - p.sigma) >= -TOL
        hat = compatible_move(rng, X[1], p.eps_p[1], p.eps_theta[1])
        assert disc_inside(placed(p, X[1]), p.m[1], placed(p, hat), p.s[1]) >= -TOL


def test_face_wise_growth_does_not_nest_for_the_papers_numbers():
    """Review B1: with the previous face-wise sets {G y <= g + s(k) 1} and the previous uniform eps
    (k_f = 0.25 / dt, beta = 0.7012: eps = (c d, c (gamma_theta + dt (k_f/ell)(d + gamma_theta (beta + d))))),
    s(k) = m(k) + k e: some compatible move puts Q(k|t+1) outside Q(k+1|t) at the far stages, while the disc
    sets above nest for every move."""
    sc = load_scenario("paper")
    dt, N, gp, gt, ell = sc.dt, sc.horizon, sc.disturbance.position, sc.disturbance.heading, sc.robot.offset
    body = sc.agents[0].body
    rho = body.radius()

    tube = tube_radii(N, gp, gt, dt, speed_bound(sc.robot.v_max, sc.robot.omega_max, ell))
    m = tube.r_p + rho * tube.r_theta
    c, d, k_f, beta = sc.controller.compatibility.factor, float(tube.d_p[-1]), 0.25 / dt, 0.7012
    eps_p, eps_t = c * d, c * (gt + dt * (k_f / ell) * (d + gt * (beta + d)))
    assert eps_p == pytest.approx(0.03193, abs=5e-5) and eps_t == pytest.approx(0.04637, abs=5e-5)  # as before
    e = eps_p + rho * eps_t
    s = m + np.arange(N + 1) * e

    def face_excess(k: int) -> float:
        """max over moves on the eps boundary of how far Q(k|t+1)'s vertices stick out of Q(k+1|t)."""
        old = body.grow(s[k + 1])
        new_body = body.grow(s[k])
        worst = -np.inf
        for th in (-eps_t, eps_t):
            for a in np.linspace(0, 2 * np.pi, 72, endpoint=False):
                V = new_body.transform(eps_p * np.array([np.cos(a), np.sin(a)]), th).vertices
                worst = max(worst, float(np.max(V @ old.A.T - old.b[None, :])))
        return worst

    excess = {k: face_excess(k) for k in (1, N - 1)}
    assert excess[1] < 0  # near stages still nest ...
    assert excess[N - 1] > 1e-3  # ... the far ones do not: the face-grown corner swings by rho(s) eps_theta
    # the disc version of the same sets and moves nests
    for k in (1, N - 1):
        for th in (-eps_t, eps_t):
            for a in np.linspace(0, 2 * np.pi, 24, endpoint=False):
                moved = body.transform(eps_p * np.array([np.cos(a), np.sin(a)]), th)
                assert disc_inside(moved, s[k], body, s[k + 1]) >= -TOL
