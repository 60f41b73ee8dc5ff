"""The advice audit of the scenario checks (issue #13 item 4): every "use / remove / move / give / add" a
:class:`ScenarioError` suggests, followed as it reads, gives a scenario that loads; where the fix moves a goal or
a start, its §8 report passes or its failing lines say what to move next (by how much). Load and
derive_params only: no initial plan, no run."""

from __future__ import annotations

import copy

import pytest

from drmpc.design import derive_params
from drmpc.errors import ScenarioError
from drmpc.scenario import load_scenario

BASE = load_scenario("crossing").to_dict()  # four robots crossing, no obstacles, workspace [-3.5, 3.5]^2
#: what a failing §8 line must contain to count as naming the next step
NEXT = ("Move:", "raise ", "give ", "horizon >= ", "terminal.mode auto", "m needed", "terminal: {mode: hold}")


def put(path: str, value):
    def f(doc: dict) -> None:
        *head, last = path.split(".")
        d = doc
        for k in head:
            d = d[int(k)] if isinstance(d, list) else d.setdefault(k, {})
        d[last] = value

    return f


def drop(path: str):
    def f(doc: dict) -> None:
        *head, last = path.split(".")
        d = doc
        for k in head:
            d = d[int(k)] if isinstance(d, list) else d[k]
        d.pop(last)

    return f


def both(*fs):
    def f(doc: dict) -> None:
        for g in fs:
            g(doc)

    return f


# (id, break the scenario, what the message advises, follow the advice, whether to derive the §8 report too)
CASES = [
    ("quoted number: remove the quotes", put("dt", "0.6"), "remove the quotes", put("dt", 0.6), False),
    ("horizon 0: use a value >= 1", put("horizon", 0), "use a value >= 1", put("horizon", 1), False),
    (
        "bad id: use only those characters",
        put("agents.0.id", "a 1"),
        "use only those characters",
        put("agents.0.id", "a_1"),
        False,
    ),
    (
        "duplicate id: give every agent its own id",
        put("agents.1.id", "east"),
        "give every agent its own id",
        put("agents.1.id", "north2"),
        False,
    ),
    (
        "no agents: add an entry such as ...",
        put("agents", []),
        "add an entry such as {id: a1, start: [x, y, theta], goal: [x, y]}",
        put("agents", [{"id": "a1", "start": [0.0, 0.0, 0.0], "goal": [2.0, 0.0]}]),
        True,
    ),
    (
        "relaxed: use 'hold'",
        put("controller.terminal", {"mode": "relaxed"}),
        "Use 'hold'",
        put("controller.terminal", {"mode": "hold"}),
        True,
    ),
    (
        "relaxed: or 'auto'",
        put("controller.terminal", {"mode": "relaxed"}),
        "or 'auto'",
        put("controller.terminal", {"mode": "auto"}),
        True,
    ),
    (
        "typo: did you mean 'strict'",
        put("controller.terminal", {"mode": "stirct"}),
        "did you mean 'strict'",
        put("controller.terminal", {"mode": "strict"}),
        False,
    ),
    (
        "unknown key: did you mean 'horizon'",
        put("horizn", 3),
        "did you mean 'horizon'",
        both(drop("horizn"), put("horizon", 3)),
        False,
    ),
    ("jitter: use at most 180", put("plant.jitter", 200), "use at most 180", put("plant.jitter", 180), False),
    (
        "probability: use at most 1",
        put("faults", {"probability": 2}),
        "use at most 1",
        put("faults", {"probability": 1}),
        False,
    ),
    (
        "deadline: lower the deadline",
        put("network", {"deadline": 2.0, "period": 0.5}),
        "lower the deadline",
        put("network", {"deadline": 0.4, "period": 0.5}),
        False,
    ),
    (
        "deadline: or lengthen the period",
        put("network", {"deadline": 2.0, "period": 0.5}),
        "or lengthen the period",
        put("network", {"deadline": 2.0, "period": 2.5}),
        False,
    ),
    (
        "budget: use at most dt",
        put("controller.solve_budget", 5.0),
        "use at most 0.6 s",
        put("controller.solve_budget", 0.6),
        False,
    ),
    ("budget: or 'auto'", put("controller.solve_budget", 5.0), "'auto'", put("controller.solve_budget", "auto"), False),
    (
        "budget: or 'none'",
        put("controller.solve_budget", 5.0),
        "or 'none'",
        put("controller.solve_budget", "none"),
        False,
    ),
    (
        "footprint: use {box: ...}",
        put("robot.footprint", {"box": {"length": 0.4, "width": 0.3}, "polygon": [[0, 0], [1, 0], [0, 1]]}),
        "use {box: {length, width, center}}",
        put("robot.footprint", {"box": {"length": 0.4, "width": 0.3, "center": [-0.15, 0.0]}}),
        False,
    ),
    (
        "compatibility: bounds or a factor, not both",
        put("controller.compatibility", {"position": 0.01, "heading": 0.01, "factor": 1.7}),
        "give either explicit bounds {position, heading} or a {factor}",
        put("controller.compatibility", {"factor": 1.7}),
        True,
    ),
    (
        "communication: use {radius: r}",
        put("communication", {"edges": [], "radius": 3.0}),
        "{radius: r}",
        put("communication", {"radius": 30.0}),
        True,
    ),
    # placements: the fix loads; the report then passes or says how far to move (condition 5, 5h)
    (
        "goal outside: move the goal inside",
        put("agents.0.goal", [100.0, 0.0]),
        "move the goal inside",
        put("agents.0.goal", [3.49, 0.0]),
        True,
    ),
    (
        "goal outside: or enlarge 'workspace'",
        put("agents.0.goal", [100.0, 0.0]),
        "or enlarge 'workspace'",
        put("workspace", [-3.5, 101.0, -3.5, 3.5]),
        True,
    ),
    (
        "same goal: give each agent its own goal",
        put("agents.1.goal", [2.5, 0.0]),
        "give each agent its own goal",
        put("agents.1.goal", [2.5, 0.3]),
        True,
    ),
    (
        "starts overlap: move one of the starts apart",
        put("agents.1.start", [-2.5, 0.0, 0.0]),
        "move one of the starts apart",
        put("agents.1.start", [-2.5, 0.6, 0.0]),
        True,
    ),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_following_the_scenario_advice_loads(case):
    _, breaks, says, follow, derive = case
    doc = copy.deepcopy(BASE)
    breaks(doc)
    with pytest.raises(ScenarioError) as exc:
        load_scenario(doc)
    assert says in str(exc.value), str(exc.value)
    follow(doc)
    sc = load_scenario(doc)
    if derive:
        _, report = derive_params(sc)
        fails = [c for c in report.conditions if not c.passed]
        assert all(any(n in c.detail for n in NEXT) for c in fails), "\n".join(c.detail for c in fails)
