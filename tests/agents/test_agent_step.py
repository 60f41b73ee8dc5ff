"""One agent step: headings unwrapped at the entry, the fallback checked in exact geometry, both models."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from builders import make_scenario, team_after_step0
from drmpc.agents import Agent, SolverPool
from drmpc.core import step_np
from drmpc.design import derive_params


def _team_after_step0():
    sc = make_scenario()
    return (sc, *team_after_step0(sc))


@pytest.fixture(scope="module")
def two_teams():
    return _team_after_step0(), _team_after_step0()


def test_a_heading_wrapped_by_2pi_is_the_same_pose(two_teams):
    """Before: theta + 2 pi broke the heading compatibility row (fallbacks). Now it is unwrapped to the branch
    of the assumed heading, and the step is the one of the unwrapped state."""
    (sc, team, r0, nxt), (_, twin, _, _) = two_teams
    wrapped = nxt.copy()
    wrapped[:, 2] += np.array([2, -2, 4, 0]) * np.pi
    a = team.step(1, nxt)
    b = twin.step(1, wrapped)
    for ra, rb in zip(a, b, strict=True):
        assert ra.status == rb.status == "ok", rb.detail
        np.testing.assert_allclose(rb.u, ra.u, atol=1e-6)
        np.testing.assert_allclose(rb.X[0], ra.X[0], atol=1e-12)  # the plan starts on the assumed branch
    ag = team.agents[0]
    x = ag.unwrap(np.array([0.0, 0.0, ag.Xhat[0, 2] + 2 * np.pi + 0.1]))
    assert x[2] == pytest.approx(ag.Xhat[0, 2] + 0.1, abs=1e-12)
    same = np.array([0.0, 0.0, ag.Xhat[0, 2] - 0.3])
    assert ag.unwrap(same)[2] == same[2]  # bit for bit when already on the branch


def test_fallback_is_checked_in_exact_geometry():
    sc, team, r0, nxt = _team_after_step0()
    team.agents[0].force_failure({1})
    team.agents[1].force_failure({1})
    far = nxt.copy()
    far[1, :2] += 0.3  # agent a2 measured far outside its tube: its candidate cannot be compatible
    r1 = team.step(1, far)
    # a1: the shifted candidate is feasible for the problem it replaces, as the theory says
    chk = r1[0].extra["fallback_check"]
    assert r1[0].status == "fallback" and chk["ok"] and chk["rows"] > 0
    assert r1[0].detail == "injected failure"
    # a2: still applied (nothing better), but reported with the worst row
    chk = r1[1].extra["fallback_check"]
    assert r1[1].status == "fallback" and not chk["ok"]
    assert "compatibility" in chk["worst"] and chk["violation"] > 0.1
    assert "fallback_infeasible" in r1[1].detail and chk["worst"] in r1[1].detail
    assert r1[1].extra["events"][0]["kind"] == "fallback_infeasible"
    np.testing.assert_array_equal(r1[1].u, r0[1].U[1])
    assert all(r.status == "ok" and "fallback_check" not in r.extra for r in r1[2:])


@pytest.mark.parametrize("model", ["exact", "euler"])
def test_the_agent_predicts_with_its_model(model):
    sc = make_scenario()
    params, _ = derive_params(sc, "robust")
    params = [dataclasses.replace(p, model=model) for p in params]
    pool = SolverPool(sc.controller.solver)
    ag = Agent(sc, params, 0, pool)
    assert ag.model == model and ag.full_shape.model == model
    X = np.repeat(params[0].start[None], sc.horizon + 1, axis=0)
    U = np.tile([0.5, 0.4], (sc.horizon, 1))
    ag.initialise(X, U)
    Xc, Uc = ag.candidate(params[0].start)
    for k in range(sc.horizon):
        np.testing.assert_array_equal(Xc[k + 1], step_np(model, Xc[k], Uc[k], params[0].ell, sc.dt))
    other = "euler" if model == "exact" else "exact"
    assert not np.allclose(Xc[-1], _rollout(other, params[0].start, Uc, params[0].ell, sc.dt))


def _rollout(model: str, x0: np.ndarray, U: np.ndarray, ell: float, dt: float) -> np.ndarray:
    x = np.asarray(x0, float)
    for u in U:
        x = step_np(model, x, u, ell, dt)
    return x
