"""The team schedule (docs/formulation.md §9.1): prioritised planning in space and time on a grid of hold points,
and its execution on a clock no agent runs ahead of the team with.

Every agent knows every start and goal, so every agent computes the same schedule at the start, without a
message (as the team roundabout).

**Planning** (:func:`plan_schedule`). The workspace is cut into square cells of ``CELL`` metres; a cell is free
for agent k when its centre is in k's hold box and at least R_obs_k - ``FREE_TOL`` from every obstacle (its start
and goal cells always). Time runs in schedule steps of Delta = ``CELL`` / (``SPEED`` x the team's largest s_bar);
a step moves to one of the 4 neighbouring free cells along the axes or stays; agent k moves only every
ceil(s_bar_max / s_bar_k) steps (so no place moves faster than ``SPEED`` x its own s_bar in any direction).
In priority order (changed only when an agent finds no schedule, below) agent k takes the
earliest arrival at its goal, by a breadth-first search in space and time, that keeps its cell more than
r_kj = D_kj + ``PAD`` from

* every agent j planned before it, at every schedule time within ``SLACK`` steps (the schedules are
  ``SLACK``-robust: any two agents whose clocks are at most ``SLACK`` apart keep r_kj), and from j's goal for
  ever once j is there;
* the start of every agent planned after it, for ever (it has not left yet as far as k knows);

and whose goal is free of the others from its arrival on. r_kj is at most 0.999 x the distance of their starts
and of their goals (so the scene's own spacing is never a conflict). When agent k finds none: when a later
agent's start alone blocks it, that agent is planned just before k; otherwise k moves one place up; the plan is
then made again from there (at most ``RESTARTS`` x n times; an order seen before ends the search: no schedule).
The first orders tried are the agent list, the longest trip first, the shortest first and ``SHUFFLES`` fixed
shuffles; the schedule with the least makespan (then the least sum of arrival times; then the first) is taken.

**Execution** (:class:`ScheduleClock`). Agent i watches every agent's plan end (its announced last head point:
in the hold mode the robot is where its plan ends a horizon later) and keeps each one's *progress* pi_j, the
schedule time of the point of j's schedule nearest to it (searched forward from the last one, within ``NEAR``
metres), or of the last step whose place is within ``ARRIVE`` of it, whichever is later; never backwards; a
wait in the schedule is passed at once, its place being the same at every time of it. Its own clock runs at
real time, tau_i += delta / Delta, but never past m + ``SLACK`` (m: the least progress
of the agents not yet at the end of their schedules, leaving out one whose plan end has been farther than
``NEAR`` from its schedule for ``AWAY_STEPS`` steps in a row: it left it, e.g. for a new goal) nor past
pi_i + ``LEAD``; its reference is its schedule at
tau_i. Every plan end and every reference is then at a schedule time in [m, m + ``SLACK``], where the schedules
keep every pair r_kj apart; the agent with the least progress always has its way clear.

Nothing here enters a guarantee: the reference is the cost's; the local problem's rows keep the robots safe
whatever it is. Pure numpy; the one state is :func:`team_schedule`'s cache.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core import Polytope, points_polygon_distances
from ..design import AgentParams, hold_box, hold_distance, obstacle_clearance
from ..scenario import Scenario
from .roadmap import plan_route, route_levels
from .spacetime import Grid, cheapest, earliest, left_of

#: cell size (m), the schedule's speed (one cell per step at SPEED x the least s_bar)
CELL = 0.2
SPEED = 0.8
#: schedules are SLACK-robust (steps); a clock runs at most LEAD steps ahead of its own plan end
SLACK = 3
LEAD = 2
#: pad (m) on D_ij; a cell is free at R_obs - FREE_TOL from the obstacles
PAD = 0.2
FREE_TOL = 0.05
#: progress counts within NEAR m of the schedule, searched over WINDOW steps ahead
NEAR = 1.0
#: an agent whose plan end is farther than NEAR from its schedule for AWAY_STEPS steps in a row has left it (a new
#: goal): the clocks no longer wait for it
AWAY_STEPS = 10
#: a plan end within ARRIVE m of a step's place has reached that step
ARRIVE = 0.15
WINDOW = SLACK + LEAD + 4
#: schedule steps planned beyond the run's length; order changes at most RESTARTS x n
EXTRA = 60
RESTARTS = 2
#: first orders tried besides the agent list, the longest trip first and the shortest first: SHUFFLES
#: permutations drawn from numpy's default_rng(ORDER_SEED) (measured: 8 shuffles took warehouse's makespan from
#: 36.2 to 35.4 s and found one for the forest without its clearing at 34.7 s instead of 39.7 s)
SHUFFLES = 8
ORDER_SEED = 0
#: when none of those orders gives a schedule in any pass: MORE_SHUFFLES further permutations of the same stream
#: (so every schedule found before is found unchanged), with the plain and then the keep-right search (measured:
#: the outsider paper_fast_advised, four robots with D_ij = 2.83 m in a 6.5 m room, has none in the first 11
#: orders and one in the 40 after them)
MORE_SHUFFLES = 40
#: the keep-right search (only when no order gives a schedule): every step costs 1, plus RIGHT_COST per metre a
#: cell lies left of the agent's route (capped at RIGHT_CAP m either side), arriving at most RIGHT_WAIT steps after
#: the earliest arrival; so two agents meeting in a corridor or a bay each keep to their right
RIGHT_COST = 0.5
RIGHT_CAP = 2.0
#: the keep-right search may also hold an earlier-planned agent at its start for these many steps
DELAYS = (10, 20, 40)


@dataclass(frozen=True)
class TeamSchedule:
    """Every agent's schedule: ``paths[i][k]`` is agent i's place at schedule time k (``step`` seconds apart; the
    first its start, the last its goal, where it stays), planned in ``order``."""

    step: float
    paths: tuple[np.ndarray, ...]
    order: tuple[int, ...]
    makespan: float  # seconds: the last arrival

    def at(self, i: int, tau: float) -> np.ndarray:
        """Agent i's place at schedule time tau (linear between steps; the goal after the end)."""
        P = self.paths[i]
        if tau <= 0.0:
            return P[0].copy()
        if tau >= len(P) - 1:
            return P[-1].copy()
        k = int(np.floor(tau))
        u = tau - k
        return (1.0 - u) * P[k] + u * P[k + 1]


