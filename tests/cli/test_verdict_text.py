"""What ``drmpc run`` prints about safety: counts (continuous and sampled), minima, no obstacles, plurals."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from drmpc.cli import main
from drmpc.cli.common import plural, print_verdict, verdict_lines
from drmpc.core import exact_np
from drmpc.report import metrics
from synthetic_logs import box_robot, make_log, square, stationary


def _crossing_summary() -> dict:
    """Two 0.2 m squares crossing through the origin half-way through their one step (no obstacles)."""
    robot = box_robot(0.2)
    U = np.array([[[2.0, 0.0]], [[2.0, 0.0]]])
    X = np.zeros((2, 2, 3))
    for i, x0 in enumerate([(-1.0, 0.0, 0.0), (0.0, -1.0, math.pi / 2)]):
        X[i, 0] = x0
        X[i, 1] = exact_np(np.array(x0), U[i, 0], robot.offset, 1.0)
    return metrics.summarize(make_log(X, U, robots=[robot, robot], dt=1.0, d_min=0.05), substeps=8)


def test_counts_continuous_and_sampled_and_no_obstacles():
    lines = verdict_lines(_crossing_summary())
    assert lines[0] == "  verdict: UNSAFE"
    assert lines[1] == "  collisions: 1 continuous, 0 sampled; d_min violations: 1 continuous, 0 sampled"
    assert lines[2].startswith("  min agent-agent distance:    1.131 m (step 0, r1 / r2); continuous -0.2 m")
    assert "(step 0 + 0.50, r1 / r2)" in lines[2]
    assert lines[3] == "  min agent-obstacle distance: no obstacles"
    assert not any("n/a" in line or "None" in line for line in lines)


def test_one_agent_and_one_obstacle_print_plainly(capsys):
    log = make_log(stationary([(0.0, 0.0, 0.0)], 2), obstacles=[square(2.0, 0.0)], d_min=0.05)
    print_verdict(metrics.summarize(log), None)
    text = capsys.readouterr().out
    assert "  verdict: SAFE\n" in text
    assert "  collisions: 0 continuous, 0 sampled; d_min violations: 0 continuous, 0 sampled\n" in text
    assert "  min agent-agent distance:    no other agent\n" in text
    assert "  min agent-obstacle distance: 1 m (step 0, r1 / o1); continuous 1 m (step 0 + 0.00, r1 / o1)\n" in text
    assert "n/a" not in text and "None" not in text and "ir-sim" not in text


def test_possible_events_and_ir_sim_flags_are_printed():
    s = _crossing_summary()
    s["safety_events"]["continuous"].update(possible_collisions=0, possible_d_min_violations=1)
    s["intersample"].update(bound_agents_m=0.0042, bound_obstacles_m=None)
    s["plant_collision_flags"] = {
        "plant": "irsim",
        "collision_robot_steps": 1,
        "collision_steps": 1,
        "objects": ["O1"],
        "clipped_inputs": 2,
    }
    lines = verdict_lines(s)
    assert lines[1].endswith("; possible within the sub-sampling bound 0.0042 m: 0 collisions, 1 d_min violation")
    assert lines[-1] == "  ir-sim collision flags: 1 robot-step (O1); 2 inputs clipped by ir-sim"
    s["plant_collision_flags"].update(collision_robot_steps=3, objects=[], clipped_inputs=0)
    assert verdict_lines(s)[-1] == "  ir-sim collision flags: 3 robot-steps"


def test_a_summary_without_the_continuous_check_prints_the_sampled_counts():
    s = _crossing_summary()
    for key in ("safety_events", "min_agent_distance_continuous", "min_obstacle_distance_continuous"):
        del s[key]
    lines = verdict_lines(s)
    assert lines[1] == "  collisions: 0 sampled; d_min violations: 0 sampled"
    assert lines[2] == "  min agent-agent distance:    1.131 m (step 0, r1 / r2)"


@pytest.mark.parametrize(
    "n, word, want", [(0, "obstacle", "0 obstacles"), (1, "obstacle", "1 obstacle"), (2, "step", "2 steps")]
)
def test_plural(n, word, want):
    assert plural(n, word) == want


@pytest.mark.slow
def test_run_header_says_one_obstacle_and_one_agent(tmp_path, capsys):
    doc = yaml.safe_load(open(_paper_file(), encoding="utf-8"))
    doc["name"] = "lonely"
    doc["agents"] = doc["agents"][:1]
    doc["obstacles"] = doc["obstacles"][:1]
    path = tmp_path / "lonely.yaml"
    path.write_text(yaml.safe_dump(doc))
    main(["run", str(path), "--steps", "2", "--out", str(tmp_path / "out"), "--no-figures", "--quiet", "--force"])
    text = capsys.readouterr().out
    assert "drmpc run: scenario 'lonely' (1 agent, 1 obstacle, " in text and ", 2 steps, " in text
    assert "  min agent-agent distance:    no other agent\n" in text


def _paper_file() -> str:
    from pathlib import Path

    import drmpc.scenario

    return str(Path(drmpc.scenario.__file__).parent / "builtin" / "paper.yaml")
