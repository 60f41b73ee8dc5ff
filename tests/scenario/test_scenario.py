"""Scenario loading and validation: every error is a ScenarioError that names its field."""

from __future__ import annotations

import copy
import math
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drmpc.core import geometry
from drmpc.errors import ScenarioError
from drmpc.scenario import (
    DRAWS,
    INITIAL_PLANS,
    INTEGRATORS,
    METHODS,
    MODELS,
    TERMINAL_MODES,
    TUBES,
    CommunicationSpec,
    CompatibilitySpec,
    ControllerSpec,
    RobotSpec,
    Scenario,
    TerminalSpec,
    builtin_scenarios,
    load_scenario,
    sections,
)
from drmpc.scenario import load as scn

# a fixed copy of a valid document: the built-in scenarios may be retuned without breaking these tests
PAPER_FILE = Path(__file__).parents[1] / "data" / "valid_scenario.yaml"
PAPER: dict[str, Any] = yaml.safe_load(PAPER_FILE.read_text(encoding="utf-8"))


def doc() -> dict[str, Any]:
    """A fresh, valid scenario document (the paper scenario as written in its file)."""
    return copy.deepcopy(PAPER)


def raises_at(source: object, path: str) -> ScenarioError:
    """Load ``source``, expect a ScenarioError at exactly ``path`` (also visible in ``str(err)``)."""
    with pytest.raises(ScenarioError) as info:
        load_scenario(source)
    err = info.value
    assert err.path == path, f"expected the error at {path!r}, got {str(err)!r}"
    if path:
        assert str(err).startswith(f"{path}: ")
    return err


