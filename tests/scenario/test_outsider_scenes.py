"""The outsider scenes (benchmarks/outsider/*.yaml, written from the docs only; issue #11's third "Done when")
load, and `drmpc check`'s §8 report says of each what the benchmark's README records: PASS for the scenes that
run, and for the two it refuses, exactly the conditions that fail (the advised variants beside them pass). Also
the hold-passage note on the two doorways with a 1.2 m door. No initial plan, no closed loop (too slow here;
benchmarks/outsider/run_all.py runs them)."""

from __future__ import annotations

from pathlib import Path

import pytest

from drmpc.design import derive_params
from drmpc.scenario import load_scenario

HERE = Path(__file__).resolve().parents[2] / "benchmarks" / "outsider"
SCENES = sorted(p.stem for p in HERE.glob("*.yaml"))
#: the conditions check refuses each scene with (every other scene passes)
REFUSED = {"lcorridor": {"5h"}}
#: scenes whose robots' hold points cannot pass a gap (the note), by robot
NO_PASSAGE = {"doorway2": {"a1", "a2"}, "doorway3": {"a1", "a2", "a3"}}


def test_the_outsider_folder_has_the_scenes_of_the_brief():
    expected = {
        *("warehouse", "doorway2", "doorway3", "circle6", "circle12"),
        *("mixed", "paper_fast", "lcorridor", "forest"),
    }
    assert expected <= set(SCENES)


@pytest.mark.parametrize("name", SCENES)
def test_outsider_scene_check(name: str):
    sc = load_scenario(HERE / f"{name}.yaml")
    assert "from the docs" in sc.description
    _, report = derive_params(sc)
    failed = {c.id for c in report.conditions if not c.passed}
    assert failed == REFUSED.get(name, set()), [c.detail for c in report.conditions if not c.passed]
    assert report.mode == "hold"  # every goal is beyond one horizon's reach
    blocked = {n.split("'s hold point")[0].split()[-1] for n in report.notes if "hold point cannot reach" in n}
    assert blocked == NO_PASSAGE.get(name, set())
