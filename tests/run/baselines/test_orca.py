"""ORCA (pyrvo) on the common plant: its own rate, inputs in U after clipping, the verdict from geometry."""

from __future__ import annotations

import importlib.util
import sys

import numpy as np
import pytest

from drmpc.cli import main
from drmpc.core import signed_distance
from drmpc.errors import MissingExtra
from drmpc.report import metrics
from drmpc.run import OrcaTeam, import_pyrvo, run
from drmpc.scenario import load_scenario

HAVE_PYRVO = importlib.util.find_spec("pyrvo") is not None
needs_pyrvo = pytest.mark.skipif(not HAVE_PYRVO, reason='pyrvo is not installed: pip install "drmpc[peers]"')


def sampled_minima(log) -> tuple[float, float]:
    """The smallest body-body and body-obstacle signed distances at the recorded instants, from the exact
    polygons (drmpc.core.signed_distance), computed here and not by the report."""
    sc = log.scenario
    X = np.asarray(log.states)
    A, T1 = X.shape[0], X.shape[1]
    obstacles = [o.polytope for o in sc.obstacles]
    pair, obst = np.inf, np.inf
    for t in range(T1):
        bodies = [sc.agents[i].body.transform(X[i, t, :2], X[i, t, 2]) for i in range(A)]
        for i in range(A):
            for j in range(i + 1, A):
                pair = min(pair, signed_distance(bodies[i], bodies[j]))
            for O in obstacles:
                obst = min(obst, signed_distance(bodies[i], O))
    return pair, obst


def check_peer_run(log, k: int) -> dict:
    sc = log.scenario
    assert log.dt * k == pytest.approx(load_scenario(sc.name).dt)
    U = np.asarray(log.inputs)
    v_max = np.array([a.robot.v_max for a in sc.agents])[:, None]
    w_max = np.array([a.robot.omega_max for a in sc.agents])[:, None]
    assert np.all(np.abs(U[..., 0]) <= v_max) and np.all(np.abs(U[..., 1]) <= w_max)  # in U after clipping
    m = metrics.summarize(log)
    assert m["max_input_violation"] == 0.0
    pair, obst = sampled_minima(log)
    assert m["min_agent_distance"]["value"] == pytest.approx(pair, abs=1e-9)
    if np.isfinite(obst):
        assert m["min_obstacle_distance"]["value"] == pytest.approx(obst, abs=1e-9)
        assert m["min_obstacle_distance_continuous"]["value"] <= obst + 1e-12
    assert m["min_agent_distance_continuous"]["value"] <= pair + 1e-12  # between samples it can only be lower
    unsafe = (pair < sc.controller.d_min) or (np.isfinite(obst) and obst < sc.controller.d_min)
    if unsafe:
        assert m["verdict"] == "unsafe"
    return m


@needs_pyrvo
@pytest.mark.parametrize("name", ["paper", "crossing"])
def test_orca_runs_at_its_rate_on_the_common_plant(name):
    sc = load_scenario(name)
    log = run(sc, method="orca", steps=12)  # 7.2 s: through the middle, where the robots meet
    ctrl = log.meta["controller"]
    assert ctrl["name"] == "orca" and ctrl["substeps"] == 6 and log.n_steps == 12 * 6
    m = check_peer_run(log, 6)
    # the commands before clipping are counted: on paper ORCA asks for more than U (measured 1.6-1.8)
    assert ctrl["commands"] == sc.n_agents * log.n_steps
    assert ctrl["max_input_violation_before_clipping"] >= 0.0
    if name == "paper":
        assert ctrl["clipped_commands"] > 0 and ctrl["max_input_violation_before_clipping"] > 0.1
    # the same draws from W per sampling period as any method at the scenario's own rate
    capf = run(sc, method="capf", steps=12)
    assert log.meta["plant"]["disturbance_crc32"] == capf.meta["plant"]["disturbance_crc32"]
    assert log.meta["plant"]["draw_every"] == 6 and capf.meta["plant"]["draw_every"] == 1
    assert m["fallbacks"] == 0


@needs_pyrvo
def test_orca_is_deterministic_for_a_seed():
    sc = load_scenario("crossing")
    a, b = run(sc, method="orca", steps=5), run(sc, method="orca", steps=5)
    np.testing.assert_array_equal(a.states, b.states)


@needs_pyrvo
def test_orca_obstacles_are_the_grown_polygons_counter_clockwise():
    sc = load_scenario("paper")
    team = OrcaTeam(sc)
    team.start()
    sim = team.sim
    # RVO2 stores the obstacles' vertices in order: the first polygon is O1 grown by d_min / 2
    first = np.array([sim.get_obstacle_vertex(k).to_tuple() for k in range(4)])
    grown = sc.obstacles[0].polytope.grow(sc.controller.d_min / 2).vertices
    np.testing.assert_allclose(first, grown, atol=1e-6)
    area = 0.5 * np.sum(first[:, 0] * np.roll(first[:, 1], -1) - np.roll(first[:, 0], -1) * first[:, 1])
    assert area > 0  # counter-clockwise
    assert team.radii[0] == pytest.approx(sc.agents[0].body.radius() + sc.controller.d_min / 2)


def test_missing_pyrvo_names_the_extra(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "pyrvo", None)  # makes `import pyrvo` fail as if not installed
    with pytest.raises(MissingExtra) as err:
        import_pyrvo()
    assert err.value.extra == "peers" and 'pip install "drmpc[peers]"' in str(err.value)
    with pytest.raises(MissingExtra):
        run(load_scenario("paper"), method="orca")
    assert main(["run", "paper", "--method", "orca", "--no-figures", "--quiet"]) == 2
    assert "drmpc[peers]" in capsys.readouterr().err


def test_compare_refuses_orca_without_the_extra_before_any_run(monkeypatch):
    from drmpc.errors import ScenarioError
    from drmpc.studies import compare

    monkeypatch.setitem(sys.modules, "pyrvo", None)
    with pytest.raises(ScenarioError, match=r"drmpc\[peers\]"):
        compare(load_scenario("paper"), ["robust", "orca"], seeds=1)


@needs_pyrvo
def test_the_perturbation_fades_out_at_the_goal():
    sc = load_scenario("crossing")
    team = OrcaTeam(sc)
    st, r, g = team.settings, team.radii[0], team.goals[0]
    far = g + np.array([3.0, 0.0])  # 3 m away: the whole perturbation, the capped pull toward the goal
    pull = (g - far) / np.linalg.norm(g - far) * team.pref_speed[0]
    noise = np.array([team.preferred_velocity(0, far) - pull for _ in range(400)])
    size = np.linalg.norm(noise, axis=1)
    assert size.max() <= st.perturbation + 1e-12 and size.max() > 0.8 * st.perturbation
    for gap in (0.5 * r, 0.1 * r, 0.0):  # within one disc radius: at most perturbation * gap / r
        p = g + np.array([gap, 0.0])
        noise = np.array([team.preferred_velocity(0, p) - (g - p) for _ in range(200)])
        assert np.linalg.norm(noise, axis=1).max() <= st.perturbation * gap / r + 1e-12
    assert np.all(team.preferred_velocity(0, g) == 0.0)  # at the goal: nothing at all
