"""The rate block of the local problem: rows after the terminal row, bounds +-Delta and the junction, the
multipliers' tail, and a solve that honours the limits from the previously applied input."""

from __future__ import annotations

import numpy as np

from drmpc.core import box
from drmpc.design import kappa_np
from drmpc.scenario import SolverSpec
from drmpc.solve import CompiledSolver, LocalProblem, ProblemShape

BODY = box(0.4, 0.3, center=(-0.15, 0.0))
ELL, DT, K_F = 0.2, 0.6, 0.3


def _problem(N: int = 8) -> LocalProblem:
    return LocalProblem(ProblemShape(N=N, body_faces=4, slots=1, faces=4, model="exact"))


def _solve(prob, u_prev, delta, junction, goal=(2.0, 0.5), rate=(0.5, 0.5, 0.5, 0.5, K_F), beta=0.4):
    sh = prob.shape
    N = sh.N
    x0 = np.zeros(3)
    pv = prob.param_vector(
        x0=x0, goal=np.asarray(goal, float), xhat=np.zeros((N + 1, 3)), ell=ELL, dt=DT,
        weights=(1.0, 0.1, 0.1, 10.0), G=BODY.A, g=BODY.b, slot_A=np.zeros((1, N, 4, 2)),
        slot_b=np.ones((1, N, 4)), u_prev=u_prev, rate=rate, beta=beta,
    )  # fmt: skip
    lbx, ubx, lbg, ubg = prob.bounds(
        v_max=1.0, omega_max=1.5, workspace=(-100.0, 100.0, -100.0, 100.0), r_p=np.zeros(N + 1), eps_p=np.inf,
        eps_theta=np.inf, beta=beta, d_min=0.0, active=np.zeros((1, N), bool), rate_limit=delta, junction=junction,
    )  # fmt: skip
    X0 = np.zeros((N + 1, 3))
    w0 = prob.join_w(X0, np.zeros((N, 2)), np.zeros((N, 1, sh.slot_vars)))
    sol = CompiledSolver(prob.nlp(), SolverSpec(), labels=prob.g_labels, warm=False)
    return sol.solve(x0=w0, p=pv, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg), pv


def test_the_rate_rows_come_after_the_terminal_row_and_the_tail_round_trips():
    prob = _problem()
    N = prob.shape.N
    assert prob.g_labels[prob.terminal_row] == "terminal"
    assert prob.g_labels[prob.rate_row : prob.rate_row + 2] == ["rate[k=0].v", "rate[k=0].omega"]
    assert prob.g_labels[-2:] == ["rate_junction.v", "rate_junction.omega"]
    assert prob.n_g == prob.rate_row + 2 * N + 2
    lg = np.arange(prob.n_g, dtype=float)
    parts = prob.split_lam_g(lg)
    assert len(parts[3]) == 1 + 2 * N + 2
    np.testing.assert_array_equal(prob.join_lam_g(*parts), lg)
    _, _, lbg, ubg = prob.bounds(
        v_max=1.0, omega_max=1.5, workspace=(-9.0, 9.0, -9.0, 9.0), r_p=np.zeros(N + 1), eps_p=np.inf,
        eps_theta=np.inf, beta=0.5, d_min=0.0, active=np.ones((1, N), bool), rate_limit=(0.3, 0.4),
        junction=(0.2, 0.1),
    )  # fmt: skip
    np.testing.assert_array_equal(ubg[prob.rate_row : prob.rate_row + 2 * N], np.tile([0.3, 0.4], N))
    np.testing.assert_array_equal(lbg[-2:], [-0.2, -0.1])
    assert ubg[prob.terminal_row] < 1.0 and lbg[prob.terminal_row] == -np.inf
    # no limits: the rows are off
    _, _, lbg, ubg = prob.bounds(
        v_max=1.0, omega_max=1.5, workspace=(-9.0, 9.0, -9.0, 9.0), r_p=np.zeros(N + 1), eps_p=np.inf,
        eps_theta=np.inf, beta=None, d_min=0.0, active=np.ones((1, N), bool),
    )  # fmt: skip
    assert np.all(np.isinf(ubg[prob.rate_row :])) and np.all(np.isinf(lbg[prob.rate_row :]))


def test_a_solve_honours_the_limits_from_the_previous_input_and_the_junction():
    prob = _problem()
    delta, junction = np.array([0.25, 0.3]), np.array([0.2, 0.2])
    u_prev = np.array([0.6, -0.6])
    res, _ = _solve(prob, u_prev, delta, junction)
    assert res.ok, res.status
    X, U = prob.unpack(res.w)
    du = np.abs(np.diff(np.vstack([u_prev, U]), axis=0))
    assert np.all(du <= delta + 1e-6), du
    assert np.all(np.abs(kappa_np(X[-1], np.array([2.0, 0.5]), K_F, ELL) - U[-1]) <= junction + 1e-6)
    assert np.linalg.norm(X[-1, :2] - [2.0, 0.5]) <= 0.4 + 1e-9
    # without the limits the optimiser jumps further than Delta from the same u_prev
    res2, _ = _solve(prob, u_prev, (np.inf, np.inf), (np.inf, np.inf), rate=(0.0, 0.0, 0.0, 0.0, K_F))
    U2 = prob.unpack(res2.w)[1]
    assert np.max(np.abs(np.diff(np.vstack([u_prev, U2]), axis=0)) - delta) > 0.05