def plan_schedule(scenario: Scenario, params: list[AgentParams], horizon_s: float | None = None) -> TeamSchedule | None:
    """The team schedule of the module docstring (every agent's start and goal, radii and hold distances), or
    None when the search finds none within the run's length (``horizon_s``, default ``scenario.steps`` x dt)
    plus ``EXTRA`` steps."""
    n = len(params)
    if n == 0:
        return None
    d_min = float(scenario.controller.d_min)
    grid = Grid(scenario.workspace, CELL)
    fastest = max(float(q.s_bar) for q in params)
    step = CELL / (SPEED * fastest)
    every = [int(np.ceil(fastest / float(q.s_bar) - 1e-9)) for q in params]  # a slower robot moves every few steps
    T = int(np.ceil((horizon_s if horizon_s is not None else scenario.steps * scenario.dt) / step)) + EXTRA
    obstacles: list[Polytope] = [o.polytope for o in scenario.obstacles]
    pts = grid.centres.reshape(-1, 2)
    clearance = np.full(len(pts), np.inf)
    for O in obstacles:
        clearance = np.minimum(clearance, points_polygon_distances(pts, O))
    clearance = clearance.reshape(grid.nx, grid.ny)
    starts = [np.asarray(q.start[:2], float) for q in params]
    goals = [np.asarray(q.goal, float) for q in params]
    cells_s = [grid.index(s) for s in starts]
    cells_g = [grid.index(g) for g in goals]
    free = []
    for k, q in enumerate(params):
        x0, x1, y0, y1 = hold_box(q, scenario.workspace)
        C = grid.centres
        f = (clearance >= obstacle_clearance(q, d_min) - FREE_TOL) & (C[..., 0] >= x0) & (C[..., 0] <= x1)
        f &= (C[..., 1] >= y0) & (C[..., 1] <= y1)
        f[cells_s[k]] = True
        f[cells_g[k]] = True
        free.append(f)

    def radius(k: int, j: int) -> float:
        r = hold_distance(params[k], params[j], d_min) + PAD
        return min(
            r, 0.999 * float(np.linalg.norm(starts[k] - starts[j])), 0.999 * float(np.linalg.norm(goals[k] - goals[j]))
        )

    cache: dict[tuple, np.ndarray] = {}

    def swept(j: int, r: float, P: list[tuple[int, int]]) -> np.ndarray:
        """The cells within r of j's place at every schedule time within SLACK of each time (kept per path)."""
        key = (j, r, tuple(P))
        if key not in cache:
            base = np.zeros((T + 1, grid.nx, grid.ny), dtype=bool)
            m = grid.stencil(r)
            h = m.shape[0] // 2
            for t in range(T + 1):
                grid.stamp(base[t], P[min(t, len(P) - 1)], m, h)
            out = base.copy()
            for s in range(1, SLACK + 1):  # SLACK-robust: j at any time within SLACK steps
                out[: T + 1 - s] |= base[s:]
                out[s:] |= base[: T + 1 - s]
            cache[key] = out
        return cache[key]

    def occupancy(k: int, before: list[int], after: list[int], paths: dict[int, list[tuple[int, int]]]) -> np.ndarray:
        occ = np.zeros((T + 1, grid.nx, grid.ny), dtype=bool)
        for j in before:
            occ |= swept(j, radius(k, j), paths[j])
        for j in after:  # its start until it can have left it: ceil(r / CELL) steps + 2 SLACK + 2
            r = radius(k, j)
            sx, sy, m = grid.disc(grid.centres[cells_s[j]], r)
            occ[: min(T, int(np.ceil(r / CELL)) + 2 * SLACK + 2) + 1, sx, sy] |= m
        return occ

    find = [None]  # the search in use: earliest, or the keep-right one (a cost field per agent)

    release = [0] * n  # keep-right search: the step before which each agent stays at its start
    allow = [False]  # delays allowed (the last pass)

    def path_of(k: int, occ: np.ndarray) -> list[tuple[int, int]] | None:
        if find[0] is None:
            return earliest(grid, free[k], occ, cells_s[k], cells_g[k], every[k])
        return cheapest(grid, free[k], occ, cells_s[k], cells_g[k], every[k], find[0][k], release[k])

    def delayed(order: list[int], failed: int, paths: dict[int, list[tuple[int, int]]]) -> bool:
        """Keep-right search: let an agent planned before the failed one leave its start later (``DELAYS``
        steps, the nearest in order first) so that the failed one finds a schedule; True (paths replanned)."""
        for a in range(failed - 1, -1, -1):
            j = order[a]
            for d in DELAYS:
                if d <= release[j]:
                    continue
                old, saved = release[j], {q: paths[q] for q in order[a:failed]}
                release[j] = d
                for b in range(a, failed + 1):
                    q = order[b]
                    got = path_of(q, occupancy(q, order[:b], order[b + 1 :], paths))
                    if got is None:
                        break
                    paths[q] = got
                else:
                    return True
                release[j] = old
                paths.update(saved)
                paths.pop(order[failed], None)
        return False

    def right_costs() -> list[np.ndarray]:
        """Per agent: RIGHT_COST per metre left of its route (the roadmap's, else the straight line), >= 0."""
        out = []
        for k, q in enumerate(params):
            route = plan_route(starts[k], goals[k], obstacles, route_levels(q, d_min), scenario.workspace)
            line = route.points if route is not None else np.array([starts[k], goals[k]])
            left = np.clip(left_of(pts, line), -RIGHT_CAP, RIGHT_CAP).reshape(grid.nx, grid.ny)
            out.append(RIGHT_COST * (left + RIGHT_CAP))
        return out

    def search(first: list[int]) -> tuple[list[int], dict[int, list[tuple[int, int]]]] | None:
        order = list(first)
        release[:] = [0] * n
        paths: dict[int, list[tuple[int, int]]] = {}
        seen: set[tuple[int, ...]] = set()
        pos = 0
        for _ in range(RESTARTS * n + 1):
            seen.add(tuple(order))
            failed = None
            while pos < n:
                k = order[pos]
                got = path_of(k, occupancy(k, order[:pos], order[pos + 1 :], paths))
                if got is None and allow[0] and delayed(order, pos, paths):
                    got = paths[k]
                if got is None:
                    failed = pos
                    break
                paths[k] = got
                pos += 1
            if failed is None:
                return order, paths
            k = order[failed]
            later = order[failed + 1 :]
            blocker = None

            def alone(rest: list[int], k: int = k, failed: int = failed) -> bool:  # k finds one with these held
                return path_of(k, occupancy(k, order[:failed], rest, paths)) is not None

            if later and alone([]):
                for j in later:
                    if alone([q for q in later if q != j]):
                        blocker = j
                        break
            if blocker is not None:
                order.remove(blocker)
                order.insert(failed, blocker)
                pos = failed
            elif failed > 0:
                order[failed - 1], order[failed] = order[failed], order[failed - 1]
                pos = failed - 1
            else:
                return None
            if tuple(order) in seen:
                return None
            for q in order[pos:]:
                paths.pop(q, None)
        return None

    # the orders tried: the agent list, the longest trip first, the shortest first and SHUFFLES shuffles; the least
    # makespan wins (then the least sum of arrivals, then the first tried)
    far = [float(np.linalg.norm(goals[k] - starts[k])) for k in range(n)]
    firsts = [list(range(n)), sorted(range(n), key=lambda k: (-far[k], k)), sorted(range(n), key=lambda k: (far[k], k))]
    rng = np.random.default_rng(ORDER_SEED)  # a fixed seed: the same orders for every agent and every run
    firsts += [[int(k) for k in rng.permutation(n)] for _ in range(SHUFFLES)]
    more = [[int(k) for k in rng.permutation(n)] for _ in range(MORE_SHUFFLES)]
    best: tuple[tuple[int, int], list[int], dict[int, list[tuple[int, int]]]] | None = None
    passes = [(False, False, firsts), (True, False, firsts), (True, True, firsts)]
    passes += [(False, False, more), (True, False, more)]
    costs: list[list[np.ndarray] | None] = [None]
    for keep_right, delays, orders in passes:  # each only when the last gave none
        if keep_right and costs[0] is None:
            costs[0] = right_costs()
        find[0] = costs[0] if keep_right else None
        allow[0] = delays
        tried: set[tuple[int, ...]] = set()
        for first in orders:
            if tuple(first) in tried:
                continue
            tried.add(tuple(first))
            found = search(first)
            if found is None:
                continue
            score = (max(len(P) for P in found[1].values()), sum(len(P) for P in found[1].values()))
            if best is None or score < best[0]:
                best = (score, found[0], found[1])
        if best is not None:
            break
    if best is None:
        return None
    _, order, paths = best
    out = []
    for k in range(n):
        P = grid.centres[tuple(np.array(paths[k]).T)].copy()
        P[0] = starts[k]
        P[-1] = goals[k]
        out.append(P)
    makespan = max(len(P) - 1 for P in out) * step
    return TeamSchedule(step=float(step), paths=tuple(out), order=tuple(order), makespan=float(makespan))


