"""The hold-passage note of `drmpc check` (design.room.hold_passage_notes): in the hold mode a hold point keeps
R_obs from every obstacle, so a door narrower than 2 R_obs can never be passed (measured on the outsider doorway:
both robots stalled in front of a 1.2 m door for 200 steps, with and without the solve budget). The note must
appear for such a door and not for one wider than 2 R_obs; cheap (derive_params only)."""

from __future__ import annotations

import pytest

from drmpc.design import derive_params
from drmpc.design.hold import obstacle_clearance
from drmpc.scenario import load_scenario


def doorway(gap: float) -> dict:
    """Two rooms joined by a door ``gap`` wide in a 0.3 m wall at x = 5; a1 crosses, a2 stays in its room."""
    lo, hi = 3.0 - gap / 2, 3.0 + gap / 2
    return {
        "name": "door",
        "dt": 0.2,
        "horizon": 20,
        "workspace": [0.0, 10.0, 0.0, 6.0],
        "robot": {"offset": 0.2, "footprint": {"box": {"length": 0.4, "width": 0.3, "center": [-0.15, 0.0]}}},
        "agents": [
            {"id": "a1", "start": [1.5, 2.0, 0.0], "goal": [8.5, 4.0]},
            {"id": "a2", "start": [8.5, 1.5, 3.1416], "goal": [8.0, 4.8]},
        ],
        "obstacles": [
            {"id": "low", "vertices": [[4.85, 0.0], [5.15, 0.0], [5.15, lo], [4.85, lo]]},
            {"id": "high", "vertices": [[4.85, hi], [5.15, hi], [5.15, 6.0], [4.85, 6.0]]},
        ],
    }


def passage_notes(doc: dict) -> tuple[list[str], float]:
    params, report = derive_params(load_scenario(doc))
    assert report.mode == "hold"
    return [n for n in report.notes if "hold point cannot reach its goal" in n], obstacle_clearance(params[0], 0.05)


def test_a_door_narrower_than_the_hold_clearance_is_noted_for_the_robot_that_crosses():
    notes, R = passage_notes(doorway(1.2))
    assert R > 0.6  # the premise: 1.2 m < 2 R_obs
    assert len(notes) == 1 and notes[0].startswith("hold mode: a1's hold point")
    assert f"needs >= {2 * R:.4g} m" in notes[0]


@pytest.mark.parametrize("side", [-1, +1])
def test_the_note_switches_at_twice_the_clearance(side: int):
    _, R = passage_notes(doorway(1.2))
    notes, _ = passage_notes(doorway(2 * R + side * 0.15))  # the grid step is 0.05 m
    assert bool(notes) == (side < 0)
