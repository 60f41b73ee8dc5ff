"""Suboptimal acceptance (docs/theory.md §14): an iterate of a solve that stopped early is applied if and only if
it passes the exact check of every row (rate and hold rows included) and its cost is no greater than the
candidate's. A row broken by a little more than its tolerance, or a higher cost, is refused."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from builders import team_after_step0
from drmpc.agents import SolverPool
from drmpc.agents.check import CHECK_TOL, accept_early, check_plan
from drmpc.design import derive_params
from drmpc.report import check_iss, summarize
from drmpc.run import DistributedTeam, run
from drmpc.scenario import load_scenario
from drmpc.solve import SolveResult


@pytest.fixture(scope="module")
def at_step1():
    """paper (acceleration limits on) after one closed-loop step; agent a1's inputs of step 1 and its optimum."""
    sc = dataclasses.replace(load_scenario("paper"), steps=3)
    team, _, nxt = team_after_step0(sc)
    ag = team.agents[0]
    plans = {a.id: a.assumed_plan(1) for a in team.agents}
    measured = ag.unwrap(nxt[0])
    inp = ag.build_inputs(measured, plans)
    res = inp["solver"].solve(**inp["args"])  # no budget: the optimum
    assert res.ok, res.status
    return ag, inp, res, measured, plans


def _stopped(res: SolveResult) -> SolveResult:
    """The optimum presented as the iterate of a solve stopped at max_iter."""
    return dataclasses.replace(res, ok=False, stopped_early=True, status="Maximum_Iterations_Exceeded", extra={})


def test_a_feasible_iterate_no_dearer_than_the_candidate_is_accepted(at_step1):
    ag, inp, res, measured, plans = at_step1
    assert np.all(np.isfinite(ag.p.delta)) and np.all(np.isfinite(ag.p.junction))  # paper has limits
    ev = accept_early(ag, inp, _stopped(res), measured, plans)
    assert ev is not None and ev["kind"] == "suboptimal"
    assert ev["cost"] <= ev["candidate_cost"]
    # not a solve that stopped early, or back after the step: never
    assert accept_early(ag, inp, res, measured, plans) is None
    late = dataclasses.replace(_stopped(res), time_ms=ag.scenario.dt * 1e3 + 1.0)
    assert accept_early(ag, inp, late, measured, plans) is None


def test_a_higher_cost_is_refused(at_step1):
    """The candidate (feasible by §4) as the iterate, against a cheaper reference: refused on cost alone."""
    ag, inp, res, measured, plans = at_step1
    args = inp["args"]
    cand = dataclasses.replace(_stopped(res), w=np.array(args["x0"], float))
    assert accept_early(ag, inp, cand, measured, plans) is not None  # equal cost: accepted (<=)
    cheaper = {**inp, "args": {**args, "x0": res.w}}
    refused = dataclasses.replace(cand, extra={})
    assert accept_early(ag, cheaper, refused, measured, plans) is None
    assert "above the candidate" in refused.extra["suboptimal_refused"]


def _rows_of(ag, inp, X, U, plans, h=None, x0=None):
    return check_plan(ag, X, U, plans, inp["table"], h=ag.centre if h is None else h, rows=inp["hold_rows"], x0=x0)


