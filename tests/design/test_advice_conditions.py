"""The advice audit of the §8 report (issue #13 item 4): every piece of advice a FAIL line gives, followed as it
reads (the scenario mutated by the numbers in the message), gives a scenario whose report passes, or whose
failing lines name the next step. Cheap: derive_params only, no initial plan, no run. The table of advice and
outcomes is the parametrisation below (the initial-plan advice: tests/agents/test_advice_initial.py)."""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass

import pytest

from drmpc.design import derive_params
from drmpc.scenario import load_scenario

NUM = r"([\d.]+)"


def paper(mode: str = "strict", **controller) -> dict:
    doc = load_scenario("paper").to_dict()
    doc["controller"]["terminal"] = {"mode": mode}
    doc["controller"].update(controller)
    return doc


def two(gap: float, radius: float | None = None, mode: str = "strict") -> dict:
    """`small` and `big` (1.0 m x 0.8 m) with goals ``gap`` apart (the issue's example)."""
    term = {"mode": mode} | ({} if radius is None else {"radius": radius})
    return {
        "name": "two",
        "dt": 0.6,
        "horizon": 12,
        "workspace": [-1.0, 8.0, -1.0, 8.0],
        "agents": [
            {"id": "small", "start": [0.0, 0.0, 0.0], "goal": [4.0, 2.0]},
            {
                "id": "big",
                "start": [0.0, 5.0, 0.0],
                "goal": [4.0, 2.0 + gap],
                "footprint": {"box": {"length": 1.0, "width": 0.8, "center": [-0.4, 0.0]}},
            },
        ],
        "controller": {"terminal": term},
    }


def every_agent(key: str, value: float) -> Callable[[dict], dict]:
    def f(doc: dict) -> dict:
        for a in doc["agents"]:
            a[key] = value
        return doc

    return f


def rate_bound() -> dict:
    """paper with a given gain and radius and alpha_max 0.5 rad/s^2 (condition 8 needs more)."""
    doc = every_agent("alpha_max", 0.5)(paper())
    doc["controller"]["terminal"] = {"mode": "strict", "gain": 0.2, "radius": 0.77}
    return doc


def doorway(horizon: int) -> dict:
    doc = load_scenario("doorway").to_dict()
    doc["horizon"] = horizon
    doc["controller"]["terminal"] = {"mode": "strict"}
    return doc


def set_in(doc: dict, path: str, value) -> None:
    *head, last = path.split(".")
    for k in head:
        doc = doc.setdefault(k, {})
    doc[last] = value


@dataclass(frozen=True)
class Advice:
    """A scenario whose report gives ``says`` on a FAIL line, and how to follow it."""

    id: str
    scenario: Callable[[], dict]
    says: str  # regex; its groups are the numbers the follow step uses
    follow: Callable[[dict, re.Match], None]
    then: str = "pass"  # "pass", or a regex every remaining FAIL line must match (it names the next step)


def move_goal_y(agent: int, sign: float) -> Callable[[dict, re.Match], None]:
    def f(doc: dict, m: re.Match) -> None:  # groups: distance now, distance needed
        doc["agents"][agent]["goal"][1] += sign * (float(m.group(2)) - float(m.group(1)))

    return f


def crate(doc: dict) -> dict:
    doc["obstacles"] = [{"id": "crate", "vertices": [[3.0, 2.2], [5.0, 2.2], [5.0, 3.0], [3.0, 3.0]]}]
    return doc


def near_wall(doc: dict) -> dict:
    doc["agents"][0]["goal"] = [4.0, -0.9]
    return doc


