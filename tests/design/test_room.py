"""Condition 5 says what to move and by how much (issue #13 item 2): for every wall, obstacle and neighbour's
goal that leaves a terminal region too little room, the distance now and the distance needed, on the lines of
the agents it concerns; following the numbers passes condition 5. The expected numbers are computed here from
the scenario (footprints, workspace, goals) and the derived margins m(N), s(N), beta, not read from the text."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from drmpc.design import derive_params
from drmpc.design.room import up
from drmpc.scenario import load_scenario

NEED = re.compile(r"goals of `(\w+)` and `(\w+)` are ([\d.]+) m apart; with these margins they need >= ([\d.]+) m")
NEED_TO = re.compile(
    r"goal of `(\w+)` is ([\d.]+) m from (obstacle `\w+`|the wall [xy] = [-\d.]+); it needs >= ([\d.]+) m"
)


def small_big(gap: float, terminal: dict | None = None) -> dict:
    """Two robots of the issue: `small` (the default body) and `big` (1.0 m x 0.8 m), goals ``gap`` apart."""
    return {
        "name": "smallbig",
        "dt": 0.6,
        "horizon": 12,
        "steps": 30,
        "workspace": [-1.0, 8.0, -1.0, 8.0],
        "disturbance": {"position": 0.005, "heading": 0.002},
        "robot": {"offset": 0.2, "footprint": {"box": {"length": 0.4, "width": 0.3, "center": [-0.15, 0.0]}}},
        "agents": [
            {"id": "small", "start": [0.0, 0.0, 0.0], "goal": [4.0, 2.0]},
            {
                "id": "big",
                "start": [0.0, 5.0, 0.0],
                "goal": [4.0, 2.0 + gap],
                "footprint": {"box": {"length": 1.0, "width": 0.8, "center": [-0.4, 0.0]}},
            },
        ],
        "controller": {"terminal": {"mode": "strict", **(terminal or {})}},
    }


def box_radius(length: float, width: float, cx: float, cy: float) -> float:
    return max(math.hypot(cx + sx * length / 2, cy + sy * width / 2) for sx in (-1, 1) for sy in (-1, 1))


def cond5(report, agent):
    return next(c for c in report.conditions if c.id == "5" and c.agent == agent)


def test_pair_with_a_given_radius_names_the_distance_now_and_needed():
    doc = small_big(2.2, {"radius": 0.3})
    params, report = derive_params(load_scenario(doc))
    ps, pb = params
    rho_s, rho_b = box_radius(0.4, 0.3, -0.15, 0.0), box_radius(1.0, 0.8, -0.4, 0.0)
    # formulation §8: the two goals keep rho_i + rho_j + max(m_i + s_j, m_j + s_i) + d_min + 2 max(beta) apart
    need = rho_s + rho_b + max(ps.m[-1] + pb.s[-1], pb.m[-1] + ps.s[-1]) + 0.05 + 2 * max(ps.beta, pb.beta)
    for me, other in (("small", "big"), ("big", "small")):
        c = cond5(report, me)
        assert not c.passed
        m = NEED.search(c.detail)
        assert m and m.group(1, 2) == (me, other), c.detail
        assert float(m.group(3)) == pytest.approx(2.2, abs=5e-3)
        assert float(m.group(4)) == pytest.approx(up(need), abs=1e-9)
        # no radius fits this gap (the room is below what condition 2 needs): a smaller one is not offered
        assert "smaller terminal.radius" not in c.detail
    # following it passes; 2 mm less does not (the number is the threshold, not a loose bound)
    assert all(c.passed for c in derive_params(load_scenario(small_big(up(need), {"radius": 0.3})))[1].conditions
               if c.id == "5")  # fmt: skip
    short = derive_params(load_scenario(small_big(up(need) - 0.002, {"radius": 0.3})))[1]
    assert not cond5(short, "small").passed


def test_pair_with_the_auto_radius_needs_a_distance_that_then_passes():
    """The auto radius is 95 % of the room, empty when the room is: the line names the pair, and the distance it
    asks for (sized for a radius conditions 2 and 3 accept) makes every strict condition pass."""
    _, report = derive_params(load_scenario(small_big(2.2)))
    c = cond5(report, "small")
    assert not c.passed and c.detail.startswith("terminal set is empty")
    m = NEED.search(c.detail)
    assert m and m.group(1, 2) == ("small", "big") and float(m.group(3)) == pytest.approx(2.2, abs=5e-3)
    need = float(m.group(4))
    # the needed distance is at least the bodies, the margins and d_min (beta > 0 on top)
    ps, pb = derive_params(load_scenario(small_big(need)))[0]
    floor = box_radius(0.4, 0.3, -0.15, 0.0) + box_radius(1.0, 0.8, -0.4, 0.0) + 0.05
    assert need > floor + max(ps.m[-1] + pb.s[-1], pb.m[-1] + ps.s[-1])
    assert derive_params(load_scenario(small_big(need)))[1].all_pass
    # in terminal.mode auto the note says what the strict mode needs
    doc = small_big(2.2)
    doc["controller"]["terminal"] = {"mode": "auto"}
    note = " ".join(derive_params(load_scenario(doc))[1].notes)
    assert "strict condition 5 fails for small" in note and NEED.search(note).group(4) == m.group(4)


def paper_strict(goal_a1) -> dict:
    doc = load_scenario("paper").to_dict()
    doc["controller"]["terminal"]["mode"] = "strict"
    doc["agents"][0]["goal"] = list(goal_a1)
    return doc


def test_obstacle_and_wall_lines_name_the_distance_from_the_goal():
    # a1's goal 0.15 m below O1 (y = 2.7): the obstacle's line, with the distance from the scenario
    _, report = derive_params(load_scenario(paper_strict((1.5, 2.55))))
    c = cond5(report, "a1")
    hits = {m.group(3): m for m in NEED_TO.finditer(c.detail)}
    assert float(hits["obstacle `O1`"].group(2)) == pytest.approx(2.7 - 2.55, abs=5e-3)
    # a1's goal 0.1 m from the wall x = 5.5
    _, report = derive_params(load_scenario(paper_strict((5.4, 4.5))))
    c = cond5(report, "a1")
    hits = {m.group(3): m for m in NEED_TO.finditer(c.detail)}
    assert float(hits["the wall x = 5.5"].group(2)) == pytest.approx(0.1, abs=5e-3)
    # the other agents' lines do not mention a1's wall
    assert all("wall" not in cond5(report, a).detail for a in ("a2", "a3", "a4"))


@pytest.mark.parametrize("where", ["obstacle", "wall"])
def test_moving_the_goal_as_asked_passes_condition_5(where):
    """small's goal 0.2 m below an obstacle, or 0.1 m from the wall y = -1: move it straight away by what the
    line asks (rounded up to the millimetre, as printed) and condition 5 passes for every agent."""
    doc = small_big(5.0)
    if where == "obstacle":
        doc["obstacles"] = [{"id": "crate", "vertices": [[3.0, 2.2], [5.0, 2.2], [5.0, 3.0], [3.0, 3.0]]}]
    else:
        doc["agents"][0]["goal"] = [4.0, -0.9]
    _, report = derive_params(load_scenario(doc))
    c = cond5(report, "small")
    m = NEED_TO.search(c.detail)
    assert not c.passed and m, c.detail
    assert float(m.group(2)) == pytest.approx(0.2 if where == "obstacle" else 0.1, abs=5e-3)
    assert m.group(3) == ("obstacle `crate`" if where == "obstacle" else "the wall y = -1")
    away = -1.0 if where == "obstacle" else 1.0
    doc["agents"][0]["goal"][1] += away * (float(m.group(4)) - float(m.group(2)))
    _, report = derive_params(load_scenario(doc))
    assert all(c.passed for c in report.conditions if c.id == "5"), cond5(report, "small").detail
    assert report.all_pass


def test_a_big_team_lists_a_few_limits_per_agent_and_counts_the_rest():
    doc = load_scenario("grid16").to_dict()
    doc["controller"]["terminal"] = {"mode": "strict"}
    goals = np.array([a["goal"] for a in doc["agents"]], float)
    centre = goals.mean(axis=0)
    for a, g in zip(doc["agents"], goals, strict=True):
        a["goal"] = [float(v) for v in centre + 0.25 * (g - centre)]  # goals packed four times closer
    _, report = derive_params(load_scenario(doc))
    lines = [c for c in report.conditions if c.id == "5" and not c.passed]
    assert lines
    for c in lines:
        pairs = NEED.findall(c.detail)
        assert 1 <= len(pairs) <= 4 and all(p[0] == c.agent for p in pairs)
        more = re.search(r"and (\d+) more", c.detail)
        assert (more is not None) == (c.values["limits_short"] > 4)
        if more:
            assert int(more.group(1)) == c.values["limits_short"] - 4


def test_the_readme_states_the_spacing_rule_with_paper_s_numbers():
    from pathlib import Path

    text = (Path(__file__).parents[2] / "README.md").read_text(encoding="utf-8")
    section = text[text.index("**Spacing rule (condition 5") :]
    section = section[: section.index("\n\n", section.index("On `paper`"))]
    assert "ρ̄_i + ρ̄_j + max(m_i(N) + s_j(N), m_j(N) + s_i(N)) + d_min + 2β" in section
    assert "ρ̄ + m(N) + d_min + β" in section and "r_p(N) + β" in section
    params, _ = derive_params(load_scenario("paper"))
    p = params[0]
    nums = dict(re.findall(r"(ρ̄|m\(N\)|s\(N\)|r_p\(N\)) = ([\d.]+) m", section.replace("\n", " ")))
    assert float(nums["ρ̄"]) == pytest.approx(p.rho, abs=5e-4)
    assert float(nums["m(N)"]) == pytest.approx(p.m[-1], abs=5e-4)
    assert float(nums["s(N)"]) == pytest.approx(max(q.s[-1] for q in params), abs=5e-4)
    assert float(nums["r_p(N)"]) == pytest.approx(p.tube.r_p[-1], abs=5e-4)
    flat = section.replace("\n", " ")
    pair = 2 * p.rho + p.m[-1] + max(q.s[-1] for q in params) + 0.05
    assert f"goals {pair:.2f} m + 2β apart" in flat
    assert f"{p.rho + p.m[-1] + 0.05:.2f} m + β from obstacles" in flat
    # the README's example line is what check prints for the two robots
    example = NEED.search(flat)
    c = cond5(derive_params(load_scenario(small_big(2.2)))[1], "small")
    assert example and example.group(0) == NEED.search(c.detail).group(0)