def write(tmp_path: Path, text: str, name: str = "s.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def assert_plain(value: object) -> None:
    """Only python str/int/float/bool/list/dict (no numpy, no tuples, no None)."""
    if isinstance(value, dict):
        for k, v in value.items():
            assert type(k) is str
            assert_plain(v)
    elif isinstance(value, list):
        for v in value:
            assert_plain(v)
    else:
        assert type(value) in (str, int, float, bool), f"{value!r} is a {type(value).__name__}"


# ---------------------------------------------------------------------------------------------------------
# the happy path


def test_paper_loads_with_the_documented_mapping():
    s = load_scenario(PAPER_FILE)
    assert isinstance(s, Scenario)
    assert s.name == "paper" and s.dt == 0.6 and s.horizon == 12 and s.steps == 40 and s.seed == 0
    assert s.workspace == (-1.0, 7.0, -1.0, 7.0)
    assert s.agent_ids == ("a1", "a2", "a3", "a4")
    assert s.agents[2].start == (5.0, 5.0, -2.356) and s.agents[2].goal == (0.0, 0.0)
    expected_box = tuple(tuple(map(float, v)) for v in geometry.box(0.4, 0.3, (-0.15, 0.0)).vertices)
    assert s.robot.footprint == expected_box
    assert all(a.robot == s.robot for a in s.agents)
    assert [o.id for o in s.obstacles] == ["O1", "O2"]
    assert all(geometry.from_vertices(o.vertices).area > 0 for o in s.obstacles)
    assert s.communication == CommunicationSpec(mode="complete")
    assert s.controller.method == "robust" and s.controller.d_min == 0.05
    assert s.controller.weights.P is None
    assert s.controller.compatibility == CompatibilitySpec() and s.controller.terminal == TerminalSpec()
    assert isinstance(s.description, str) and s.description.startswith("Four robots")


def test_builtin_scenarios_lists_paper_with_a_one_line_description():
    known = builtin_scenarios()
    assert "paper" in known
    assert known["paper"].startswith("Four robots") and "\n" not in known["paper"]


def test_sources_name_path_str_and_dict_agree(tmp_path):
    builtin = Path(scn.__file__).parent / "builtin" / "paper.yaml"
    p = write(tmp_path, builtin.read_text(encoding="utf-8"))
    s = load_scenario("paper")
    assert load_scenario(p) == s
    assert load_scenario(yaml.safe_load(builtin.read_text(encoding="utf-8"))) == s
    p = write(tmp_path, PAPER_FILE.read_text(encoding="utf-8"), "t.yaml")
    s = load_scenario(PAPER_FILE)
    assert load_scenario(str(p)) == s
    assert load_scenario(doc()) == s


def test_minimal_document_gets_every_default():
    s = load_scenario({"name": "m", "agents": [{"id": "a", "start": [0, 0, 0], "goal": [1, 1]}]})
    assert s.dt == 0.6 and s.horizon == 12 and s.obstacles == ()
    assert s.agents[0].robot == RobotSpec() and s.controller == ControllerSpec()
    assert isinstance(s.agents[0].start[0], float)


@pytest.mark.parametrize("name", sorted(builtin_scenarios()))
def test_round_trip_of_every_builtin(name, tmp_path):
    s = load_scenario(name)
    d = s.to_dict()
    assert_plain(d)
    assert load_scenario(d) == s
    # and through YAML text, as an output directory's scenario.yaml would hold it
    p = write(tmp_path, yaml.safe_dump(d, sort_keys=False))
    assert load_scenario(p) == s
    assert load_scenario(d).fingerprint() == s.fingerprint()


def test_model_and_intersample_defaults_and_choices():
    d = doc()
    for sec, key in (("controller", "model"), ("controller", "intersample"), ("plant", "integrator")):
        d.get(sec, {}).pop(key, None)
    s = load_scenario(d)
    assert (s.controller.model, s.controller.intersample, s.plant.integrator) == ("exact", True, "exact")
    assert MODELS == ("exact", "euler") and INTEGRATORS == ("exact", "euler", "rk4")
    for model in MODELS:
        for integrator in INTEGRATORS:
            d["controller"]["model"], d["controller"]["intersample"] = model, False
            d.setdefault("plant", {})["integrator"] = integrator
            s = load_scenario(d)
            assert (s.controller.model, s.controller.intersample, s.plant.integrator) == (model, False, integrator)
            out = s.to_dict()
            assert (out["controller"]["model"], out["controller"]["intersample"]) == (model, False)
            assert load_scenario(out) == s
    err = raises_at(with_value("controller.model", "exakt"), "controller.model")
    assert "did you mean 'exact'" in str(err)


def test_round_trip_with_every_option_set():
    d = doc()
    d["agents"][1].update(offset=0.25, v_max=0.8, footprint={"polygon": [[0, 0], [-0.3, 0.1], [-0.3, -0.1]]})
    d["communication"] = {"edges": [["a1", "a2"], ["a3", "a2"]]}
    d["controller"] = {
        "method": "nominal",
        "d_min": 0.0,
        "weights": {"Q": 2, "R": [0.5, 0.25], "P": 30},
        "compatibility": {"position": 0.01, "heading": 0.02},
        "terminal": {"mode": "hold", "gain": 0.5, "radius": "auto"},
        "tube": "lipschitz",
        "initial_plan": "sequential",
        "require_guarantees": False,
        "model": "euler",
        "intersample": False,
        "solver": {
            "name": "ipopt",
            "tol": 1e-8,
            "max_iter": 50,
            "warm_start": False,
            "options": {"print_level": 0, "mu_strategy": "adaptive", "bound_push": 0.01, "x": True},
        },
    }
    d["plant"] = {"integrator": "rk4", "draw": "bound", "scale": 2}
    s = load_scenario(d)
    out = s.to_dict()
    assert_plain(out)
    assert load_scenario(out) == s
    assert out["controller"]["terminal"] == {"mode": "hold", "gain": 0.5, "radius": "auto"}
    assert out["communication"] == {"edges": [["a1", "a2"], ["a3", "a2"]]}
    for comm in ({"radius": 3.0}, "complete"):
        d["communication"] = comm
        s = load_scenario(d)
        assert load_scenario(s.to_dict()) == s
        assert s.to_dict()["communication"] == comm
    d["controller"]["compatibility"] = {"factor": 2.5}
    s = load_scenario(d)
    assert s.to_dict()["controller"]["compatibility"] == {"factor": 2.5}
    assert load_scenario(s.to_dict()) == s


def test_numpy_values_in_a_dict_are_accepted_and_written_plain():
    d = doc()
    d["horizon"] = np.int64(12)
    d["dt"] = np.float64(0.6)
    d["agents"][0]["start"] = np.array([0.0, 0.0, 0.785])
    d["agents"][0]["id"] = np.str_("a1")
    d["controller"]["solver"] = {"options": {np.str_("mu_strategy"): np.str_("adaptive"), "print_level": np.int32(0)}}
    s = load_scenario(d)
    assert type(s.agents[0].id) is str and type(s.horizon) is int
    assert_plain(s.to_dict())
    assert load_scenario(s.to_dict()) == s


def test_to_dict_writes_boxes_and_full_agent_robot_keys():
    d = load_scenario("paper").to_dict()
    assert d["controller"]["weights"]["P"] == "auto"
    assert d["controller"]["compatibility"] == "auto"
    assert d["controller"]["terminal"] == {"mode": "auto", "gain": "auto", "radius": "auto"}
    assert d["communication"] == "complete"
    assert set(d["robot"]["footprint"]) == {"box"}  # paper's body is a box
    for a in d["agents"]:
        assert {"offset", "footprint", "v_max", "omega_max"} <= set(a)
        assert set(a["footprint"]) == {"box"}


def test_per_agent_override_of_robot_keys():
    d = doc()
    d["agents"][1]["offset"] = 0.3
    d["agents"][1]["v_max"] = 0.5
    d["agents"][2]["omega_max"] = 2.0
    d["agents"][3]["footprint"] = {"box": {"length": 0.2, "width": 0.2}}
    s = load_scenario(d)
    top = s.robot
    assert s.agents[0].robot == top
    assert s.agents[1].robot.offset == 0.3 and s.agents[1].robot.v_max == 0.5
    assert s.agents[1].robot.omega_max == top.omega_max and s.agents[1].robot.footprint == top.footprint
    assert s.agents[2].robot.omega_max == 2.0 and s.agents[2].robot.offset == top.offset
    assert s.agents[3].robot.footprint == ((-0.1, -0.1), (0.1, -0.1), (0.1, 0.1), (-0.1, 0.1))
    assert s.agents[3].robot.v_max == top.v_max


def test_clockwise_polygons_are_stored_counter_clockwise():
    d = doc()
    cw = [[1.8, 3.6], [2.6, 3.6], [2.6, 2.9], [1.8, 2.9]]
    d["obstacles"][0]["vertices"] = cw
    d["robot"]["footprint"] = {"polygon": [[-0.35, 0.15], [0.05, 0.15], [0.05, -0.15], [-0.35, -0.15]]}
    s = load_scenario(d)
    for verts in (s.obstacles[0].vertices, s.robot.footprint):
        v = np.array(verts)
        area2 = np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1])
        assert area2 > 0
    assert {tuple(p) for p in s.obstacles[0].vertices} == {tuple(p) for p in cw}
    assert all(type(x) is float for p in s.obstacles[0].vertices for x in p)


