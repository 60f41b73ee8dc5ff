"""The advice audit of the initial plan's messages (issue #13 item 4, condition 6): each message, followed as it
reads, gives a scenario that ``drmpc check`` passes, or one whose message names the next step. Small scenes
only (one or two robots, short horizons), so every check stays within a few seconds."""

from __future__ import annotations

import re

import pytest
import yaml

from drmpc.cli import main


def two_abreast(gap: float, **controller) -> dict:
    """Two robots side by side ``gap`` apart driving 6 m in +x (no obstacles), hold terminal mode."""
    return {
        "name": "abreast",
        "dt": 0.6,
        "horizon": 8,
        "workspace": [-1.0, 8.0, -3.0, 4.0],
        "agents": [
            {"id": "a1", "start": [0.0, 0.0, 0.0], "goal": [6.0, 0.0]},
            {"id": "a2", "start": [0.0, gap, 0.0], "goal": [6.0, gap]},
        ],
        "controller": {"terminal": {"mode": "hold"}, **controller},
    }


def behind_a_wall(mode: str = "strict") -> dict:
    """One robot whose goal is 3.2 m away, within one horizon's straight reach (3.6 m at v_max), behind a wall
    that leaves a gap only far to the side: no plan exists even alone."""
    return {
        "name": "wall",
        "dt": 0.6,
        "horizon": 6,
        "workspace": [-1.0, 4.0, -3.0, 3.0],
        "agents": [{"id": "a1", "start": [0.0, 0.0, 0.0], "goal": [3.2, 0.0]}],
        "obstacles": [{"id": "wall", "vertices": [[1.4, -1.5], [1.6, -1.5], [1.6, 3.0], [1.4, 3.0]]}],
        "controller": {"terminal": {"mode": mode}},
    }


def check(doc: dict, tmp_path, capsys) -> tuple[int, str]:
    f = tmp_path / f"{doc['name']}.yaml"
    f.write_text(yaml.safe_dump(doc))
    code = main(["check", str(f)])
    cap = capsys.readouterr()
    return code, cap.out + cap.err


def move_a2(doc: dict, m: re.Match) -> None:  # groups: distance now, distance needed
    doc["agents"][1]["start"][1] += float(m.group(2)) - float(m.group(1)) + 1e-3
    doc["agents"][1]["goal"][1] = doc["agents"][1]["start"][1]


def halve_disturbance(doc: dict, m: re.Match) -> None:
    doc["disturbance"] = {"position": 0.0025, "heading": 0.001}


def enclosed() -> dict:
    doc = behind_a_wall()
    doc["obstacles"][0]["vertices"] = [[1.4, -2.5], [1.6, -2.5], [1.6, 2.5], [1.4, 2.5]]  # gaps of 0.5 m: too narrow
    return doc


def open_a_gap(doc: dict, m: re.Match) -> None:
    doc["obstacles"][0]["vertices"] = behind_a_wall()["obstacles"][0]["vertices"]  # a 1.5 m gap at the bottom


CASES = [
    (
        "route: no route to the goal, open a gap",
        enclosed,
        r"the goal is enclosed by wall and the workspace walls; move the goal or open a gap",
        open_a_gap,
        r"or use terminal: \{mode: hold\}",  # the gap is there, the trip around is longer than one horizon
    ),
    (
        "5h/6 stationary: move the starts apart to D_ij",
        lambda: two_abreast(2.0),
        r"hold points ([\d.]+) m apart, D_ij = ([\d.]+) m needed \(short by [\d.]+ m\)",
        move_a2,
        "pass",
    ),
    (
        "5h/6 stationary: or lower the disturbance (smaller margins)",
        lambda: two_abreast(2.0),
        r"or lower the disturbance or compatibility bounds",
        halve_disturbance,
        r"hold points [\d.]+ m apart, D_ij = [\d.]+ m needed",  # still short: the distances say how far to move
    ),
    (
        "6 joint in the hold mode: use initial_plan: stationary",
        lambda: two_abreast(3.3, initial_plan="joint"),
        r"use initial_plan: stationary \(or auto\)",
        lambda doc, m: doc["controller"].update(initial_plan="stationary"),
        "pass",
    ),
    (
        "6 no plan even alone: use terminal: {mode: hold}",
        behind_a_wall,
        r"goal 3.2 m away, one horizon drives at most N dt v_max = 3.6 m .* or use terminal: \{mode: hold\}",
        lambda doc, m: doc["controller"].update(terminal={"mode": "hold"}),
        "pass",
    ),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_following_the_initial_plan_advice(case, tmp_path, capsys):
    _, build, says, follow, then = case
    doc = build()
    code, text = check(doc, tmp_path, capsys)
    m = re.search(says, text)
    assert code in (1, 2) and m, text  # 1: a FAIL line; 2: a scenario error
    if "FAIL   6." in text:  # the paragraph is printed once (the FAIL 6 line); the error line points at it
        assert text.count(m.group(0)) <= 2 and "no initial plan (the FAIL 6 line above says why)" in text
    follow(doc, m)
    code, text = check(doc, tmp_path, capsys)
    if then == "pass":
        assert code == 0, text
    else:
        assert code == 1 and re.search(then, text), text
