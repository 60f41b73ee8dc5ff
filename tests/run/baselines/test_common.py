"""What the peers share: their control rate, saturation through B(theta)^-1 and its record."""

from __future__ import annotations

import numpy as np
import pytest

from drmpc.core import head_velocity_to_input
from drmpc.run import PERIODS, substeps_for, substeps_of
from drmpc.run.baselines.common import Saturation, bound_violation, head_velocity, saturate
from drmpc.scenario import load_scenario


def test_substeps_divide_the_sampling_period():
    assert substeps_for(0.6, 0.1) == 6
    assert substeps_for(0.6, 0.05) == 12
    assert substeps_for(0.2, 0.05) == 4
    assert substeps_for(0.2, 0.5) == 1  # never slower than the scenario
    with pytest.raises(ValueError, match="control period"):
        substeps_for(0.6, 0.0)
    paper = load_scenario("paper")
    assert substeps_of(paper, "robust") == 1 and substeps_of(paper, "capf") == 1
    assert substeps_of(paper, "orca") == round(0.6 / PERIODS["orca"])
    assert substeps_of(paper, "cbf") == round(0.6 / PERIODS["cbf"])


def test_saturation_clips_and_counts_what_it_clipped():
    sc = load_scenario("paper")
    sat = Saturation(sc)
    ell = sc.agents[0].robot.offset
    inside = head_velocity(0.3, np.array([0.5, 0.4]), ell)
    u, viol = sat.input(0, 0.3, inside)
    np.testing.assert_allclose(u, [0.5, 0.4], atol=1e-12)
    assert viol == 0.0 and sat.clipped == 0
    sideways = np.array([0.0, 1.0])  # at theta = 0 a lateral 1 m/s needs omega = 1/ell = 5 rad/s
    raw = head_velocity_to_input(0.0, sideways, ell)
    u, viol = sat.input(0, 0.0, sideways)
    assert viol == pytest.approx(abs(raw[1]) - sc.agents[0].robot.omega_max)
    assert abs(u[1]) == pytest.approx(sc.agents[0].robot.omega_max) and abs(u[0]) <= sc.agents[0].robot.v_max
    assert sat.meta()["clipped_commands"] == 1 and sat.meta()["commands"] == 2
    assert sat.meta()["max_input_violation_before_clipping"] == pytest.approx(viol)
    np.testing.assert_array_equal(saturate(np.array([3.0, -9.0]), 1.0, 1.5), [1.0, -1.5])
    assert bound_violation(np.array([1.2, 0.0]), 1.0, 1.5) == pytest.approx(0.2)
