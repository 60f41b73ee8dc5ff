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

from ..core import Polytope
from ..design import AgentParams, hold_box, hold_distance, obstacle_clearance
from ..scenario import Scenario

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

#: staying, and the 4 moves along the axes: a schedule's place then never moves faster than one cell per step in
#: any direction (with diagonal moves, a detour sideways would cost no time, and a diagonal would ask for sqrt(2)
#: times the speed: measured, the robots fell behind their schedules and the team with them)
MOVES = ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1))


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


def polygon_distances(points: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Distances of many points ``(M, 2)`` to the convex polygon with vertices ``V`` (0 inside)."""
    a, b = V, np.roll(V, -1, axis=0)
    ab = b - a
    d = points[:, None, :] - a[None, :, :]
    t = np.clip(np.einsum("mej,ej->me", d, ab) / np.maximum(np.einsum("ej,ej->e", ab, ab), 1e-300), 0.0, 1.0)
    dist = np.linalg.norm(d - t[..., None] * ab[None, :, :], axis=2).min(axis=1)
    cross = ab[None, :, 0] * d[..., 1] - ab[None, :, 1] * d[..., 0]
    inside = np.all(cross >= 0, axis=1) | np.all(cross <= 0, axis=1)
    return np.where(inside, 0.0, dist)


class _Grid:
    """The cells of a workspace: centres ``(nx, ny, 2)`` and index lookup."""

    def __init__(self, workspace: tuple[float, float, float, float], cell: float) -> None:
        x0, x1, y0, y1 = (float(v) for v in workspace)
        self.x0, self.y0, self.cell = x0, y0, cell
        self.nx = max(1, int(np.floor((x1 - x0) / cell + 1e-9)))
        self.ny = max(1, int(np.floor((y1 - y0) / cell + 1e-9)))
        xs = x0 + cell * (0.5 + np.arange(self.nx))
        ys = y0 + cell * (0.5 + np.arange(self.ny))
        self.centres = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1)

    def index(self, q: np.ndarray) -> tuple[int, int]:
        ix = int(np.clip(np.floor((q[0] - self.x0) / self.cell), 0, self.nx - 1))
        iy = int(np.clip(np.floor((q[1] - self.y0) / self.cell), 0, self.ny - 1))
        return ix, iy

    def disc(self, q: np.ndarray, r: float) -> tuple[slice, slice, np.ndarray]:
        """The cells whose centre is closer than r to q: (x slice, y slice, mask of that window)."""
        i0 = max(0, int(np.floor((q[0] - r - self.x0) / self.cell)))
        i1 = min(self.nx, int(np.ceil((q[0] + r - self.x0) / self.cell)) + 1)
        j0 = max(0, int(np.floor((q[1] - r - self.y0) / self.cell)))
        j1 = min(self.ny, int(np.ceil((q[1] + r - self.y0) / self.cell)) + 1)
        sx, sy = slice(i0, max(i0, i1)), slice(j0, max(j0, j1))
        C = self.centres[sx, sy]
        return sx, sy, np.linalg.norm(C - q, axis=-1) < r

    def stencil(self, r: float) -> np.ndarray:
        """The cells whose centre is closer than r to a cell's centre, as a square mask about it."""
        h = int(np.ceil(r / self.cell))
        d = np.arange(-h, h + 1) * self.cell
        return np.hypot(d[:, None], d[None, :]) < r

    def stamp(self, A: np.ndarray, c: tuple[int, int], m: np.ndarray, h: int) -> None:
        """A |= the stencil m (half width h) about cell c, clipped to the grid."""
        i0, j0 = c[0] - h, c[1] - h
        a0, b0 = max(0, i0), max(0, j0)
        a1, b1 = min(self.nx, i0 + m.shape[0]), min(self.ny, j0 + m.shape[1])
        if a1 > a0 and b1 > b0:
            A[a0:a1, b0:b1] |= m[a0 - i0 : a1 - i0, b0 - j0 : b1 - j0]


def _shift(A: np.ndarray, dx: int, dy: int) -> np.ndarray:
    """A moved by (dx, dy) cells (what was at c is at c + (dx, dy)); zeros shifted in."""
    out = np.zeros_like(A)
    nx, ny = A.shape
    xs_src = slice(max(0, -dx), nx - max(0, dx))
    xs_dst = slice(max(0, dx), nx - max(0, -dx))
    ys_src = slice(max(0, -dy), ny - max(0, dy))
    ys_dst = slice(max(0, dy), ny - max(0, -dy))
    out[xs_dst, ys_dst] = A[xs_src, ys_src]
    return out


def _move_masks(free: np.ndarray) -> list[np.ndarray]:
    """For each move, the cells it may start from (both ends free; a diagonal, were there one, also both cells
    beside it)."""
    masks = []
    for dx, dy in MOVES:
        m = free & _shift(free, -dx, -dy)  # free here and at c + (dx, dy)
        if dx != 0 and dy != 0:
            m &= _shift(free, -dx, 0) & _shift(free, 0, -dy)
        masks.append(m)
    return masks


def _earliest(
    grid: _Grid,
    free: np.ndarray,
    occ: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int],
    every: int = 1,
) -> list[tuple[int, int]] | None:
    """The earliest arrival at ``goal`` from ``start`` through free cells not occupied at their time
    (``occ[t]``), staying at the goal from then on, moving only into steps t with t % every == 0 (a slower
    robot); the cells per schedule time, or None."""
    T = occ.shape[0] - 1
    if occ[0][start]:
        return None
    after = occ[:, goal[0], goal[1]]
    last_busy = int(np.nonzero(after)[0].max()) if after.any() else -1
    if last_busy >= T:
        return None
    masks = _move_masks(free)
    reach = np.zeros(occ.shape, dtype=bool)
    reach[0][start] = True
    arrive = None
    for t in range(1, T + 1):
        cur = reach[t - 1]
        nxt = np.zeros_like(cur)
        for (dx, dy), m in zip(MOVES if t % every == 0 else MOVES[:1], masks, strict=False):
            nxt |= _shift(cur & m, dx, dy)
        nxt &= ~occ[t]
        reach[t] = nxt
        if t > last_busy and nxt[goal]:
            arrive = t
            break
        if not nxt.any():
            return None
    if arrive is None:
        return None
    # back from the goal: a predecessor reached at t - 1; staying first, then the move that keeps direction
    path = [goal]
    cur = goal
    heading = (0, 0)
    for t in range(arrive, 0, -1):
        options = []
        for dx, dy in MOVES if t % every == 0 else MOVES[:1]:
            prev = (cur[0] - dx, cur[1] - dy)
            if not (0 <= prev[0] < grid.nx and 0 <= prev[1] < grid.ny) or not reach[t - 1][prev]:
                continue
            if not masks[MOVES.index((dx, dy))][prev]:
                continue
            options.append(((0 if (dx, dy) == heading else 1, abs(dx) + abs(dy)), prev, (dx, dy)))
        assert options, "a reached cell has a reached predecessor"
        options.sort(key=lambda o: o[0])
        _, cur, heading = options[0]
        path.append(cur)
    path.reverse()
    return path


