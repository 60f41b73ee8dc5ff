"""The solve budget in the compiled solver: a budget the solve cannot meet stops it and the result is not ok;
no budget and a generous one leave the answer unchanged (the budget never depends on timing here: 1e-6 s is
shorter than any IPOPT call, 1e3 s longer than any)."""

from __future__ import annotations

import casadi as ca
import numpy as np

from drmpc.scenario import SolverSpec
from drmpc.solve import CompiledSolver


def rosenbrock() -> CompiledSolver:
    x = ca.SX.sym("x", 2)
    p = ca.SX.sym("p", 1)
    nlp = {"x": x, "p": p, "f": (p[0] - x[0]) ** 2 + 100 * (x[1] - x[0] ** 2) ** 2, "g": x[0] + x[1]}
    return CompiledSolver(nlp, SolverSpec(), labels=["sum"], warm=False)


ARGS = dict(
    x0=np.array([-1.0, 1.0]),
    p=np.array([1.0]),
    lbx=-np.inf * np.ones(2),
    ubx=np.inf * np.ones(2),
    lbg=np.array([-10.0]),
    ubg=np.array([10.0]),
)


def test_a_tiny_budget_stops_the_solve_and_it_is_not_ok():
    s = rosenbrock()
    res = s.solve(**ARGS, budget=1e-6)
    assert not res.ok and res.over_budget
    assert res.status.startswith("solve_budget:") and "Maximum_WallTime_Exceeded" in res.status


def test_no_budget_and_a_generous_budget_give_the_same_answer():
    s = rosenbrock()
    free = s.solve(**ARGS)
    roomy = s.solve(**ARGS, budget=1e3)
    assert free.ok and roomy.ok and not free.over_budget and not roomy.over_budget
    assert np.array_equal(free.w, roomy.w) and free.iterations == roomy.iterations
    np.testing.assert_allclose(free.w, [1.0, 1.0], atol=1e-6)
    # the budgeted nlpsol is built once per budget and kept; the plain one is untouched
    assert s.solve(**ARGS, budget=1e-6).over_budget and s.solve(**ARGS).ok
