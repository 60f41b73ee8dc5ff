"""Hold-mode advice of the §8 report, followed as it reads (the outsider scenes' findings, issue #11): condition 8's
"give a smaller terminal radius" (a lower gain does not help there: beta ~ c_adm / k_f) and condition 5h's
"move the start / give a smaller terminal radius". Each case builds the scene, finds the advice on a FAIL line,
applies its number and asserts that the report then passes. Cheap: derive_params only, no plan, no run."""

from __future__ import annotations

import re

import pytest

from drmpc.design import derive_params
from drmpc.scenario import load_scenario

NUM = r"([\d.]+)"
BODY = {"offset": 0.2, "footprint": {"box": {"length": 0.4, "width": 0.3, "center": [-0.15, 0.0]}}}


def paper_fast() -> dict:
    """The paper's crossing (its starts, goals, obstacles and acceleration limits) at dt = 0.2 s, N = 20: far
    goals, so the hold mode; with the terminal radius a user might pick (1.6 m, about what the hold scan took
    before it capped the radius by condition 8) a_max/alpha_max make condition 8 fail."""
    doc = load_scenario("paper").to_dict()
    doc.update(dt=0.2, horizon=20, steps=120)
    doc.setdefault("controller", {}).setdefault("terminal", {})["radius"] = 1.6
    return doc


def test_the_hold_scan_caps_the_radius_by_the_acceleration_limits():
    """Without a given radius the hold scan keeps condition 8 (the strict scan always did): paper at dt = 0.2 s
    passes it, with beta no larger than condition 8's largest radius."""
    doc = paper_fast()
    del doc["controller"]["terminal"]["radius"]
    rep = report(doc)
    assert rep.mode == "hold" and not [c.id for c in fails(rep)], [c.detail for c in fails(rep)]


def corridor(y: float) -> dict:
    """Two robots at the two ends of a 2 m wide L-shaped corridor, the first at height ``y``."""
    return {
        "name": "corridor",
        "dt": 0.2,
        "horizon": 20,
        "workspace": [0.0, 9.0, 0.0, 9.0],
        "robot": BODY,
        "agents": [
            {"id": "east", "start": [0.8, y, 0.0], "goal": [8.0, 8.2]},
            {"id": "south", "start": [8.2, 8.2, -1.5708], "goal": [0.8, 1.0]},
        ],
        "obstacles": [{"id": "inner", "vertices": [[0.0, 2.0], [7.0, 2.0], [7.0, 9.0], [0.0, 9.0]]}],
    }


def report(doc: dict):
    return derive_params(load_scenario(doc))[1]


def fails(rep) -> list:
    return [c for c in rep.conditions if not c.passed]


def advice(rep, cid: str, pattern: str) -> list[re.Match]:
    hits = [m for c in fails(rep) if c.id == cid for m in [re.search(pattern, c.detail)] if m]
    assert hits, "\n".join(f"{c.id}: {c.detail}" for c in fails(rep))
    return hits


def set_radius(doc: dict, alpha: float) -> dict:
    doc.setdefault("controller", {}).setdefault("terminal", {})["radius"] = alpha
    return doc


def test_rate_advice_in_the_hold_mode_is_a_radius_and_following_it_passes():
    rep = report(paper_fast())
    assert rep.mode == "hold"
    assert all("terminal.radius in [" in c.detail for c in fails(rep) if c.id == "8")
    hits = advice(rep, "8", rf"controller\.terminal\.radius in \[{NUM}, {NUM}\] m")
    lo, hi = float(hits[0].group(1)), float(hits[0].group(2))
    assert lo < hi
    for alpha in (lo, hi):  # both ends of the range pass condition 8 (and 2-4)
        after = report(set_radius(paper_fast(), alpha))
        assert not [c for c in fails(after) if c.id in ("2", "3", "4", "8")], [c.detail for c in fails(after)]
    after = report(set_radius(paper_fast(), lo))  # "the smaller, the smaller the hold discs": the whole report
    assert after.all_pass, "\n".join(f"{c.id}: {c.detail}" for c in fails(after))


def test_rate_advice_in_the_hold_mode_is_needed_a_lower_gain_does_not_pass():
    doc = paper_fast()
    doc.setdefault("controller", {})["terminal"] = {"gain": 0.1}  # below the grid's floor: beta grows as 1/k_f
    assert any(c.id == "8" for c in fails(report(doc)))


def test_hold_start_advice_on_a_wall_radius_followed_passes():
    doc = set_radius(paper_fast(), 1.016)  # condition 8 passes; the hold box is then 1.016 m inside the walls
    rep = report(doc)
    assert [c.id for c in fails(rep)] and {c.id for c in fails(rep)} == {"5h"}
    hits = advice(rep, "5h", rf"controller\.terminal\.radius <= {NUM} m")
    after = report(set_radius(doc, min(float(m.group(1)) for m in hits)))
    assert after.all_pass, "\n".join(f"{c.id}: {c.detail}" for c in fails(after))


@pytest.mark.parametrize("follow", ["radius", "move"])
def test_hold_start_advice_on_an_obstacle_followed_passes(follow: str):
    y = 1.25  # 0.75 m from the inner block, R_obs = 0.784 m (default disturbance at dt = 0.2 s)
    rep = report(corridor(y))
    hits = advice(rep, "5h", rf"move the start by {NUM} m, or give a smaller terminal radius, controller\.terminal"
                  rf"\.radius <= {NUM} m")  # fmt: skip
    shift, alpha = float(hits[0].group(1)), float(hits[0].group(2))
    doc = set_radius(corridor(y), alpha) if follow == "radius" else corridor(y - shift)
    after = report(doc)
    assert after.all_pass, "\n".join(f"{c.id}: {c.detail}" for c in fails(after))