#: team schedules by scenario (:func:`team_schedule`): every agent of a process computes the same one
_SCHEDULES: dict[tuple, TeamSchedule | None] = {}


def team_schedule(scenario: Scenario, params: list[AgentParams]) -> TeamSchedule | None:
    """:func:`plan_schedule`, computed once per scenario and process (every agent computes the same one)."""
    d_min = float(scenario.controller.d_min)
    key = (
        tuple(
            (
                tuple(np.round(q.start[:2], 9)),
                tuple(np.round(q.goal, 9)),
                round(float(q.s_bar), 9),
                round(obstacle_clearance(q, d_min), 9),
                tuple(np.round(hold_box(q, scenario.workspace), 9)),
            )
            for q in params
        ),
        tuple(round(hold_distance(a, b, d_min), 9) for a in params for b in params),
        tuple(tuple(map(tuple, np.round(o.polytope.vertices, 9))) for o in scenario.obstacles),
        tuple(scenario.workspace),
        int(scenario.steps),
        float(scenario.dt),
    )
    if key not in _SCHEDULES:
        _SCHEDULES[key] = plan_schedule(scenario, params)
    return _SCHEDULES[key]


class ScheduleClock:
    """Agent ``index``'s clock on a team schedule (the module docstring): every agent's progress from its plan's
    end, the own clock tau, and the reference."""

    def __init__(self, schedule: TeamSchedule, index: int, ids: list[str], dt: float) -> None:
        self.schedule = schedule
        self.index = index
        self.ids = list(ids)
        self.rate = float(dt) / schedule.step
        self.progress = np.zeros(len(ids))
        self.tau = 0.0
        self.ends = np.array([len(P) - 1 for P in schedule.paths], float)
        self.away = np.zeros(len(ids), int)  # steps each plan end has been farther than NEAR from its schedule
        self.left = np.zeros(len(ids), bool)  # agents off their schedules for AWAY_STEPS steps: not waited for

    def observe(self, j: int, lead: np.ndarray) -> None:
        """Agent j's plan end is at ``lead``: its progress moves to the schedule time of the nearest point of its
        schedule within ``WINDOW`` steps ahead and ``NEAR`` metres (never back; a wait is passed at once)."""
        P = self.schedule.paths[j]
        K = len(P) - 1
        k0 = int(np.floor(self.progress[j] + 1e-6))
        if k0 >= K:
            self.progress[j] = K
            return
        hi = min(K, k0 + WINDOW)
        a, b = P[k0:hi], P[k0 + 1 : hi + 1]
        ab = b - a
        L2 = np.einsum("ij,ij->i", ab, ab)
        moving = L2 > 1e-18
        u = np.where(moving, np.clip(np.einsum("ij,ij->i", lead - a, ab) / np.maximum(L2, 1e-18), 0.0, 1.0), 0.0)
        dist = np.linalg.norm(a + u[:, None] * ab - lead, axis=1)
        dist[~moving] = np.inf
        if not np.isfinite(dist).any():  # only waits ahead: passed at once
            self.progress[j] = float(hi)
            return
        best = int(np.flatnonzero(dist <= dist.min() + 1e-9)[-1])
        if dist[best] > NEAR:
            self.away[j] += 1
            if self.away[j] >= AWAY_STEPS:  # off its schedule (a new goal, say): the team no longer waits for it
                self.left[j] = True
            return
        self.away[j] = 0
        got = k0 + best + float(u[best])
        at = np.flatnonzero(np.linalg.norm(P[k0 : hi + 1] - lead, axis=1) <= ARRIVE)
        if at.size:  # within ARRIVE of a step's place: that step is reached
            got = max(got, float(k0 + at[-1]))
        if abs(got - round(got)) < 1e-6:  # at a step's place exactly: that step (a wait after it is then passed)
            got = float(round(got))
        self.progress[j] = max(self.progress[j], got)

    def team_time(self) -> float:
        """m: the least progress of the agents not yet at the end of their schedules (inf when none)."""
        busy = (self.progress < self.ends - 1e-9) & ~self.left
        return float(self.progress[busy].min()) if busy.any() else np.inf

    def reference(self, leads: dict[str, np.ndarray]) -> np.ndarray:
        """Observe every plan end given (id -> point; the own one included), advance the own clock, and return
        the own reference."""
        for j, jid in enumerate(self.ids):
            if jid in leads:
                self.observe(j, np.asarray(leads[jid], float)[:2])
        cap = min(self.team_time() + SLACK, self.progress[self.index] + LEAD, self.ends[self.index])
        self.tau = max(self.tau, min(self.tau + self.rate, cap))
        return self.schedule.at(self.index, self.tau)
