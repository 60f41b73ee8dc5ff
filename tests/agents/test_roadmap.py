"""Roadmaps: the two disc growths bracket O + B(r), routes clear the grown obstacles in exact geometry, and
an enclosed goal is reported with its numbers."""

from __future__ import annotations

import numpy as np
import pytest

from builders import random_convex
from drmpc.agents import (
    MAX_TURN,
    blocked,
    grow_inner,
    grow_outer,
    grown_set,
    necessary_radius,
    plan_route,
    route_issues,
    route_levels,
    shortest_path,
)
from drmpc.core import Polytope, point_polygon_distance, segment_distance
from drmpc.design import derive_params
from drmpc.scenario import load_scenario


def _segment_polygon_distance(a: np.ndarray, b: np.ndarray, O: Polytope) -> float:
    """Exact distance of a segment to a convex polygon, from the core's segment and point distances."""
    if point_polygon_distance(a, O) == 0.0 or point_polygon_distance(b, O) == 0.0:
        return 0.0
    V = O.vertices
    return min(segment_distance(a, b, V[i], V[(i + 1) % len(V)]) for i in range(len(V)))


@pytest.mark.parametrize("seed", range(6))
def test_outer_growth_contains_the_disc_growth_and_inner_lies_inside(seed):
    rng = np.random.default_rng(seed)
    O = random_convex(rng, n=7, scale=0.8)
    r = float(rng.uniform(0.1, 1.5))
    outer, inner = grow_outer(O, r), grow_inner(O, r)
    # every point within r of O is inside the outer polygon (points on and near the boundary of O + B(r))
    d = rng.normal(size=(400, 2))
    d /= np.linalg.norm(d, axis=1)[:, None]
    for y in O.vertices[rng.integers(0, len(O.vertices), 400)] + r * d * rng.uniform(0, 1, (400, 1)):
        assert point_polygon_distance(y, O) <= r + 1e-12
        assert outer.contains(y, 1e-9)
    # the outer polygon is at most r / cos(MAX_TURN / 2) from O; the inner one's vertices lie on O + B(r)
    assert max(point_polygon_distance(v, O) for v in outer.vertices) <= r / np.cos(MAX_TURN / 2) + 1e-9
    assert max(point_polygon_distance(v, O) for v in outer.vertices) > r - 1e-9
    for v in inner.vertices:
        assert point_polygon_distance(v, O) == pytest.approx(r, abs=1e-9)
    # both are convex, counter-clockwise, with unit rows that hold their own vertices
    for P in (outer, inner):
        assert np.allclose(np.linalg.norm(P.A, axis=1), 1.0)
        assert np.all(P.vertices @ P.A.T <= P.b + 1e-9)
        assert P.area > O.area


def test_blocked_is_the_interior_test():
    sq = Polytope(
        A=np.array([[1.0, 0], [0, 1], [-1, 0], [0, -1]]),
        b=np.ones(4),
        vertices=np.array([[1.0, 1], [-1, 1], [-1, -1], [1, -1]]),
    )
    a = np.array([[-2.0, 0.0], [-2.0, 1.0], [-2.0, 1.0 + 1e-6], [0.0, 0.0], [1.0, -1.0]])
    b = np.array([[2.0, 0.0], [2.0, 1.0], [2.0, 1.0 + 1e-6], [0.1, 0.0], [1.0, 1.0]])
    # through it; along a face; just outside; inside; along a face
    assert blocked(a, b, [sq]).tolist() == [True, False, False, True, False]


@pytest.mark.parametrize("seed", range(8))
def test_routes_clear_every_grown_obstacle_in_exact_geometry(seed):
    rng = np.random.default_rng(200 + seed)
    obstacles = [random_convex(rng, n=6, scale=0.5, center=rng.uniform(1.0, 7.0, 2)) for _ in range(6)]
    ws = (0.0, 8.0, 0.0, 8.0)
    start, goal = np.array([0.3, 0.4]), np.array([7.6, 7.5])
    r = float(rng.uniform(0.1, 0.4))
    route = plan_route(start, goal, obstacles, (r,), ws)
    assert route is not None
    P = route.points
    assert np.allclose(P[0], start) and np.allclose(P[-1], goal)
    _, radii, box = grown_set(obstacles, r, (start, goal), ws)
    for a, b in zip(P[:-1], P[1:], strict=True):
        for O, r_o in zip(obstacles, radii, strict=True):
            assert _segment_polygon_distance(a, b, O) >= r_o - 1e-7
    assert np.all(P[:, 0] >= box[0] - 1e-9) and np.all(P[:, 0] <= box[1] + 1e-9)
    assert np.all(P[:, 1] >= box[2] - 1e-9) and np.all(P[:, 1] <= box[3] + 1e-9)
    assert route.length >= np.linalg.norm(goal - start) - 1e-9


