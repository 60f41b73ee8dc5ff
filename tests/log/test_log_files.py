"""RunLog.save: every file, exact CSV layout, bit-exact round trip, atomic writes."""

from __future__ import annotations

import csv
import json

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import yaml  # noqa: E402
from PIL import Image  # noqa: E402

from drmpc.core import io as _io
from drmpc.log import TRAJECTORY_COLUMNS, RunLog, read_trajectory_csv
from drmpc.report import save_run
from drmpc.scenario import Scenario
from synthetic_logs import four_agent_log  # noqa: E402

HEADER = "step,time,agent,x,y,theta,v,omega,solve_ms,iterations,status"


@pytest.fixture
def to_dict(monkeypatch):
    """Scenario.to_dict is implemented elsewhere; a small stand-in document."""
    monkeypatch.setattr(Scenario, "to_dict", lambda self: {"name": self.name, "dt": self.dt, "steps": self.steps})


def _awkward_log() -> RunLog:
    """Floats that a short format would not round-trip: thirds, tiny values, negative zero, nan."""
    log = four_agent_log(steps=6)
    rng = np.random.default_rng(7)
    log.states = log.states + rng.normal(0, 1e-3, log.states.shape) / 3.0
    log.states[0, 1, 2] = -0.0
    log.states[1, 2, 0] = 1e-300
    log.inputs = log.inputs * (1.0 + 1.0 / 3.0)
    log.solve_ms = rng.uniform(0.1, 30.0, log.solve_ms.shape)
    log.solve_ms[2, 3] = np.nan
    log.iterations = rng.integers(0, 300, log.iterations.shape)
    log.status = log.status.copy()
    log.status[1, 4] = "fallback"
    log.events = [{"step": 4, "agent": "r2", "kind": "fallback", "detail": "solver status 2"}]
    log.meta = {"host": "test", "n": np.int64(3), "x": np.float32(0.5)}
    log.params["agents"]["r1"]["m"] = np.linspace(0, 0.1, 5)
    return log


def test_save_writes_every_file(tmp_path, to_dict):
    log = _awkward_log()
    paths = save_run(log, tmp_path / "run", figures=True, animate=True)
    expected = {
        "scenario.yaml",
        "trajectory.csv",
        "plans.csv",
        "summary.json",
        "fig3_trajectories.png",
        "fig4_centre_distances.png",
        "fig5_vertex_distances.png",
        "fig6_inputs.png",
        "fig7_input_set.png",
        "animation.gif",
    }
    assert set(paths) == expected
    assert {p.name for p in (tmp_path / "run").iterdir()} == expected  # and nothing else (no temp files)
    assert all(paths[k].name == k for k in paths)
    assert yaml.safe_load((tmp_path / "run" / "scenario.yaml").read_text()) == {
        "name": "four",
        "dt": 0.6,
        "steps": 6,
    }
    with Image.open(paths["animation.gif"]) as im:
        assert im.n_frames > 1


def test_save_without_figures(tmp_path, to_dict):
    paths = save_run(four_agent_log(steps=3), tmp_path, figures=False)
    assert set(paths) == {"scenario.yaml", "trajectory.csv", "plans.csv", "summary.json"}


def test_summary_json(tmp_path, to_dict):
    log = _awkward_log()
    log.interrupted = True
    save_run(log, tmp_path, figures=False)
    text = (tmp_path / "summary.json").read_text()
    doc = json.loads(text)  # strict JSON: nan would have failed the writer (allow_nan=False)
    assert list(doc) == ["scenario", "method", "report", "params", "metrics", "events", "interrupted", "meta"]
    assert doc["scenario"] == "four" and doc["method"] == "robust"
    assert doc["interrupted"] is True
    assert doc["report"] == {"all_pass": True}
    assert doc["events"] == log.events
    assert doc["meta"] == {"host": "test", "n": 3, "x": 0.5}
    assert doc["params"]["agents"]["r1"]["m"] == pytest.approx(list(np.linspace(0, 0.1, 5)))
    assert doc["metrics"]["verdict"] in ("safe", "unsafe")
    assert doc["metrics"]["fallbacks"] == 1
    assert doc["metrics"]["guarantees_hold"] is True
    assert text.startswith("{\n  ")  # indent 2


