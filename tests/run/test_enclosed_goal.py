"""A goal no route can reach (enclosed by obstacles) is refused before any solve, naming the field and the
obstacles (issue #11, "Bad input")."""

from __future__ import annotations

import pytest

from drmpc.errors import ScenarioError
from drmpc.run import prepare
from drmpc.scenario import load_scenario


def _room(gap: float) -> dict:
    walls = [
        [[-1.0, -1.5], [1.0, -1.5], [1.0, -1.2], [-1.0, -1.2]],
        [[-1.0, 1.2], [1.0, 1.2], [1.0, 1.5], [-1.0, 1.5]],
        [[1.2, -1.5], [1.5, -1.5], [1.5, 1.5], [1.2, 1.5]],
    ]
    # the left wall, with a door of ``gap`` metres in its middle (0: closed)
    half = gap / 2.0
    walls += (
        [
            [[-1.5, -1.5], [-1.2, -1.5], [-1.2, -half], [-1.5, -half]],
            [[-1.5, half], [-1.2, half], [-1.2, 1.5], [-1.5, 1.5]],
        ]
        if gap > 0
        else [[[-1.5, -1.5], [-1.2, -1.5], [-1.2, 1.5], [-1.5, 1.5]]]
    )
    return {
        "name": "room",
        "dt": 0.2,
        "horizon": 20,
        "workspace": [-6.0, 6.0, -6.0, 6.0],
        "disturbance": {"position": 0.0016667, "heading": 0.00066667},
        "agents": [{"id": "a", "start": [-5.0, 0.0, 0.0], "goal": [0.0, 0.0]}],
        "obstacles": [{"id": f"W{k}", "vertices": w} for k, w in enumerate(walls)],
    }


def test_an_enclosed_goal_is_refused_before_any_solve():
    sc = load_scenario(_room(0.0))
    with pytest.raises(ScenarioError) as exc:
        prepare(sc)
    assert str(exc.value).startswith("agents[0].goal")


def test_a_room_with_a_wide_door_is_not_refused():
    prepare(load_scenario(_room(2.0)))