def plan_schedule(scenario: Scenario, params: list[AgentParams], horizon_s: float | None = None) -> TeamSchedule | None:
    """The team schedule of the module docstring (every agent's start and goal, radii and hold distances), or
    None when the search finds none within the run's length (``horizon_s``, default ``scenario.steps`` x dt)
    plus ``EXTRA`` steps."""
    n = len(params)
    if n == 0:
        return None
    d_min = float(scenario.controller.d_min)
    grid = _Grid(scenario.workspace, CELL)
    fastest = max(float(q.s_bar) for q in params)
    step = CELL / (SPEED * fastest)
    every = [int(np.ceil(fastest / float(q.s_bar) - 1e-9)) for q in params]  # a slower robot moves every few steps
    T = int(np.ceil((horizon_s if horizon_s is not None else scenario.steps * scenario.dt) / step)) + EXTRA
    obstacles: list[Polytope] = [o.polytope for o in scenario.obstacles]
    pts = grid.centres.reshape(-1, 2)
    clearance = np.full(len(pts), np.inf)
    for O in obstacles:
        clearance = np.minimum(clearance, polygon_distances(pts, np.asarray(O.vertices, float)))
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

    def search(first: list[int]) -> tuple[list[int], dict[int, list[tuple[int, int]]]] | None:
        order = list(first)
        paths: dict[int, list[tuple[int, int]]] = {}
        seen: set[tuple[int, ...]] = set()
        pos = 0
        for _ in range(RESTARTS * n + 1):
            seen.add(tuple(order))
            failed = None
            while pos < n:
                k = order[pos]
                occ = occupancy(k, order[:pos], order[pos + 1 :], paths)
                got = _earliest(grid, free[k], occ, cells_s[k], cells_g[k], every[k])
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
                occ = occupancy(k, order[:failed], rest, paths)
                return _earliest(grid, free[k], occ, cells_s[k], cells_g[k], every[k]) is not None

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
    best: tuple[tuple[int, int], list[int], dict[int, list[tuple[int, int]]]] | None = None
    tried: set[tuple[int, ...]] = set()
    for first in firsts:
        if tuple(first) in tried:
            continue
        tried.add(tuple(first))
        found = search(first)
        if found is None:
            continue
        score = (max(len(P) for P in found[1].values()), sum(len(P) for P in found[1].values()))
        if best is None or score < best[0]:
            best = (score, found[0], found[1])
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
