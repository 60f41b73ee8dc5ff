"""The ir-sim plant: ir-sim's own diff drive against the exact unicycle, drmpc's w, frames, flags, closed loop."""

from __future__ import annotations

import importlib.util
import math
import sys
from dataclasses import replace

import numpy as np
import pytest

from builders import make_scenario
from drmpc.core import arc_poses, exact_np, signed_distance
from drmpc.errors import MissingExtra
from drmpc.plant import Plant
from drmpc.plant.irsim import (
    IrsimPlant,
    axle_to_head,
    euler_axle_error_bound,
    head_to_axle,
    import_irsim,
    unwrap_heading,
    wrap_angle,
)
from drmpc.scenario import DisturbanceSpec, ObstacleSpec, PlantSpec

HAVE_IRSIM = importlib.util.find_spec("irsim") is not None
needs_irsim = pytest.mark.skipif(
    not HAVE_IRSIM, reason='ir-sim is not installed: pip install "drmpc[irsim]" to run the ir-sim plant tests'
)
QUIET = DisturbanceSpec(position=0.0, heading=0.0)


def _euler_axle(xi: np.ndarray, u: np.ndarray, ell: float, dt: float, substeps: int) -> np.ndarray:
    """What ir-sim's diff model should do: forward Euler of the axle midpoint at dt/substeps, u held."""
    c = head_to_axle(xi, ell)
    h = dt / substeps
    for _ in range(substeps):
        c = c + h * np.array([u[0] * math.cos(c[2]), u[0] * math.sin(c[2]), u[1]])
    return axle_to_head(c, ell)