def test_obstacle_id_defaults_to_its_position():
    d = doc()
    del d["obstacles"][1]["id"]
    assert load_scenario(d).obstacles[1].id == "O2"
    d["obstacles"][0]["id"] = "big"
    assert [o.id for o in load_scenario(d).obstacles] == ["big", "O2"]


def test_solver_options_are_sorted_pairs_and_exponent_floats_parse(tmp_path):
    text = PAPER_FILE.read_text(encoding="utf-8") + (
        "  solver: {tol: 1e-6, max_iter: 100, options: {print_level: 0, acceptable_tol: 1e-4, b: x}}\n"
    )
    s = load_scenario(write(tmp_path, text))
    assert s.controller.solver.tol == 1e-6 and s.controller.solver.max_iter == 100
    assert s.controller.solver.options == (("acceptable_tol", 1e-4), ("b", "x"), ("print_level", 0))


def test_compatibility_and_terminal_forms():
    d = doc()
    d["controller"]["compatibility"] = {"factor": 3}
    assert load_scenario(d).controller.compatibility == CompatibilitySpec(factor=3.0)
    d["controller"]["compatibility"] = {"position": 0.01, "heading": 0.002}
    c = load_scenario(d).controller.compatibility
    assert (c.position, c.heading, c.auto) == (0.01, 0.002, False)
    d["controller"]["terminal"] = {"gain": 0.8, "radius": "auto"}
    assert load_scenario(d).controller.terminal == TerminalSpec(mode="auto", gain=0.8, radius=None)
    d["controller"]["terminal"] = "auto"
    assert load_scenario(d).controller.terminal == TerminalSpec()


@pytest.mark.parametrize("method", METHODS)
def test_every_method_is_accepted(method):
    d = doc()
    d["controller"]["method"] = method
    assert load_scenario(d).controller.method == method


def test_communication_edges_and_radius():
    d = doc()
    d["communication"] = {"edges": [["a1", "a2"], ["a2", "a3"]]}
    c = load_scenario(d).communication
    assert c.mode == "edges" and c.edges == (("a1", "a2"), ("a2", "a3")) and c.radius is None
    d["communication"] = {"radius": 3}
    c = load_scenario(d).communication
    assert c == CommunicationSpec(mode="radius", radius=3.0)


# ---------------------------------------------------------------------------------------------------------
# sources that are not scenarios


def test_yaml_syntax_error_names_the_line(tmp_path):
    p = write(tmp_path, "name: x\nagents: [\n  {id: a1, start: [0, 0, 0]\n")
    err = raises_at(p, "")
    assert "invalid YAML" in str(err) and "line" in str(err) and str(p) in str(err)


def test_file_not_found(tmp_path):
    for source in (tmp_path / "missing.yaml", str(tmp_path / "missing.yaml"), "missing.yaml"):
        err = raises_at(source, "")
        assert "not found" in str(err) and "missing.yaml" in str(err)


