"""Acceleration limits in closed loop (docs/theory.md §13): every applied input change within Delta, with and
without a run of fallbacks longer than the horizon (the candidate's junction and the kappa chain), safe."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from drmpc.core import inputs_from_states
from drmpc.design import derive_params, plan_rate_excess
from drmpc.report import metrics
from drmpc.run import run
from drmpc.scenario import load_scenario

SC = load_scenario("paper")


def _changes(log) -> np.ndarray:
    U = np.asarray(log.inputs, float)
    return np.abs(np.diff(np.concatenate([np.zeros((U.shape[0], 1, 2)), U], axis=1), axis=1))


def test_paper_declares_limits_that_every_condition_accepts():
    rb = SC.agents[0].robot
    assert rb.a_max is not None and rb.alpha_max is not None and SC.controller.weights.rate != (0.0, 0.0)
    params, rep = derive_params(SC)
    assert rep.all_pass and any(c.id == "8" for c in rep.conditions)
    assert params[0].delta == pytest.approx((rb.a_max * SC.dt, rb.alpha_max * SC.dt))


@pytest.mark.parametrize(
    "failures",
    [{}, {"a2": set(range(2, 17))}],
    ids=["no-failures", "a2-falls-back-15-steps-in-a-row"],
)
def test_applied_inputs_stay_within_the_limits(failures):
    sc = replace(SC, steps=18)
    log = run(sc, failures=failures)
    s = metrics.summarize(log)
    assert s["verdict"] == "safe" and s["collisions"] == 0 and s["safe_distance_violations"] == 0
    assert s["fallbacks"] == sum(len(v) for v in failures.values())
    assert not [e for e in log.events if "fallback_infeasible" in str(e.get("detail", ""))]
    assert s["input_rate_violations"] == 0
    delta = np.array([[a.robot.a_max, a.robot.alpha_max] for a in sc.agents]) * sc.dt
    du = _changes(log)
    assert np.all(du <= delta[:, None, :] + 1e-6), float(np.max(du - delta[:, None, :]))
    # the limits bind (otherwise the test would prove nothing): v starts from rest at its limit
    assert np.max(du[..., 0]) >= delta[0, 0] - 1e-6
    assert s["max_input_change"]["v"] == pytest.approx(float(np.max(du[..., 0])))
    # every applied plan, solved or fallback, meets its rate rows from the input applied before it, junction
    # included (the candidate's own junction is condition 8's chain bound)
    params, _ = derive_params(sc)
    for i, p in enumerate(params):
        for t in range(log.n_steps):
            X = np.asarray(log.plans[i, t], float)
            U = inputs_from_states(p.model, X, p.ell, sc.dt)
            u_prev = np.asarray(log.inputs[i, t - 1], float) if t else np.zeros(2)
            ex = plan_rate_excess(U, X[-1], p.goal, p.k_f, p.ell, np.array(p.delta), np.array(p.junction), u_prev)
            assert ex <= 1e-6, (p.id, t, ex)


def test_the_count_sees_a_violation():
    sc = replace(SC, steps=3)
    log = run(sc)
    assert metrics.input_rate_violations(log)["count"] == 0
    U = np.asarray(log.inputs, float)
    U[0, 1, 1] = U[0, 0, 1] + 2.0 * sc.agents[0].robot.alpha_max * sc.dt  # one change of omega twice the limit
    log.inputs = U
    assert metrics.input_rate_violations(log)["count"] == 2  # into the jump and out of it
