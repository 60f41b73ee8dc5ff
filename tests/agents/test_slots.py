"""Slot planning on hand-made plans, without a solver: exact culling by the compatibility bound, the slot
count chosen among the prebuilt ones, and slot tables that keep keys in their slots across steps."""

from __future__ import annotations

import numpy as np
import pytest

from drmpc.agents import SLOT_SIZES, SlotPlanner, assign, slot_count, slot_geometry, slot_sizes
from drmpc.core import box, point_polygon_distance, polygon_distance
from drmpc.exchange import AssumedPlan

N = 4
D_MIN = 0.1
R = 0.3  # own culling radius at every stage: the un-grown body about the head point plus eps_p


def straight(y: float = 0.0, step: float = 0.4) -> np.ndarray:
    """Assumed trajectory (N+1, 3) along the x axis at height y: head points x = 0, step, ..., N step."""
    X = np.zeros((N + 1, 3))
    X[:, 0] = step * np.arange(N + 1)
    X[:, 1] = y
    return X


def planner(obstacles, bodies=None, radius=R, margins=None):
    return SlotPlanner(N, obstacles, bodies or {}, np.full(N + 1, radius), D_MIN, margins)


def test_far_obstacle_is_culled_and_near_one_kept_stage_by_stage():
    # the head points of stages 1..4 are x = 0.6, 1.2, 1.8, 2.4 on y = 0; reach = R + d_min = 0.4
    near = box(0.2, 0.2, center=(1.2, 0.45))  # lower face at y = 0.35 < 0.4, above x in [1.1, 1.3]
    beyond = box(0.2, 0.2, center=(1.2, 0.55))  # lower face at y = 0.45 > 0.4: out of reach everywhere
    far = box(1.0, 1.0, center=(10.0, 10.0))
    rel = planner([near, beyond, far]).relevance(straight(step=0.6), {}, exact=True)
    assert list(rel) == [("o", 0), ("o", 1), ("o", 2)]
    # only x = 1.2 faces the near box's lower face; x = 0.6 and 1.8 are 0.5 beyond its side faces
    np.testing.assert_array_equal(rel[("o", 0)], [False, True, False, False])
    assert not rel[("o", 1)].any()
    assert not rel[("o", 2)].any()


def test_a_culled_obstacle_keeps_d_min_from_every_point_within_reach():
    """What makes culling exact: no body within R of the assumed head point can come near a culled set."""
    obstacles = [box(0.3, 0.2, center=(x, y)) for x in (0.2, 0.9, 1.5) for y in (-0.7, -0.5, 0.45, 0.6)]
    X = straight()
    rel = planner(obstacles).relevance(X, {}, exact=True)
    angles = np.linspace(0.0, 2 * np.pi, 64, endpoint=False)
    ring = R * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    culled = 0
    for (_, o), mask in rel.items():
        for k in range(1, N + 1):
            if mask[k - 1]:
                continue
            culled += 1
            d = min(point_polygon_distance(X[k, :2] + q, obstacles[o]) for q in ring)
            assert d >= D_MIN
    kept = sum(int(m.sum()) for m in rel.values())
    assert culled and kept  # both cases occur in this layout


def test_neighbours_culled_by_their_announced_sets():
    body = box(0.2, 0.2)
    margins = np.linspace(0.0, 0.2, N + 1)
    own = np.linspace(0.0, 0.05, N + 1)  # own disc margins m_i(k), added to d_min (disc growth)
    Rj = body.radius() + margins  # disc about p_hat_j(k) holding j's body plus its announced disc s_j(k)
    pl = planner([], {1: body, 2: body, 3: body}, margins=own)
    X = straight()
    gap = R + D_MIN + own + Rj  # centre distance below which neighbour j is within reach at stage k
    close = X.copy()
    close[:, 1] = gap - 0.01  # always just within reach
    off = X.copy()
    off[:, 1] = gap + 0.01  # always just out of reach
    plans = {
        1: AssumedPlan("b", 0, close, margins, body),
        2: AssumedPlan("c", 0, off, margins, body),
    }  # agent 3 has no plan: it does not enter the problem
    rel = pl.relevance(X, plans, exact=True)
    assert list(rel) == [("a", 1), ("a", 2)]
    assert rel[("a", 1)].all()
    assert not rel[("a", 2)].any()
    np.testing.assert_array_equal(pl.neighbour_radii(1, margins), Rj)