def test_unknown_builtin_name_lists_the_known_ones():
    err = raises_at("papr", "")
    assert "unknown built-in scenario 'papr'" in str(err)
    assert "did you mean 'paper'" in str(err)
    for name in builtin_scenarios():
        assert name in str(err)


@pytest.mark.parametrize(
    "source", [None, b"name: x", bytearray(b"x"), 3, 2.5, True, ["paper"], ("paper",), object(), ""]
)
def test_sources_of_the_wrong_kind(source):
    err = raises_at(source, "")
    assert "expected" in str(err) or "unknown built-in" in str(err)


@pytest.mark.parametrize(
    "text, words",
    [
        ("", "empty"),
        ("# only a comment\n", "empty"),
        ("- a\n- b\n", "a mapping"),
        ("just a string\n", "a mapping"),
        ("name: x\nname: y\nagents: []\n", "twice"),
        ("name: !!python/object:os.system x\n", "invalid YAML"),
        ("name: !!int abc\n", "invalid YAML"),
        ("a: 1\n---\nb: 2\n", "invalid YAML"),
        ("name: x\n\tagents: 3\n", "invalid YAML"),
        ("[" * 5000 + "]" * 5000, "invalid YAML"),
    ],
)
def test_bad_files(tmp_path, text, words):
    err = raises_at(write(tmp_path, text), "")
    assert words in str(err)


def test_directory_and_non_utf8_files(tmp_path):
    assert "directory" in str(raises_at(tmp_path, ""))
    p = tmp_path / "latin1.yaml"
    p.write_bytes("name: caf\xe9\n".encode("latin-1"))
    assert "UTF-8" in str(raises_at(p, ""))
    assert "cannot read" in str(raises_at("bad\0name.yaml", ""))


def test_errors_inside_a_file_name_the_field_and_the_file(tmp_path):
    p = write(tmp_path, PAPER_FILE.read_text(encoding="utf-8").replace("horizon: 12", "horizon: 12.5"))
    err = raises_at(p, "horizon")
    assert str(p) in str(err)
    err = raises_at(write(tmp_path, "name: x\ndt: .nan\nagents: []\n"), "dt")
    assert "not finite" in str(err)
    err = raises_at(write(tmp_path, PAPER_FILE.read_text().replace("[5.0, 5.0]}", "[.inf, 5.0]}")), "agents[0].goal[0]")
    assert "inf" in str(err)


# ---------------------------------------------------------------------------------------------------------
# validation errors, one kind at a time


def at(d: dict[str, Any], path: str) -> tuple[Any, str | int]:
    """(container, last key) for a dotted/indexed path like ``agents[1].goal`` inside ``d``."""
    parts: list[str | int] = []
    for piece in path.split("."):
        name, *idx = piece.replace("]", "").split("[")
        if name:
            parts.append(name)
        parts.extend(int(i) for i in idx)
    node: Any = d
    for part in parts[:-1]:
        node = node.setdefault(part, {}) if isinstance(node, dict) and isinstance(part, str) else node[part]
    return node, parts[-1]


def with_value(path: str, value: object) -> dict[str, Any]:
    d = doc()
    container, key = at(d, path)
    container[key] = value
    return d


@pytest.mark.parametrize(
    "key, path, suggestion",
    [
        ("horizn", "horizn", "horizon"),
        ("Horizon", "Horizon", "horizon"),
        ("controller.weigths", "controller.weigths", "weights"),
        ("agents[1].gaol", "agents[1].gaol", "goal"),
        ("robot.footprint.box.lenght", "robot.footprint.box.lenght", "length"),
        ("controller.solver.max_iters", "controller.solver.max_iters", "max_iter"),
        ("plant.integrater", "plant.integrater", "integrator"),
        ("obstacles[0].vertex", "obstacles[0].vertex", "vertices"),
    ],
)
def test_unknown_keys_suggest_the_close_one(key, path, suggestion):
    err = raises_at(with_value(key, 1), path)
    assert f"did you mean {suggestion!r}?" in str(err)


def test_unknown_key_without_close_match_lists_the_allowed_keys():
    err = raises_at(with_value("zzzzzz", 1), "zzzzzz")
    assert "allowed keys" in str(err) and "horizon" in str(err)


def test_non_string_keys():
    d = doc()
    d["controller"][3] = "x"
    assert "keys must be strings" in str(raises_at(d, "controller"))


@pytest.mark.parametrize("key", ["name", "agents"])
def test_required_top_level_keys(key):
    d = doc()
    del d[key]
    assert "missing" in str(raises_at(d, key))


