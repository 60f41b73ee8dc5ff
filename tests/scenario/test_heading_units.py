"""A start heading beyond +-2 pi is refused with the heading in radians (in [-pi, pi]) to write instead (a user
who writes degrees, 90 for "facing +y", was taken silently before); following the message gives a scene that
loads."""

from __future__ import annotations

import math
import re

import pytest

from drmpc.errors import ScenarioError
from drmpc.scenario import load_scenario


def scene(theta: float) -> dict:
    return {
        "name": "one",
        "dt": 0.2,
        "horizon": 10,
        "workspace": [0.0, 5.0, 0.0, 5.0],
        "agents": [{"id": "a1", "start": [1.0, 1.0, theta], "goal": [4.0, 4.0]}],
    }


@pytest.mark.parametrize("degrees", [90.0, -135.0, 360.1])
def test_a_heading_in_degrees_is_refused_and_the_radians_given_load(degrees: float):
    with pytest.raises(ScenarioError) as err:
        load_scenario(scene(degrees))
    msg = str(err.value)
    assert msg.startswith("agents[0].start:") and "radians" in msg
    rad = float(re.search(r"write (-?[\d.]+) \(rad\)", msg).group(1))
    assert rad == pytest.approx(math.remainder(math.radians(degrees), 2 * math.pi), abs=1e-3)
    assert load_scenario(scene(rad)).agents[0].start[2] == pytest.approx(rad)


@pytest.mark.parametrize("theta", [0.0, math.pi, -2 * math.pi, 2 * math.pi])
def test_headings_within_two_pi_load(theta: float):
    assert load_scenario(scene(theta)).agents[0].start[2] == theta
