"""The CBF safety filter on the common plant: its barrier rows hold at its own rate where its QP is feasible
(checked here from the log with the exact geometry), infeasible QPs are reported, inputs stay in U."""

from __future__ import annotations

import numpy as np
import pytest
from test_orca import check_peer_run

from drmpc.core import point_polygon_distance
from drmpc.run import CbfSettings, CbfTeam, run
from drmpc.run.baselines.common import head_velocity
from drmpc.scenario import load_scenario


def barrier_margins(log, settings: CbfSettings) -> np.ndarray:
    """For every step: the smallest ``hdot + gamma h^3`` over the pairs, obstacles and walls, from the
    recorded states and applied inputs. Obstacle barriers use the exact point-polygon distance and a central
    difference along the head-point velocity (independent of the filter's closest points)."""
    sc = log.scenario
    X, U = np.asarray(log.states), np.asarray(log.inputs)
    A, T = U.shape[0], U.shape[1]
    rho = [a.body.radius() for a in sc.agents]
    ell = [a.robot.offset for a in sc.agents]
    dmin, g, gw = sc.controller.d_min, settings.barrier_gain, settings.boundary_gain
    x0, x1, y0, y1 = sc.workspace
    out = np.full(T, np.inf)
    eps = 1e-6
    for t in range(T):
        P = X[:, t, :2]
        V = np.array([head_velocity(X[i, t, 2], U[i, t], ell[i]) for i in range(A)])
        worst = np.inf
        for i in range(A):
            for j in range(i + 1, A):
                d = P[i] - P[j]
                h = d @ d - (rho[i] + rho[j] + dmin) ** 2
                worst = min(worst, 2 * d @ (V[i] - V[j]) + g * h**3)
            for o in sc.obstacles:

                def hb(p, o=o, i=i):
                    return point_polygon_distance(p, o.polytope) ** 2 - (rho[i] + dmin) ** 2

                hdot = (hb(P[i] + eps * V[i]) - hb(P[i] - eps * V[i])) / (2 * eps)
                worst = min(worst, hdot + g * hb(P[i]) ** 3)
            for hw, rate in ((P[i, 0] - x0, V[i, 0]), (x1 - P[i, 0], -V[i, 0])):
                worst = min(worst, rate + gw * hw**3)
            for hw, rate in ((P[i, 1] - y0, V[i, 1]), (y1 - P[i, 1], -V[i, 1])):
                worst = min(worst, rate + gw * hw**3)
        out[t] = worst
    return out


@pytest.mark.parametrize("name", ["paper", "crossing"])
def test_cbf_keeps_its_barrier_rows_where_its_qp_is_feasible(name):
    sc = load_scenario(name)
    settings = CbfSettings()
    log = run(sc, method="cbf", steps=12)  # 7.2 s: through the middle, where the robots meet
    k = round(sc.dt / settings.period)
    ctrl = log.meta["controller"]
    assert ctrl["name"] == "cbf" and ctrl["substeps"] == k and ctrl["qp_solves"] == log.n_steps
    check_peer_run(log, k)
    status = np.asarray(log.status)
    feasible = np.all(status == "ok", axis=0)
    assert int(np.sum(~feasible)) == ctrl["qp_infeasible"]  # every infeasible QP is a reported fallback
    margins = barrier_margins(log, settings)
    assert feasible.any()
    assert margins[feasible].min() >= -1e-5  # hdot >= -gamma h^3 at the filter's own rate
    # the bounds of U are rows of the QP: nothing to clip beyond round-off
    assert ctrl["max_input_violation_before_clipping"] < 1e-9


def test_cbf_reports_an_infeasible_qp_and_still_commands_inside_u():
    sc = load_scenario("crossing")
    team = CbfTeam(sc)
    x = np.array([a.start_array for a in sc.agents], float)
    x[1, :2] = x[0, :2] + [0.05, 0.0]  # two discs almost on top of each other: no input separates them fast enough
    steps = team.step(0, x)
    assert [s.status for s in steps] == ["fallback"] * sc.n_agents
    assert "infeasible" in steps[0].detail
    assert team.meta()["qp_infeasible"] == 1
    for s, a in zip(steps, sc.agents, strict=True):
        assert np.all(np.isfinite(s.u)) and abs(s.u[0]) <= a.robot.v_max and abs(s.u[1]) <= a.robot.omega_max
    # back in the safe set the hard QP is feasible again (v = 0 satisfies every row there)
    ok = team.step(1, np.array([a.start_array for a in sc.agents], float))
    assert [s.status for s in ok] == ["ok"] * sc.n_agents and team.meta()["qp_infeasible"] == 1


def test_cbf_filter_is_the_nominal_command_when_nothing_is_near():
    sc = load_scenario("swap")
    team = CbfTeam(sc)
    x = np.array([[-2.8, 0.0, 0.0], [2.8, 0.0, np.pi]])
    v, ok, _ = team.filter(x)
    assert ok
    # far apart and far from the walls the barrier rows are slack; only U's bounds (0.3 m/s sideways) act
    nominal = team.nominal(x)
    np.testing.assert_allclose(v[:, 0], np.clip(nominal[:, 0], -1, 1), atol=1e-6)