@pytest.mark.parametrize("key", ["id", "start", "goal"])
def test_required_agent_keys(key):
    d = doc()
    del d["agents"][2][key]
    assert "missing" in str(raises_at(d, f"agents[2].{key}"))


@pytest.mark.parametrize(
    "path, value, raised_at",
    [
        ("dt", "fast", "dt"),
        ("dt", "0.6", "dt"),
        ("dt", None, "dt"),
        ("name", 2022, "name"),
        ("name", "  ", "name"),
        ("description", None, "description"),
        ("agents", {"id": "a1"}, "agents"),
        ("agents", [], "agents"),
        ("agents[0]", "a1", "agents[0]"),
        ("agents[1].start", [0.0, 0.0], "agents[1].start"),
        ("agents[1].start", "0, 0, 0", "agents[1].start"),
        ("agents[1].goal", [1.0, 2.0, 3.0], "agents[1].goal"),
        ("agents[1].goal", [1.0, "2"], "agents[1].goal[1]"),
        ("workspace", [0, 1, 2], "workspace"),
        ("workspace", [7, -1, -1, 7], "workspace"),
        ("workspace", [-1, 7, 7, 7], "workspace"),
        ("disturbance", 0.1, "disturbance"),
        ("robot", [], "robot"),
        ("robot.footprint", [[0, 0], [1, 0], [0, 1]], "robot.footprint"),
        ("robot.footprint", {}, "robot.footprint"),
        (
            "robot.footprint",
            {"box": {"length": 1, "width": 1}, "polygon": [[0, 0], [1, 0], [0, 1]]},
            "robot.footprint",
        ),
        ("robot.footprint.box", {"length": 0.4}, "robot.footprint.box.width"),
        ("robot.footprint.box.center", [0.0], "robot.footprint.box.center"),
        ("obstacles", "O1", "obstacles"),
        ("obstacles", None, "obstacles"),
        ("obstacles[0].vertices", [[1, 2], [3], [4, 5]], "obstacles[0].vertices[1]"),
        ("obstacles[0].vertices", [[1, 2], [3, 4]], "obstacles[0].vertices"),
        ("obstacles[1]", [[0, 0], [1, 0], [0, 1]], "obstacles[1]"),
        ("communication", ["a1", "a2"], "communication"),
        ("communication", {"edges": [["a1", "a2"]], "radius": 2}, "communication"),
        ("communication", {"edges": [["a1", "a2", "a3"]]}, "communication.edges[0]"),
        ("controller", "robust", "controller"),
        ("controller.weights.R", 0.1, "controller.weights.R"),
        ("controller.weights.R", [0.1], "controller.weights.R"),
        ("controller.weights.P", "automatic", "controller.weights.P"),
        ("controller.weights.P", None, "controller.weights.P"),
        ("controller.require_guarantees", "yes", "controller.require_guarantees"),
        ("controller.require_guarantees", 1, "controller.require_guarantees"),
        ("controller.intersample", "yes", "controller.intersample"),
        ("controller.intersample", 0, "controller.intersample"),
        ("controller.solver", "ipopt", "controller.solver"),
        ("controller.solver.name", "", "controller.solver.name"),
        ("controller.solver.options", [["print_level", 0]], "controller.solver.options"),
        ("controller.solver.options", {"print_level": [0]}, "controller.solver.options.print_level"),
        ("controller.solver.options", {"tol": float("nan")}, "controller.solver.options.tol"),
        ("controller.compatibility", {"position": 0.01}, "controller.compatibility.heading"),
        (
            "controller.compatibility",
            {"position": 0.1, "heading": 0.1, "factor": 2},
            "controller.compatibility",
        ),
        ("controller.compatibility", {}, "controller.compatibility"),
        ("controller.terminal", "strict", "controller.terminal"),
        ("controller.terminal", {"gain": "fast"}, "controller.terminal.gain"),
        ("plant", "euler", "plant"),
    ],
)
def test_wrong_types_and_shapes(path, value, raised_at):
    err = raises_at(with_value(path, value), raised_at)
    assert "expected" in str(err) or "needs" in str(err) or "missing" in str(err) or "give" in str(err)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf"), np.float64("nan")])
@pytest.mark.parametrize(
    "path",
    [
        "dt",
        "agents[2].goal[0]",
        "agents[0].start[2]",
        "disturbance.position",
        "robot.footprint.box.length",
        "controller.d_min",
        "obstacles[0].vertices[2][1]",
        "workspace[3]",
    ],
)
def test_non_finite_numbers(path, bad):
    err = raises_at(with_value(path, bad), path)
    assert "finite" in str(err)


