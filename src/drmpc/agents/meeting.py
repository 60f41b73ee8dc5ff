"""Meetings of routes (docs/formulation.md §9.1): the geometry of the two rules that resolve them.

* **yielding** (two routes): :func:`meets` says whether the next stretch of two routes, from the plans' ends,
  comes within the hold distance D_ij; :func:`yield_point` finds the nearest point a hold point may take off
  the routes of the agents yielded to;
* **roundabout** (three or more routes crossing at one place, e.g. an antipodal swap): :func:`crossing` is
  where a neighbour's route meets the own one, :func:`find_hub` the largest group of such crossings within a
  hold distance of each other, :func:`hub_radius` the ring on which n hold points fit D apart with a gap, and
  :func:`roundabout` the route around the hub, counter-clockwise (everyone keeps right, so the ring turns as
  one and every pair's distance is kept while it turns).

* **team roundabout**: :func:`team_hub` is the hub of the routes planned from every start, the same for every
  agent (:func:`team_roundabout` plans them and keeps the answer per scenario).

Pure numpy; the one state is :func:`team_roundabout`'s cache. Nothing here enters a guarantee: the reference
is the cost's; the rows keep the robots safe whatever it is.
"""

from __future__ import annotations

import numpy as np

from ..core import Polytope
from ..design import AgentParams, closest_point, hold_distance
from ..scenario import Scenario
from .roadmap import Route, blocked, plan_route, route_levels

#: the stretch of each route (m, from the plans' ends) that :func:`meets` compares, and the pad on D_ij
YIELD_WINDOW = 0.5
YIELD_PAD = 0.1
#: the yield point is searched on these rings (m) about the plan's end, YIELD_RAYS points each
YIELD_RINGS = (0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0)
YIELD_RAYS = 24
#: a hub needs this many agents (the own one included) whose routes cross within a hold distance
HUB_MIN = 3
#: the ring's radius is (D_max + gap) / (2 sin(pi / n)): neighbouring hold points gap more than D apart, so the
#: half-gap rows let the ring turn by about gap / 2 per step whatever n; gaps tried in order (the first ring that
#: fits the workspace and the obstacles is taken)
HUB_GAPS = (0.3, 0.15, 0.075)
#: routes are sampled every HUB_STEP metres to find crossings; the ring's polyline has a corner every HUB_ARC
HUB_STEP = 0.25
HUB_ARC = np.deg2rad(10.0)


def meets(mine: Route, s_i: float, other: Route, s_j: float, D: float) -> bool:
    """True when the next ``YIELD_WINDOW`` metres of the two routes (from arc lengths s_i, s_j) come within
    D + ``YIELD_PAD`` of each other: the hold points would meet there."""
    q = mine.points_at(np.linspace(s_i, s_i + YIELD_WINDOW, 13))
    return any(other.distance_to(y, s_j, s_j + YIELD_WINDOW) < D + YIELD_PAD for y in q)


def free_hold_point(
    q: np.ndarray, box: tuple[float, float, float, float], obstacles: list[Polytope], R_obs: float
) -> bool:
    """q may be a hold point: inside the hold box and R_obs + ``YIELD_PAD`` from every obstacle."""
    x0, x1, y0, y1 = box
    if not (x0 <= q[0] <= x1 and y0 <= q[1] <= y1):
        return False
    return all(closest_point(q, O.vertices)[0] >= R_obs + YIELD_PAD for O in obstacles)


def yield_point(
    lead: np.ndarray,
    heading: np.ndarray,
    avoid: list[tuple[Route, float, float]],
    others: list[tuple[np.ndarray, float]],
    free: object,
    polys: list[Polytope],
    mine: Route | None = None,
) -> np.ndarray | None:
    """The yield point: on the nearest ring of ``YIELD_RINGS`` about ``lead`` with a point that a hold point
    may take (``free(q)``), in sight of ``lead`` (``polys``), D + pad from the rest of every route in ``avoid``
    (route, arc length, D) and D from the other neighbours' plan ends ``others`` (point, D); within a ring
    the point farthest along the own route ``mine``, then the one nearest the right of ``heading``. None
    when there is none."""
    right = float(np.arctan2(heading[1], heading[0])) - np.pi / 2
    for r in YIELD_RINGS:
        best: tuple[float, np.ndarray] | None = None
        for k in range(YIELD_RAYS if r > 0 else 1):
            a = 2 * np.pi * k / YIELD_RAYS
            q = lead + r * np.array([np.cos(a), np.sin(a)])
            if not free(q):  # type: ignore[operator]
                continue
            if any(R.distance_to(q, s_j) < D + YIELD_PAD for R, s_j, D in avoid):
                continue
            if any(float(np.linalg.norm(q - c)) < D for c, D in others):
                continue
            if r > 0 and blocked(lead, q, polys)[0]:
                continue
            score = -(mine.project(q)[0] if mine is not None else 0.0) + 0.2 * (1.0 - float(np.cos(a - right)))
            if best is None or score < best[0]:
                best = (score, q)
        if best is not None:
            return best[1]
    return None


