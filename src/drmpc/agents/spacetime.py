"""Searches in space and time on a grid of cells (docs/formulation.md §9.1, the team schedule of
:mod:`drmpc.agents.schedule`): the grid and its stencils, the earliest arrival through cells free at their time
(a breadth-first search, vectorised over the grid) and the keep-right search (the least cost of steps plus a cost
per cell, the same moves). Pure numpy."""

from __future__ import annotations

import numpy as np

#: staying, and the 4 moves along the axes: a schedule's place then never moves faster than one cell per step in
#: any direction (with diagonal moves, a detour sideways would cost no time, and a diagonal would ask for sqrt(2)
#: times the speed: measured, the robots fell behind their schedules and the team with them)
MOVES = ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1))

#: the keep-right search arrives at most RIGHT_WAIT steps after the earliest arrival
RIGHT_WAIT = 40


class Grid:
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


def shift(A: np.ndarray, dx: int, dy: int, fill: float = 0) -> np.ndarray:
    """A moved by (dx, dy) cells (what was at c is at c + (dx, dy)); ``fill`` shifted in."""
    out = np.full_like(A, fill)
    nx, ny = A.shape
    xs_src = slice(max(0, -dx), nx - max(0, dx))
    xs_dst = slice(max(0, dx), nx - max(0, -dx))
    ys_src = slice(max(0, -dy), ny - max(0, dy))
    ys_dst = slice(max(0, dy), ny - max(0, -dy))
    out[xs_dst, ys_dst] = A[xs_src, ys_src]
    return out


def move_masks(free: np.ndarray) -> list[np.ndarray]:
    """For each move, the cells it may start from (both ends free; a diagonal, were there one, also both cells
    beside it)."""
    masks = []
    for dx, dy in MOVES:
        m = free & shift(free, -dx, -dy)  # free here and at c + (dx, dy)
        if dx != 0 and dy != 0:
            m &= shift(free, -dx, 0) & shift(free, 0, -dy)
        masks.append(m)
    return masks


def moves_at(t: int, every: int, release: int = 0) -> tuple[tuple[int, int], ...]:
    """The moves into step t: all of them on a step a robot moving every ``every`` steps may move (and past
    ``release``), else staying only."""
    return MOVES if t % every == 0 and t > release else MOVES[:1]


def goal_opens(occ: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> int | None:
    """The last step at which the goal cell is occupied (-1: never), or None when no arrival can stay there
    (the start is occupied at step 0, or the goal up to the last step)."""
    if occ[0][start]:
        return None
    after = occ[:, goal[0], goal[1]]
    last_busy = int(np.nonzero(after)[0].max()) if after.any() else -1
    return None if last_busy >= occ.shape[0] - 1 else last_busy


def earliest(
    grid: Grid,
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
    last_busy = goal_opens(occ, start, goal)
    if last_busy is None:
        return None
    masks = move_masks(free)
    reach = np.zeros(occ.shape, dtype=bool)
    reach[0][start] = True
    arrive = None
    for t in range(1, T + 1):
        cur = reach[t - 1]
        nxt = np.zeros_like(cur)
        for (dx, dy), m in zip(moves_at(t, every), masks, strict=False):
            nxt |= shift(cur & m, dx, dy)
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
        for dx, dy in moves_at(t, every):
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


def cheapest(
    grid: Grid,
    free: np.ndarray,
    occ: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int],
    every: int,
    cost: np.ndarray,
    release: int = 0,
) -> list[tuple[int, int]] | None:
    """The keep-right search (leaving the start not before step ``release``): the arrival at ``goal`` (staying
    from then on) that least costs (its schedule
    steps, plus ``cost`` of the cell it is in at each step), arriving at most ``RIGHT_WAIT`` steps after the
    earliest one; the same moves, occupancy and slower robots as :func:`earliest`. None when there is none."""
    T = occ.shape[0] - 1
    last_busy = goal_opens(occ, start, goal)
    if last_busy is None:
        return None
    masks = move_masks(free)
    C = np.full(occ.shape, np.inf)
    C[0][start] = 0.0
    best: tuple[float, int] | None = None
    first = None
    for t in range(1, T + 1):
        cur = C[t - 1]
        nxt = np.full_like(cur, np.inf)
        for (dx, dy), m in zip(moves_at(t, every, release), masks, strict=False):
            nxt = np.minimum(nxt, shift(np.where(m, cur, np.inf), dx, dy, np.inf))
        nxt = nxt + 1.0 + cost
        nxt[occ[t]] = np.inf
        C[t] = nxt
        if t > last_busy and np.isfinite(nxt[goal]):
            first = t if first is None else first
            score = float(nxt[goal])
            if best is None or score < best[0] - 1e-9:
                best = (score, t)
        if first is not None and t >= first + RIGHT_WAIT:
            break
        if not np.isfinite(nxt).any():
            break
    if best is None:
        return None
    path = [goal]
    cur_c = goal
    for t in range(best[1], 0, -1):
        options = []
        for dx, dy in moves_at(t, every, release):
            prev = (cur_c[0] - dx, cur_c[1] - dy)
            if not (0 <= prev[0] < grid.nx and 0 <= prev[1] < grid.ny):
                continue
            if not masks[MOVES.index((dx, dy))][prev] or not np.isfinite(C[t - 1][prev]):
                continue
            if abs(C[t - 1][prev] + 1.0 + cost[cur_c] - C[t][cur_c]) <= 1e-6 * max(1.0, C[t][cur_c]):
                options.append((C[t - 1][prev], prev))
        assert options, "a cell reached at least cost has a predecessor that gives it"
        cur_c = min(options)[1]
        path.append(cur_c)
    path.reverse()
    return path


def left_of(points: np.ndarray, route: np.ndarray) -> np.ndarray:
    """Signed distance of points to the left of a polyline (negative: to its right), from its nearest segment."""
    a, b = route[:-1], route[1:]
    ab = b - a
    L2 = np.maximum(np.einsum("ej,ej->e", ab, ab), 1e-18)
    d = points[:, None, :] - a[None, :, :]
    u = np.clip(np.einsum("mej,ej->me", d, ab) / L2, 0.0, 1.0)
    rel = d - u[..., None] * ab[None, :, :]
    dist = np.linalg.norm(rel, axis=2)
    k = np.argmin(dist, axis=1)
    idx = np.arange(len(points))
    side = np.sign(ab[k, 0] * rel[idx, k, 1] - ab[k, 1] * rel[idx, k, 0])
    return side * dist[idx, k]
