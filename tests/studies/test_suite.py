"""``drmpc compare --suite``: the suite runner's files, columns and values, refusals as rows, stalls."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from builders import HEAD_ON
from drmpc.cli import main
from drmpc.errors import ScenarioError
from drmpc.scenario import load_scenario
from drmpc.studies import (
    SUITE_COLUMNS,
    SUITE_RUN_COLUMNS,
    SUITES,
    path_lengths,
    run_suite,
    stalls,
    suite_case,
    suite_scenarios,
)


def read_csv(path):
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    return rows[0], [dict(zip(rows[0], r, strict=True)) for r in rows[1:]]


def trajectory(folder):
    """(A, T+1, 2) head points from a run folder's trajectory.csv."""
    _, rows = read_csv(folder / "trajectory.csv")
    ids = sorted({r["agent"] for r in rows}, key=lambda a: [r["agent"] for r in rows].index(a))
    return np.array([[(float(r["x"]), float(r["y"])) for r in rows if r["agent"] == a] for a in ids])


def inputs(folder):
    """(A, T+1, 2) inputs (v, omega) from a run folder's trajectory.csv (the last instant's may be empty)."""
    _, rows = read_csv(folder / "trajectory.csv")
    ids = list(dict.fromkeys(r["agent"] for r in rows))
    val = lambda x: float(x) if x else float("nan")  # noqa: E731
    return np.array([[(val(r["v"]), val(r["omega"])) for r in rows if r["agent"] == a] for a in ids])


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("suite")
    res = run_suite(["paper", "crossing"], "robust", seeds=1, steps=5, out=out)
    return res, out


def test_tiny_suite_writes_both_files_with_the_columns(tiny):
    res, out = tiny
    header, rows = read_csv(out / "suite.csv")
    assert tuple(header) == SUITE_COLUMNS
    assert [(r["scenario"], r["method"]) for r in rows] == [("paper", "robust"), ("crossing", "robust")]
    run_header, runs = read_csv(out / "suite_runs.csv")
    assert tuple(run_header) == SUITE_RUN_COLUMNS
    assert [r["status"] for r in runs] == ["ok", "ok"]
    md = (out / "suite.md").read_text(encoding="utf-8")
    assert "| paper | robust |" in md and "| crossing | robust |" in md
    assert "Stalls:" in md and "adversarial" in md


def test_tiny_suite_values_are_those_of_the_runs(tiny):
    res, out = tiny
    for row in res.rows:
        sc = load_scenario(row["scenario"])
        P = trajectory(out / row["scenario"] / "robust")
        assert P.shape[1] == 6  # 5 steps
        # the arcs of the applied inputs, sum dt |(v, ell omega)| (not the chords: they depend on the rate)
        V = inputs(out / row["scenario"] / "robust")[:, :5]
        ell = np.array([a.robot.offset for a in sc.agents])[:, None]
        arc = (np.hypot(V[..., 0], ell * V[..., 1]) * sc.dt).sum(1).mean()
        assert row["path_length"] == pytest.approx(float(arc))
        assert row["path_length"] >= float(np.linalg.norm(np.diff(P, axis=1), axis=-1).sum(1).mean()) - 0.05
        goals = np.array([a.goal for a in sc.agents])
        far = np.linalg.norm(P[:, -1] - goals, axis=-1).max()
        assert far > 0.1  # 5 steps of 0.6 s cannot reach: not reached, so no success and no makespan
        assert row["reached"] is False and row["success"] is False and row["makespan_s"] is None
        assert row["collisions_continuous"] == 0 and row["verdict"] == "safe"
        assert 0 < row["solve_ms_p50"] <= row["solve_ms_p99"] <= row["solve_ms_max"]
    table = {t["scenario"]: t for t in res.table}
    assert table["paper"]["success_rate"] == 0.0 and table["paper"]["runs_ok"] == 1
    assert table["paper"]["min_obstacle_distance_continuous_min"] == res.rows[0]["min_obstacle_distance_continuous"]
    assert table["paper"]["unsafe_runs"] == 0 and table["paper"]["control_period"] == pytest.approx(0.6)
    assert table["paper"]["cost_integral_mean"] == pytest.approx(res.rows[0]["total_cost"] * 0.6)


def test_the_suite_draws_adversarially_by_default(tiny):
    res, out = tiny
    text = (out / "paper" / "robust" / "scenario.yaml").read_text(encoding="utf-8")
    assert "draw: adversarial" in text


def test_a_forced_collision_is_a_failure_even_when_every_goal_is_reached():
    row = suite_case(HEAD_ON, "capf", 0)
    assert row["status"] == "ok"
    assert row["reached"] is True  # they drive through each other to their goals
    assert row["collisions_continuous"] > 0  # here only between the samples: the continuous check sees it
    assert row["verdict"] == "unsafe" and row["success"] is False


def test_a_refused_scenario_is_a_row_with_the_reason(tmp_path):
    # strict terminal mode with goals beyond one horizon's reach: condition 6a fails and the run is refused
    far = load_scenario(
        {
            **load_scenario("crossing").to_dict(),
            "name": "far",
            "horizon": 3,
            "controller": {"terminal": {"mode": "strict"}},
        }
    )
    res = run_suite([far, "paper"], ["robust"], seeds=2, steps=2, out=tmp_path)
    refused = [r for r in res.rows if r["scenario"] == "far"]
    assert len(refused) == 2 and all(r["status"].startswith("refused: condition 6a") for r in refused)
    assert [r["status"] for r in res.rows if r["scenario"] == "paper"] == ["ok", "ok"]
    t = next(t for t in res.table if t["scenario"] == "far")
    assert t["runs_ok"] == 0 and t["success_runs"] == 0 and "6a" in t["not_run"]
    assert "far robust seed 1: refused" in (tmp_path / "suite.md").read_text(encoding="utf-8")