CASES = [
    Advice(
        "5 pair: move the goals apart to the distance needed",
        lambda: two(2.2),
        rf"goals of `small` and `big` are {NUM} m apart; with these margins they need >= {NUM} m",
        move_goal_y(1, +1.0),
    ),
    Advice(
        "5 obstacle: move the goal away from the obstacle",
        lambda: crate(two(5.0)),
        rf"goal of `small` is {NUM} m from obstacle `crate`; it needs >= {NUM} m",
        move_goal_y(0, -1.0),
    ),
    Advice(
        "5 wall: move the goal away from the wall",
        lambda: near_wall(two(5.0)),
        rf"goal of `small` is {NUM} m from the wall y = -1; it needs >= {NUM} m",
        move_goal_y(0, +1.0),
    ),
    Advice(
        "5 given radius: or a smaller terminal.radius",
        lambda: two(4.2, radius=0.9),
        rf"or give a smaller terminal.radius, alpha in \[{NUM}, {NUM}\] m",
        lambda doc, m: set_in(doc, "controller.terminal.radius", float(m.group(2))),
    ),
    Advice(
        "2 given radius inside the tube: give terminal.radius >= X",
        lambda: paper(radius=None) | {"controller": {"terminal": {"mode": "strict", "radius": 0.01}}},
        rf"give terminal.radius >= r_p\(N\) \+ beta = {NUM} m",
        lambda doc, m: set_in(doc, "controller.terminal.radius", float(m.group(1))),
    ),
    Advice(
        "2 given radius: or leave it auto",
        lambda: paper() | {"controller": {"terminal": {"mode": "strict", "radius": 0.01}}},
        r"or leave it auto",
        lambda doc, m: doc["controller"]["terminal"].pop("radius"),
    ),
    Advice(
        "8 given gain, empty set: raise alpha_max",
        lambda: every_agent("alpha_max", 0.3)(paper() | {"controller": {"terminal": {"mode": "strict", "gain": 1.0}}}),
        rf"raise the acceleration limits: alpha_max >= {NUM} rad/s\^2",
        lambda doc, m: every_agent("alpha_max", float(m.group(1)))(doc),
    ),
    Advice(
        "8 given gain: or leave controller.terminal.gain auto",
        lambda: every_agent("alpha_max", 0.3)(paper() | {"controller": {"terminal": {"mode": "strict", "gain": 1.0}}}),
        r"or leave controller.terminal.gain auto",
        lambda doc, m: doc["controller"]["terminal"].pop("gain"),
    ),
    Advice(
        "8 given gain and radius: raise them (only the limit that misses)",
        lambda: rate_bound(),
        rf"cannot follow these limits: raise them \(alpha_max >= {NUM} rad/s\^2\)",
        lambda doc, m: every_agent("alpha_max", float(m.group(1)))(doc),
    ),
    Advice(
        "8 given gain and radius: or lower the terminal gain",
        lambda: rate_bound(),
        r"or lower the terminal gain \(controller.terminal.gain\)",
        lambda doc, m: set_in(doc, "controller.terminal.gain", 0.1),
        then=r"Move: |raise |give ",  # at 0.1 1/s condition 8 passes; the given radius no longer fits two goals
    ),
    Advice(
        "2 auto gain, radius capped by the limits: raise alpha_max",
        lambda: every_agent("alpha_max", 0.05)(paper()),
        rf"raise the acceleration limits: alpha_max >= {NUM} rad/s\^2",
        lambda doc, m: every_agent("alpha_max", float(m.group(1)))(doc),
    ),
    Advice(
        "3 slow turning: raise omega_max",
        lambda: every_agent("omega_max", 0.01)(paper()),
        rf"raise omega_max >= {NUM} rad/s",
        lambda doc, m: every_agent("omega_max", float(m.group(1)))(doc),
    ),
    Advice(
        "7 radius: raise communication.radius",
        lambda: paper() | {"communication": {"radius": 5.0}},
        rf"raise communication.radius to at least {NUM} m",
        lambda doc, m: doc.update(communication={"radius": float(m.group(1))}),
    ),
    Advice(
        "6a strict, N = 12: the horizon that reaches the goal",
        lambda: doorway(12),
        r"horizon >= (\d+)",
        lambda doc, m: doc.update(horizon=int(m.group(1))),
    ),
    Advice(
        "6a strict, N = 20: the same horizon (not a contradictory one)",
        lambda: doorway(20),
        r"horizon >= (30)",
        lambda doc, m: doc.update(horizon=int(m.group(1))),
    ),
    Advice(
        "6a strict: or terminal.mode auto",
        lambda: doorway(12),
        r"or terminal\.mode auto",
        lambda doc, m: set_in(doc, "controller.terminal.mode", "auto"),
    ),
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_following_the_advice_passes_or_names_the_next_step(case: Advice):
    doc = case.scenario()
    _, report = derive_params(load_scenario(doc))
    fails = [c for c in report.conditions if not c.passed]
    hits = [m for c in fails for m in [re.search(case.says, c.detail)] if m]
    assert hits, "\n".join(c.detail for c in fails)
    case.follow(doc, hits[0])
    _, after = derive_params(load_scenario(doc))
    if case.then == "pass":
        assert after.all_pass, "\n".join(f"{c.id} {c.agent}: {c.detail}" for c in after.conditions if not c.passed)
    else:
        assert all(re.search(case.then, c.detail) for c in after.conditions if not c.passed)
