"""Roadmaps for routes: obstacles grown by a disc, the visibility graph, shortest paths, and the enclosure check.

docs/formulation.md §9.1. A route is a shortest path for the head point among the obstacles grown by a radius
r (the body radius about the head point plus margins), inside the workspace box. Two polygonal versions of
the disc growth O + B(r) are used, so every statement is exact:

* :func:`grow_outer` contains O + B(r) (the intersection of the supporting half-planes of O + B(r) for a
  set of directions at most ``MAX_TURN`` apart): a path that never enters its interior keeps at least r from
  O. Routes use it.
* :func:`grow_inner` is contained in O + B(r) (the convex hull of points on its boundary arcs): when no path
  avoids these, none avoids O + B(r). The enclosure check (:func:`route_issues`) uses it.

The visibility graph (:func:`shortest_path`) has as nodes the start, the goal, the box corners and the
vertices of the grown polygons clipped to the box; two nodes are linked when the segment between them does
not meet the interior of any grown polygon. For polygonal obstacles in a box this graph holds a shortest
path whenever the start and goal are connected, so "no path" means no path at all.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core import Polytope, point_polygon_distance
from ..design import AgentParams
from ..scenario import Scenario

#: the largest turn between two consecutive directions of a grown corner (rad); the outer polygon is then
#: at most r (1 / cos(MAX_TURN / 2) - 1) = 3.5 % of r outside the disc growth
MAX_TURN = np.pi / 6
#: an endpoint closer to an obstacle than the growth radius shrinks that obstacle's radius to this fraction of
#: the endpoint's distance (the robot is already there; the route leaves it without going closer)
ENDPOINT_FRACTION = 0.999
#: strict-interior tolerance of the blocking test (m): a segment along a polygon's boundary is not blocked
TOL = 1e-9

Box = tuple[float, float, float, float]


def _from_ccw(V: np.ndarray) -> Polytope:
    """The polygon with counter-clockwise vertices V (face i from vertex i to i+1)."""
    e = np.roll(V, -1, axis=0) - V
    A = np.column_stack([e[:, 1], -e[:, 0]])
    A /= np.linalg.norm(A, axis=1)[:, None]
    return Polytope(A=A, b=np.einsum("ij,ij->i", A, V), vertices=V.copy())


def _corner_angles(O: Polytope, i: int, max_turn: float) -> np.ndarray:
    """Directions (angles) from the normal of face i-1 to that of face i (both included) at most max_turn apart."""
    a1 = np.arctan2(O.A[i - 1, 1], O.A[i - 1, 0])
    turn = (np.arctan2(O.A[i, 1], O.A[i, 0]) - a1) % (2 * np.pi)
    pieces = max(int(np.ceil(turn / max_turn - 1e-12)), 1)
    return a1 + turn * np.arange(pieces + 1) / pieces


def grow_outer(O: Polytope, r: float, max_turn: float = MAX_TURN) -> Polytope:
    """A polygon containing the disc growth O + B(r): the supporting half-planes n.y <= h_O(n) + r of
    O + B(r) for the face normals of O and directions between them at most ``max_turn`` apart."""
    if r <= 0:
        return O
    dirs = []
    for i in range(O.n_faces):
        dirs.extend(_corner_angles(O, i, max_turn)[1:])  # the corner's directions, ending with face i's normal
    ang = np.array(dirs)
    A = np.column_stack([np.cos(ang), np.sin(ang)])
    b = np.max(O.vertices @ A.T, axis=0) + r
    n = len(b)
    V = np.empty((n, 2))
    for j in range(n):  # vertex j between line j-1 and line j
        V[j] = np.linalg.solve(np.vstack([A[j - 1], A[j]]), np.array([b[j - 1], b[j]]))
    return Polytope(A=A, b=b, vertices=V)


def grow_inner(O: Polytope, r: float, max_turn: float = MAX_TURN) -> Polytope:
    """A polygon inside the disc growth O + B(r): the convex hull of points on its boundary (every vertex
    pushed out by r along directions at most ``max_turn`` apart)."""
    if r <= 0:
        return O
    pts = []
    for i in range(O.n_faces):
        ang = _corner_angles(O, i, max_turn)
        pts.extend(O.vertices[i] + r * np.column_stack([np.cos(ang), np.sin(ang)]))
    return _from_ccw(np.array(pts))


def disc_polygon(center: np.ndarray, r: float, sides: int = 12) -> Polytope:
    """The regular polygon circumscribed about the disc B(center, r) (a neighbour on a route, grown)."""
    ang = 2 * np.pi * (np.arange(sides) + 0.5) / sides
    R = r / np.cos(np.pi / sides)
    return _from_ccw(np.asarray(center, float) + R * np.column_stack([np.cos(ang), np.sin(ang)]))


def _clip_to_box(V: np.ndarray, box: Box) -> np.ndarray:
    """Sutherland-Hodgman: the convex polygon V cut to the box (may be empty)."""
    x0, x1, y0, y1 = box
    for n, c in (((1, 0), x1), ((-1, 0), -x0), ((0, 1), y1), ((0, -1), -y0)):
        if len(V) == 0:
            break
        n = np.asarray(n, float)
        s = V @ n - c  # <= 0 inside
        out = []
        for i in range(len(V)):
            j = (i + 1) % len(V)
            if s[i] <= 0:
                out.append(V[i])
            if (s[i] < 0 < s[j]) or (s[j] < 0 < s[i]):
                out.append(V[i] + (V[j] - V[i]) * s[i] / (s[i] - s[j]))
        V = np.array(out).reshape(-1, 2)
    return V


def blocked(a: np.ndarray, b: np.ndarray, polys: list[Polytope], tol: float = TOL) -> np.ndarray:
    """For segments a[e] -> b[e] (``(E, 2)`` each): True where a segment meets the interior
    {A y < b - tol} of one of the convex polygons (the Cyrus-Beck parameter interval is not empty)."""
    a, b = np.atleast_2d(np.asarray(a, float)), np.atleast_2d(np.asarray(b, float))
    out = np.zeros(len(a), bool)
    d = b - a
    for P in polys:
        num = P.b[None, :] - tol - a @ P.A.T  # (E, F): A (a + t d) < b - tol  <=>  t (A d) < num
        den = d @ P.A.T
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = num / den
        lo = np.max(np.where(den < -1e-15, ratio, -np.inf), axis=1, initial=0.0)
        hi = np.min(np.where(den > 1e-15, ratio, np.inf), axis=1, initial=1.0)
        parallel_out = np.any((np.abs(den) <= 1e-15) & (num <= 0), axis=1)
        out |= (hi - lo > 1e-12) & ~parallel_out
    return out


def _dijkstra(X: np.ndarray, free: np.ndarray, source: int, target: int | None) -> tuple[np.ndarray, np.ndarray]:
    """Distances and predecessors from ``source`` over the edges ``free[u, v]`` of length ||X[v] - X[u]||
    (heap order (distance, index), strict improvements only: ties go to the node found first)."""
    n = len(X)
    dist = np.full(n, np.inf)
    prev = np.full(n, -1)
    dist[source] = 0.0
    heap = [(0.0, source)]
    while heap:
        d, u = heapq.heappop(heap)
        if d > dist[u]:
            continue
        if u == target:
            break
        for v in np.flatnonzero(free[u]):
            w = float(np.linalg.norm(X[v] - X[u]))
            if d + w < dist[v]:
                dist[v] = d + w
                prev[v] = u
                heapq.heappush(heap, (d + w, int(v)))
    return dist, prev


def shortest_path(
    start: np.ndarray,
    goal: np.ndarray,
    polys: list[Polytope],
    box: Box | None = None,
    *,
    clip: bool = True,
    nudge: float = 0.0,
) -> tuple[np.ndarray | None, dict[str, Any]]:
    """The shortest path from start to goal that never enters the interior of a polygon, inside ``box``
    (waypoints ``(n, 2)``), or None with the diagnostics: ``goal_side`` = the indices of the polygons whose
    vertices the goal can reach or that rays from the goal meet first (the ones that enclose it).

    ``clip = False`` (the initial guesses' older graph): vertices outside the box are dropped instead of the
    polygons being clipped to it, and the box corners are no nodes. ``nudge`` moves every vertex node that far
    outward from its polygon's vertex mean."""
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    nodes = [start, goal]
    owner = [-1, -1]
    for i, P in enumerate(polys):
        V = P.vertices if (box is None or not clip) else _clip_to_box(P.vertices, box)
        if nudge > 0 and len(V):
            c = P.vertices.mean(axis=0)
            V = V + nudge * (V - c) / np.maximum(np.linalg.norm(V - c, axis=1), 1e-12)[:, None]
        if box is not None and not clip:
            x0, x1, y0, y1 = box
            V = V[(V[:, 0] >= x0) & (V[:, 0] <= x1) & (V[:, 1] >= y0) & (V[:, 1] <= y1)]
        nodes.extend(V)
        owner.extend([i] * len(V))
    if box is not None and clip:
        x0, x1, y0, y1 = box
        nodes.extend(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float))
        owner.extend([-2] * 4)
    X = np.array(nodes)
    own = np.array(owner)
    inside = np.zeros(len(X), bool)
    for P in polys:
        inside |= np.all(X @ P.A.T < P.b - 1e-7, axis=1)
    inside[:2] = False
    keep = np.flatnonzero(~inside)
    X, own = X[keep], own[keep]
    n = len(X)
    iu, ju = np.triu_indices(n, 1)
    free = np.zeros((n, n), bool)
    ok = ~blocked(X[iu], X[ju], polys) & np.any(X[ju] != X[iu], axis=1)
    free[iu[ok], ju[ok]] = True
    free |= free.T
    dist, prev = _dijkstra(X, free, 0, 1)
    if not np.isfinite(dist[1]):
        reach = np.isfinite(_dijkstra(X, free, 1, None)[0])
        hits = _first_hits(goal, polys, box)
        near = sorted({int(o) for o in own[reach] if o >= 0} | {h for h in hits if h >= 0})
        return None, {"goal_side": near, "box_reached": bool(np.any(own[reach] == -2) or -2 in hits)}
    path = [1]
    while path[-1] != 0:
        path.append(int(prev[path[-1]]))
    return X[path[::-1]], {"length": float(dist[1])}


