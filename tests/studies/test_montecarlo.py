"""Monte Carlo batches: table and summary, reproduction of a row, beyond-W report, interruption and resume."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest

from drmpc.cli import main
from drmpc.errors import BatchError
from drmpc.scenario import PlantSpec, load_scenario
from drmpc.studies import run_batch, seed_file

SHORT = replace(load_scenario("paper"), steps=4)


def _table(path: Path, drop: tuple[str, ...] = ("wall_s",)) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return [{k: v for k, v in row.items() if k not in drop} for row in csv.DictReader(fh)]


def test_resume_runs_only_the_missing_seeds_and_rebuilds_the_same_table(tmp_path):
    out = tmp_path / "mc"
    first = run_batch(SHORT, 4, out)
    assert first.ran == [0, 1, 2, 3] and not first.interrupted
    full = _table(out / "runs.csv")
    assert [r["seed"] for r in full] == ["0", "1", "2", "3"]
    kept = {s: seed_file(out, s).stat().st_mtime_ns for s in (0, 2)}
    for s in (1, 3):
        seed_file(out, s).unlink()
    with pytest.raises(BatchError, match="--resume"):
        run_batch(SHORT, 4, out)  # finished seeds are never overwritten silently
    again = run_batch(SHORT, 4, out, resume=True)
    assert again.ran == [1, 3]
    assert {s: seed_file(out, s).stat().st_mtime_ns for s in (0, 2)} == kept
    assert _table(out / "runs.csv") == full
    summary = json.loads((out / "summary.json").read_text())
    assert summary["seeds"]["completed"] == 4 and summary["seeds"]["missing"] == []
    # extending a batch runs only the new seeds
    assert run_batch(SHORT, 5, out, resume=True).ran == [4]


def test_a_folder_of_another_batch_is_refused(tmp_path):
    out = tmp_path / "mc"
    run_batch(SHORT, 1, out)
    other = replace(SHORT, plant=PlantSpec(draw="bound"))
    with pytest.raises(BatchError, match="another batch"):
        run_batch(other, 1, out, resume=True)


def test_cli_batch_passes_and_its_rows_reproduce_with_drmpc_run(tmp_path, capsys):
    out = tmp_path / "adv"
    code = main(
        ["montecarlo", "paper", "--seeds", "2", "--seed", "10", "--disturbance", "adversarial"]
        + ["--workers", "1", "--out", str(out), "--quiet"]
    )
    text = capsys.readouterr().out
    assert code == 0, text
    assert "guarantee check: PASS" in text and "collisions: 0 (in 0 seeds)" in text
    assert "drmpc run paper --seed 1" in text and "--disturbance adversarial" in text
    rows = _table(out / "runs.csv", drop=())
    assert [r["seed"] for r in rows] == ["10", "11"]
    assert all(r["guarantee"] == "ok" and r["infeasible_steps"] == "0" and r["iss_ok"] == "true" for r in rows)
    assert all(r["suboptimal_steps"] == "0" for r in rows) and "suboptimal steps" in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["check"] == "PASS" and summary["counts"]["runs"] == 2
    for aid, v in summary["iss"].items():
        assert v["ok"] and v["max_final_error"] <= v["upsilon"], aid
    worst = summary["worst"]["min_obstacle_distance"]
    assert worst["reproduce"] == f"drmpc run paper --seed {worst['seed']} --disturbance adversarial"
    # the command printed for the worst case gives exactly that run
    run_out = tmp_path / "again"
    argv = worst["reproduce"].split()[1:] + ["--out", str(run_out), "--no-figures", "--quiet"]
    assert main(argv) == 0
    capsys.readouterr()
    m = json.loads((run_out / "summary.json").read_text())["metrics"]
    assert m["min_obstacle_distance"]["value"] == worst["value"]


def test_beyond_w_is_refused_unless_forced_and_then_reports_what_breaks_first(tmp_path, capsys):
    args = ["montecarlo", "paper", "--seeds", "1", "--disturbance", "adversarial", "--disturbance-scale", "3"]
    assert main([*args, "--workers", "1", "--out", str(tmp_path / "a"), "--quiet"]) == 2
    assert "0a" in capsys.readouterr().err
    code = main([*args, "--force", "--workers", "1", "--out", str(tmp_path / "b"), "--quiet"])
    text = capsys.readouterr().out
    assert code == 1
    assert "FAIL (the guarantees are not expected to hold)" in text and "guarantee check: FAIL" in text
    summary = json.loads((tmp_path / "b" / "summary.json").read_text())
    first = summary["first"]
    # beyond W the first promise to go is recursive feasibility: the measured state leaves the compatibility
    # bound around the announced plan, the solve is infeasible and the fallback applies; the disc margins (the
    # inter-sample margin sigma included) still keep every body d_min apart at 3 x W
    assert first["metric"] == "infeasible" and first["first_seed"] == 0 and first["step"] > 0
    assert "worst row compatibility[" in first["detail"] and "fallback applied" in first["detail"]
    assert "--disturbance-scale 3.0 --force" in first["reproduce"]
    counts = summary["counts"]
    assert counts["infeasible_steps"] > 0 and counts["injected_failures"] == 0
    assert counts["collisions"] == 0 and counts["d_min_violations"] == 0 and "d_min" not in summary["first_break"]
    # the ISS argument shows a gap no later: A2 (J <= p_f ||e||^2) inside the level set that the fallback runs widen
    # the ISS argument gives way before feasibility: the solver stops beating the candidate (A1) at step 2,
    # the first infeasible solve comes at step 3
    assert summary["first_theory"]["metric"] in ("solver_optimality", "upper_bound", "candidate_bound")
    assert summary["first_theory"]["step"] < first["step"]


def test_a_seed_written_just_before_the_interrupt_is_in_the_table(tmp_path, monkeypatch):
    import drmpc.studies.montecarlo as mc

    write = mc.write_seed

    def write_then_interrupt(out, bid, rec):  # the signal lands between the seed file and its bookkeeping
        path = write(out, bid, rec)
        if rec["seed"] == 1:
            raise KeyboardInterrupt("signal 15")
        return path

    monkeypatch.setattr(mc, "write_seed", write_then_interrupt)
    out = tmp_path / "mc"
    res = run_batch(SHORT, 3, out)
    assert res.interrupted and res.ran == [0, 1]
    assert [int(r["seed"]) for r in _table(out / "runs.csv")] == [0, 1]
    assert json.loads((out / "summary.json").read_text())["seeds"]["completed"] == 2


@pytest.mark.slow
def test_interrupted_parallel_batch_keeps_finished_seeds_and_resumes(tmp_path):
    # SIGTERM as soon as the third seed file appears, when its worker has most likely not reported it yet: the
    # table must hold it all the same. 200 seeds (~0.1 s each) so that the batch cannot finish before the signal.
    out = tmp_path / "int"
    seeds = 200
    cmd = [sys.executable, "-m", "drmpc.cli", "montecarlo", "paper", "--seeds", str(seeds), "--steps", "4"]
    proc = subprocess.Popen(
        [*cmd, "--workers", "2", "--out", str(out), "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    deadline = time.time() + 120
    while len(list((out / "seeds").glob("seed_*.json"))) < 3:
        if proc.poll() is not None or time.time() > deadline:
            proc.kill()
            pytest.fail(f"no 3 finished seeds (exit {proc.poll()}): {proc.communicate()[1]}")
        time.sleep(0.001)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "--resume" in stdout
    done = sorted(int(p.stem.split("_")[1]) for p in (out / "seeds").glob("seed_*.json"))
    assert 3 <= len(done) < seeds
    assert [int(r["seed"]) for r in _table(out / "runs.csv")] == done  # the partial table: every finished seed
    assert json.loads((out / "summary.json").read_text())["interrupted"] is True
    # resume the first 8 seeds in-process: only the missing ones run, and the table equals a fresh batch
    res = run_batch(SHORT, 8, out, resume=True)
    assert res.ran == [s for s in range(8) if s not in done]
    fresh = tmp_path / "fresh"
    run_batch(SHORT, 8, fresh, workers=2)
    assert _table(out / "runs.csv") == _table(fresh / "runs.csv")
