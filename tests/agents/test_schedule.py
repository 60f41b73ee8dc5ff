"""The team schedule (docs/formulation.md §9.1, drmpc.agents.schedule): what the planner promises, checked with
geometry of its own (core distances, hold distances), and the clock's argument (every plan end at a schedule time
within SLACK of the team's least progress, so every pair keeps D_ij; the last agent always moves on) checked on
simulated plan ends that lag and pause at random."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from drmpc.agents import ScheduleClock, plan_schedule, team_schedule, uses_schedule
from drmpc.agents.schedule import CELL, SLACK
from drmpc.core import point_polygon_distance
from drmpc.design import derive_params, hold_distance, obstacle_clearance
from drmpc.errors import ScenarioError
from drmpc.scenario import load_scenario


@pytest.fixture(scope="module")
def warehouse():
    sc = load_scenario("warehouse")
    params, _ = derive_params(sc)
    return sc, params, plan_schedule(sc, params)


def _random_scene(seed: int) -> dict:
    """Two to four robots crossing a 12 m x 8 m room with a wall and a gap, starts and goals drawn apart."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 5))
    agents, pts = [], []
    while len(agents) < n:
        side = len(agents) % 2
        s = (rng.uniform(0.8, 3.5) if side == 0 else rng.uniform(8.5, 11.2), rng.uniform(1.0, 7.0))
        g = (rng.uniform(8.5, 11.2) if side == 0 else rng.uniform(0.8, 3.5), rng.uniform(1.0, 7.0))
        if all(np.hypot(s[0] - q[0], s[1] - q[1]) > 2.4 for q, _ in pts) and all(
            np.hypot(g[0] - q[0], g[1] - q[1]) > 2.4 for _, q in pts
        ):
            pts.append((s, g))
            agents.append({"id": f"r{len(agents)}", "start": [*s, 0.0 if side == 0 else 3.1416], "goal": list(g)})
    gap = rng.uniform(2.5, 5.5)
    return {
        "name": f"rand{seed}",
        "dt": 0.2,
        "horizon": 20,
        "steps": 300,
        "workspace": [0, 12, 0, 8],
        "disturbance": {"position": 0.0016667, "heading": 0.00066667},
        "agents": agents,
        "obstacles": [
            {"id": "low", "vertices": [[5.8, -1], [6.2, -1], [6.2, gap - 1.0], [5.8, gap - 1.0]]},
            {"id": "high", "vertices": [[5.8, gap + 1.0], [6.2, gap + 1.0], [6.2, 9], [5.8, 9]]},
        ],
    }


def _check(sc, params, S) -> None:
    """Every promise of plan_schedule, in geometry of the test's own."""
    d_min = float(sc.controller.d_min)
    for q, P in zip(params, S.paths, strict=True):
        assert np.allclose(P[0], q.start[:2]) and np.allclose(P[-1], q.goal), q.id
        step = np.linalg.norm(np.diff(P[1:-1], axis=0), axis=1)
        assert np.all(step <= CELL + 1e-9), f"{q.id}: a place moves {step.max():.3f} m in one step"
        R = obstacle_clearance(q, d_min)
        for x in P[1:-1]:
            clear = min((point_polygon_distance(x, o.polytope) for o in sc.obstacles), default=np.inf)
            assert clear >= R - 0.05 - 1e-9 or np.linalg.norm(x - P[0]) < CELL or np.linalg.norm(x - P[-1]) < CELL
    # every pair D_ij apart at every pair of schedule times at most SLACK apart (between the steps too)
    T = max(len(P) for P in S.paths) + 2 * SLACK
    times = np.arange(0.0, T, 0.25)
    for i in range(len(params)):
        for j in range(i + 1, len(params)):
            D = hold_distance(params[i], params[j], d_min)
            Pi = np.array([S.at(i, t) for t in times])
            for off in np.arange(-SLACK, SLACK + 1e-9, 0.25):
                Pj = np.array([S.at(j, t + off) for t in times])
                gap = float(np.min(np.linalg.norm(Pi - Pj, axis=1)))
                assert gap >= D, f"{params[i].id}/{params[j].id} at offset {off}: {gap:.3f} < D {D:.3f}"


