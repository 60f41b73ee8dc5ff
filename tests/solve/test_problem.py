"""The local problem: prediction model per shape, disc-growth distance bounds, scaled rows checked in metres."""

from __future__ import annotations

import numpy as np
import pytest

from drmpc.core import box, exact_np, polygon_distance, step_np
from drmpc.scenario import SolverSpec
from drmpc.solve import (
    SCALED_TOL,
    SUCCESS_STATUSES,
    CompiledSolver,
    LocalProblem,
    ProblemShape,
    ScaledRows,
)

BODY = box(0.4, 0.3, center=(-0.15, 0.0))
ELL, DT = 0.2, 0.6


def _params(prob: LocalProblem, xhat: np.ndarray, goal, *, eps, beta=None, slot_A=None, slot_b=None):
    sh = prob.shape
    S, N, F = sh.slots, sh.N, sh.faces
    return prob.param_vector(
        x0=xhat[0],
        goal=np.asarray(goal, float),
        xhat=xhat,
        ell=ELL,
        dt=DT,
        weights=(1.0, 0.1, 0.1, 10.0),
        G=BODY.A,
        g=BODY.b,
        slot_A=np.zeros((S, N, F, 2)) if slot_A is None else slot_A,
        slot_b=np.ones((S, N, F)) if slot_b is None else slot_b,
        eps_p=eps,
        eps_theta=eps,
        beta=beta,
    )


def _bounds(prob: LocalProblem, *, eps, beta=None, d_min=0.0, active=None, margins=None):
    sh = prob.shape
    return prob.bounds(
        v_max=1.0,
        omega_max=1.5,
        workspace=(-100.0, 100.0, -100.0, 100.0),
        r_p=np.zeros(sh.N + 1),
        eps_p=eps,
        eps_theta=eps,
        beta=beta,
        d_min=d_min,
        active=np.ones((sh.slots, sh.N), bool) if active is None else active,
        margins=margins,
    )


@pytest.mark.parametrize("model", ["exact", "euler"])
def test_dynamics_rows_are_the_shapes_model(model):
    prob = LocalProblem(ProblemShape(N=3, body_faces=4, slots=0, faces=3, model=model))
    rng = np.random.default_rng(1)
    X = np.zeros((4, 3))
    U = rng.uniform([-1, -1.5], [1, 1.5], (3, 2))
    X[0] = [0.3, -0.2, 0.7]
    for k in range(3):
        X[k + 1] = step_np(model, X[k], U[k], ELL, DT)
    w = prob.join_w(X, U, np.zeros((3, 0)))
    pv = _params(prob, X, (0, 0), eps=np.inf)
    solver = CompiledSolver(prob.nlp(), SolverSpec(), labels=prob.g_labels)
    g = np.asarray(solver.g_fun(w, pv), float).ravel()
    dyn = [i for i, lab in enumerate(prob.g_labels) if lab.startswith("dynamics")]
    np.testing.assert_allclose(g[dyn], 0.0, atol=1e-12)
    # and the other model's rollout does not satisfy them (the rows do depend on the model)
    other = "euler" if model == "exact" else "exact"
    X2 = X.copy()
    for k in range(3):
        X2[k + 1] = step_np(other, X2[k], U[k], ELL, DT)
    g2 = np.asarray(solver.g_fun(prob.join_w(X2, U, np.zeros((3, 0))), pv), float).ravel()
    assert np.max(np.abs(g2[dyn])) > 1e-3
    assert ProblemShape(3, 4, 0, 3, "exact").fingerprint() != ProblemShape(3, 4, 0, 3, "euler").fingerprint()
    assert np.allclose(exact_np(X[0], U[0], ELL, DT), step_np("exact", X[0], U[0], ELL, DT))


def test_distance_row_uses_the_ungrown_body_and_the_margin_on_its_bound():
    """Disc growth: at the optimum of the duals the row is the distance of the UN-GROWN polygons, and the
    bound is d_min + margin per (slot, stage)."""
    N = 2
    prob = LocalProblem(ProblemShape(N=N, body_faces=4, slots=1, faces=4, model="exact"))
    other = box(0.5, 0.5, center=(1.5, 0.2))
    A, b = other.padded(4)
    X = np.array([[0.0, 0.0, 0.3]] * (N + 1))
    pv = _params(
        prob,
        X,
        (0, 0),
        eps=np.inf,
        slot_A=np.broadcast_to(A, (1, N, 4, 2)).copy(),
        slot_b=np.broadcast_to(b, (1, N, 4)).copy(),
    )
    from drmpc.agents import dual_guess

    D = np.array([[dual_guess(BODY, X[k], 0.0, other, 4)] for k in range(1, N + 1)])
    solver = CompiledSolver(prob.nlp(), SolverSpec(), labels=prob.g_labels)
    g = np.asarray(solver.g_fun(prob.join_w(X, np.zeros((N, 2)), D), pv), float).ravel()
    exact = polygon_distance(BODY.transform(X[1, :2], X[1, 2]), other)
    assert g[prob.distance_row(0, 1)] == pytest.approx(exact, abs=1e-9)
    margins = np.array([[0.11, 0.23]])
    _, _, lbg, _ = _bounds(prob, eps=np.inf, d_min=0.05, margins=margins)
    assert lbg[prob.distance_row(0, 1)] == pytest.approx(0.16)
    assert lbg[prob.distance_row(0, 2)] == pytest.approx(0.28)
    _, _, lbg, _ = _bounds(prob, eps=np.inf, d_min=0.05, margins=margins, active=np.array([[True, False]]))
    assert lbg[prob.distance_row(0, 2)] == -np.inf