def test_seeds_are_the_scenarios_own(tmp_path):
    res = run_suite([load_scenario({**HEAD_ON, "seed": 7, "steps": 2})], ["capf"], seeds=3)
    assert [r["seed"] for r in res.rows] == [7, 8, 9]
    assert len({r["disturbance_crc32"] for r in res.rows}) == 3


def test_stalls_count_waiting_and_not_arriving():
    dt, T = 0.5, 40  # window 5 s = 10 steps
    goals = np.array([[10.0, 0.0], [0.0, 0.0], [5.0, 0.0]])
    X = np.zeros((3, T + 1, 3))
    X[0, :, 0] = np.minimum(np.arange(T + 1) * 0.2, 10.0)  # drives on: 1 m per window, never stalled
    X[1, :, 0] = 0.05  # at its goal all the time: never stalled
    X[2, :21, 0] = 0.0  # waits 10 s far from its goal, then drives there
    X[2, 21:, 0] = np.minimum((np.arange(21, T + 1) - 20) * 0.5, 5.0)
    stalled, episodes = stalls(X, goals, dt)
    assert not stalled[0].any() and not stalled[1].any()
    assert episodes == 1
    assert np.flatnonzero(stalled[2]).tolist() == list(range(10, 21))  # judged from t = w; 0.5 m made by t = 21
    assert path_lengths(X)[2] == pytest.approx(5.0)


def test_suite_names_and_bad_input():
    assert [sc.name for sc in suite_scenarios("nav")] == list(SUITES["nav"])
    assert [sc.name for sc in suite_scenarios("paper, crossing")] == ["paper", "crossing"]
    with pytest.raises(ScenarioError, match="--methods"):
        run_suite(["paper"], "robust,bogus")
    with pytest.raises(ScenarioError, match="--seeds"):
        run_suite(["paper"], seeds=0)
    with pytest.raises(ScenarioError, match="share a name"):
        run_suite(["paper", "paper"])
    with pytest.raises(ScenarioError, match="no_such_scenario"):
        suite_scenarios("paper,no_such_scenario")


def test_cli_suite(tmp_path, capsys):
    out = tmp_path / "cli"
    code = main(["compare", "--suite", "paper", "--seeds", "1", "--steps", "2", "--out", str(out), "--quiet"])
    assert code == 0
    assert (out / "suite.csv").exists() and (out / "suite.md").exists()
    assert "# Navigation suite" in capsys.readouterr().out
    assert main(["compare", "paper", "--suite", "nav"]) == 2
    assert main(["compare", "--suite", "paper", "--seed", "3"]) == 2
    assert main(["compare"]) == 2
    assert math.isfinite(float(read_csv(out / "suite.csv")[1][0]["solve_ms_max"]))


def test_worker_processes_give_the_serial_rows():
    serial = run_suite(["paper"], seeds=2, steps=2)
    parallel = run_suite(["paper"], seeds=2, steps=2, workers=2)
    keys = ("seed", "status", "total_cost", "path_length", "disturbance_crc32", "min_obstacle_distance_continuous")
    assert [[r[k] for k in keys] for r in parallel.rows] == [[r[k] for k in keys] for r in serial.rows]


def test_compare_scales_w_once(tmp_path):
    """``compare --disturbance-scale`` scales W for plant and controller together, not the plant's draws again
    on top (which put the draws outside the scaled W: the robust run was refused by condition 0a)."""
    out = tmp_path / "cmp"
    # crossing: paper's initial plan (with its acceleration limits, from rest) has no room for 1.2 W
    args = ["compare", "crossing", "--methods", "robust", "--steps", "2", "--disturbance-scale", "1.2"]
    assert main([*args, "--out", str(out), "--quiet", "--no-figures"]) == 0
    _, runs = read_csv(out / "runs.csv")
    assert [r["status"] for r in runs] == ["ok"]
    assert "scale: 1.0" in (out / "robust" / "scenario.yaml").read_text(encoding="utf-8")


def test_unsafe_runs_count_the_verdicts_of_completed_runs():
    from drmpc.studies import aggregate_suite

    sc = load_scenario("crossing")

    def row(seed, verdict, status="ok", success=False):
        r = dict.fromkeys(SUITE_RUN_COLUMNS)
        r.update(scenario="crossing", method="orca", seed=seed, status=status, verdict=verdict, success=success)
        r.update(control_period=0.1, cost_integral=10.0 * (seed + 1), reached=success)
        return r

    rows = [row(0, "safe", success=True), row(1, "unsafe"), row(2, "unsafe"), row(3, None, status="refused: x")]
    (t,) = aggregate_suite(rows, [sc], ["orca"])
    assert t["unsafe_runs"] == 2 and t["runs_ok"] == 3 and t["seeds"] == 4 and t["success_runs"] == 1
    assert t["cost_integral_mean"] == pytest.approx(20.0) and t["control_period"] == pytest.approx(0.1)