@pytest.mark.parametrize("family", ["rate", "junction", "distance", "terminal", "init", "hold"])
def test_a_row_broken_by_a_little_is_refused(at_step1, family):
    """Each family: the bound moved to the plan's own value minus 3 tolerances breaks exactly that row; the
    bound at the plan's value plus nothing passes (the check is not loose, and not vacuous)."""
    ag, inp, res, measured, plans = at_step1
    prob = inp["problem"]
    X, U = prob.unpack(res.w)
    base = _rows_of(ag, inp, X, U, plans, x0=measured)
    assert base.ok, base.describe()
    p0, m0, x0 = ag.p, ag.m.copy(), measured
    rows = inp["hold_rows"]
    h = None
    try:
        if family == "rate":
            du = np.abs(np.diff(np.vstack([ag.u_prev, U]), axis=0)).max(axis=0)
            ag.p = dataclasses.replace(p0, delta=(float(du[0]), float(p0.delta[1])))
            assert _rows_of(ag, inp, X, U, plans).ok
            ag.p = dataclasses.replace(p0, delta=(float(du[0]) - 3 * CHECK_TOL, float(p0.delta[1])))
            want = "rate[k="
        elif family == "junction":
            from drmpc.design import kappa_np

            dj = np.abs(kappa_np(X[-1], ag.centre, p0.k_f, p0.ell) - U[-1])
            ag.p = dataclasses.replace(p0, junction=(float(p0.junction[0]), float(dj[1]) - 3 * CHECK_TOL))
            want = "rate_junction.omega"
        elif family == "distance":
            # the tightest active distance row of the table: raise its margin to 3 tolerances past the distance
            chk = [(k0 + 1, key) for row in inp["table"] for k0, key in enumerate(row) if key and key[0] == "o"]
            assert chk, "paper's table holds an obstacle"
            k, key = chk[0]
            from drmpc.core import polygon_distance

            d = polygon_distance(p0.body.transform(X[k, :2], X[k, 2]), ag.obstacles[key[1]])
            ag.m = m0.copy()
            ag.m[k] = d - float(ag.scenario.controller.d_min) + 3 * CHECK_TOL
            want = "avoid obstacle"
        elif family == "terminal":
            r = float(np.linalg.norm(X[-1, :2] - ag.centre))
            ag.p = dataclasses.replace(p0, beta=r - 3e-9)  # scaled row: 1e-9 m
            want = "terminal"
        elif family == "init":
            x0 = measured + np.array([0.0, 3 * CHECK_TOL, 0.0])
            want = "init"
        else:  # a hold row at the plan's hold point, 3 tolerances short
            from drmpc.design import HoldRow

            a = np.array([1.0, 0.0])
            rows = [*rows, HoldRow(a=a, c=float(a @ ag.centre) + 3 * CHECK_TOL, slack=-3 * CHECK_TOL, what="test row")]
            want = "hold["
        chk = check_plan(ag, X, U, plans, inp["table"], h=h if h is not None else ag.centre, rows=rows, x0=x0)
        assert not chk.ok and chk.worst.startswith(want), chk.describe()
        early = {**inp, "hold_rows": rows}
        st = _stopped(res)
        assert accept_early(ag, early, st, x0, plans) is None
        assert st.extra["suboptimal_refused"].startswith("worst row " + want)
    finally:
        ag.p, ag.m = p0, m0


class _IterationLimited(DistributedTeam):
    """The team with its closed-loop solves limited to ``max_iter`` iterations (the t = 0 plan is not)."""

    max_iter = 14

    def start(self) -> None:
        super().start()
        pool = SolverPool(dataclasses.replace(self.scenario.controller.solver, max_iter=self.max_iter))
        for ag in self.agents:
            ag.pool = pool


def test_a_closed_loop_with_an_iteration_limit_counts_suboptimal_steps_apart():
    """max_iter 14 stops some solves; every applied plan is a solved one, a checked iterate (status ok, event
    suboptimal, cost <= candidate) or the candidate (fallback); the applied inputs keep the rate limits; the
    summary counts suboptimal steps apart from fallbacks."""
    sc = dataclasses.replace(load_scenario("paper"), steps=8)
    log = run(sc, controller=_IterationLimited(sc))
    sub = [e for e in log.events if e.get("kind") == "suboptimal"]
    assert sub, "some early-stopped iterate passes the check"
    assert all(e["cost"] <= e["candidate_cost"] for e in sub)
    status = np.asarray(log.status).astype(str)
    ids = [a.id for a in sc.agents]
    for e in sub:
        assert status[ids.index(e["agent"]), e["step"]] == "ok"
    m = summarize(log)
    assert m["suboptimal"] == len(sub)
    assert m["fallbacks"] == int(np.sum(status == "fallback"))
    assert m["verdict"] == "safe"
    params, _ = derive_params(sc, "robust")
    du = np.abs(np.diff(np.concatenate([np.zeros((len(ids), 1, 2)), np.asarray(log.inputs)], axis=1), axis=1))
    for i, p in enumerate(params):
        assert np.all(du[i] <= np.asarray(p.delta) + 1e-6), (ids[i], du[i].max(axis=0), p.delta)
    # A1 holds on every suboptimal step by the acceptance test; those steps count as non-contracting (§14)
    iss = check_iss(log, params)
    assert iss["counts"]["solver_optimality"] == 0
    for aid in {e["agent"] for e in sub}:
        assert iss["agents"][aid]["non_contracting_steps"] >= sum(e["agent"] == aid for e in sub)