def test_a_culled_neighbour_keeps_the_disc_margins_from_every_body_within_reach():
    """Disc growth: a culled (neighbour, stage) keeps d_min + m_i(k) + s_j(k) between the UN-GROWN bodies, for
    every own body whose head point is within the compatibility radius of the assumed one (R = rho + eps_p)."""
    body = box(0.3, 0.2)
    eps = R - body.radius()
    own = np.linspace(0.0, 0.08, N + 1)
    margins = np.linspace(0.02, 0.3, N + 1)
    X = straight()
    rng = np.random.default_rng(0)
    culled = 0
    for _trial in range(40):
        Y = X.copy()
        Y[:, 1] = rng.uniform(0.3, 1.4)
        Y[:, 2] = rng.uniform(-np.pi, np.pi, N + 1)
        plan = AssumedPlan("b", 0, Y, margins, body)
        rel = planner([], {1: body}, margins=own).relevance(X, {1: plan}, exact=True)
        for k in range(1, N + 1):
            if rel[("a", 1)][k - 1]:
                continue
            culled += 1
            Qj = body.transform(Y[k, :2], Y[k, 2])
            for _ in range(20):  # any compatible pose of the own body
                r, a, th = eps * np.sqrt(rng.uniform()), rng.uniform(0, 2 * np.pi), rng.uniform(-np.pi, np.pi)
                own_body = body.transform(X[k, :2] + r * np.array([np.cos(a), np.sin(a)]), th)
                assert polygon_distance(own_body, Qj) >= D_MIN + own[k] + margins[k]
    assert culled


def test_without_exact_culling_everything_matters_everywhere():
    far = box(1.0, 1.0, center=(10.0, 10.0))
    body = box(0.2, 0.2)
    plans = {1: AssumedPlan("b", 0, straight(50.0), np.zeros(N + 1), body)}
    for rel in (
        planner([far], {1: body}).relevance(straight(), plans, exact=False),
        planner([far], {1: body}, radius=np.inf).relevance(straight(), plans, exact=True),  # no eps_p bound
    ):
        assert list(rel) == [("o", 0), ("a", 1)]
        assert all(m.all() for m in rel.values())


def test_slot_sizes_are_the_prebuilt_ones_below_the_maximum_and_the_maximum():
    assert slot_sizes(0) == [0]
    assert slot_sizes(5) == [0, 1, 2, 3, 4, 5]
    assert slot_sizes(20) == [0, 1, 2, 3, 4, 6, 8, 12, 16, 20]
    big = slot_sizes(1000)
    assert big[:-1] == list(SLOT_SIZES) and big[-1] == 1000


def masks(*rows: str) -> dict[tuple[str, int], np.ndarray]:
    """Relevance masks of keys ("a", 0), ("a", 1), ... from strings like "x.x." (x: relevant at that stage)."""
    return {("a", j): np.array([c == "x" for c in row]) for j, row in enumerate(rows)}


@pytest.mark.parametrize(
    ("rel", "want"),
    [
        (masks(), 0),
        (masks("....", "...."), 0),
        (masks("x...", ".x..", "..x.", "...x"), 1),  # four keys, never two at once
        (masks("xx..", "xx..", ".xxx"), 3),
        (masks(*["x..."] * 5), 6),  # five at once: 5 is no prebuilt size, 6 is the smallest that fits
        (masks(*["x..."] * 9, *["...x"] * 11), 12),
        (masks(*["x..."] * 20), 20),  # all of them: the agent's maximum
    ],
)
def test_slot_count_is_the_smallest_prebuilt_that_fits(rel, want):
    sizes = slot_sizes(20)
    assert slot_count(rel, sizes, N) == want
    table = assign(rel, sizes, N, [])
    assert len(table) == want
    for k in range(N):  # every relevant key in exactly one slot at every stage, nothing else
        held = [row[k] for row in table if row[k] is not None]
        assert sorted(held) == sorted(key for key, m in rel.items() if m[k])


