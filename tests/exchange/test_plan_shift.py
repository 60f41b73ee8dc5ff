"""The sets a receiver assumes for a late or lost neighbour (docs/formulation.md §4), checked on a real closed loop:
they contain the neighbour's true body, and they nest from one step to the next.

Disc growth (THEORY10 §3-§4): the set of stage k is the un-grown body at the announced pose plus the disc of
radius margins(k); a polygon lies inside it iff each of its vertices is within margins(k) of that body."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from drmpc.core import point_polygon_distance
from drmpc.exchange import AssumedPlan, reach_per_step
from drmpc.plant import Plant
from drmpc.run import DistributedTeam
from drmpc.scenario import load_scenario


@pytest.fixture(scope="module")
def loop():
    sc = replace(load_scenario("paper"), steps=16)
    team = DistributedTeam(sc)
    team.plan_initial()
    team.start()
    plant = Plant(sc)
    T = sc.steps
    x = np.array([a.start_array for a in sc.agents])
    states, announced = [x.copy()], []
    for t in range(T):
        announced.append(team.announced(t))
        res = team.step(t, x)
        x = np.array([plant.step(i, x[i], r.u)[0] for i, r in enumerate(res)])
        states.append(x.copy())
    team.close()
    return sc, team.params, np.array(states), announced


def _stage_body(plan: AssumedPlan, k: int):
    xs = plan.states[k]
    return plan.body.transform(xs[:2], xs[2])


def _inside(plan: AssumedPlan, k: int, vertices: np.ndarray, radius: float | None = None, tol: float = 1e-9) -> bool:
    """The polygon with these vertices lies in the body of stage k plus the disc ``radius`` (default its margin)."""
    E = _stage_body(plan, k)
    r = float(plan.margins[k]) if radius is None else radius
    return max(point_polygon_distance(v, E) for v in vertices) <= r + tol


def _body_at(params, i: int, x: np.ndarray) -> np.ndarray:
    return params[i].body.transform(x[:2], x[2]).vertices


def test_shift_indexes_states_and_margins_as_formulated():
    from drmpc.core import box

    N = 5
    X = np.arange(3 * (N + 1), dtype=float).reshape(N + 1, 3)
    s = np.array([0.0, 0.1, 0.25, 0.4, 0.6, 0.9])
    p = AssumedPlan("a", 4, X, s, box(0.4, 0.3))
    q = p.shifted(2, reach=1.0)
    assert q.step == 6
    assert np.array_equal(q.states, X[[2, 3, 4, 5, 5, 5]])
    # states and margins shift by n; past the horizon the margin grows by reach + s(N) - s(N-1) per step
    idx = [2, 3, 4, 5, 5, 5]
    assert np.allclose(q.margins, s[idx] + np.array([0, 0, 0, 0, 1, 2]) * (1.0 + 0.3))
    # the old e argument is accepted and ignored (the margins carry the compatibility part)
    np.testing.assert_array_equal(p.shifted(2, 0.05, 1.0).margins, q.margins)
    assert p.shifted(0, 0.05) is p
    # lost since step 4: at step 7 + k it is n = 3 + k steps on; its motion stops at stop_steps, the disturbance
    # w on its body keeps acting (default w = m1)
    n = np.arange(N + 1) + 3.0
    r = p.reachable(7, reach=1.0, m1=0.01, stop_steps=4, w=0.002)
    assert np.allclose(r.margins, 0.01 + np.minimum(n, 4) * 1.0 + n * 0.002) and np.all(r.states == X[0])
    assert r.step == 7
    assert np.allclose(p.reachable(7, reach=1.0, m1=0.01, stop_steps=4).margins, 0.01 + np.minimum(n, 4) + n * 0.01)
    assert np.allclose(p.reachable(7, reach=1.0, m1=0.01, w=0.002).margins, 0.01 + n * 1.002)
    assert reach_per_step(0.6, 1.044, 0.38, 1.5) == pytest.approx(0.6 * (1.044 + 0.38 * 1.5))


def test_shifted_sets_contain_the_true_body_and_nest(loop):
    sc, params, states, announced = loop
    T, N = len(announced), sc.horizon
    checked = 0
    for t in range(T):
        for i, a in enumerate(sc.agents):
            p = params[i]
            reach = reach_per_step(sc.dt, p.s_bar, p.rho, p.omega_max)
            P = announced[t][a.id]
            for n in range(1, 5):
                Q = P.shifted(n, reach=reach)
                Qn = P.shifted(n + 1, reach=reach)
                for k in range(1, N + 1):
                    tau = t + n + k
                    if tau <= T:  # the true body at t+n+k lies in the shifted set of stage k
                        assert _inside(Q, k, _body_at(params, i, states[tau][i])), (t, a.id, n, k)
                        checked += 1
                    if k < N:  # nesting: one more missed step, one stage less, a set inside the old one
                        assert Qn.margins[k] <= Q.margins[k + 1] + 1e-12
                        assert np.array_equal(Qn.states[k], Q.states[k + 1])
                        if t + n + 1 < T:  # and the plan that does arrive then lies inside it too: its body
                            fresh = announced[t + n + 1][a.id]  # is within Q's margin minus its own of Q's body
                            room = float(Q.margins[k + 1] - fresh.margins[k])
                            verts = _stage_body(fresh, k).vertices
                            assert _inside(Q, k + 1, verts, radius=room), (t, a.id, n, k)
    assert checked > 1000


def test_reachable_set_contains_the_true_body(loop):
    sc, params, states, announced = loop
    T, N = len(announced), sc.horizon
    for t in range(T):
        for i, a in enumerate(sc.agents):
            p = params[i]
            reach = reach_per_step(sc.dt, p.s_bar, p.rho, p.omega_max)
            m1 = sc.disturbance.position + p.rho * sc.disturbance.heading
            R = announced[t][a.id].reachable(t, reach, m1, stop_steps=None)
            for k in range(0, N + 1):
                if t + k <= T:
                    assert _inside(R, k, _body_at(params, i, states[t + k][i])), (t, a.id, k)