def crossing(mine: Route, s_i: float, other: Route, s_j: float, D: float) -> np.ndarray | None:
    """Where the own remaining route (from s_i) meets the other's remaining route (from s_j): the middle of the
    first stretch of the own route within D of the other's (a crossing: about the crossing point; two routes
    along one line, as in an antipodal swap: the middle of the shared part); None when they stay D apart."""
    if mine.length - s_i <= 1e-9:
        return None
    s = np.append(np.arange(s_i, mine.length, HUB_STEP), mine.length)
    pts = mine.points_at(s)
    near = other.project_many(pts, s_j)[1] < D
    if not near.any():
        return None
    first = int(np.argmax(near))
    last = first + (int(np.argmin(near[first:])) - 1 if not near[first:].all() else len(near) - first - 1)
    return mine.at(0.5 * (s[first] + s[last]))


def find_hub(points: dict[str, np.ndarray], reach: float) -> tuple[np.ndarray, tuple[str, ...]] | None:
    """The largest group of crossing points (neighbour id -> point) within ``reach`` of their mean, when it
    makes a hub with the own agent (``HUB_MIN``); (centre, ids) or None. Ties go to the first id in order."""
    if len(points) + 1 < HUB_MIN:
        return None
    ids = sorted(points)
    best: tuple[str, ...] = ()
    for a in ids:
        group = tuple(b for b in ids if float(np.linalg.norm(points[b] - points[a])) <= reach)
        if len(group) > len(best):
            best = group
    if len(best) + 1 < HUB_MIN:
        return None
    centre = np.mean([points[b] for b in best], axis=0)
    group = tuple(b for b in best if float(np.linalg.norm(points[b] - centre)) <= reach)
    if len(group) + 1 < HUB_MIN:
        return None
    return np.mean([points[b] for b in group], axis=0), group


def hub_radius(n: int, D_max: float, gap: float = HUB_GAPS[0]) -> float:
    """The ring on which n equally spaced hold points are D_max + gap apart: (D_max + gap) / (2 sin(pi / n))."""
    return float((D_max + gap) / (2.0 * np.sin(np.pi / max(n, 3))))


def roundabout(x: np.ndarray, goal: np.ndarray, centre: np.ndarray, radius: float) -> np.ndarray:
    """The route around the hub: from x to the ring point in x's direction from the centre, counter-clockwise
    along the ring (a corner every ``HUB_ARC``) to the goal's direction, then to the goal; ``(n, 2)``."""
    x, goal, c = (np.asarray(v, float) for v in (x, goal, centre))
    a_in = float(np.arctan2(x[1] - c[1], x[0] - c[0]))
    a_out = float(np.arctan2(goal[1] - c[1], goal[0] - c[0]))
    sweep = (a_out - a_in) % (2 * np.pi)
    m = max(1, int(np.ceil(sweep / HUB_ARC)))
    a = a_in + sweep * np.arange(m + 1) / m
    ring = c + radius * np.column_stack([np.cos(a), np.sin(a)])
    pts = np.vstack([x, ring, goal])
    keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9])
    return pts[keep]


def team_hub(routes: list[Route], D: float) -> tuple[np.ndarray, tuple[int, ...]] | None:
    """The team's roundabout, the same for every agent that computes it from the same routes (the routes planned
    from the starts: every agent knows every start and goal): for each agent a in order, the crossings of its
    route with every other (:func:`crossing`, hold distance D) grouped by :func:`find_hub`; the largest group
    (ties: the first agent) with a in it. (centre, sorted agent indices) or None."""
    best: tuple[int, np.ndarray, tuple[int, ...]] | None = None
    for a, R_a in enumerate(routes):
        points = {}
        for b, R_b in enumerate(routes):
            if b != a:
                c = crossing(R_a, 0.0, R_b, 0.0, D)
                if c is not None:
                    points[f"{b:06d}"] = c
        found = find_hub(points, D)
        if found is None:
            continue
        centre, group = found
        members = tuple(sorted({a, *(int(g) for g in group)}))
        if best is None or len(members) > best[0]:
            best = (len(members), centre, members)
    return None if best is None else (best[1], best[2])


#: team roundabouts by scenario (:func:`team_roundabout`): every agent of a process computes the same one
_TEAM_HUBS: dict[tuple, tuple[np.ndarray, tuple[int, ...], float] | None] = {}


def team_roundabout(scenario: Scenario, params: list[AgentParams]) -> tuple[np.ndarray, tuple[int, ...], float] | None:
    """(centre, member indices, the largest D_ij of the team) of :func:`team_hub` on the routes planned from every
    start with every agent's radii, or None; computed once per scenario and process."""
    d_min = float(scenario.controller.d_min)
    obstacles = [o.polytope for o in scenario.obstacles]
    key = (
        tuple((tuple(np.round(q.start[:2], 9)), tuple(np.round(q.goal, 9)), route_levels(q, d_min)) for q in params),
        tuple(tuple(map(tuple, np.round(O.vertices, 9))) for O in obstacles),
        tuple(scenario.workspace),
        d_min,
    )
    if key not in _TEAM_HUBS:
        routes = [
            plan_route(
                np.asarray(q.start[:2], float),
                np.asarray(q.goal, float),
                obstacles,
                route_levels(q, d_min),
                scenario.workspace,
            )
            for q in params
        ]
        D_max = max((hold_distance(a, b, d_min) for a in params for b in params if a.id != b.id), default=0.0)
        found = None if len(params) < HUB_MIN or any(R is None for R in routes) else team_hub(routes, D_max)  # type: ignore[arg-type]
        _TEAM_HUBS[key] = None if found is None else (found[0], found[1], D_max)
    return _TEAM_HUBS[key]
