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


def test_hold_start_advice_in_a_corridor_too_narrow_to_pass_says_the_robots_may_not_pass():
    """The outsider lcorridor's finding: moving the start clears 5h, but in a 2 m corridor two hold points
    never pass each other (D_ij apart); the FAIL line says so with the corridor's width (the free width
    through the start, 2 m) and the width passing needs (check's navigation line). A corridor that wide (the
    block moved back) has no such note on its 5h line."""
    from drmpc.design.room import passing_width

    sc = load_scenario(corridor(1.25))
    params, rep = derive_params(sc)
    need = passing_width(params[0], params, sc.controller.d_min)
    hits = advice(rep, "5h", rf"this start lies in a stretch {NUM} m wide, .* about {NUM} m wide")
    assert float(hits[0].group(1)) == pytest.approx(2.0, abs=1e-3)
    assert float(hits[0].group(2)) == pytest.approx(need, abs=5e-3) and need > 2.0
    wide = corridor(1.25)
    wide["obstacles"][0]["vertices"] = [[0.0, need + 0.1], [9.0 - need - 0.1, need + 0.1], [9.0 - need - 0.1, 9.0],
                                        [0.0, 9.0]]  # fmt: skip
    wide["agents"][0]["start"] = [0.8, need + 0.1 - 0.75, 0.0]  # as close to the block as before: 5h still fails
    wide["agents"][1]["start"] = [8.2, 8.2, -1.5708]
    after = report(wide)
    lines = [c.detail for c in fails(after) if c.id == "5h"]
    assert lines and not any("this start lies in a stretch" in d for d in lines), lines


def test_the_free_width_is_the_width_across_a_corridor_also_at_its_dead_end():
    import numpy as np

    from drmpc.core import free_width

    B = np.array([[0.0, 2.0], [7.0, 2.0], [7.0, 9.0], [0.0, 9.0]])  # the inside of a 2 m L corridor
    box = (0.0, 9.0, 0.0, 9.0)
    for x in ([0.8, 1.0], [3.0, 0.5], [0.5, 1.5], [8.0, 5.0]):  # mid-corridor, near a wall, near the dead end
        assert free_width(np.array(x), [B], box, 3.0) == pytest.approx(2.0, abs=1e-3), x
    assert free_width(np.array([0.1, 1.9]), [B], box, 3.0) < 1.0  # in the dead end's corner: no wide disc
    assert free_width(np.array([8.0, 1.0]), [B], box, 3.0) > 2.0  # the L's corner holds a larger disc
    assert free_width(np.array([5.0, 3.0]), [], (0.0, 10.0, 0.0, 6.0), 4.0) == pytest.approx(6.0, abs=0.15)
    assert free_width(np.array([1.0, 1.0]), [], (0.0, 10.0, 0.0, 6.0), 1.0) < 6.0 - 1.0  # centres within reach
    assert free_width(np.array([3.0, 5.0]), [B], box, 3.0) == 0.0  # inside the block
