"""Placement checks: the bounding-disc prefilter never changes a verdict of the exact polygon check."""

from __future__ import annotations

import numpy as np
import pytest

from drmpc.core import Polytope, convex_hull, from_vertices, polygon_distance
from drmpc.errors import ScenarioError
from drmpc.scenario import AgentSpec, ObstacleSpec, RobotSpec, placement

#: gaps [m] between the bounding discs (or the bodies) of a near miss, around the rounding scale
NEAR_MISS = (-1e-6, -1e-9, -1e-12, 0.0, 1e-12, 1e-9, 1e-6)


def random_polygon(rng: np.random.Generator) -> Polytope:
    """A random convex polygon (hull of 3-9 random points, redrawn until non-degenerate)."""
    while True:
        points = rng.normal(size=(int(rng.integers(3, 10)), 2)) * rng.uniform(0.05, 2.0, size=2)
        hull = convex_hull(points)
        try:
            return from_vertices(hull)
        except Exception:  # a degenerate draw (collinear points): draw again
            continue


def disc(poly: Polytope) -> placement.Discs:
    return placement.bounding_discs([poly])


def farthest_direction(poly: Polytope) -> float:
    """The angle of the vertex farthest from the polygon's disc centre (that vertex lies on the disc)."""
    (c,), _ = disc(poly)
    v = poly.vertices[np.argmax(np.linalg.norm(poly.vertices - c, axis=1))] - c
    return float(np.arctan2(v[1], v[0]))


def verdicts(P: Polytope, Q: Polytope) -> tuple[bool, bool]:
    """(exact verdict, verdict with the prefilter first): True means the polygons touch or overlap."""
    exact = polygon_distance(P, Q) <= 0.0
    return exact, bool(placement.may_touch(disc(P), disc(Q))[0, 0]) and exact


def test_bounding_discs_contain_their_polygons():
    rng = np.random.default_rng(0)
    for _ in range(200):
        P = random_polygon(rng).transform(rng.uniform(-50, 50, size=2), rng.uniform(-np.pi, np.pi))
        (c,), (r,) = disc(P)
        assert np.all(np.linalg.norm(P.vertices - c, axis=1) <= r)
        assert np.isclose(np.max(np.linalg.norm(P.vertices - c, axis=1)), r)


def test_prefilter_gives_the_exact_verdicts_on_random_placements():
    rng = np.random.default_rng(1)
    counts = {"dropped": 0, "touching": 0, "clear_but_checked": 0}
    for _ in range(600):
        P, Q = random_polygon(rng), random_polygon(rng)
        P = P.transform(rng.uniform(-20, 20, size=2), rng.uniform(-np.pi, np.pi))
        Q = Q.transform(P.vertices.mean(axis=0) + rng.uniform(-4, 4, size=2), rng.uniform(-np.pi, np.pi))
        exact, filtered = verdicts(P, Q)
        assert filtered == exact
        near = bool(placement.may_touch(disc(P), disc(Q))[0, 0])
        counts["dropped"] += not near
        counts["touching"] += exact
        counts["clear_but_checked"] += near and not exact
    # the draw exercises all three outcomes: dropped by the discs, touching, clear only by the exact check
    assert min(counts.values()) > 30, counts


@pytest.mark.parametrize("gap", NEAR_MISS)
def test_prefilter_keeps_near_misses_at_the_disc_boundary(gap):
    """Two polygons turned so that their farthest vertices face each other across ``gap``: the discs nearly touch
    exactly where the polygons do, the hardest case for the prefilter."""
    rng = np.random.default_rng(2)
    for _ in range(100):
        P0, Q0 = random_polygon(rng), random_polygon(rng)
        (cp,), (rp,) = disc(P0)
        (cq,), (rq,) = disc(Q0)
        # P's farthest vertex points along +x from its centre at the origin, Q's along -x from (rp + rq + gap, 0)
        P = P0.transform(np.zeros(2), -farthest_direction(P0))
        P = P.transform(-disc(P)[0][0], 0.0)
        Q = Q0.transform(np.zeros(2), np.pi - farthest_direction(Q0))
        Q = Q.transform(np.array([rp + rq + gap, 0.0]) - disc(Q)[0][0], 0.0)
        exact, filtered = verdicts(P, Q)
        assert filtered == exact
        if gap < 0.0:
            assert exact, "facing vertices that pass each other must count as touching"
        if gap < 1e-6:
            assert placement.may_touch(disc(P), disc(Q))[0, 0], "a near miss must go to the exact check"


def test_prefilter_drops_pairs_clearly_apart():
    P = from_vertices([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    Q = P.transform(np.array([10.0, 0.0]), 0.0)
    assert not placement.may_touch(disc(P), disc(Q))[0, 0]
    assert placement.may_touch(disc(P), disc(Q), clearance=10.0)[0, 0]


def outcome(agents: tuple[AgentSpec, ...], obstacles: tuple[ObstacleSpec, ...]) -> str:
    try:
        placement.check_placement(agents, obstacles, (-6.0, 6.0, -6.0, 6.0))
    except ScenarioError as exc:
        return str(exc)
    return "clear"


def random_layout(rng: np.random.Generator, n: int) -> tuple[tuple[AgentSpec, ...], tuple[ObstacleSpec, ...]]:
    robot = RobotSpec()
    agents = []
    for k in range(n):
        start = (*(float(x) for x in rng.uniform(-5.5, 5.5, size=2)), float(rng.uniform(-np.pi, np.pi)))
        goal = tuple(float(x) for x in rng.uniform(-5.5, 5.5, size=2))
        agents.append(AgentSpec(id=f"a{k}", start=start, goal=goal, robot=robot))
    obstacles = []
    for m in range(int(rng.integers(0, 4))):
        poly = random_polygon(rng).transform(rng.uniform(-5, 5, size=2), 0.0)
        obstacles.append(ObstacleSpec(id=f"O{m}", vertices=tuple(map(tuple, poly.vertices.tolist()))))
    return tuple(agents), tuple(obstacles)


def test_check_placement_reports_what_the_exact_check_reports(monkeypatch):
    """Same scenarios with the prefilter and with every pair checked exactly: the same first failure (or none)."""
    rng = np.random.default_rng(3)
    layouts = [random_layout(rng, int(rng.integers(2, 12))) for _ in range(150)]
    # near misses between two bodies side by side (the default footprint is 0.4 m long): gap from touching
    robot = RobotSpec()
    for gap in NEAR_MISS:
        a = AgentSpec(id="a0", start=(0.0, 0.0, 0.0), goal=(1.0, 1.0), robot=robot)
        b = AgentSpec(id="a1", start=(0.4 + gap, 0.0, 0.0), goal=(2.0, 2.0), robot=robot)
        layouts.append(((a, b), ()))
    with_prefilter = [outcome(*layout) for layout in layouts]
    monkeypatch.setattr(placement, "may_touch", lambda a, b, clearance=0.0: np.ones((len(a[1]), len(b[1])), bool))
    exact = [outcome(*layout) for layout in layouts]
    assert with_prefilter == exact
    assert sum(o == "clear" for o in exact) > 20 and sum(o != "clear" for o in exact) > 20
    side_by_side = dict(zip(NEAR_MISS, exact[-len(NEAR_MISS) :], strict=True))
    assert all("overlaps the body of agent 'a0'" in side_by_side[g] for g in NEAR_MISS if g < 0.0), side_by_side
    assert side_by_side[1e-9] == side_by_side[1e-6] == "clear"
