"""Meetings (docs/formulation.md §9.1, drmpc.agents.meeting): the ring of a hub fits its hold points with a gap
and the half-gap rows let it turn as one; crossings, hubs, roundabouts and yield points are what they say."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drmpc.agents.meeting import (
    HUB_GAPS,
    crossing,
    find_hub,
    free_hold_point,
    hub_radius,
    meets,
    roundabout,
    yield_point,
)
from drmpc.agents.roadmap import Route
from drmpc.core import from_vertices
from drmpc.design import pair_row


def _route(*pts) -> Route:
    return Route(points=np.array(pts, float), inflation=0.5, level=0)


@settings(max_examples=60, deadline=None)
@given(st.integers(3, 40), st.floats(0.5, 3.0), st.floats(0.0, 2 * np.pi), st.sampled_from(HUB_GAPS))
def test_the_ring_fits_n_hold_points_and_the_half_gap_rows_let_it_turn(n, D, a0, g):
    """n hold points equally spaced on the hub's ring are D + gap apart; turning them all by the step the
    formulation states (|dh| cos(pi/n - phi/2) = gap/2) meets every agent's half-gap row against every other
    (so simultaneous updates can make it), and a turn 10 % larger breaks one."""
    R = hub_radius(n, D, g)
    ang = a0 + 2 * np.pi * np.arange(n) / n
    H = R * np.column_stack([np.cos(ang), np.sin(ang)])
    chord = float(np.linalg.norm(H[1] - H[0]))
    assert chord == pytest.approx(D + g, rel=1e-9)
    gap = chord - D - 1e-4  # pair_row's pad

    def turned(phi: float) -> np.ndarray:
        c, s = np.cos(phi), np.sin(phi)
        return H @ np.array([[c, s], [-s, c]])

    # the largest phi with 2 R sin(phi/2) cos(pi/n - phi/2) <= gap/2 (bisection: increasing on the range)
    lo, hi = 0.0, np.pi / n
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if 2 * R * np.sin(mid / 2) * np.cos(np.pi / n - mid / 2) <= gap / 2 else (lo, mid)
    for phi, ok in ((lo * (1 - 1e-9), True), (1.1 * lo, False)):
        Hn = turned(phi)
        worst = min(
            float(r.a @ Hn[i]) - r.c
            for i in range(n)
            for j in range(n)
            if i != j
            for r in [pair_row(H[i], H[j], D, "")]
        )
        assert (worst >= -1e-12) == ok, (phi, worst)
    # the step along the ring is about gap / (2 cos(pi / n)) (small turns: n >= 6)
    if n >= 6:
        assert 2 * R * np.sin(lo / 2) == pytest.approx(gap / (2 * np.cos(np.pi / n)), rel=0.1)


def test_crossing_is_the_crossing_point_or_the_middle_of_a_shared_line():
    a = _route((3.0, 0.0), (-3.0, 0.0))
    b = _route((0.0, 3.0), (0.0, -3.0))
    c = crossing(a, 0.0, b, 0.0, 1.0)
    assert c is not None and np.linalg.norm(c) < 0.2
    back = _route((-3.0, 0.0), (3.0, 0.0))  # an antipodal partner: the same line, the other way
    c = crossing(a, 0.0, back, 0.0, 1.0)
    assert c is not None and np.linalg.norm(c) < 0.2
    far = _route((0.0, 3.0), (5.0, 3.0))
    assert crossing(a, 0.0, far, 0.0, 1.0) is None
    # the next 0.5 m of each (from the plans' ends): 6 m apart they do not meet yet, 1 m apart they do
    assert not meets(a, 0.0, back, 0.0, 1.0) and meets(a, 2.5, back, 2.5, 1.0)
    assert not meets(a, 0.0, b, 0.0, 1.0) and meets(a, 2.5, b, 2.5, 1.0)


def test_find_hub_needs_three_agents_within_a_hold_distance():
    pts = {"b": np.array([0.1, 0.0]), "c": np.array([-0.1, 0.05]), "d": np.array([5.0, 5.0])}
    centre, group = find_hub(pts, 1.0)
    assert group == ("b", "c") and np.linalg.norm(centre - [0.0, 0.025]) < 1e-12
    assert find_hub({"b": np.zeros(2)}, 1.0) is None
    assert find_hub({"b": np.zeros(2), "d": np.array([5.0, 0.0])}, 1.0) is None


def test_the_roundabout_turns_counter_clockwise_on_the_ring_and_ends_at_the_goal():
    x, goal = np.array([3.0, 0.0]), np.array([-3.0, 0.0])
    pts = roundabout(x, goal, np.zeros(2), 2.5)
    assert np.allclose(pts[0], x) and np.allclose(pts[-1], goal)
    ring = pts[1:-1]
    assert np.allclose(np.linalg.norm(ring, axis=1), 2.5)
    ang = np.unwrap(np.arctan2(ring[:, 1], ring[:, 0]))
    assert np.all(np.diff(ang) > 0) and ang[-1] - ang[0] == pytest.approx(np.pi)  # CCW, half a turn
    assert np.all(ring[1:-1, 1] > 0)  # from the east to the west by the north: keep right


def test_the_yield_point_is_free_off_the_routes_yielded_to_and_away_from_the_others():
    wall = from_vertices(np.array([[-0.2, 0.9], [0.2, 0.9], [0.2, 5.0], [-0.2, 5.0]]))
    box = (-4.8, 4.8, -3.8, 3.8)
    R_obs = 0.78

    def free(q):
        return free_hold_point(q, box, [wall], R_obs)

    theirs = _route((-1.0, 0.0), (3.5, 0.0))
    mine = _route((1.5, 0.0), (-3.5, 0.0))
    other = (np.array([1.5, -2.0]), 1.8)
    q = yield_point(np.array([1.5, 0.0]), np.array([-1.0, 0.0]), [(theirs, 0.0, 1.8)], [other], free, [wall], mine)
    assert q is not None and free(q)
    assert theirs.distance_to(q) >= 1.8 + 0.1 - 1e-9
    assert np.linalg.norm(q - other[0]) >= 1.8
    assert q[1] > 0  # the right of a robot driving to -x is +y (and the other neighbour is below)
    # nothing free: a box too small for any point off the route
    narrow = lambda q: abs(q[1]) < 1.0  # noqa: E731
    assert yield_point(np.array([1.5, 0.0]), np.array([-1.0, 0.0]), [(theirs, 0.0, 1.8)], [], narrow, [], mine) is None


def test_the_team_roundabout_is_the_same_for_every_agent_and_none_for_two():
    """circle8: all eight routes cross at the centre, every router takes the same ring at the start (the
    computation needs no communication: the routes from the starts); a two-robot corridor has no hub."""
    from drmpc.agents import Router
    from drmpc.agents.meeting import team_roundabout
    from drmpc.design import derive_params
    from drmpc.scenario import load_scenario

    sc = load_scenario("circle8")
    params = derive_params(sc)[0]
    centre, members, _ = team_roundabout(sc, params)
    assert np.allclose(centre, 0.0, atol=1e-9) and members == tuple(range(8))
    hubs = [Router(sc, params, k).hub for k in range(8)]
    assert all(h is not None for h in hubs)
    assert all(np.allclose(h[0], hubs[0][0]) and h[1] == hubs[0][1] for h in hubs)
    cor = load_scenario("corridor")
    assert team_roundabout(cor, derive_params(cor)[0]) is None
