"""The hold point in the local problem (docs/formulation.md §6): h at the end of w (hold mode) or the parameter
``hold`` (strict), the terminal row centred on it, the hold rows after the terminal row, the cost reference."""

from __future__ import annotations

import numpy as np
import pytest

from drmpc.core import box
from drmpc.scenario import SolverSpec
from drmpc.solve import CompiledSolver, LocalProblem, ProblemShape

BODY = box(0.4, 0.3, center=(-0.15, 0.0))
N = 6


def _setup(free: bool, holds: int, *, hold_A=None, hold_c=None, ref=(3.0, 0.0), hold=None, weight=0.0):
    prob = LocalProblem(ProblemShape(N=N, body_faces=4, slots=1, faces=4, holds=holds, free_hold=free))
    xhat = np.zeros((N + 1, 3))
    pv = prob.param_vector(
        x0=xhat[0],
        ref=np.asarray(ref, float),
        xhat=xhat,
        ell=0.2,
        dt=0.2,
        weights=(1.0, 0.1, 0.1, 10.0),
        G=BODY.A,
        g=BODY.b,
        slot_A=np.zeros((1, N, 4, 2)),
        slot_b=np.ones((1, N, 4)),
        beta=0.1,
        hold_A=hold_A,
        hold_c=hold_c,
        hold_weight=weight,
        hold=hold,
    )
    b = prob.bounds(
        v_max=1.0,
        omega_max=1.5,
        workspace=(-10.0, 10.0, -10.0, 10.0),
        r_p=np.zeros(N + 1),
        eps_p=np.inf,
        eps_theta=np.inf,
        beta=0.1,
        d_min=0.0,
        active=np.zeros((1, N), bool),
        hold_box=(-5.0, 5.0, -5.0, 5.0),
    )
    return prob, pv, b


def test_layout_index_helpers_and_rows_after_the_terminal_row():
    prob, pv, (lbx, ubx, lbg, ubg) = _setup(True, 4)
    assert prob.h_slice == slice(prob.n_w - 2, prob.n_w)
    assert prob.g_labels[prob.terminal_row] == "terminal"
    assert prob.g_labels[prob.hold_rows] == [f"hold[{r}]" for r in range(4)]
    assert prob.n_g == prob.terminal_row + 1 + 4 + 2 * N + 2  # then the rate block (2N changes, 2 junction rows)
    assert prob.rate_row == prob.terminal_row + 1 + 4
    assert np.all(lbg[prob.hold_rows] == 0) and np.all(np.isinf(ubg[prob.hold_rows]))
    assert lbx[prob.h_slice].tolist() == [-5.0, -5.0] and ubx[prob.h_slice].tolist() == [5.0, 5.0]
    X = np.arange((N + 1) * 3, dtype=float).reshape(N + 1, 3)
    U = np.arange(N * 2, dtype=float).reshape(N, 2)
    D = np.arange(N * prob.shape.n_dual, dtype=float).reshape(N, 1, -1)
    w = prob.join_w(X, U, D, np.array([7.0, 8.0]))
    X2, U2, D2 = prob.split_w(w)
    assert np.array_equal(X2, X) and np.array_equal(U2, U) and np.array_equal(D2, D)
    assert prob.split_h(w).tolist() == [7.0, 8.0]
    lg = np.arange(prob.n_g, dtype=float)
    l0, base, slots, term = prob.split_lam_g(lg)
    assert term.tolist() == lg[prob.terminal_row :].tolist() and len(term) == 1 + 4 + 2 * N + 2
    assert np.array_equal(prob.join_lam_g(l0, base, slots, term), lg)


def test_strict_problem_has_no_hold_variable():
    prob, pv, (lbx, ubx, lbg, ubg) = _setup(False, 0, hold=np.array([0.1, 0.0]))
    assert prob.n_w == 3 + N * prob.stage_w and prob.n_g == prob.terminal_row + 1 + 2 * N + 2
    with pytest.raises(ValueError):
        prob.split_h(np.zeros(prob.n_w))
    assert prob.params.get(pv, "hold").tolist() == [0.1, 0.0]
    # the hold point defaults to the reference (the goal in the strict mode)
    _, pv2, _ = _setup(False, 0)
    assert prob.params.get(pv2, "hold").tolist() == [3.0, 0.0]


def test_terminal_row_follows_h_and_the_hold_rows_bind():
    """From rest at the origin with the reference 3 m ahead: the terminal row keeps p(N) within 0.1 of h, the
    hold row h_x <= 0.05 (written -h_x >= -0.05) caps h, and the cost's pull puts h on the row."""
    A = np.array([[-1.0, 0.0], [0.0, 0.0]])
    c = np.array([-0.05, -1.0])
    prob, pv, (lbx, ubx, lbg, ubg) = _setup(True, 2, hold_A=A, hold_c=c, weight=10.0)
    solver = CompiledSolver(prob.nlp(), SolverSpec(), labels=prob.g_labels, warm=False)
    X0 = np.zeros((N + 1, 3))
    w0 = prob.join_w(X0, np.zeros((N, 2)), np.zeros((N, 1, prob.shape.slot_vars)), np.zeros(2))
    res = solver.solve(x0=w0, p=pv, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    assert res.ok, res.status
    X, _ = prob.unpack(res.w)
    h = prob.split_h(res.w)
    assert h[0] == pytest.approx(0.05, abs=1e-5)
    assert np.linalg.norm(X[N, :2] - h) <= 0.1 + 1e-6
    assert X[N, 0] > 0.1  # pulled to the far side of the terminal disc, toward the reference


def test_inert_rows_are_met_everywhere():
    prob, pv, (lbx, ubx, lbg, ubg) = _setup(True, 4)
    solver = CompiledSolver(prob.nlp(), SolverSpec(), labels=prob.g_labels, warm=False)
    g = np.asarray(solver.g_fun(np.random.default_rng(0).normal(size=prob.n_w), pv), float).ravel()
    assert np.all(g[prob.hold_rows] == 1.0)  # 0 . h - (-1)