def _random_case(rng: np.random.Generator, sc, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Random head-point states and inputs in bounds, one lane per robot below the obstacles: 3 m apart, so
    no body (0.38 m about the head point, which moves at most 0.78 m in a step) touches another or O1, O2."""
    A = sc.n_agents
    states = np.zeros((n, A, 3))
    states[..., 0] = rng.uniform(0.0, 4.5, size=(n, A))
    states[..., 1] = rng.uniform(-0.2, 0.2, size=(n, A)) - 3.0 * (np.arange(A)[None, :] + 1)
    states[..., 2] = rng.uniform(-3 * np.pi, 3 * np.pi, size=(n, A))
    rb = sc.robot
    inputs = np.stack(
        [rng.uniform(-rb.v_max, rb.v_max, size=(n, A)), rng.uniform(-rb.omega_max, rb.omega_max, size=(n, A))], -1
    )
    return states, inputs


def _same_polygon(got: np.ndarray, want: np.ndarray) -> None:
    """Same vertex set (ir-sim may start the ring elsewhere)."""
    assert got.shape == want.shape
    d = np.linalg.norm(got[:, None, :] - want[None, :, :], axis=-1)
    assert d.min(axis=1).max() < 1e-12 and d.min(axis=0).max() < 1e-12


def test_missing_ir_sim_raises_missing_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "irsim", None)  # makes `import irsim` fail as if not installed
    with pytest.raises(MissingExtra) as err:
        import_irsim()
    assert err.value.extra == "irsim"
    assert 'pip install "drmpc[irsim]"' in str(err.value) and "the ir-sim plant" in str(err.value)
    with pytest.raises(MissingExtra):
        IrsimPlant(make_scenario())


def test_heading_helpers_unwrap_across_pi():
    assert wrap_angle(math.pi + 0.1) == pytest.approx(-math.pi + 0.1)
    assert unwrap_heading(math.pi - 0.05, -math.pi + 0.05) == pytest.approx(math.pi + 0.05)
    assert unwrap_heading(-math.pi + 0.05, math.pi - 0.05) == pytest.approx(-math.pi - 0.05)
    assert unwrap_heading(7.0, wrap_angle(7.3)) == pytest.approx(7.3)
    xi = np.array([0.3, -1.2, 2.9])
    np.testing.assert_allclose(axle_to_head(head_to_axle(xi, 0.2), 0.2), xi, atol=1e-15)


@needs_irsim
def test_footprint_and_obstacles_are_drmpc_polygons_in_the_world(rng):
    sc = make_scenario()
    plant = IrsimPlant(sc)
    states, _ = _random_case(rng, sc, 1)
    plant.set_states(states[0])
    for i, (a, r) in enumerate(zip(sc.agents, plant.robots, strict=True)):
        want = a.body.transform(states[0, i, :2], states[0, i, 2])
        _same_polygon(np.asarray(r.geometry.exterior.coords)[:-1], np.asarray(want.vertices))
    for o, r in zip(sc.obstacles, plant.env.obstacle_list, strict=True):
        _same_polygon(np.asarray(r.geometry.exterior.coords)[:-1], np.asarray(o.vertices))


@needs_irsim
def test_zero_disturbance_step_is_irsims_euler_axle_and_within_the_bound_of_the_exact_unicycle(rng):
    """ir-sim integrates the axle with forward Euler at dt/substeps, so it is not exact_np to 1e-6: the
    heading is exact and the position is off by at most v omega dt^2 / (2 substeps) (euler_axle_error_bound),
    2.7 cm for the paper robot at 10 substeps; 1e-6 would take about 27 000 substeps."""
    sc = make_scenario(disturbance=QUIET)
    ell, dt = sc.robot.offset, sc.dt
    assert euler_axle_error_bound(1.0, 1.5, dt, 10) == pytest.approx(0.027)
    states, inputs = _random_case(rng, sc, 8)
    errors = {}
    for substeps in (10, 40):
        plant = IrsimPlant(sc, substeps=substeps)
        errors[substeps] = err = np.zeros(states.shape[:2])
        ratio = 0.0
        for t, (xs, us) in enumerate(zip(states, inputs, strict=True)):
            nxt, w = plant.step_all(xs, us)
            assert np.all(w == 0.0)
            for i in range(sc.n_agents):
                # ir-sim is the Euler axle model, converted back to the head point and unwrapped
                np.testing.assert_allclose(nxt[i], _euler_axle(xs[i], us[i], ell, dt, substeps), atol=1e-9)
                exact = exact_np(xs[i], us[i], ell, dt)
                assert abs(nxt[i, 2] - exact[2]) < 1e-12  # the heading is exact (constant omega), unwrapped
                err[t, i] = float(np.linalg.norm(nxt[i, :2] - exact[:2]))
                bound = euler_axle_error_bound(abs(us[i, 0]), abs(us[i, 1]), dt, substeps)
                assert err[t, i] <= bound + 1e-12
                ratio = max(ratio, err[t, i] / bound)
        # the bound is nearly attained (the per-substep error directions turn by only omega h): it is tight
        assert ratio > 0.9
        assert plant.clipped == [] and not plant.collisions.any()
        assert plant.collisions.shape == (8, sc.n_agents)
    # and first order: four times the substeps, a quarter of the error
    np.testing.assert_allclose(errors[40] * 4, errors[10], rtol=0.02)


@needs_irsim
@pytest.mark.parametrize("draw", ["uniform", "bound"])
def test_disturbance_is_plants_w_with_the_same_seed(rng, draw):
    sc = make_scenario(seed=7, disturbance=DisturbanceSpec(position=0.02, heading=0.01), plant=PlantSpec(draw=draw))
    ref, plant = Plant(sc), IrsimPlant(sc)
    quiet = IrsimPlant(replace(sc, disturbance=QUIET), substeps=plant.substeps)
    states, inputs = _random_case(rng, sc, 5)
    for xs, us in zip(states, inputs, strict=True):
        _, w_ref = ref.step_all(xs, us)
        nxt, w = plant.step_all(xs, us)
        np.testing.assert_array_equal(w, w_ref)
        assert np.all(np.linalg.norm(w[:, :2], axis=1) <= 0.02 + 1e-15) and np.all(np.abs(w[:, 2]) <= 0.01)
        nominal, _ = quiet.step_all(xs, us)
        np.testing.assert_allclose(nxt - nominal, w, atol=1e-12)
        # ir-sim is left at the disturbed pose (its axle, its wrapped heading)
        for i, r in enumerate(plant.robots):
            c = np.asarray(r.state, float).reshape(-1)[:3]
            np.testing.assert_allclose(c[:2], head_to_axle(nxt[i], sc.robot.offset)[:2], atol=1e-12)
            assert abs(wrap_angle(c[2] - nxt[i, 2])) < 1e-12


@needs_irsim
def test_adversarial_draw_is_taken_at_irsims_nominal_poses():
    sc = make_scenario(plant=PlantSpec(draw="adversarial", jitter=0.0))
    plant = IrsimPlant(sc)
    quiet = IrsimPlant(replace(sc, disturbance=QUIET), substeps=plant.substeps)
    states = np.array([a.start_array for a in sc.agents])
    inputs = np.array([[0.8, 0.4]] * sc.n_agents)
    nxt, w = plant.step_all(states, inputs)
    nominal, _ = quiet.step_all(states, inputs)
    np.testing.assert_allclose(nxt - nominal, w, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(w[:, :2], axis=1), sc.disturbance.position, rtol=1e-12)
    np.testing.assert_allclose(np.abs(w[:, 2]), sc.disturbance.heading, rtol=1e-12)


@needs_irsim
def test_heading_is_unwrapped_across_pi_and_far_from_zero():
    sc = make_scenario(disturbance=QUIET)
    plant = IrsimPlant(sc)
    states = np.array(
        [[0.0, -3.0, math.pi - 0.1], [1.5, -1.5, -math.pi + 0.1], [3.0, 0.0, 4 * math.pi], [4.5, 1.5, -7.0]]
    )
    inputs = np.array([[0.5, 1.5], [0.5, -1.5], [0.5, 0.5], [0.5, -0.5]])
    for _ in range(3):
        nxt, _ = plant.step_all(states, inputs)
        np.testing.assert_allclose(nxt[:, 2], states[:, 2] + inputs[:, 1] * sc.dt, atol=1e-12)
        states = nxt
    assert states[0, 2] > math.pi and states[1, 2] < -math.pi  # crossed +-pi without a jump
    thetas = [float(np.asarray(r.state).reshape(-1)[2]) for r in plant.robots]
    assert all(-math.pi <= t <= math.pi for t in thetas)  # while ir-sim's own headings are wrapped


@needs_irsim
def test_irsim_flags_a_robot_overlapping_an_obstacle_and_none_in_free_space():
    sc = make_scenario(disturbance=QUIET)
    plant = IrsimPlant(sc)
    o1 = np.asarray(sc.obstacles[0].vertices).mean(axis=0)  # a1's head point inside O1
    states = np.array([[o1[0], o1[1], 0.0], [4.5, -0.5, 0.0], [0.0, -0.5, 0.0], [-0.1, -0.5, math.pi]])
    still = np.zeros((sc.n_agents, 2))
    plant.step_all(states, still)
    # a3 (body x in [-0.35, 0.05]) and a4 (facing -x: body x in [-0.15, 0.25]) overlap as well
    assert plant.collisions[-1].tolist() == [True, False, True, True]
    assert plant.collision_objects[-1] == [("O1",), (), ("a4",), ("a3",)]
    free = np.array([[0.0, -2.0, 0.0], [1.5, -2.0, 0.0], [3.0, -2.0, 0.0], [4.5, -2.0, 0.0]])
    plant.step_all(free, still)
    assert plant.collisions[-1].tolist() == [False] * 4 and plant.collision_objects[-1] == [()] * 4


@needs_irsim
@pytest.mark.parametrize("substeps", [1, 10])
def test_a_robot_crossing_a_thin_wall_inside_a_step_is_flagged_only_with_substeps(substeps):
    """ir-sim checks after each of its steps: a robot that drives through a 5 cm wall within one sampling
    step, clear of it at both ends, is flagged with substeps and tunnels through unseen without."""
    wall = ObstacleSpec(id="W", vertices=((2.6, 1.2), (2.65, 1.2), (2.65, 1.9), (2.6, 1.9)))
    sc = make_scenario(disturbance=QUIET, obstacles=(wall,))
    plant = IrsimPlant(sc, substeps=substeps)
    # a2's body spans x in [2.15, 2.55] and, after 0.6 m, [2.75, 3.15]: clear of the wall at both instants
    states = np.array([[0.0, -3.0, 0.0], [2.5, 1.5, 0.0], [3.0, -3.0, 0.0], [4.5, -3.0, 0.0]])
    inputs = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    nxt, _ = plant.step_all(states, inputs)
    assert nxt[1, 0] == pytest.approx(3.1)
    seen = substeps > 1
    assert plant.collisions[-1].tolist() == [False, seen, False, False]
    assert plant.collision_objects[-1][1] == (("W",) if seen else ())


@needs_irsim
def test_inputs_outside_the_bounds_are_recorded_not_silently_clipped():
    sc = make_scenario(disturbance=QUIET)
    plant = IrsimPlant(sc)
    states = np.array([[0.0, -3.0, 0.0], [1.5, -3.0, 0.0], [3.0, -3.0, 0.0], [4.5, -3.0, 0.0]])
    inputs = np.array([[1.0, 1.5], [-1.0, -1.5], [1.2, 0.0], [0.5, -2.0]])
    nxt, _ = plant.step_all(states, inputs)
    assert [c["agent"] for c in plant.clipped] == ["a3", "a4"]
    np.testing.assert_array_equal(plant.clipped[0]["applied"], [1.0, 0.0])
    np.testing.assert_array_equal(plant.clipped[1]["applied"], [0.5, -1.5])
    assert plant.clipped[0]["step"] == 0 and plant.clipped[0]["u"].tolist() == [1.2, 0.0]
    assert nxt[2, 0] == pytest.approx(3.0 + 1.0 * sc.dt)  # ir-sim drove the clipped command


@needs_irsim
def test_headless_writes_no_files_and_prints_nothing(tmp_path, monkeypatch, capfd):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    sc = make_scenario()
    plant = IrsimPlant(sc)
    plant.step_all(np.array([a.start_array for a in sc.agents]), np.full((sc.n_agents, 2), 0.5))
    assert list(tmp_path.iterdir()) == []
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def _least_clearance(sc, states: np.ndarray, inputs: np.ndarray, substeps: int) -> np.ndarray:
    """Per robot, drmpc's exact signed distance to the nearest obstacle or other body over the exact arc,
    sampled at ir-sim's substep instants (A,)."""
    f = np.arange(1, substeps + 1) / substeps
    poses = [arc_poses(states[i], inputs[i], sc.robot.offset, sc.dt, f) for i in range(sc.n_agents)]
    out = np.full(sc.n_agents, np.inf)
    for i, a in enumerate(sc.agents):
        for k in range(substeps):
            me = a.body.transform(poses[i][k, :2], poses[i][k, 2])
            others = [b.body.transform(poses[j][k, :2], poses[j][k, 2]) for j, b in enumerate(sc.agents) if j != i]
            for o in [ob.polytope for ob in sc.obstacles] + others:
                out[i] = min(out[i], signed_distance(me, o))
    return out


@needs_irsim
@pytest.mark.slow
def test_closed_loop_with_the_robust_team_agrees_with_the_exact_plant():
    """The robust team (designed on the Euler head-point model) drives ir-sim for a few steps. Both plants
    agree within the Euler-axle bound and draw the same w; ir-sim's flags agree with drmpc's exact
    geometry along the exact arcs wherever the clearance is larger than the two plants' difference."""
    from drmpc.run import DistributedTeam

    sc = make_scenario()
    exact = Plant(replace(sc, plant=replace(sc.plant, integrator="exact")))
    plant = IrsimPlant(sc)
    team = DistributedTeam(sc)
    team.plan_initial()
    team.start()
    states = np.array([a.start_array for a in sc.agents])
    rb = sc.robot
    bound = euler_axle_error_bound(rb.v_max, rb.omega_max, sc.dt, plant.substeps)
    rho = float(np.max(np.linalg.norm(np.asarray(rb.footprint), axis=1)))
    # a body point is off by the plants' difference plus w (the flags at the sampling instant see it);
    # between two robots both are off
    margin = 2.0 * (bound + sc.disturbance.position + rho * sc.disturbance.heading)
    steps = 5
    try:
        for t in range(steps):
            inputs = np.array([r.u for r in team.step(t, states)])
            want, w_ref = exact.step_all(states, inputs)
            nxt, w = plant.step_all(states, inputs)
            np.testing.assert_array_equal(w, w_ref)
            assert np.all(np.linalg.norm(nxt[:, :2] - want[:, :2], axis=1) <= bound + 1e-12)
            np.testing.assert_allclose(nxt[:, 2], want[:, 2], atol=1e-12)
            clearance = _least_clearance(sc, states, inputs, plant.substeps)
            flagged = plant.collisions[t]
            assert np.all(clearance[flagged] <= margin)
            assert np.all(clearance[~flagged] >= -margin)
            states = nxt
    finally:
        team.close()
    assert plant.steps == steps and plant.clipped == []
