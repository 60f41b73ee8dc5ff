"""Hold mode in closed loop (docs/theory.md §8): far goals, adversarial disturbance inside W; with routing where
the robots meet (yielding, a roundabout: docs/formulation.md §9.1).

At every step and for every agent the shifted candidate is checked with exact geometry, independently of the
optimiser and of the slot culling: every stage against every obstacle and every neighbour's announced plan
(disc margins on d_min), the terminal row about the announced hold point, the hold box, and the invariant H of
the announced hold points (pairs D_ij apart, R_obs from every obstacle). The run must need no fallback, and
its continuous-time verdict (drmpc.report.summarize) must be SAFE.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from builders import ROBOT
from drmpc.agents import Agent, passage_steps
from drmpc.agents.schedule import CELL
from drmpc.core import point_polygon_distance, polygon_distance, stagewise
from drmpc.design import hold_box, hold_distance, obstacle_clearance, terminal_contraction
from drmpc.report import summarize
from drmpc.run import prepare, run
from drmpc.scenario import (
    AgentSpec,
    ControllerSpec,
    DisturbanceSpec,
    ObstacleSpec,
    PlantSpec,
    Scenario,
    TerminalSpec,
)


def _scene(
    agents, obstacles, steps, workspace=(-8.0, 8.0, -8.0, 8.0), mode="auto", route="off", schedule="auto"
) -> Scenario:
    return Scenario(
        name="hold-far",
        dt=0.2,
        horizon=20,
        steps=steps,
        seed=3,
        workspace=workspace,
        disturbance=DisturbanceSpec(position=0.0016667, heading=0.00066667),
        robot=ROBOT,
        agents=tuple(AgentSpec(id=i, start=s, goal=g, robot=ROBOT) for i, s, g in agents),
        obstacles=tuple(ObstacleSpec(id=o, vertices=v) for o, v in obstacles),
        plant=PlantSpec(draw="adversarial"),
        # no wall-clock budget: these runs assert feasibility (0 fallbacks), which must not depend on the load;
        # route: off unless a test asks (the meetings' rules resolve symmetric crossings, which without them
        # stall at hold-disc spacing, where IPOPT reaches its iteration limit: a safe fallback, not 0 of them)
        controller=ControllerSpec(terminal=TerminalSpec(mode=mode), solve_budget=None, route=route, schedule=schedule),
    )


PILLAR = ("pillar", ((2.5, 1.0), (3.5, 1.0), (3.5, 2.0), (2.5, 2.0)))


def _check_candidate(ag: Agent, measured: np.ndarray, plans: dict, out: list) -> None:
    """The candidate of this step in exact geometry; appends the worst slack (>= -1e-6 expected) and what."""
    inp = ag.build_inputs(ag.unwrap(measured), plans)
    X, U = inp["candidate"]
    p, N = ag.p, ag.N
    sc = ag.scenario
    d_min = sc.controller.d_min
    worst = [(np.inf, "")]

    def note(v: float, what: str) -> None:
        if v < worst[0][0]:
            worst[0] = (v, what)

    m = stagewise(p.m, N)
    for k in range(1, N + 1):
        E = p.body.transform(X[k, :2], X[k, 2])
        for o in sc.obstacles:
            note(polygon_distance(E, o.polytope) - d_min - m[k], f"obstacle {o.id} k={k}")
        for j in ag.neighbours:
            plan = plans[ag.all[j].id]
            s = stagewise(plan.margins, N)
            Ej = plan.body.transform(plan.states[k, :2], plan.states[k, 2])
            note(polygon_distance(E, Ej) - d_min - m[k] - s[k], f"agent {plan.agent_id} k={k}")
    note(p.beta - float(np.linalg.norm(X[N, :2] - ag.h)), "terminal")
    x0, x1, y0, y1 = hold_box(p, sc.workspace)
    note(min(ag.h[0] - x0, x1 - ag.h[0], ag.h[1] - y0, y1 - ag.h[1]), "hold box")
    for o in sc.obstacles:
        note(point_polygon_distance(ag.h, o.polytope) - obstacle_clearance(p, d_min), f"hold vs {o.id}")
    for j in ag.neighbours:
        hj = plans[ag.all[j].id].hold_point
        note(float(np.linalg.norm(ag.h - hj)) - hold_distance(p, ag.all[j], d_min), f"hold vs {ag.all[j].id}")
    for k in range(N):
        note(p.v_max - abs(U[k, 0]), "v")
        note(p.omega_max - abs(U[k, 1]), "omega")
    pair_rows = sum(1 for r in inp["hold_rows"] if r.what.startswith("agent"))
    out.append((ag.id, worst[0][0], worst[0][1], pair_rows))


def _run_checked(sc: Scenario, monkeypatch: pytest.MonkeyPatch) -> tuple[dict, list, object]:
    seen: list = []
    original = Agent.step

    def checked(self, t, measured, plans):
        _check_candidate(self, measured, plans, seen)
        return original(self, t, measured, plans)

    monkeypatch.setattr(Agent, "step", checked)
    ctrl = prepare(sc)
    log = run(sc, controller=ctrl)
    return summarize(log), seen, ctrl


def _assert_hold_run(summary: dict, seen: list, ctrl) -> None:
    assert all(p.mode == "hold" for p in ctrl.params)
    assert ctrl.init.method == "stationary"
    assert summary["verdict"] == "safe"
    assert summary["fallbacks"] == 0
    bad = [s for s in seen if s[1] < -1e-6]
    assert not bad, bad[:5]


@pytest.mark.parametrize("schedule", ["off", "auto"])
def test_two_robots_with_goals_12_m_away_hold_mode_safe_without_fallbacks(monkeypatch, schedule):
    sc = _scene(
        [("a", (-6.0, 0.0, 0.0), (6.0, 0.0)), ("b", (0.0, -6.0, 1.5708), (0.0, 6.0))],
        [PILLAR],
        steps=90,
        route="on",
        schedule=schedule,
    )
    summary, seen, ctrl = _run_checked(sc, monkeypatch)
    _assert_hold_run(summary, seen, ctrl)
    # progress is measured, not proven: after 18 s a (first in the list) is within 1 m of its goal 12 m away
    # (the tail runs at 0.8 v_max), b, which gave way to it at the crossing, has covered over 4 of its 12 m
    a, b = ctrl.agents
    assert np.linalg.norm(a.Xhat[0, :2] - a.p.goal) < 1.0, a.Xhat[0]
    assert np.linalg.norm(b.Xhat[0, :2] - b.p.goal) < 8.0, b.Xhat[0]
    assert a.router is not None and b.router is not None
    if schedule == "off":  # the rules: b yields to a
        assert b.router.yields >= 1 and a.router.yields == 0
    else:  # the team schedule (no roundabout takes both): a first, b waits its turn, no rule acts
        assert a.router.clock is not None and b.router.clock is not None
        S = a.router.clock.schedule
        first, later = (S.paths[k] for k in S.order)  # the one planned second gives way: it takes longer than
        trip = [float(np.abs(P[-1] - P[0]).sum()) / CELL for P in (first, later)]  # a straight trip
        assert len(first) - 1 <= np.ceil(trip[0]) + 1 and len(later) - 1 > np.ceil(trip[1]) + 1
        assert a.router.yields == b.router.yields == 0


def test_four_robot_crossing_with_far_goals_hold_mode_safe_without_fallbacks(monkeypatch):
    agents = [
        ("e", (-6.0, 0.0, 0.0), (6.0, 0.3)),
        ("w", (6.0, 0.0, 3.1416), (-6.0, -0.3)),
        ("n", (0.0, 6.0, -1.5708), (0.3, -6.0)),
        ("s", (0.0, -6.0, 1.5708), (-0.3, 6.0)),
    ]
    sc = _scene(agents, [], steps=110, route="on")
    summary, seen, ctrl = _run_checked(sc, monkeypatch)
    _assert_hold_run(summary, seen, ctrl)
    # the four meet at the centre: they take the roundabout and all arrive (without the rules: a 4-way stall)
    for ag in ctrl.agents:
        assert ag.router is not None and ag.router.hubs >= 1
        assert np.linalg.norm(ag.Xhat[0, :2] - ag.p.goal) < 0.1, (ag.id, ag.Xhat[0])
    # the hold points really interact: at some steps neighbour hold rows survived the culling
    assert max(s[3] for s in seen) >= 1


def test_strict_agents_announce_their_goal_and_hold_agents_their_hold_point():
    sc = _scene([("a", (-6.0, 0.0, 0.0), (6.0, 0.0))], [], steps=3)
    ctrl = prepare(sc)
    ctrl.start()
    plan = ctrl.agents[0].assumed_plan(0)
    assert np.allclose(plan.hold_point, [-6.0, 0.0])
    near = replace(sc, agents=(AgentSpec(id="a", start=(-1.0, 0.0, 0.0), goal=(0.5, 0.0), robot=ROBOT),))
    ctrl = prepare(near)
    assert ctrl.params[0].mode == "strict"
    ctrl.start()
    assert np.allclose(ctrl.agents[0].assumed_plan(0).hold_point, [0.5, 0.0])
    ctrl.close()


def test_a_run_of_fallbacks_comes_to_rest_in_the_hold_disc(monkeypatch):
    """docs/theory.md §8: after a run of fallbacks (forced from step 15 to the end) the robot applies kappa_h about
    its announced hold point, which it never leaves by more than beta + d; every fallback's candidate is
    feasible in exact geometry, and the run stays SAFE (the neighbour keeps solving around it)."""
    sc = _scene([("a", (-6.0, 0.0, 0.0), (6.0, 0.0)), ("b", (-3.0, -3.0, 0.7854), (3.0, 3.0))], [PILLAR], steps=60)
    seen: list = []
    original = Agent.step

    def checked(self, t, measured, plans):
        _check_candidate(self, measured, plans, seen)
        return original(self, t, measured, plans)

    monkeypatch.setattr(Agent, "step", checked)
    ctrl = prepare(sc)
    log = run(sc, controller=ctrl, failures={"a": set(range(15, 60))})
    summary = summarize(log)
    assert summary["verdict"] == "safe"
    assert not [s for s in seen if s[1] < -1e-6]
    a = ctrl.agents[0]
    d = float(a.p.tube.d_p[-1])
    states = np.asarray(log.states, float)
    held = np.linalg.norm(states[0, 15 + sc.horizon :, :2] - a.h, axis=1)
    assert held.size and np.all(held <= a.p.beta + d + 1e-9), held.max()
    # and it has stopped: about h, e+ = (I - dt k_f S) e + w with ||S|| <= 1 and ||e+|| <= rho_kappa ||e|| + gamma,
    # so once the start has died out ||e|| <= gamma / (1 - rho_kappa) and a step moves at most
    # dt k_f gamma / (1 - rho_kappa) + gamma (3.4 mm here; an adversarial w keeps it circling that close);
    # 0.1 mm for what is left of the start (rho_kappa^25 of beta: 1e-7 m)
    g = sc.disturbance.position
    rho = terminal_contraction(a.p.model, sc.dt, a.p.k_f, a.p.ell, a.p.omega_max, a.p.beta + d)
    bound = sc.dt * a.p.k_f * g / (1.0 - rho) + g + 1e-4
    step_len = np.linalg.norm(np.diff(states[0, -5:, :2], axis=0), axis=1)
    assert np.all(step_len <= bound), (step_len, bound)


#: two rooms joined by a 1.2 m door in a 0.3 m wall: narrower than two hold radii R_obs (docs/formulation.md §9.2)
DOOR_WALLS = [
    ("wall_low", ((4.85, 0.0), (5.15, 0.0), (5.15, 2.4), (4.85, 2.4))),
    ("wall_high", ((4.85, 3.6), (5.15, 3.6), (5.15, 6.0), (4.85, 6.0))),
]


def _door_swap(steps: int) -> Scenario:
    """Two robots swapping rooms through the 1.2 m door of DOOR_WALLS (route rules on)."""
    return _scene(
        [("a1", (1.5, 2.0, 0.0), (8.5, 4.0)), ("a2", (8.5, 2.0, 3.1416), (1.5, 4.0))],
        DOOR_WALLS,
        steps=steps,
        workspace=(0.0, 10.0, 0.0, 6.0),
        route="on",
    )


@pytest.mark.slow
def test_a_door_narrower_than_two_hold_radii_is_crossed_by_passage_steps(monkeypatch):
    """formulation §9.2, theory.md §15: two robots swap rooms through a door no hold disc fits in (2 R_obs > 1.2 m),
    adversarial disturbance inside W. Each crosses in a passage step (its plan's end jumps the door, no
    compatibility row) while the other keeps its candidate; every candidate of every step — the one after a
    passage step included — is feasible in exact geometry (the hold points D_ij apart and R_obs from the walls),
    the continuous-time verdict SAFE, and both reach their goals."""
    sc = _door_swap(170)
    jumps: list = []
    original = passage_steps.solo_step

    def solo(self, t, measured, plans, q):
        out = original(self, t, measured, plans, q)
        own = plans[self.id]
        dev = np.linalg.norm(out.X[1:, :2] - own.states[1:, :2], axis=1)
        jumps.append((self.id, t, out.status, float(np.max(dev - self.eps_p[1:]))))
        return out

    monkeypatch.setattr(passage_steps, "solo_step", solo)
    summary, seen, ctrl = _run_checked(sc, monkeypatch)
    # not _assert_hold_run: IPOPT may stop at its iteration limit while a robot waits at the door (measured: one
    # such solve in this run); its fallback is the candidate, checked feasible with every other one below
    assert all(p.mode == "hold" for p in ctrl.params) and ctrl.init.method == "stationary"
    assert summary["verdict"] == "safe" and summary["collisions"] == 0
    bad = [s for s in seen if s[1] < -1e-6]
    assert not bad, bad[:5]
    R = ctrl.agents[0].R_obs
    assert 2 * R > 1.2  # no hold point fits in the door
    # each robot jumped once, and the jump really left its announced sets (the others had to keep still)
    assert sorted(j[0] for j in jumps if j[2] == "ok") == ["a1", "a2"], jumps
    assert all(j[3] > 0.1 for j in jumps if j[2] == "ok"), jumps
    # the run's metrics count them, and the neighbours' kept candidates apart from the fallbacks
    assert summary["passages"] == sum(1 for j in jumps if j[2] == "ok")
    assert summary["kept"] >= summary["passages"]
    for ag in ctrl.agents:
        assert np.linalg.norm(ag.Xhat[0, :2] - ag.p.goal) < 0.1, (ag.id, ag.Xhat[0])


@pytest.mark.slow
def test_a_door_swap_of_two_different_robots_keeps_every_candidate_feasible(monkeypatch):
    """theory.md §15 (b) for a mixed pair: a large and a small robot swap through the 1.2 m door; the pair's extra
    solo margin x_ij is > 0 at some stage (0 for one kind), both cross by a passage step, every candidate of every
    step is feasible in exact geometry and both arrive. This run does not show that x_ij is needed (measured: it
    also passes with x_ij = 0; the solo plans keep more than the margin here): the inequality x_ij closes is
    checked in tests/agents/test_passage.py."""
    from drmpc.agents.passage import solo_extra
    from drmpc.core import box

    small = replace(ROBOT, footprint=tuple(map(tuple, box(0.3, 0.2, (-0.1, 0.0)).vertices)), v_max=0.6)
    sc = _door_swap(200)
    sc = replace(sc, agents=(sc.agents[0], replace(sc.agents[1], robot=small)))
    jumps: list = []
    original = passage_steps.solo_step

    def solo(self, t, measured, plans, q):
        out = original(self, t, measured, plans, q)
        jumps.append((self.id, out.status))
        return out

    monkeypatch.setattr(passage_steps, "solo_step", solo)
    summary, seen, ctrl = _run_checked(sc, monkeypatch)
    assert sorted(j[0] for j in jumps if j[1] == "ok") == ["a1", "a2"], jumps
    a1, a2 = ctrl.params
    assert max(float(np.max(solo_extra(a1, a2))), float(np.max(solo_extra(a2, a1)))) > 1e-4
    assert summary["verdict"] == "safe" and summary["collisions"] == 0
    bad = [s for s in seen if s[1] < -1e-6]
    assert not bad, bad[:5]
    for ag in ctrl.agents:
        assert np.linalg.norm(ag.Xhat[0, :2] - ag.p.goal) < 0.1, (ag.id, ag.Xhat[0])