def _pulled_plan(prob: LocalProblem) -> tuple[np.ndarray, tuple[float, float]]:
    """An assumed trajectory standing still at the origin and a goal 3 m away: the plan pushes against the
    compatibility rows at every stage."""
    return np.zeros((prob.shape.N + 1, 3)), (3.0, 0.0)


def _compat_excess(prob: LocalProblem, w: np.ndarray, xhat: np.ndarray, eps: float) -> float:
    X, _ = prob.unpack(w)
    return float(np.max(np.linalg.norm(X[1:, :2] - xhat[1:, :2], axis=1)) - eps)


def test_scaled_compatibility_rows_hold_in_metres_at_the_papers_scale():
    """Review B2: with gamma = 1e-4 (eps ~ 1.7e-4 m) the unscaled row ||dp||^2 <= eps^2 let IPOPT's absolute
    bound relaxation (1e-8 in m^2) through as 2.7e-5 m beyond the radius, and the 1e-6 feasibility check
    accepted it. The scaled row ||dp||^2 / eps^2 <= 1 keeps the returned plan within 1e-9 m of the radius,
    and that is what the acceptance check now measures."""
    eps = 1.7e-4
    N = 4
    prob = LocalProblem(ProblemShape(N=N, body_faces=4, slots=0, faces=3, model="exact"))
    solver = CompiledSolver(prob.nlp(), SolverSpec(), labels=prob.g_labels, warm=False)
    xhat, goal = _pulled_plan(prob)
    w0 = prob.join_w(xhat, np.zeros((N, 2)), np.zeros((N, 0)))
    # before: the same rows unscaled (inverse radius 1, bound eps^2 in m^2), IPOPT's default options
    # (measured: 2.72e-5 m beyond the radius, accepted; now: 1.7e-10 m inside it)
    pv_old = _params(prob, xhat, goal, eps=1.0)
    lbx, ubx, lbg, ubg = _bounds(prob, eps=1.0)
    rows = [i for i, lab in enumerate(prob.g_labels) if "compatibility" in lab]
    for i in rows:
        if prob.g_labels[i].endswith(".position"):
            ubg[i] = eps**2
        else:
            lbg[i], ubg[i] = -eps, eps
    old = solver.solve(x0=w0, p=pv_old, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    assert old.ok  # accepted by the 1e-6 check in the row's own units (m^2) ...
    assert _compat_excess(prob, old.w, xhat, eps) > 1e-6  # ... though it is micrometres beyond the radius
    # now: scaled rows, checked in metres
    pv = _params(prob, xhat, goal, eps=eps)
    lbx, ubx, lbg, ubg = _bounds(prob, eps=eps)
    new = solver.solve(x0=w0, p=pv, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, scaled=prob.scaled(eps, eps, None))
    assert new.ok, new.status
    assert _compat_excess(prob, new.w, xhat, eps) <= SCALED_TOL
    assert _compat_excess(prob, new.w, xhat, eps) > -1e-3 * eps  # and the rows are active: it pushed against them


def test_the_check_in_metres_rejects_a_point_beyond_the_radius():
    eps = 0.3
    N = 2
    prob = LocalProblem(ProblemShape(N=N, body_faces=4, slots=0, faces=3, model="exact"))
    scaled = prob.scaled(eps, eps, 0.5)
    assert len(scaled.rows) == 2 * N + 1
    g = np.zeros(prob.n_g)
    row = int(scaled.rows[0])
    g[row] = (1.0 + 4e-9 / eps) ** 2  # 4e-9 m beyond the radius: inside IPOPT's and the old 1e-6 tolerance
    assert scaled.excess(g)[0] == pytest.approx(4e-9, rel=1e-5)
    assert scaled.excess(g)[0] > SCALED_TOL
    # stacking shifts rows; infinite radii are not scaled rows at all
    two = ScaledRows.stack([scaled, scaled.offset(prob.n_g)])
    assert len(two.rows) == 2 * len(scaled.rows) and two.rows[-1] == scaled.rows[-1] + prob.n_g
    assert len(prob.scaled(np.inf, np.inf, None).rows) == 0


def test_search_direction_too_small_is_not_a_success():
    assert "Search_Direction_Becomes_Too_Small" not in SUCCESS_STATUSES
    assert {"Solve_Succeeded", "Solved_To_Acceptable_Level"} <= SUCCESS_STATUSES