def test_keys_keep_their_slots_across_steps():
    sizes = slot_sizes(3)
    first = assign({("a", 1): np.ones(N, bool), ("o", 0): np.ones(N, bool)}, sizes, N, [])
    assert first == [[("a", 1)] * N, [("o", 0)] * N]
    # next step: the obstacle is gone and agent 2 comes first in the masks; agent 1 stays in slot 0 for the
    # stages it was in the last table (one stage later there); the last stage has no such stage and is packed
    # in order
    rel = {("a", 2): np.ones(N, bool), ("a", 1): np.ones(N, bool)}
    second = assign(rel, sizes, N, first)
    assert second == [[("a", 1)] * (N - 1) + [("a", 2)], [("a", 2)] * (N - 1) + [("a", 1)]]
    assert assign(rel, sizes, N, []) == [[("a", 2)] * N, [("a", 1)] * N]  # without memory: in order


def test_a_key_follows_its_stages_and_yields_a_slot_that_is_gone():
    sizes = slot_sizes(4)
    prev = [[None, None, None, None], [None, None, None, None], [None, None, ("a", 3), ("a", 3)]]
    # agent 3 was in slot 2 at stages 3, 4: now (one step on) at stages 2, 3 it keeps slot 2 while the table has it
    rel = {
        ("o", 0): np.array([True, True, True, False]),
        ("o", 1): np.array([False, True, False, False]),
        ("a", 3): np.array([False, True, True, False]),
    }
    assert assign(rel, sizes, N, prev) == [
        [("o", 0), ("o", 0), ("o", 0), None],
        [None, ("o", 1), None, None],
        [None, ("a", 3), ("a", 3), None],
    ]
    # with only two keys at a time the table has two slots: slot 2 is gone, agent 3 takes the free one
    rel = {("o", 0): np.array([True, True, False, False]), ("a", 3): np.array([False, True, True, False])}
    assert assign(rel, sizes, N, prev) == [[("o", 0), ("o", 0), ("a", 3), None], [None, ("a", 3), None, None]]


def test_planner_assign_is_sticky_to_its_last_table():
    # two obstacles in reach of stage 1 only (above and below the path), one of stage 4 only
    pl = planner(
        [box(0.2, 0.2, center=(0.0, 0.35)), box(0.2, 0.2, center=(0.0, -0.35)), box(0.2, 0.2, center=(2.0, 0.35))]
    )
    rel = pl.relevance(straight(), {}, exact=True)
    assert pl.sizes == [0, 1, 2, 3]
    np.testing.assert_array_equal([rel[("o", o)] for o in range(3)], [[1, 0, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1]])
    a, b, c = ("o", 0), ("o", 1), ("o", 2)
    assert assign(rel, pl.sizes, N, []) == [[a, None, None, c], [b, None, None, None]]
    pl.table = [[b] * N, [a] * N]  # the last step had them the other way round
    assert pl.assign(rel) == [[b, None, None, c], [a, None, None, None]]


def test_slot_geometry_fills_the_held_sets_and_leaves_idle_slots_empty():
    F = 5
    O = box(0.2, 0.2, center=(1.0, 1.0))
    obs_A, obs_b = np.zeros((1, F, 2)), np.ones((1, F))
    obs_A[0], obs_b[0] = O.padded(F)
    hsA = np.arange(N * F * 2, dtype=float).reshape(N, F, 2)
    hsb = -np.arange(N * F, dtype=float).reshape(N, F)
    asked = []

    def halfspaces(j):
        asked.append(j)
        return hsA, hsb

    table = [[("o", 0), None, ("a", 7), ("a", 7)], [None, ("a", 7), None, None]]
    A, b, active = slot_geometry(table, N, F, obs_A, obs_b, halfspaces)
    assert asked == [7]
    np.testing.assert_array_equal(active, [[True, False, True, True], [False, True, False, False]])
    np.testing.assert_array_equal(A[0, 0], obs_A[0])
    np.testing.assert_array_equal(b[0, 0], obs_b[0])
    for s, k0 in [(0, 2), (0, 3), (1, 1)]:
        np.testing.assert_array_equal(A[s, k0], hsA[k0])
        np.testing.assert_array_equal(b[s, k0], hsb[k0])
    for s, k0 in [(0, 1), (1, 0), (1, 2), (1, 3)]:
        assert not A[s, k0].any() and (b[s, k0] == 1).all()