@pytest.mark.parametrize(
    "path",
    [
        "dt",
        "horizon",
        "steps",
        "seed",
        "agents[0].goal[1]",
        "controller.weights.Q",
        "robot.v_max",
        "disturbance.heading",
        "controller.solver.max_iter",
    ],
)
@pytest.mark.parametrize("flag", [True, False, np.bool_(True)])
def test_booleans_where_numbers_are_expected(path, flag):
    err = raises_at(with_value(path, flag), path)
    assert "boolean" in str(err)


@pytest.mark.parametrize(
    "path, value",
    [
        ("dt", 0),
        ("dt", -0.6),
        ("horizon", 0),
        ("horizon", -3),
        ("horizon", 12.5),
        ("horizon", 12.0),
        ("horizon", "12"),
        ("steps", 0),
        ("seed", -1),
        ("seed", 1.5),
        ("robot.offset", 0.0),
        ("robot.v_max", -1.0),
        ("robot.omega_max", 0),
        ("agents[1].offset", -0.2),
        ("robot.footprint.box.length", 0),
        ("robot.footprint.box.width", -0.3),
        ("controller.d_min", -0.01),
        ("controller.weights.Q", 0),
        ("controller.weights.R", [0.1, 0.0]),
        ("controller.weights.P", -1),
        ("controller.compatibility", {"position": 0.0, "heading": 0.1}),
        ("controller.compatibility", {"factor": 0.5}),
        ("controller.terminal", {"radius": 0}),
        ("controller.solver.tol", 0.0),
        ("controller.solver.max_iter", 0),
        ("plant.scale", 0),
        ("communication", {"radius": 0}),
        ("communication", {"radius": -2.0}),
    ],
)
def test_non_positive_and_non_integer_values(path, value):
    with pytest.raises(ScenarioError) as info:
        load_scenario(with_value(path, value))
    assert info.value.path.startswith(path)
    assert "expected" in str(info.value)


def test_horizon_messages_say_how_to_fix():
    assert "whole number" in str(raises_at(with_value("horizon", 12.5), "horizon"))
    assert "> 0" in str(raises_at(with_value("dt", 0), "dt"))


@pytest.mark.parametrize("key", ["position", "heading"])
def test_negative_disturbance_bounds(key):
    err = raises_at(with_value(f"disturbance.{key}", -0.001), f"disturbance.{key}")
    assert ">= 0" in str(err)
    assert load_scenario(with_value(f"disturbance.{key}", 0)).disturbance.__getattribute__(key) == 0.0


def test_duplicate_agent_ids():
    d = doc()
    d["agents"][2]["id"] = "a1"
    err = raises_at(d, "agents[2].id")
    assert "duplicate" in str(err) and "agents[0]" in str(err)


def test_duplicate_obstacle_ids_also_with_default_ids():
    d = doc()
    d["obstacles"][1]["id"] = "O1"
    assert "duplicate" in str(raises_at(d, "obstacles[1].id"))
    d = doc()
    d["obstacles"][0]["id"] = "O2"
    del d["obstacles"][1]["id"]  # default id O2 clashes
    assert "default id" in str(raises_at(d, "obstacles[1].id"))


@pytest.mark.parametrize("bad", ["a 1", "", "a/1", "agent:1", "é", 7, 1.5, None, ["a1"]])
def test_invalid_ids(bad):
    assert "id" in str(raises_at(with_value("agents[0].id", bad), "agents[0].id"))
    assert "id" in str(raises_at(with_value("obstacles[1].id", bad), "obstacles[1].id"))


def test_non_convex_obstacle():
    arrow = [[0, 0], [2, 0], [1, 0.3], [2, 2], [0, 2]]
    err = raises_at(with_value("obstacles[0].vertices", arrow), "obstacles[0].vertices")
    assert "convex" in str(err) and "GeometryError" not in str(err)


@pytest.mark.parametrize(
    "vertices, words",
    [
        ([[0, 0], [1, 1], [2, 2]], "collinear"),
        ([[0, 0], [1, 0], [1, 0], [0, 1]], "coincide"),
        ([[0, 0], [1, 0]], "at least 3"),
        ([[0, 0], [2, 2], [2, 0], [0, 1]], "convex"),  # self-intersecting
    ],
)
def test_degenerate_polygons(vertices, words):
    assert words in str(raises_at(with_value("obstacles[1].vertices", vertices), "obstacles[1].vertices"))
    assert words in str(raises_at(with_value("robot.footprint", {"polygon": vertices}), "robot.footprint.polygon"))
    err = raises_at(with_value("agents[3].footprint", {"polygon": vertices}), "agents[3].footprint.polygon")
    assert words in str(err)