def _distances(Y: np.ndarray, O: Polytope) -> np.ndarray:
    """Exact distances of the points Y to the convex polygon O (0 inside), vectorised over its edges."""
    V, W = O.vertices, np.roll(O.vertices, -1, axis=0)
    e = W - V
    t = np.clip(np.einsum("pej,ej->pe", Y[:, None, :] - V[None], e) / np.einsum("ej,ej->e", e, e), 0.0, 1.0)
    d = np.linalg.norm(Y[:, None, :] - (V[None] + t[..., None] * e[None]), axis=2).min(axis=1)
    return np.where(np.all(Y @ O.A.T <= O.b, axis=1), 0.0, d)


def test_no_path_agrees_with_a_grid_search_of_the_free_space():
    """Seed 101 at r = 0.552 disconnects the start from the goal: the roadmap (inner growth, so a "no path" is
    a statement about O + B(r) itself) and a flood fill of the free grid cells of O + B(r) agree."""
    from scipy.ndimage import label

    rng = np.random.default_rng(101)
    obstacles = [random_convex(rng, n=6, scale=0.5, center=rng.uniform(1.0, 7.0, 2)) for _ in range(6)]
    ws, start, goal = (0.0, 8.0, 0.0, 8.0), np.array([0.3, 0.4]), np.array([7.6, 7.5])
    r = 0.552
    polys, radii, box = grown_set(obstacles, r, (start, goal), ws, inner=True)
    assert shortest_path(start, goal, polys, box)[0] is None
    xs, ys = np.linspace(box[0], box[1], 160), np.linspace(box[2], box[3], 160)
    gx, gy = np.meshgrid(xs, ys)
    Y = np.column_stack([gx.ravel(), gy.ravel()])
    free = np.all([_distances(Y, O) > r for O in obstacles], axis=0).reshape(gx.shape)
    lab, _ = label(free)
    cell = lambda p: (int(np.argmin(abs(ys - p[1]))), int(np.argmin(abs(xs - p[0]))))  # noqa: E731
    assert lab[cell(start)] != lab[cell(goal)]
    # and a radius that opens the way gives a route
    assert plan_route(start, goal, obstacles, (0.2,), ws) is not None


def test_no_obstacle_gives_the_straight_line_and_a_wall_bends_the_route():
    ws = (-5.0, 5.0, -5.0, 5.0)
    start, goal = np.array([-3.0, 0.0]), np.array([3.0, 0.0])
    straight = plan_route(start, goal, [], (0.5,), ws)
    assert straight is not None and len(straight.points) == 2 and straight.length == pytest.approx(6.0)
    wall = Polytope(
        A=np.array([[1.0, 0], [0, 1], [-1, 0], [0, -1]]),
        b=np.array([0.1, 2.0, 0.1, 2.0]),
        vertices=np.array([[0.1, 2.0], [-0.1, 2.0], [-0.1, -2.0], [0.1, -2.0]]),
    )
    bent = plan_route(start, goal, [wall], (0.5,), ws)
    assert bent is not None
    # around the end of the wall: at least the way over the grown corner (0.1 + 0.5, 2 + 0.5) and back
    via = np.array([0.0, 2.5])
    assert bent.length >= 2 * np.linalg.norm(via - start) - 1e-6
    assert bent.length <= 2 * np.linalg.norm(np.array([0.6, 2.0 + 0.5 / np.cos(MAX_TURN / 2)]) - start) + 1e-6


def test_shortest_path_reports_no_path_and_who_encloses_the_goal():
    ring = [
        Polytope(A=A, b=b, vertices=V)
        for A, b, V in [
            _box(-2, 2, 1.5, 2),
            _box(-2, 2, -2, -1.5),
            _box(-2, -1.5, -1.6, 1.6),  # overlapping its neighbours (touching ones leave a seam of zero width)
            _box(1.5, 2, -1.6, 1.6),
        ]
    ]
    path, info = shortest_path(np.array([-4.0, 0.0]), np.zeros(2), ring, (-5.0, 5.0, -5.0, 5.0))
    assert path is None
    assert info["goal_side"] == [0, 1, 2, 3] and not info["box_reached"]


def _box(x0, x1, y0, y1):
    A = np.array([[1.0, 0], [0, 1], [-1, 0], [0, -1]])
    b = np.array([x1, y1, -x0, -y0], float)
    V = np.array([[x1, y1], [x0, y1], [x0, y0], [x1, y0]], float)
    return A, b, V


