"""The cost's reference point is a parameter of its own: moving it changes the cost and no constraint row, so
the terminal row stays centred on the goal (docs/formulation.md §6, §9.1)."""

from __future__ import annotations

import casadi as ca
import numpy as np

from drmpc.core import box
from drmpc.solve import LocalProblem, ProblemShape

BODY = box(0.4, 0.3, center=(-0.15, 0.0))


def test_the_reference_moves_the_cost_and_no_row():
    N, S, F = 6, 1, 4
    prob = LocalProblem(ProblemShape(N=N, body_faces=BODY.n_faces, slots=S, faces=F, model="exact"))
    rng = np.random.default_rng(0)
    xhat = np.column_stack([np.linspace(0, 2, N + 1), np.zeros(N + 1), np.zeros(N + 1)])
    goal = np.array([2.5, 0.3])

    def params(ref):
        return prob.param_vector(
            x0=xhat[0], goal=goal, xhat=xhat, ell=0.2, dt=0.6, weights=(1.0, 0.1, 0.1, 10.0), G=BODY.A, g=BODY.b,
            slot_A=rng.normal(size=(S, N, F, 2)), slot_b=np.ones((S, N, F)), eps_p=0.1, eps_theta=0.1, beta=0.5,
            ref=ref,
        )  # fmt: skip

    fg = ca.Function("fg", [prob.w, prob.p], [prob.f, prob.g])
    w = rng.normal(size=prob.n_w)
    state = rng.bit_generator.state
    p_goal = params(None)
    rng.bit_generator.state = state
    p_far = params(np.array([40.0, -7.0]))
    f0, g0 = (np.asarray(v, float).ravel() for v in fg(w, p_goal))
    f1, g1 = (np.asarray(v, float).ravel() for v in fg(w, p_far))
    assert np.array_equal(g0, g1)  # every row, the terminal one included, is independent of the reference
    assert f1[0] != f0[0]
    # ref = None is the goal: the cost then equals the one with the goal passed explicitly
    rng.bit_generator.state = state
    f2, _ = (np.asarray(v, float).ravel() for v in fg(w, params(goal)))
    assert f2[0] == f0[0]
    # and the terminal row is the goal's: ||p(N) - goal||^2 / beta^2
    XN = w[prob.x_slice(N)][:2]
    assert abs(g0[prob.terminal_row] - np.sum((XN - goal) ** 2) / 0.5**2) < 1e-12