def _first_hits(x: np.ndarray, polys: list[Polytope], box: Box | None, rays: int = 72) -> set[int]:
    """The polygons (index; -2 for the box) that rays from x meet first: what surrounds x."""
    ang = 2 * np.pi * np.arange(rays) / rays
    far = 1e6
    ends = x + far * np.column_stack([np.cos(ang), np.sin(ang)])
    first = np.full(rays, np.inf)
    who = np.full(rays, -2)
    d = ends - x
    for i, P in enumerate(polys):
        num = P.b[None, :] - x @ P.A.T
        den = d @ P.A.T
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = num[None, :] / den if num.ndim == 1 else num / den
        lo = np.max(np.where(den < -1e-15, ratio, -np.inf), axis=1, initial=0.0)
        hi = np.min(np.where(den > 1e-15, ratio, np.inf), axis=1, initial=1.0)
        hit = (hi > lo) & (lo < first)
        first[hit], who[hit] = lo[hit], i
    if box is not None:
        x0, x1, y0, y1 = box
        with np.errstate(divide="ignore", invalid="ignore"):
            tx = np.where(d[:, 0] > 0, (x1 - x[0]) / d[:, 0], np.where(d[:, 0] < 0, (x0 - x[0]) / d[:, 0], np.inf))
            ty = np.where(d[:, 1] > 0, (y1 - x[1]) / d[:, 1], np.where(d[:, 1] < 0, (y0 - x[1]) / d[:, 1], np.inf))
        who[np.minimum(tx, ty) < first] = -2
    return {int(w) for w in who if w != -2 or box is not None}


