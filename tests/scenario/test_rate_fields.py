"""robots[].a_max / alpha_max and controller.weights.rate: defaults, validation with the field named, and the
round trip through to_dict."""

from __future__ import annotations

import copy

import pytest

from drmpc.errors import ScenarioError
from drmpc.scenario import load_scenario

DOC = {
    "name": "t",
    "agents": [{"id": "a1", "start": [0.0, 0.0, 0.0], "goal": [1.0, 0.0]}],
}


def _with(**kw) -> dict:
    d = copy.deepcopy(DOC)
    for path, value in kw.items():
        node = d
        keys = path.split("__")
        for k in keys[:-1]:
            node = node.setdefault(k, {}) if not k.isdigit() else node[int(k)]
        node[keys[-1]] = value
    return d


def test_defaults_are_no_limit_and_no_rate_weight():
    sc = load_scenario(DOC)
    assert sc.agents[0].robot.a_max is None and sc.agents[0].robot.alpha_max is None
    assert sc.controller.weights.rate == (0.0, 0.0)


def test_limits_per_robot_and_per_agent_and_the_round_trip():
    d = _with(robot__a_max=1.5, robot__alpha_max="none", controller__weights__rate=[0.5, 0.25])
    d["agents"].append({"id": "a2", "start": [0.0, 2.0, 0.0], "goal": [1.0, 2.0], "alpha_max": 2.0})
    sc = load_scenario(d)
    assert (sc.agents[0].robot.a_max, sc.agents[0].robot.alpha_max) == (1.5, None)
    assert (sc.agents[1].robot.a_max, sc.agents[1].robot.alpha_max) == (1.5, 2.0)
    assert sc.controller.weights.rate == (0.5, 0.25)
    assert load_scenario(sc.to_dict()) == sc
    assert sc.to_dict()["agents"][0]["alpha_max"] == "none"


@pytest.mark.parametrize(
    ("kw", "path", "words"),
    [
        ({"robot__a_max": 0.0}, "robot.a_max", "must be positive"),
        ({"robot__alpha_max": -1.0}, "robot.alpha_max", "must be positive"),
        ({"robot__a_max": "fast"}, "robot.a_max", "expected a finite number"),
        ({"controller__weights__rate": [0.1]}, "controller.weights.rate", "two numbers >= 0"),
        ({"controller__weights__rate": [0.1, -0.2]}, "controller.weights.rate[1]", "rate weight is >= 0"),
    ],
)
def test_bad_values_name_the_field(kw, path, words):
    with pytest.raises(ScenarioError) as info:
        load_scenario(_with(**kw))
    assert info.value.path == path and words in info.value.message


def test_an_agent_level_zero_limit_names_the_agent():
    d = copy.deepcopy(DOC)
    d["agents"][0]["a_max"] = 0
    with pytest.raises(ScenarioError) as info:
        load_scenario(d)
    assert info.value.path == "agents[0].a_max"