def test_warehouse_schedule_keeps_every_promise(warehouse):
    sc, params, S = warehouse
    assert S is not None
    _check(sc, params, S)
    # it fits the scene's step limit with room for the robots to lag
    assert S.makespan < 0.85 * sc.steps * sc.dt


@pytest.mark.parametrize("seed", range(6))
def test_random_rooms_schedules_keep_every_promise(seed):
    sc = load_scenario(_random_scene(seed))
    params, _ = derive_params(sc)
    S = plan_schedule(sc, params)
    if S is None:  # the search may find none (it is prioritised, not complete): then the rules apply
        pytest.skip("no schedule for this draw")
    _check(sc, params, S)


def test_the_planner_is_deterministic(warehouse):
    sc, params, S = warehouse
    again = plan_schedule(sc, params)
    assert again.order == S.order
    assert all(np.array_equal(a, b) for a, b in zip(again.paths, S.paths, strict=True))
    assert team_schedule(sc, params) is team_schedule(sc, params)


def _simulate(S, ids, dt, seed, steps, pause=0.15):
    """Plan ends that follow each agent's reference along its schedule (never ahead of it), at most 0.9 of the
    schedule's speed, and pause at random; every agent runs its own clock on what it sees."""
    rng = np.random.default_rng(seed)
    n = len(ids)
    clocks = [ScheduleClock(S, i, ids, dt) for i in range(n)]
    actual = np.zeros(n)  # the schedule time each plan end is at
    worst, ahead = np.inf, 0.0
    for _ in range(steps):
        leads = {ids[i]: S.at(i, actual[i]) for i in range(n)}
        taus = []
        for c in clocks:
            c.reference(leads)
            taus.append(c.tau)
            ahead = max(ahead, c.tau - min(c.team_time(), np.inf))
        for i in range(n):
            if rng.random() > pause:
                actual[i] = min(taus[i], actual[i] + 0.9 * dt / S.step)
        pos = np.array([S.at(i, actual[i]) for i in range(n)])
        for i in range(n):
            for j in range(i + 1, n):
                worst = min(worst, float(np.linalg.norm(pos[i] - pos[j])))
        if all(actual[i] >= len(S.paths[i]) - 1 for i in range(n)):
            return True, worst, ahead
    return False, worst, ahead


@pytest.mark.parametrize("seed", range(3))
def test_clocks_keep_the_team_apart_and_everyone_arrives(warehouse, seed):
    sc, params, S = warehouse
    ids = [q.id for q in params]
    D = min(hold_distance(a, b, sc.controller.d_min) for a in params for b in params if a.id != b.id)
    done, worst, ahead = _simulate(S, ids, sc.dt, seed, steps=4 * len(max(S.paths, key=len)))
    assert done, "an agent never reached the end of its schedule"
    assert worst >= D, f"two plan ends came {worst:.3f} m apart (D {D:.3f})"
    assert ahead <= SLACK + 1e-9


def test_a_clock_without_the_team_rule_would_let_pairs_meet(warehouse):
    """The test above can fail: with the team rule off (every clock at real time), the pausing plan ends fall
    out of step and two of them come closer than D_ij."""
    sc, params, S = warehouse
    ids = [q.id for q in params]
    D = min(hold_distance(a, b, sc.controller.d_min) for a in params for b in params if a.id != b.id)
    original = ScheduleClock.team_time
    try:
        ScheduleClock.team_time = lambda self: np.inf  # type: ignore[method-assign]
        _, worst, _ = _simulate(S, ids, sc.dt, 0, steps=4 * len(max(S.paths, key=len)), pause=0.4)
    finally:
        ScheduleClock.team_time = original  # type: ignore[method-assign]
    assert worst < D