def test_csv_layout(tmp_path, to_dict):
    log = _awkward_log()
    save_run(log, tmp_path, figures=False)
    lines = (tmp_path / "trajectory.csv").read_text().splitlines()
    assert lines[0] == HEADER
    assert ",".join(TRAJECTORY_COLUMNS) == HEADER
    rows = list(csv.reader(lines[1:]))
    A, T = log.scenario.n_agents, log.n_steps
    assert len(rows) == A * (T + 1)
    for agent in log.agent_ids:
        assert sum(r[2] == agent for r in rows) == T + 1
    # ordered by step then agent
    assert [(int(r[0]), r[2]) for r in rows] == [(t, a) for t in range(T + 1) for a in log.agent_ids]
    # the last instant has a state but no input, solve time, iterations or status
    for r in rows[-A:]:
        assert r[3] and r[4] and r[5]
        assert r[6:] == ["", "", "", "", ""]
    assert rows[0][10] == "ok"
    assert float(rows[A * 2][1]) == 2 * log.dt


def test_csv_round_trip_is_bit_exact(tmp_path, to_dict):
    log = _awkward_log()
    save_run(log, tmp_path, figures=False)
    back = RunLog.load_trajectory(tmp_path / "trajectory.csv")
    assert back["agent_ids"] == log.agent_ids
    assert back["states"].shape == log.states.shape and back["inputs"].shape == log.inputs.shape
    assert np.array_equal(back["states"].view(np.uint64), log.states.view(np.uint64))  # -0.0 included
    assert np.array_equal(back["inputs"].view(np.uint64), log.inputs.view(np.uint64))
    assert np.array_equal(back["solve_ms"], log.solve_ms, equal_nan=True)
    assert np.array_equal(back["iterations"], log.iterations)
    assert back["status"].tolist() == log.status.tolist()
    assert np.array_equal(back["times"], np.arange(log.n_steps + 1) * log.dt)
    assert np.array_equal(back["steps"], np.arange(log.n_steps + 1))


def test_read_rejects_a_wrong_file(tmp_path):
    bad = tmp_path / "t.csv"
    bad.write_text("step,time,agent\n0,0.0,r1\n")
    with pytest.raises(ValueError, match="expected the header"):
        read_trajectory_csv(bad)
    bad.write_text(
        HEADER + "\n0,0.0,r1,0,0,0,0,0,1,1,ok\n0,0.0,r2,0,0,0,0,0,1,1,ok\n1,0.5,r2,0,0,0,,,,,\n1,0.5,r1,0,0,0,,,,,\n"
    )
    with pytest.raises(ValueError, match="ordered by step then agent"):
        read_trajectory_csv(bad)


def test_atomic_write_keeps_the_old_file_on_failure(tmp_path):
    target = tmp_path / "summary.json"
    target.write_text("old")

    def boom(tmp):
        tmp.write_text("half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        _io.write_with(target, boom)
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_save_leaves_no_half_file_when_a_step_fails(tmp_path, monkeypatch):
    def fail(self):
        raise RuntimeError("to_dict not implemented")

    monkeypatch.setattr(Scenario, "to_dict", fail)
    with pytest.raises(RuntimeError):
        save_run(four_agent_log(steps=2), tmp_path, figures=False)
    # the trajectory (written first) is complete; nothing half-written is left behind
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plans.csv", "trajectory.csv"]
    assert read_trajectory_csv(tmp_path / "trajectory.csv")["states"].shape == (4, 3, 3)


def test_saved_files_get_ordinary_permissions(tmp_path):
    import os

    from drmpc.core import write_text_atomic

    mask = os.umask(0o022)
    try:
        f = write_text_atomic(tmp_path / "x.txt", "hello")
    finally:
        os.umask(mask)
    assert (f.stat().st_mode & 0o777) == 0o644
