"""``drmpc compare``: every method on the same disturbances, Table 1 with every column, run folders, errors."""

from __future__ import annotations

import csv
import math

import pytest
import yaml

from drmpc.cli import main
from drmpc.errors import ScenarioError
from drmpc.scenario import load_scenario
from drmpc.studies import (
    DEFAULT_METHODS,
    METRICS,
    RUN_COLUMNS,
    TABLE_COLUMNS,
    parse_methods,
    scaled_scenario,
    steps_within,
)

# two robots on parallel lanes past one obstacle: every method reaches its goal within a few steps. The lanes
# are 3 m apart (obstacle between them, workspace 0.5 m wider): at dt = 0.6 s the inter-sample margin
# sigma = 0.49 m per body puts m(N) + s(N) = 1.22 m between the goals' terminal discs, which 2 m did not fit
SMALL = {
    "name": "small",
    "dt": 0.6,
    "horizon": 8,
    "steps": 6,
    "workspace": [-1.5, 4.0, -1.5, 4.5],
    "disturbance": {"position": 0.005, "heading": 0.002},
    "agents": [
        {"id": "a1", "start": [0.0, 0.0, 0.0], "goal": [2.5, 0.0]},
        {"id": "a2", "start": [0.0, 3.0, 0.0], "goal": [2.5, 3.0]},
    ],
    "obstacles": [{"id": "O1", "vertices": [[1.0, 1.3], [1.6, 1.3], [1.6, 1.7], [1.0, 1.7]]}],
    "controller": {"capf": {"k_a": 1.0, "influence": 0.5}},
}


def read_csv(path):
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    return rows[0], [dict(zip(rows[0], r, strict=True)) for r in rows[1:]]


def test_compare_two_seeds_writes_both_tables_with_every_column(tmp_path, capsys):
    src = tmp_path / "small.yaml"
    src.write_text(yaml.safe_dump(SMALL), encoding="utf-8")
    out = tmp_path / "cmp"
    code = main(["compare", str(src), "--seeds", "2", "--out", str(out), "--quiet"])
    assert code == 0
    text = capsys.readouterr().out
    # Table 1 in CSV: every column, one row per method, mean/std over the two seeds
    header, table = read_csv(out / "table1.csv")
    assert tuple(header) == TABLE_COLUMNS
    assert [r["method"] for r in table] == list(DEFAULT_METHODS)
    for r in table:
        assert r["seeds"] == "2" and r["runs_ok"] == "2"
        for col in header:
            assert r[col] != "", (r["method"], col)
        for col in header[1:]:
            assert math.isfinite(float(r[col])), (r["method"], col)
    by = {r["method"]: r for r in table}
    assert float(by["capf"]["max_input_violation_mean"]) >= 0.0
    assert float(by["robust"]["max_input_violation_mean"]) == 0.0 and by["robust"]["collision_instants_total"] == "0"
    # Table 1 in markdown: every metric and every method, printed at the end
    md = (out / "table1.md").read_text(encoding="utf-8")
    for head, _ in METRICS.values():
        assert head in md
    for m in DEFAULT_METHODS:
        assert f"| {m} |" in md
    assert " ± " in md and "2 seeds" in md
    assert md.strip().splitlines()[0] in text and "| robust |" in text
    # per-seed rows: the same disturbance sequence for every method on a seed, a different one per seed
    header, runs = read_csv(out / "runs.csv")
    assert tuple(header) == RUN_COLUMNS and len(runs) == 2 * len(DEFAULT_METHODS)
    assert all(r["status"] == "ok" for r in runs)
    crc = {s: {r["disturbance_crc32"] for r in runs if r["seed"] == s} for s in ("0", "1")}
    assert all(len(v) == 1 for v in crc.values()) and crc["0"] != crc["1"]
    # the first seed's run folder per method; CAPF's with Figs. 8-10
    for m in DEFAULT_METHODS:
        assert (out / m / "summary.json").is_file() and (out / m / "fig3_trajectories.png").is_file()
    for f in ("fig8_trajectories.png", "fig9_inputs.png", "fig10_input_index.png"):
        assert (out / "capf" / f).is_file()
    assert load_scenario(out / "robust" / "scenario.yaml").seed == 0


def test_disturbance_scale_scales_the_bound_for_plant_and_controller():
    sc = load_scenario("paper")
    s2 = scaled_scenario(sc, 1.5)
    assert s2.disturbance.position == pytest.approx(1.5 * sc.disturbance.position)
    assert s2.disturbance.heading == pytest.approx(1.5 * sc.disturbance.heading)
    assert s2.plant == sc.plant  # the plant draws from the (scaled) W, the controllers assume it
    assert scaled_scenario(sc, 1.0) is sc
    with pytest.raises(ScenarioError) as info:
        scaled_scenario(sc, -1.0)
    assert info.value.path == "--disturbance-scale"


def test_methods_are_validated_with_a_suggestion():
    assert parse_methods("robust, capf,robust") == ("robust", "capf")
    with pytest.raises(ScenarioError) as info:
        parse_methods("robust,centralised")
    assert info.value.path == "--methods" and "did you mean 'centralized'?" in str(info.value)
    assert main(["compare", "paper", "--methods", "apf", "--quiet"]) == 2


def test_steps_within():
    import numpy as np

    goals = np.zeros((1, 2))
    states = np.array([[[3.0, 0, 0], [1.0, 0, 0], [0.5, 0, 0], [0.2, 0, 0]]])
    assert steps_within(states, goals, [0.6]) == 2
    assert steps_within(states, goals, [5.0]) == 0
    assert steps_within(states, goals, [0.1]) is None
