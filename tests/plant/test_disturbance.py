"""Disturbance draws: the adversarial push (exact geometry), Plant.step_all vs the per-agent streams."""

from dataclasses import replace

import numpy as np
import pytest

from builders import make_scenario
from drmpc.core import geometry as geo
from drmpc.plant import Plant, adversarial_disturbance, sample_disturbance
from drmpc.scenario import PlantSpec

GP, GT = 0.005, 0.002
BODY = geo.box(0.4, 0.3, (-0.15, 0.0))
WS = (-10.0, 10.0, -10.0, 10.0)


def _rotated_distance(pose, w, obstacle):
    moved = BODY.transform(pose[:2] + w[:2], pose[2] + w[2])
    return geo.polygon_distance(moved, obstacle)


@pytest.mark.parametrize("theta", [0.0, 0.7, 1.9, -2.5])
def test_adversarial_push_points_at_the_closest_obstacle_point(theta):
    obstacle = geo.box(1.0, 1.0, (1.2, 0.3))
    far = geo.box(1.0, 1.0, (-6.0, 6.0))
    pose = np.array([0.0, 0.0, theta])
    w, info = adversarial_disturbance(
        0, pose[None], [BODY], [far, obstacle], WS, 0.05, GP, GT, np.random.default_rng(1), jitter=0.0
    )
    assert info["threat"] == "obstacle 1"
    dist, cb, co = geo.closest_points(BODY.transform(pose[:2], theta), obstacle)
    n = (co - cb) / np.linalg.norm(co - cb)
    np.testing.assert_allclose(w[:2], GP * n, atol=1e-15)
    assert abs(w[2]) == GT
    # the heading part turns the body toward the obstacle: the opposite sign would leave more room
    toward = _rotated_distance(pose, np.array([0.0, 0.0, w[2]]), obstacle)
    away = _rotated_distance(pose, np.array([0.0, 0.0, -w[2]]), obstacle)
    assert toward <= away
    # and the whole push takes off (nearly) gamma_p plus the rotation of the closest point
    assert _rotated_distance(pose, w, obstacle) < dist - 0.99 * GP


def test_adversarial_push_targets_the_nearest_neighbour_and_walls():
    other = np.array([0.6, 0.0, np.pi])  # another robot right ahead
    poses = np.array([[0.0, 0.0, 0.0], other])
    w, info = adversarial_disturbance(0, poses, [BODY, BODY], [], WS, 0.05, GP, GT, np.random.default_rng(0))
    assert info["threat"] == "agent 1" and w[0] > 0.9 * GP
    near_wall = np.array([[9.99, 0.0, 0.0]])
    w, info = adversarial_disturbance(0, near_wall, [BODY], [], WS, 0.05, GP, GT, np.random.default_rng(0), 0.0)
    assert info["threat"] == "wall x+"
    np.testing.assert_allclose(w[:2], [GP, 0.0])


def test_adversarial_draw_lies_on_the_boundary_of_W_within_the_jitter(rng):
    obstacle = geo.box(1.0, 1.0, (1.2, 0.3))
    jitter = np.deg2rad(15.0)
    for _ in range(50):
        pose = np.array([rng.uniform(-1, 0.2), rng.uniform(-1, 1), rng.uniform(-np.pi, np.pi)])
        w, _ = adversarial_disturbance(0, pose[None], [BODY], [obstacle], WS, 0.05, GP, GT, rng, jitter)
        assert np.isclose(np.hypot(w[0], w[1]), GP) and abs(w[2]) == GT
        dist, cb, co = geo.closest_points(BODY.transform(pose[:2], pose[2]), obstacle)
        n = (co - cb) / np.linalg.norm(co - cb)
        assert w[:2] @ n >= GP * np.cos(jitter) - 1e-15


def test_sample_disturbance_refuses_the_adversarial_draw():
    with pytest.raises(ValueError, match="step_all"):
        sample_disturbance(np.random.default_rng(0), GP, GT, "adversarial")


@pytest.mark.parametrize("draw", ["uniform", "bound"])
def test_step_all_draws_exactly_the_per_agent_streams(draw, rng):
    sc = make_scenario(plant=PlantSpec(draw=draw))
    a, b = Plant(sc), Plant(sc)
    states = np.array([ag.start_array for ag in sc.agents])
    for _ in range(5):
        u = rng.uniform(-0.5, 0.5, (sc.n_agents, 2))
        nxt, w = a.step_all(states, u)
        for i in range(sc.n_agents):
            ni, wi = b.step(i, states[i], u[i])
            np.testing.assert_array_equal(nxt[i], ni)
            np.testing.assert_array_equal(w[i], wi)
        states = nxt


def test_adversarial_plant_is_reproducible_and_seeded_by_the_jitter():
    sc = make_scenario(plant=PlantSpec(draw="adversarial"))
    states = np.array([ag.start_array for ag in sc.agents])
    u = np.full((sc.n_agents, 2), 0.3)
    w1 = Plant(sc).step_all(states, u)[1]
    w2 = Plant(sc).step_all(states, u)[1]
    w3 = Plant(replace(sc, seed=5)).step_all(states, u)[1]
    np.testing.assert_array_equal(w1, w2)
    assert not np.array_equal(w1, w3)
    pure = replace(sc, plant=PlantSpec(draw="adversarial", jitter=0.0))
    np.testing.assert_array_equal(
        Plant(pure).step_all(states, u)[1][:, :2], Plant(replace(pure, seed=5)).step_all(states, u)[1][:, :2]
    )
    scaled = replace(sc, plant=PlantSpec(draw="adversarial", scale=3.0))
    np.testing.assert_allclose(Plant(scaled).step_all(states, u)[1], 3.0 * w1)