def _room(gap: float) -> dict:
    """A goal inside a walled square with a door of width ``gap`` (0: closed) on its west side."""
    half = gap / 2
    walls = [
        [[-2.0, 1.5], [2.0, 1.5], [2.0, 2.0], [-2.0, 2.0]],
        [[-2.0, -2.0], [2.0, -2.0], [2.0, -1.5], [-2.0, -1.5]],
        [[1.5, -1.5], [2.0, -1.5], [2.0, 1.5], [1.5, 1.5]],
    ]
    if gap > 0:
        walls += [
            [[-2.0, half], [-1.5, half], [-1.5, 1.5], [-2.0, 1.5]],
            [[-2.0, -1.5], [-1.5, -1.5], [-1.5, -half], [-2.0, -half]],
        ]
    else:
        walls += [[[-2.0, -1.5], [-1.5, -1.5], [-1.5, 1.5], [-2.0, 1.5]]]
    return {
        "name": "room",
        "dt": 0.6,
        "horizon": 12,
        "workspace": [-6.0, 6.0, -6.0, 6.0],
        "agents": [{"id": "a", "start": [-5.0, 0.0, 0.0], "goal": [0.0, 0.0]}],
        "obstacles": [{"id": f"W{k}", "vertices": w} for k, w in enumerate(walls)],
        "controller": {"terminal": {"mode": "hold"}},
    }


def test_an_enclosed_goal_is_an_error_with_the_enclosing_obstacles_and_the_radius():
    sc = load_scenario(_room(0.0))
    params = derive_params(sc)[0]
    issues = route_issues(sc, params)
    assert [i.kind for i in issues] == ["enclosed"]
    (issue,) = issues
    assert issue.field == "agents[0].goal" and issue.agent == "a"
    assert sorted(issue.numbers["enclosing"]) == ["W0", "W1", "W2", "W3"]
    assert issue.numbers["radius"] == pytest.approx(necessary_radius(params[0], sc.controller.d_min))
    assert "W0" in issue.message and f"{issue.numbers['radius']:.3f}" in issue.message


def test_a_door_the_head_point_fits_is_not_enclosed_and_a_narrower_one_is():
    sc = load_scenario(_room(2.6))
    params = derive_params(sc)[0]
    r_nec = necessary_radius(params[0], sc.controller.d_min)
    assert [i.kind for i in route_issues(sc, params)] == []
    wide_enough = load_scenario(_room(2 * r_nec + 0.02))
    assert "enclosed" not in [i.kind for i in route_issues(wide_enough, derive_params(wide_enough)[0])]
    too_narrow = load_scenario(_room(2 * r_nec - 0.02))
    assert [i.kind for i in route_issues(too_narrow, derive_params(too_narrow)[0])] == ["enclosed"]


def test_a_door_only_a_body_heading_through_fits_is_a_narrow_note_with_the_radius_used():
    sc = load_scenario(_room(2.6))
    levels = route_levels(derive_params(sc)[0][0], sc.controller.d_min)
    assert levels[0] > levels[1] > levels[2]
    gap = levels[2] + levels[1]  # between 2 levels[2] and 2 levels[1]
    door = load_scenario(_room(gap))
    params = derive_params(door)[0]
    (issue,) = route_issues(door, params)
    assert issue.kind == "narrow" and issue.numbers["used"] == pytest.approx(levels[2])
    route = plan_route(
        params[0].start[:2], params[0].goal, [o.polytope for o in door.obstacles], levels, door.workspace
    )
    assert route is not None and route.level == 2


def test_project_many_agrees_with_project_point_by_point():
    """The vectorised projection (used by the roundabout's crossing search) gives what project gives, for points
    all around a bent route and for clipped parts of it, including a part shorter than a segment."""
    from drmpc.agents.roadmap import Route

    R = Route(points=np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 0.0], [3.0, 1.5], [1.0, 3.0]]), inflation=0.1, level=0)
    rng = np.random.default_rng(3)
    xs = rng.uniform(-1.0, 4.0, size=(200, 2))
    for lo, hi in ((0.0, np.inf), (1.3, 2.9), (2.5, 2.6), (3.0, 3.0), (0.0, 0.5)):
        s, d = R.project_many(xs, lo, hi)
        for x, sk, dk in zip(xs, s, d, strict=True):
            s1, d1 = R.project(x, lo, hi)
            assert abs(dk - d1) <= 1e-12
            assert abs(sk - s1) <= 1e-9 or abs(np.linalg.norm(R.at(sk) - x) - d1) <= 1e-12
