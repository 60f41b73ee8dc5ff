"""Shared fixtures: small scenarios built directly from the dataclasses (no YAML needed)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from drmpc.geometry import box  # noqa: E402
from drmpc.scenario import (  # noqa: E402
    AgentSpec,
    DisturbanceSpec,
    ObstacleSpec,
    RobotSpec,
    Scenario,
)

ROBOT = RobotSpec(
    offset=0.2,
    footprint=tuple(map(tuple, box(0.4, 0.3, (-0.15, 0.0)).vertices)),
    v_max=1.0,
    omega_max=1.5,
)


def make_scenario(**over: object) -> Scenario:
    """Four robots crossing past two square obstacles (a small copy of the paper set-up)."""
    agents = (
        AgentSpec(id="a1", start=(0.0, 0.0, 0.785), goal=(4.5, 4.5), robot=ROBOT),
        AgentSpec(id="a2", start=(4.5, 0.0, 2.356), goal=(0.0, 4.5), robot=ROBOT),
        AgentSpec(id="a3", start=(4.5, 4.5, -2.356), goal=(0.0, 0.0), robot=ROBOT),
        AgentSpec(id="a4", start=(0.0, 4.5, -0.785), goal=(4.5, 0.0), robot=ROBOT),
    )
    obstacles = (
        ObstacleSpec(id="O1", vertices=((1.2, 2.6), (1.9, 2.6), (1.9, 3.3), (1.2, 3.3))),
        ObstacleSpec(id="O2", vertices=((2.6, 1.2), (3.3, 1.2), (3.3, 1.9), (2.6, 1.9))),
    )
    kw: dict[str, object] = dict(
        name="mini",
        dt=0.6,
        horizon=12,
        steps=40,
        seed=0,
        workspace=(-1.0, 6.0, -1.0, 6.0),
        disturbance=DisturbanceSpec(position=0.005, heading=0.002),
        robot=ROBOT,
        agents=agents,
        obstacles=obstacles,
    )
    kw.update(over)
    return Scenario(**kw)  # type: ignore[arg-type]


@pytest.fixture
def scenario() -> Scenario:
    return make_scenario()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
