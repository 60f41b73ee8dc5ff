"""The navigation suite's built-ins: they load, their geometry is sane, they follow the sizing rules they state,
and they are what ``benchmarks/make_suite.py`` generates (the forest from its seed)."""

from __future__ import annotations

import importlib.util
import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from drmpc.core import point_polygon_distance, polygon_distance
from drmpc.scenario import RobotSpec, load_scenario

ROOT = Path(__file__).resolve().parents[2]
NAV = ("circle8", "circle16", "circle32", "doorway", "doorway4", "warehouse", "forest", "corridor")


@pytest.fixture(scope="module")
def gen():
    spec = importlib.util.spec_from_file_location("make_suite", ROOT / "benchmarks" / "make_suite.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def sizes(gen):
    return gen.hold_sizes()


@pytest.mark.parametrize("name", NAV)
def test_suite_scenario_loads_with_default_settings(name):
    sc = load_scenario(name)
    assert sc.name == name and sc.dt == 0.2 and 20 <= sc.horizon <= 25
    doc = (ROOT / "src" / "drmpc" / "scenario" / "builtin" / f"{name}.yaml").read_text(encoding="utf-8")
    assert "controller:" not in doc and "robot:" not in doc  # default controller and body
    assert all(a.robot == RobotSpec() for a in sc.agents)
    assert "R_obs" in sc.description and "D_ij" in sc.description  # states its sizing rule


@pytest.mark.parametrize("name", NAV)
def test_suite_geometry_is_sane(name, gen, sizes):
    sc = load_scenario(name)
    x0, x1, y0, y1 = sc.workspace
    d_min = sc.controller.d_min
    for a in sc.agents:
        for p in (a.start[:2], a.goal):
            assert x0 < p[0] < x1 and y0 < p[1] < y1, (a.id, p)
        body = a.body.transform(np.asarray(a.start[:2], float), a.start[2])
        for o in sc.obstacles:
            # the body at the start, in any heading (a disc of radius rho), and at the goal clear the obstacles
            for p in (a.start[:2], a.goal):
                clear = point_polygon_distance(np.asarray(p, float), o.polytope)
                assert clear >= sizes["R_obs"] + gen.CLEAR - 1e-9, (a.id, o.id, clear)
                assert clear - a.body.radius() > d_min
            assert polygon_distance(body, o.polytope) > d_min
    for a, b in itertools.combinations(sc.agents, 2):  # hold points D_ij apart, with the 1.25 spacing
        assert math.dist(a.start[:2], b.start[:2]) >= 1.25 * sizes["D"] - 1e-9, (a.id, b.id)
        assert math.dist(a.goal, b.goal) >= 1.25 * sizes["D"] - 1e-9, (a.id, b.id)


def test_suite_files_are_what_the_generator_writes(gen):
    docs = gen.suite_docs()
    assert tuple(docs) == NAV
    for name, doc in docs.items():
        text = (ROOT / "src" / "drmpc" / "scenario" / "builtin" / f"{name}.yaml").read_text(encoding="utf-8")
        assert text == gen.yaml_text(doc), f"{name}.yaml is stale: run python benchmarks/make_suite.py"


def test_forest_is_seeded_and_reproducible(gen, sizes):
    sc = load_scenario("forest")
    assert f"seed={gen.FOREST_SEED}" in sc.description and f"default_rng({gen.FOREST_SEED})" in sc.description
    again = gen.forest(8, gen.FOREST_SEED, sizes)
    assert again == gen.forest(8, gen.FOREST_SEED, sizes)
    assert [o["vertices"] for o in again["obstacles"]] == [[list(v) for v in o.vertices] for o in sc.obstacles]
    other = gen.forest(8, gen.FOREST_SEED + 1, sizes)
    assert [o["vertices"] for o in other["obstacles"]] != [o["vertices"] for o in again["obstacles"]]
    # every gap between two trees lets a holding robot through (2 R_obs + slack)
    polys = [o.polytope for o in sc.obstacles]
    for P, Q in itertools.combinations(polys, 2):
        assert polygon_distance(P, Q) >= 2 * sizes["R_obs"] + gen.LANE_SLACK - 1e-9


def test_lanes_are_one_lane_and_bays_two(gen, sizes):
    lane, bay = 2 * sizes["R_obs"] + gen.LANE_SLACK, 2 * sizes["R_obs"] + sizes["D"]
    door = load_scenario("doorway")
    lo, hi = (o.polytope for o in door.obstacles)
    gap = polygon_distance(lo, hi)
    assert lane <= gap < bay  # one robot's hold disc fits through the door, two side by side do not
    cor = load_scenario("corridor")
    walls = {o.id: o.polytope for o in cor.obstacles}
    width = polygon_distance(walls["wall_s"], walls["wall_nw"])
    assert lane <= width < bay
    assert polygon_distance(walls["wall_s"], walls["bay"]) >= bay + gen.LANE_SLACK - 1e-9


def test_warehouse_goals_are_far():
    sc = load_scenario("warehouse")
    far = [math.dist(a.start[:2], a.goal) for a in sc.agents]
    assert len(sc.obstacles) == 9 and min(far) >= 10.0 and max(far) <= 18.0
    assert min(far) > sc.horizon * sc.dt * max(a.robot.v_max for a in sc.agents)  # beyond one horizon


@pytest.mark.parametrize("name", ("corridor", "circle16", "doorway4"))
def test_sizes_are_the_real_design(name, gen, sizes):
    """The generator's sizes are what derive_params gives for the scene itself (not an estimate)."""
    from drmpc.design import derive_params, hold_distance, obstacle_clearance

    sc = load_scenario(name)
    params, _ = derive_params(sc)
    for p in params:
        assert p.mode == "hold"
        assert obstacle_clearance(p, sc.controller.d_min) == pytest.approx(sizes["R_obs"], abs=1e-12)
        assert hold_distance(p, p, sc.controller.d_min) == pytest.approx(sizes["D"], abs=1e-12)
        assert float(p.beta) == pytest.approx(sizes["beta"], abs=1e-12)


@pytest.mark.parametrize("name", NAV)
def test_step_limit_follows_the_stated_rule(name, gen, sizes):
    """The step limit is ceil((1.5 x forced path / cruise + 10 s) / dt), and the description states it."""
    sc = load_scenario(name)
    assert f"Step limit {sc.steps} = ceil(" in sc.description
    path = float(sc.description.split("Step limit")[1].split(" x ")[1].split(" m /")[0])
    assert sc.steps == math.ceil((gen.LIMIT_FACTOR * path / gen.cruise(sizes) + gen.LIMIT_SLACK) / sc.dt - 1e-9)
    # the forced path is at least the straight trip of every robot
    assert path >= max(math.dist(a.start[:2], a.goal) for a in sc.agents) - 0.01


def test_the_forest_has_no_clearing_where_the_flows_cross(gen, sizes):
    """Every straight start-goal line runs through the field's centre, and trees stand there: no team ring fits
    (drmpc.agents.hubs.team_ring), so the team schedule decides who passes where (the forest of session 5 had a
    clearing for the ring, 6 trees instead of 10)."""
    from drmpc.agents import uses_schedule
    from drmpc.agents.hubs import team_ring
    from drmpc.agents.meeting import HUB_GAPS, hub_radius
    from drmpc.design import derive_params

    sc = load_scenario("forest")
    x0, x1, y0, y1 = sc.workspace
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
    for a in sc.agents:  # the line from start to goal passes the centre
        s, g = np.asarray(a.start[:2], float), np.asarray(a.goal, float)
        u, v = g - s, centre - s
        assert abs(u[0] * v[1] - u[1] * v[0]) / np.linalg.norm(u) < 1e-9
    ring = hub_radius(len(sc.agents), sizes["D"], HUB_GAPS[0]) + sizes["R_obs"] + gen.CLEAR
    assert min(point_polygon_distance(centre, o.polytope) for o in sc.obstacles) < ring
    assert len(sc.obstacles) == 10
    params, _ = derive_params(sc)
    assert team_ring(sc, params) is None and uses_schedule(sc, params) is not None