@pytest.mark.parametrize(
    "key, value",
    [("start", [-3.0, 1.0, 0.0]), ("start", [1.0, 7.5, 0.0]), ("goal", [12.0, 3.0]), ("goal", [3.0, -1.01])],
)
def test_start_or_goal_outside_the_workspace(key, value):
    err = raises_at(with_value(f"agents[2].{key}", value), f"agents[2].{key}")
    assert "outside the workspace [-1, 7] x [-1, 7]" in str(err) and "enlarge 'workspace'" in str(err)


def test_goal_outside_workspace_message_matches_the_house_style():
    err = raises_at(with_value("agents[2].goal", [12.0, 3.0]), "agents[2].goal")
    assert str(err) == (
        "agents[2].goal: (12.0, 3.0) is outside the workspace [-1, 7] x [-1, 7]; "
        "move the goal inside or enlarge 'workspace'"
    )


def test_start_on_the_workspace_boundary_is_fine():
    assert load_scenario(with_value("agents[0].start", [-1.0, 7.0, 0.0])).agents[0].start[0] == -1.0


def test_start_body_overlapping_an_obstacle():
    # O1 is x in [1.8, 2.6], y in [2.9, 3.6]; the head point (2.7, 3.2) is outside it but the body, which
    # reaches 0.35 m behind the head point, overlaps it.
    d = with_value("agents[0].start", [2.7, 3.2, 0.0])
    s_obstacle = geometry.from_vertices(PAPER["obstacles"][0]["vertices"])
    assert not s_obstacle.contains(np.array([2.7, 3.2]))
    err = raises_at(d, "agents[0].start")
    assert "'O1'" in str(err) and "overlaps" in str(err)
    # turned around, the body points away from the obstacle and the start is fine
    assert load_scenario(with_value("agents[0].start", [2.7, 3.2, math.pi])).agents[0].start[2] == math.pi


def test_start_body_touching_an_obstacle_counts_as_overlap():
    # body x-extent [head - 0.35, head + 0.05]; with heading 0 and head x = 1.75 the front edge is x = 1.8
    err = raises_at(with_value("agents[0].start", [1.75, 3.2, 0.0]), "agents[0].start")
    assert "obstacle 'O1'" in str(err)


def test_goal_inside_an_obstacle():
    err = raises_at(with_value("agents[1].goal", [2.2, 3.2]), "agents[1].goal")
    assert "inside obstacle 'O1'" in str(err)


def test_two_bodies_overlapping_at_the_start():
    err = raises_at(with_value("agents[1].start", [0.1, 0.05, 0.785]), "agents[1].start")
    assert "'a1'" in str(err) and "overlaps" in str(err)


def test_two_agents_with_the_same_goal():
    err = raises_at(with_value("agents[3].goal", [5.0, 5.0]), "agents[3].goal")
    assert "'a1'" in str(err)
    raises_at(with_value("agents[3].goal", [5.0 + 1e-10, 5.0]), "agents[3].goal")
    load_scenario(with_value("agents[3].goal", [5.0 + 1e-6, 5.0]))  # distinct goals, however close


def test_unknown_method_lists_methods():
    err = raises_at(with_value("controller.method", "robst"), "controller.method")
    assert "did you mean 'robust'" in str(err)
    for m in METHODS:
        assert repr(m) in str(err)


@pytest.mark.parametrize(
    "path, choices",
    [
        ("controller.tube", TUBES),
        ("controller.initial_plan", INITIAL_PLANS),
        ("controller.terminal.mode", TERMINAL_MODES),
        ("plant.integrator", INTEGRATORS),
        ("controller.model", MODELS),
        ("plant.draw", DRAWS),
    ],
)
@pytest.mark.parametrize("bad", ["nonsense", "", 3, None])
def test_unknown_enum_values(path, choices, bad):
    err = raises_at(with_value(path, bad), path)
    for c in choices:
        assert repr(c) in str(err)


@pytest.mark.parametrize(
    "path, value",
    [("communication", "full"), ("controller.compatibility", "automatic"), ("controller.terminal", "none")],
)
def test_unknown_keywords(path, value):
    assert "expected" in str(raises_at(with_value(path, value), path))


@pytest.mark.parametrize(
    "edges, path, words",
    [
        ([["a1", "a9"]], "communication.edges[0][1]", "unknown agent id"),
        ([["a1", "a2"], ["b1", "a2"]], "communication.edges[1][0]", "unknown agent id"),
        ([["a1", "a1"]], "communication.edges[0]", "self-loop"),
        ([["a1", "a2"], ["a2", "a1"]], "communication.edges[1]", "duplicate"),
        ("a1-a2", "communication.edges", "expected"),
        ([[1, 2]], "communication.edges[0][0]", "id"),
    ],
)
def test_bad_communication_edges(edges, path, words):
    assert words in str(raises_at(with_value("communication", {"edges": edges}), path))


