"""Placement checks: every start and goal inside the workspace, clear of the obstacles and of each other.

Every verdict is the exact polygon geometry of :mod:`drmpc.core` (independent of any optimiser). A
bounding-disc prefilter first drops the pairs that cannot touch: a pair whose bounding discs are farther apart
than the needed clearance (plus a small slack for rounding) is farther apart as polygons too and needs no exact
check, so a large scenario checks only its nearby pairs exactly. The checks run in a fixed order and the first
failure is reported, the same one as without the prefilter.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..core import Polytope, polygon_distance, signed_distance
from .fields import fail
from .spec import GOAL_TOLERANCE, AgentSpec, ObstacleSpec

#: slack of the disc test relative to the size of the coordinates: pairs whose discs are within
#: ``clearance + _SLACK * scale`` of each other always get the exact check (rounding cannot drop a pair)
_SLACK = 1e-9

#: bounding discs of a list of shapes: centres ``(n, 2)`` and radii ``(n,)``
Discs = tuple[np.ndarray, np.ndarray]


def bounding_discs(polytopes: Sequence[Polytope]) -> Discs:
    """Discs that contain the polygons: centre the mean of the vertices, radius the farthest vertex from it."""
    if not polytopes:
        return np.zeros((0, 2)), np.zeros(0)
    centres = np.array([p.vertices.mean(axis=0) for p in polytopes], dtype=float)
    radii = np.array(
        [float(np.max(np.linalg.norm(p.vertices - c, axis=1))) for p, c in zip(polytopes, centres, strict=True)]
    )
    return centres, radii


def may_touch(a: Discs, b: Discs, clearance: float = 0.0) -> np.ndarray:
    """``(len(a), len(b))`` booleans: False where disc ``a[i]`` is farther than ``clearance`` from disc ``b[j]``.

    False is a verdict (the shapes inside are farther apart than ``clearance`` too); True only means that the
    exact check must decide.
    """
    (ca, ra), (cb, rb) = a, b
    if not len(ra) or not len(rb):
        return np.zeros((len(ra), len(rb)), dtype=bool)
    gap = np.linalg.norm(ca[:, None, :] - cb[None, :, :], axis=2) - ra[:, None] - rb[None, :]
    scale = 1.0 + max(float(np.abs(ca).max()), float(np.abs(cb).max())) + float(ra.max()) + float(rb.max())
    return gap <= clearance + _SLACK * scale


def _fmt_box(ws: tuple[float, float, float, float]) -> str:
    return f"[{ws[0]:g}, {ws[1]:g}] x [{ws[2]:g}, {ws[3]:g}]"


def check_placement(
    agents: tuple[AgentSpec, ...], obstacles: tuple[ObstacleSpec, ...], ws: tuple[float, float, float, float]
) -> None:
    """Starts and goals inside the workspace, clear of obstacles and of each other (raises ScenarioError)."""

    def inside(x: float, y: float) -> bool:
        return ws[0] <= x <= ws[1] and ws[2] <= y <= ws[3]

    for i, a in enumerate(agents):
        for key, point in (("start", a.start[:2]), ("goal", a.goal)):
            if not inside(*point):
                fail(
                    f"agents[{i}].{key}",
                    f"{a.start if key == 'start' else a.goal} is outside the workspace {_fmt_box(ws)}; "
                    f"move the {key} inside or enlarge 'workspace'",
                )
    with np.errstate(all="ignore"):
        obstacle_sets = [o.polytope for o in obstacles]
        shapes = {robot: robot.body for robot in {a.robot for a in agents}}  # frozen robots, usually one
        bodies = [shapes[a.robot].transform(np.array(a.start[:2]), a.start[2]) for a in agents]
        body_discs, obstacle_discs = bounding_discs(bodies), bounding_discs(obstacle_sets)
        goal_points = (np.array([a.goal for a in agents], dtype=float).reshape(-1, 2), np.zeros(len(agents)))
        body_near_obstacle = may_touch(body_discs, obstacle_discs)
        goal_near_obstacle = may_touch(goal_points, obstacle_discs)
        body_near_body = may_touch(body_discs, body_discs)
        for i, (a, body) in enumerate(zip(agents, bodies, strict=True)):
            for m, (o, poly) in enumerate(zip(obstacles, obstacle_sets, strict=True)):
                if body_near_obstacle[i, m] and polygon_distance(body, poly) <= 0.0:
                    depth = -signed_distance(body, poly)
                    verb = f"overlaps obstacle {o.id!r} by {depth:.3g} m" if depth > 0 else f"touches obstacle {o.id!r}"
                    how = f"{verb} (obstacles[{m}])"
                    fail(
                        f"agents[{i}].start",
                        f"the body of agent {a.id!r} at its start pose {a.start} {how}; move the start or "
                        "the obstacle so that the body is clear",
                    )
                if goal_near_obstacle[i, m] and poly.contains(np.array(a.goal)):
                    fail(
                        f"agents[{i}].goal",
                        f"{a.goal} lies inside obstacle {o.id!r} (obstacles[{m}]); move the goal out of it",
                    )
        for j in range(len(agents)):
            for i in range(j):
                if body_near_body[i, j] and polygon_distance(bodies[i], bodies[j]) <= 0.0:
                    fail(
                        f"agents[{j}].start",
                        f"the body of agent {agents[j].id!r} at its start pose {agents[j].start} overlaps "
                        f"the body of agent {agents[i].id!r} (agents[{i}]) at {agents[i].start}; move one "
                        "of the starts apart",
                    )
                gi, gj = agents[i].goal, agents[j].goal
                if math.hypot(gi[0] - gj[0], gi[1] - gj[1]) <= GOAL_TOLERANCE:
                    fail(
                        f"agents[{j}].goal",
                        f"{gj} is also the goal of agent {agents[i].id!r} (agents[{i}]); two robots cannot "
                        "both end there, give each agent its own goal",
                    )
