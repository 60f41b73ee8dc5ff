"""``compare`` and ``montecarlo`` pass the plant choice through to every run (``--plant irsim``)."""

from __future__ import annotations

import importlib.util
import json
from dataclasses import replace

import pytest

from drmpc.cli import main
from drmpc.scenario import load_scenario
from drmpc.studies import compare, run_batch

needs_irsim = pytest.mark.skipif(
    importlib.util.find_spec("irsim") is None, reason='ir-sim is not installed: pip install "drmpc[irsim]"'
)


@needs_irsim
def test_compare_runs_every_method_on_the_chosen_plant(tmp_path):
    sc = replace(load_scenario("crossing"), steps=2)
    compare(sc, ["capf"], out=tmp_path / "irsim", figures=False, plant="irsim")
    compare(sc, ["capf"], out=tmp_path / "default", figures=False)
    got = json.loads((tmp_path / "irsim" / "capf" / "summary.json").read_text())
    ref = json.loads((tmp_path / "default" / "capf" / "summary.json").read_text())
    assert got["meta"]["plant"]["name"] == "irsim" and len(got["meta"]["plant"]["collisions"]) == 2
    assert got["metrics"]["plant_collision_flags"]["plant"] == "irsim"
    assert ref["meta"]["plant"]["name"] == "drmpc" and ref["metrics"]["plant_collision_flags"] is None


@needs_irsim
@pytest.mark.slow
def test_montecarlo_with_irsim_is_its_own_batch_and_reproduces_with_the_flag(tmp_path, capsys):
    sc = replace(load_scenario("crossing"), steps=2)
    res = run_batch(sc, 1, tmp_path / "irsim", plant="irsim", force=True)
    plant = res.summary["plant"]
    assert (
        plant["name"] == "irsim" and plant["collision_robot_steps"] == 0 and plant["seeds_with_collision_flags"] == []
    )
    seed = json.loads(next((tmp_path / "irsim" / "seeds").glob("seed_*.json")).read_text())
    assert seed["plant_collision_flags"]["plant"] == "irsim"
    batch = json.loads((tmp_path / "irsim" / "batch.json").read_text())
    assert batch["plant"] == "irsim" and batch["batch"].endswith("-irsim")
    # the default plant's batch is another batch: resuming the ir-sim folder with it is refused
    from drmpc.errors import BatchError

    with pytest.raises(BatchError, match="another batch"):
        run_batch(sc, 1, tmp_path / "irsim", resume=True, force=True)
    # the CLI prints a reproduce command that names the plant
    out = tmp_path / "cli"
    main(["montecarlo", "crossing", "--steps", "2", "--seeds", "1", "--plant", "irsim", "--force", "--out", str(out)])
    summary = json.loads((out / "summary.json").read_text())
    assert "--plant irsim" in json.dumps(summary["worst"]) and summary["plant"]["name"] == "irsim"
    assert ", plant irsim" in capsys.readouterr().out