# ---------------------------------------------------------------------------------------------------------
# properties: never any exception other than ScenarioError

_SCHEMA_WORDS = [
    *sections._TOP_KEYS,
    *sections._AGENT_KEYS,
    *sections._CONTROLLER_KEYS,
    "box",
    "polygon",
    "length",
    "width",
    "center",
    "vertices",
    "edges",
    "radius",
    "position",
    "heading",
    "factor",
    "mode",
    "gain",
    "Q",
    "R",
    "P",
    "auto",
    "complete",
    "robust",
    "a1",
    "O1",
    "paper",
    "options",
    "integrator",
    "draw",
    "scale",
    "tol",
]
_scalars = (
    st.none()
    | st.booleans()
    | st.integers(min_value=-5, max_value=20)
    | st.integers()
    | st.floats()
    | st.text(max_size=6)
    | st.sampled_from(_SCHEMA_WORDS)
)
_keys = st.sampled_from(_SCHEMA_WORDS) | st.text(max_size=6) | st.integers(-3, 3) | st.none()
_values = st.recursive(
    _scalars,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(_keys, inner, max_size=4),
    max_leaves=10,
)
_FAST = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _loads_or_scenario_error(source: object) -> None:
    try:
        result = load_scenario(source)
    except ScenarioError as err:
        assert isinstance(str(err), str)
    else:
        assert isinstance(result, Scenario)
        assert load_scenario(result.to_dict()) == result


@_FAST
@given(_values)
def test_random_documents_only_raise_scenario_error(value):
    _loads_or_scenario_error(value)


def _paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix]
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, (*prefix, i))
    return out


_BASES = [PAPER, load_scenario(PAPER).to_dict()]


@_FAST
@given(st.data())
def test_mutated_valid_scenarios_only_raise_scenario_error(data):
    d = copy.deepcopy(data.draw(st.sampled_from(_BASES)))
    for _ in range(data.draw(st.integers(1, 3))):
        path = data.draw(st.sampled_from(_paths(d)))
        op = data.draw(st.sampled_from(["delete", "replace", "add"]))
        if not path:
            continue
        parent: Any = d
        for part in path[:-1]:
            parent = parent[part]
        key = path[-1]
        if op == "delete":
            del parent[key]
        elif op == "replace":
            parent[key] = data.draw(_values)
        elif isinstance(parent[key], dict):
            parent[key][data.draw(_keys)] = data.draw(_values)
        elif isinstance(parent[key], list):
            parent[key].append(data.draw(_values))
    _loads_or_scenario_error(d)


@settings(max_examples=100, deadline=None)
@given(st.data())
def test_mangled_yaml_text_only_raises_scenario_error(data):
    text = PAPER_FILE.read_text(encoding="utf-8")
    for _ in range(data.draw(st.integers(1, 3))):
        i = data.draw(st.integers(0, len(text)))
        j = data.draw(st.integers(i, min(len(text), i + 8)))
        text = text[:i] + data.draw(st.text(alphabet=":-[]{},'\"&*!|> \n\t#0123456789.aexyz", max_size=4)) + text[j:]
    with tempfile.TemporaryDirectory(prefix="drmpc-scenario-test-") as tmp:
        p = Path(tmp) / "mangled.yaml"
        p.write_text(text, encoding="utf-8")
        _loads_or_scenario_error(p)


def test_box_footprint_is_written_back_as_a_box_and_polygons_as_polygons():
    """scenario.yaml "as run" keeps a `box:` a box with the numbers the user wrote (issue #13 item 7), and every
    document still loads back to the same scenario."""
    import yaml

    base = load_scenario("paper").to_dict()
    robot = base["agents"][0]
    assert robot["footprint"] == {"box": {"length": 0.4, "width": 0.3, "center": [-0.15, 0.0]}}
    assert "0.39999" not in yaml.safe_dump(base) and "0.0500000" not in yaml.safe_dump(base)
    for fp in (
        {"box": {"length": 0.7, "width": 0.45, "center": [-0.31, 0.02]}},
        {"polygon": [[-0.3, -0.2], [0.1, -0.1], [0.1, 0.1], [-0.3, 0.2]]},  # four vertices, not a box
        {"polygon": [[0.0, 0.0], [0.2, 0.1], [-0.1, 0.3]]},
    ):
        doc = load_scenario("paper").to_dict()
        doc["agents"][0]["footprint"] = fp
        sc = load_scenario(doc)
        written = sc.to_dict()
        assert next(iter(written["agents"][0]["footprint"])) == next(iter(fp))
        assert load_scenario(written) == sc
