"""The stop set of a silent or lost sender (``AssumedPlan.reachable(..., along=L)``, docs/formulation.md §4.4):
whichever way its robot stopped - at its measured pose of the plan's step, or after moving as announced for
l <= L steps, then up to stop_steps - 1 more steps of any input - every point of its body lies in the set the
receiver avoids. Checked on random plans (rotating bodies, random margins) with exact point-polygon distances,
at the extreme points of each hypothesis (the body's vertices pushed out by the hypothesis' disc radius)."""

from __future__ import annotations

import numpy as np
import pytest

from drmpc.core import box, point_polygon_distance
from drmpc.exchange import AssumedPlan


def distances(Y: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Exact distances of the points ``Y (n, 2)`` to the convex polygon with counter-clockwise vertices ``V``
    (0 inside): the nearest point of its edges, vectorised."""
    A, B = V, np.roll(V, -1, axis=0)
    AB = B - A
    t = np.clip(np.einsum("nej,ej->ne", Y[:, None, :] - A[None], AB) / np.sum(AB * AB, axis=1), 0.0, 1.0)
    near = A[None] + t[..., None] * AB[None]
    d = np.min(np.linalg.norm(Y[:, None, :] - near, axis=2), axis=1)
    cross = AB[None, :, 0] * (Y[:, None, 1] - A[None, :, 1]) - AB[None, :, 1] * (Y[:, None, 0] - A[None, :, 0])
    return np.where(np.all(cross >= 0, axis=1), 0.0, d)


def random_plan(rng: np.random.Generator, N: int, step: int) -> AssumedPlan:
    th = rng.uniform(-np.pi, np.pi) + np.cumsum(rng.uniform(-0.4, 0.4, N + 1))
    p = np.cumsum(rng.uniform(-0.3, 0.3, (N + 1, 2)), axis=0)
    s = 0.05 + np.cumsum(rng.uniform(0.0, 0.05, N + 1))
    return AssumedPlan("a", step, np.column_stack([p, th]), s, box(0.5, 0.3, (-0.15, 0.0)))


def extreme_points(plan: AssumedPlan, l: int, radius: float, rng: np.random.Generator) -> np.ndarray:
    """Points of E(xi_hat(l)) + B(radius) on its boundary: every vertex pushed out in 16 directions."""
    x = plan.states[l]
    V = plan.body.transform(x[:2], float(x[2])).vertices
    ang = rng.uniform(0, 2 * np.pi) + np.linspace(0, 2 * np.pi, 16, endpoint=False)
    U = np.column_stack([np.cos(ang), np.sin(ang)])
    return (V[:, None, :] + radius * U[None, :, :]).reshape(-1, 2)


@pytest.mark.parametrize("stop_steps", [0, 1, 2, 4, None])
def test_every_way_of_stopping_lies_in_the_stop_set(stop_steps):
    rng = np.random.default_rng(7)
    N, L, reach, m1, w = 8, 2, 0.3, 0.04, 0.003
    for trial in range(20):
        plan = random_plan(rng, N, step=5)
        t = 5 + int(rng.integers(1, 6))
        elapsed = float(t - 5) + float(rng.uniform(0, 2)) if trial % 2 else None
        out = plan.reachable(t, reach, m1, stop_steps, w, along=L, elapsed=elapsed)
        assert out.step == t and out.states.shape == plan.states.shape
        n0 = max(t - 5, elapsed or 0.0)
        S1 = None if stop_steps is None else max(stop_steps - 1, 0)
        for k in range(N + 1):
            n = n0 + k  # steps since the plan's step, at the time of stage k
            c = out.states[k]
            E = plan.body.transform(c[:2], float(c[2]))
            for l in range(0, min(L, int(np.floor(n))) + 1):
                after = n - l
                moving = after if S1 is None else min(after, S1)
                base = m1 if l == 0 else float(plan.margins[l])
                radius = base + moving * reach + after * w
                d = float(np.max(distances(extreme_points(plan, l, radius, rng), E.vertices)))
                assert d <= out.margins[k] + 1e-9, (trial, k, l, d, out.margins[k])


def test_the_vectorised_distance_is_the_library_one():
    rng = np.random.default_rng(1)
    E = box(0.5, 0.3).transform(np.array([0.2, -0.1]), 0.7)
    Y = rng.uniform(-1, 1, (200, 2))
    assert np.allclose(distances(Y, E.vertices), [point_polygon_distance(y, E) for y in Y], atol=1e-12)


def test_without_along_the_set_is_the_formulated_one_and_elapsed_time_only_grows_it():
    rng = np.random.default_rng(3)
    plan = random_plan(rng, 6, step=4)
    n = 3.0 + np.arange(7)
    r = plan.reachable(7, 0.5, 0.02, 1, 0.004)
    assert np.allclose(r.margins, 0.02 + np.minimum(n, 1) * 0.5 + n * 0.004) and np.all(r.states == plan.states[0])
    # wall-clock: 5.5 steps since the plan counts, 3 (the step count) does not shrink it
    later = plan.reachable(7, 0.5, 0.02, 1, 0.004, elapsed=5.5)
    assert np.allclose(later.margins, 0.02 + 0.5 + (n + 2.5) * 0.004)
    assert np.array_equal(plan.reachable(7, 0.5, 0.02, 1, 0.004, elapsed=1.0).margins, r.margins)
    # along the plan with stop_steps = 1: no motion term at all, only the announced margins, the poses'
    # spread and the disturbance; much smaller than one step's reach from stage 0
    along = plan.reachable(7, 0.5, 0.02, 1, 0.004, along=2)
    assert np.all(along.margins <= np.max(plan.margins[:3]) + 2 * 0.6 + 1.2 * 0.4 + n * 0.004)