@dataclass(frozen=True, eq=False)
class Route:
    """A polyline route ``points (n, 2)`` with its arc lengths; planned with growth radius ``inflation``
    (level ``level`` of the agent's :func:`route_levels`)."""

    points: np.ndarray
    inflation: float
    level: int
    arc: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        seg = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        object.__setattr__(self, "arc", np.concatenate([[0.0], np.cumsum(seg)]))

    @property
    def length(self) -> float:
        return float(self.arc[-1])

    def at(self, s: float) -> np.ndarray:
        """The point at arc length s (clipped to the route)."""
        return self.points_at(np.array([s], float))[0]

    def points_at(self, s: np.ndarray) -> np.ndarray:
        """The points at arc lengths s (clipped to the route), ``(len(s), 2)``."""
        s = np.clip(np.asarray(s, float), 0.0, self.length)
        return np.column_stack([np.interp(s, self.arc, self.points[:, 0]), np.interp(s, self.arc, self.points[:, 1])])

    def project(self, x: np.ndarray, lo: float = 0.0, hi: float = np.inf) -> tuple[float, float]:
        """(arc length, distance) of the point of the route's part [lo, hi] closest to x (exact: on each
        segment the distance is convex in the arc length, so the clipped projection is that part's closest)."""
        x = np.asarray(x, float)
        lo, hi = max(lo, 0.0), min(hi, self.length)
        if hi <= lo:
            return lo, float(np.linalg.norm(x - self.at(lo)))
        sa, sb = self.arc[:-1], self.arc[1:]
        a, b = self.points[:-1], self.points[1:]
        seglen = sb - sa
        use = (np.maximum(sa, lo) <= np.minimum(sb, hi)) & (seglen > 0)
        t = np.einsum("ij,ij->i", x - a, b - a) / np.where(seglen > 0, seglen**2, 1.0)
        s = np.clip(sa + np.clip(t, 0.0, 1.0) * seglen, np.maximum(sa, lo), np.minimum(sb, hi))[use]
        d = np.linalg.norm(self.points_at(s) - x, axis=1)
        k = int(np.argmin(d))
        return float(s[k]), float(d[k])

    def distance_to(self, x: np.ndarray, lo: float = 0.0, hi: float = np.inf) -> float:
        return self.project(x, lo, hi)[1]

    def project_many(self, xs: np.ndarray, lo: float = 0.0, hi: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`project` for many points at once: arc lengths and distances ``(m,)`` of the points of the
        route's part [lo, hi] closest to each row of ``xs (m, 2)`` (one array pass instead of m calls)."""
        xs = np.asarray(xs, float).reshape(-1, 2)
        lo, hi = max(lo, 0.0), min(hi, self.length)
        if hi <= lo:
            return np.full(len(xs), lo), np.linalg.norm(xs - self.at(lo), axis=1)
        sa, sb = self.arc[:-1], self.arc[1:]
        a, b = self.points[:-1], self.points[1:]
        seglen = sb - sa
        use = (np.maximum(sa, lo) <= np.minimum(sb, hi)) & (seglen > 0)
        sa, sb, a, b, seglen = sa[use], sb[use], a[use], b[use], seglen[use]
        ab = b - a
        rel = xs[:, None, :] - a[None, :, :]  # (m, segments, 2)
        t = np.einsum("msk,sk->ms", rel, ab) / seglen**2
        s = np.clip(sa + np.clip(t, 0.0, 1.0) * seglen, np.maximum(sa, lo), np.minimum(sb, hi))
        pts = a[None] + ((s - sa) / seglen)[..., None] * ab[None]
        d = np.linalg.norm(pts - xs[:, None, :], axis=2)
        k = np.argmin(d, axis=1)
        rows = np.arange(len(xs))
        return s[rows, k], d[rows, k]


def half_width(p: AgentParams) -> float:
    """max |y| over the body in its own frame: how far it reaches sideways of its heading line."""
    return float(np.max(np.abs(p.body.vertices[:, 1])))


def route_levels(p: AgentParams, d_min: float) -> tuple[float, float, float]:
    """Growth radii tried in order: rho_i + m_i(N) + d_min (room for the last stage's margin), then
    rho_i + m_i(1) + d_min (the next step's, any heading), then w_i + m_i(1) + d_min with w_i the body's half
    width (:func:`half_width`: the next step's, for a body heading along the route, as through a door)."""
    m1 = float(p.m[1])
    return (float(p.rho + p.m[-1] + d_min), float(p.rho + m1 + d_min), float(half_width(p) + m1 + d_min))


def necessary_radius(p: AgentParams, d_min: float) -> float:
    """r_c + d_min + m_i(0): every accepted plan keeps the head point this far from every obstacle, r_c being
    the radius of the largest disc about the head point inside the body (0 when the head point is outside it)."""
    depth = float(np.min(p.body.b))  # distances from the origin (head point) to the faces of the body
    return max(depth, 0.0) + d_min + float(p.m[0])


def _endpoint_radius(O: Polytope, r: float, ends: tuple[np.ndarray, ...]) -> float:
    near = min(point_polygon_distance(e, O) for e in ends)
    return min(r, ENDPOINT_FRACTION * near)


def grown_set(
    obstacles: list[Polytope],
    r: float,
    ends: tuple[np.ndarray, ...],
    workspace: Box,
    discs: tuple[tuple[np.ndarray, float], ...] = (),
    *,
    inner: bool = False,
) -> tuple[list[Polytope], list[float], Box]:
    """The grown polygons (radius r, shrunk per obstacle for an endpoint closer than r), their radii and the
    workspace box shrunk by r on every side an endpoint is not closer to. ``discs``: (centre, radius) of
    round obstacles (neighbours), grown by r too. ``inner``: :func:`grow_inner` instead of :func:`grow_outer`."""
    grow = grow_inner if inner else grow_outer
    polys, radii = [], []
    for O in obstacles:
        r_o = _endpoint_radius(O, r, ends)
        polys.append(grow(O, r_o))
        radii.append(r_o)
    for c, rad in discs:
        near = min(float(np.linalg.norm(np.asarray(e) - c)) for e in ends) - rad
        r_o = min(r, ENDPOINT_FRACTION * max(near, 0.0))
        if rad + r_o > 0:
            polys.append(disc_polygon(c, rad + r_o) if not inner else disc_polygon(c, (rad + r_o) * np.cos(np.pi / 12)))
            radii.append(r_o)
    x0, x1, y0, y1 = workspace
    E = np.array(ends)
    box = (
        x0 + min(r, float(E[:, 0].min() - x0)),
        x1 - min(r, float(x1 - E[:, 0].max())),
        y0 + min(r, float(E[:, 1].min() - y0)),
        y1 - min(r, float(y1 - E[:, 1].max())),
    )
    return polys, radii, box


def plan_route(
    start: np.ndarray,
    goal: np.ndarray,
    obstacles: list[Polytope],
    levels: tuple[float, ...],
    workspace: Box,
    discs: tuple[tuple[np.ndarray, float], ...] = (),
) -> Route | None:
    """The shortest route from start to goal around the obstacles grown by the first radius of ``levels``
    that admits one (:func:`grown_set`, outer growth), or None."""
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    for level, r in enumerate(levels):
        polys, _, box = grown_set(obstacles, r, (start, goal), workspace, discs)
        path, _ = shortest_path(start, goal, polys, box)
        if path is not None:
            return Route(points=path, inflation=float(r), level=level)
    return None


@dataclass(frozen=True)
class RouteIssue:
    """A route problem of one agent: ``kind`` = ``enclosed`` (no motion reaches the goal: an error) or
    ``narrow`` (only a route at the smaller growth radius exists: a note)."""

    agent: str
    field: str
    kind: str
    message: str
    numbers: dict[str, Any]


def route_issues(scenario: Scenario, params: list[AgentParams]) -> list[RouteIssue]:
    """Every agent's route problems (for ``drmpc check``): ``enclosed`` when even the head point, kept
    :func:`necessary_radius` from every obstacle (the inner growth) and inside the workspace, has no path from
    the start to the goal; ``narrow`` when the first growth radius of :func:`route_levels` admits no route."""
    obstacles = [o.polytope for o in scenario.obstacles]
    names = [o.id for o in scenario.obstacles]
    d_min = scenario.controller.d_min
    out: list[RouteIssue] = []
    for i, p in enumerate(params):
        start, goal = np.asarray(p.start[:2], float), np.asarray(p.goal, float)
        r_nec = necessary_radius(p, d_min)
        polys, _, _ = grown_set(obstacles, r_nec, (start, goal), scenario.workspace, inner=True)
        path, info = shortest_path(start, goal, polys, scenario.workspace)
        where = f"agents[{i}].goal"
        if path is None:
            around = [names[k] for k in info["goal_side"]]
            out.append(
                RouteIssue(
                    p.id,
                    where,
                    "enclosed",
                    f"no route from {p.id}'s start ({start[0]:.3g}, {start[1]:.3g}) to its goal "
                    f"({goal[0]:.3g}, {goal[1]:.3g}): "
                    f"the head point must keep {r_nec:.3f} m (inner body radius + d_min + sigma) from every "
                    f"obstacle, and the goal is enclosed by {', '.join(around) or 'the workspace walls'}"
                    + (" and the workspace walls" if around and info["box_reached"] else "")
                    + "; move the goal or open a gap",
                    {"radius": r_nec, "enclosing": around},
                )
            )
            continue
        levels = route_levels(p, d_min)
        route = plan_route(start, goal, obstacles, levels, scenario.workspace)
        if route is None or route.level > 0:
            used = (
                "no growth radius admits a route: the goal is the reference"
                if route is None
                else (
                    f"it is planned at {route.inflation:.3f} m"
                    + (
                        " (rho + m(1) + d_min)"
                        if route.level == 1
                        else " (half width + m(1) + d_min: heading along it)"
                    )
                )
            )
            out.append(
                RouteIssue(
                    p.id,
                    where,
                    "narrow",
                    f"{p.id}'s route needs a gap narrower than the growth {levels[0]:.3f} m (rho + m(N) + d_min); "
                    + used,
                    {"radius": levels[0], "levels": list(levels), "used": None if route is None else route.inflation},
                )
            )
    return out