def test_auto_takes_the_schedule_where_no_ring_takes_everyone():
    wh = load_scenario("warehouse")
    params, _ = derive_params(wh)
    assert uses_schedule(wh, params) is not None
    c8 = load_scenario("circle8")
    params8, _ = derive_params(c8)
    assert uses_schedule(c8, params8) is None  # the team roundabout takes every robot: the ring
    off = dataclasses.replace(wh, controller=dataclasses.replace(wh.controller, schedule="off"))
    assert uses_schedule(off, params) is None


def test_schedule_field_is_read_and_checked():
    doc = _random_scene(0)
    doc["controller"] = {"schedule": False}
    assert load_scenario(doc).controller.schedule == "off"
    doc["controller"] = {"schedule": "sometimes"}
    with pytest.raises(ScenarioError, match="controller.schedule"):
        load_scenario(doc)


def test_an_agent_off_its_schedule_is_not_waited_for(warehouse):
    """An agent that left the schedule (a new goal) holds the team only AWAY_STEPS steps: then the clocks go on."""
    from drmpc.agents.schedule import AWAY_STEPS

    sc, params, S = warehouse
    ids = [q.id for q in params]
    clock = ScheduleClock(S, 0, ids, sc.dt)
    gone = S.order[-1]
    start = S.at(gone, 0.0)
    away = start + np.array([0.0, 3.0]) if start[1] < 6 else start - np.array([0.0, 3.0])
    taus = []
    for step in range(AWAY_STEPS + 40):
        leads = {q: S.at(i, clock.progress[i] + 1.0) for i, q in enumerate(ids) if i != gone}
        leads[ids[gone]] = away
        clock.reference(leads)
        taus.append(clock.tau)
        if step < AWAY_STEPS - 1:
            assert not clock.left[gone]
    assert clock.left[gone]
    assert taus[-1] > taus[AWAY_STEPS] + 5  # the clock moves on without the agent that left


@pytest.mark.parametrize("name", ["corridor", "lcorridor_wide"])
def test_meetings_in_a_lane_need_the_keep_right_search_and_it_keeps_every_promise(name):
    """A corridor with a bay, an L corridor 4 m wide: with the earliest paths (both down the middle) no order
    leaves the other robot room; keeping right, with the first one held at its start a while, does."""
    from pathlib import Path

    import drmpc.agents.schedule as schedule

    path = Path(__file__).resolve().parents[2] / "benchmarks" / "outsider" / f"{name}.yaml"
    sc = load_scenario(name if name == "corridor" else path)
    params, _ = derive_params(sc)
    S = plan_schedule(sc, params)
    assert S is not None and S.makespan < sc.steps * sc.dt
    _check(sc, params, S)
    plain = schedule.RIGHT_COST
    try:  # the keep-right passes switched off (no cost, no delays): no schedule
        schedule.RIGHT_COST, schedule.DELAYS = 0.0, ()
        assert plan_schedule(sc, params) is None
    finally:
        schedule.RIGHT_COST, schedule.DELAYS = plain, (10, 20, 40)


def test_another_process_computes_the_same_schedule(warehouse):
    """Every agent process plans the schedule itself (distributed runtime): a fresh interpreter with another
    hash seed gets the same order and the same places, bit for bit."""
    import hashlib
    import os
    import subprocess
    import sys

    sc, params, S = warehouse
    code = (
        "import hashlib, numpy as np\n"
        "from drmpc.scenario import load_scenario\n"
        "from drmpc.design import derive_params\n"
        "from drmpc.agents import plan_schedule\n"
        "sc = load_scenario('warehouse'); p, _ = derive_params(sc); S = plan_schedule(sc, p)\n"
        "print(S.order, hashlib.sha256(b''.join(np.ascontiguousarray(P).tobytes() for P in S.paths)).hexdigest())\n"
    )
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env).stdout
    mine = hashlib.sha256(b"".join(np.ascontiguousarray(P).tobytes() for P in S.paths)).hexdigest()
    assert out.split()[-1] == mine and str(S.order) in out
