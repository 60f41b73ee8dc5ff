"""Which plant the closed loop drives: the scenario's own, an object or a factory, or ir-sim (``--plant``);
what a plant flags itself goes into the run's meta, its summary and the printed verdict."""

from __future__ import annotations

import importlib.util
import json
import sys

import numpy as np
import pytest

from drmpc.cli import main
from drmpc.plant import IrsimPlant, Plant
from drmpc.plant.irsim import auto_substeps
from drmpc.report import metrics
from drmpc.run import disturbance_crc32, run
from drmpc.scenario import load_scenario

HAVE_IRSIM = importlib.util.find_spec("irsim") is not None
needs_irsim = pytest.mark.skipif(not HAVE_IRSIM, reason='ir-sim is not installed: pip install "drmpc[irsim]"')


class CountingPlant(Plant):
    """The scenario's plant, counting its steps."""

    def __init__(self, scenario) -> None:
        super().__init__(scenario)
        self.calls = 0

    def step_all(self, states, inputs):
        self.calls += 1
        return super().step_all(states, inputs)


class FlaggingPlant(CountingPlant):
    """The scenario's plant, claiming (like ir-sim's flags) that the first robot hits O1 at every step."""

    substeps = 3

    @property
    def collisions(self) -> np.ndarray:
        flags = np.zeros((self.calls, len(self.rngs)), dtype=bool)
        flags[:, 0] = True
        return flags

    @property
    def collision_objects(self) -> list[list[tuple[str, ...]]]:
        return [[("O1",)] + [()] * (len(self.rngs) - 1) for _ in range(self.calls)]

    clipped = [{"step": 0, "agent": "a1", "u": np.array([2.0, 0.0]), "applied": np.array([1.0, 0.0])}]


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("paper")


def test_an_object_or_a_factory_is_the_plant_and_the_default_is_the_scenarios(scenario):
    ref = run(scenario, method="capf", steps=3)
    crc = disturbance_crc32(ref.disturbance)  # one draw per step: the draws are the log's disturbances
    assert ref.meta["plant"] == {
        "name": "drmpc",
        "integrator": scenario.plant.integrator,
        "draw_every": 1,
        "disturbance_crc32": crc,
    }
    given = CountingPlant(scenario)
    log = run(scenario, method="capf", steps=3, plant=given)
    assert given.calls == 3
    np.testing.assert_array_equal(log.states, ref.states)
    np.testing.assert_array_equal(log.disturbance, ref.disturbance)
    built: list[CountingPlant] = []
    log = run(scenario, method="capf", steps=2, plant=lambda sc: built.append(CountingPlant(sc)) or built[-1])
    assert len(built) == 1 and built[0].calls == 2
    np.testing.assert_array_equal(log.states, ref.states[:, :3])
    assert log.meta["plant"] == {
        "name": "CountingPlant",
        "draw_every": 1,
        "disturbance_crc32": disturbance_crc32(ref.disturbance[:, :2]),
    }


def test_a_bad_plant_is_refused_before_the_run(scenario):
    with pytest.raises(TypeError, match="plant must have step_all"):
        run(scenario, method="capf", steps=1, plant=42)
    with pytest.raises(TypeError, match="factory returned int"):
        run(scenario, method="capf", steps=1, plant=lambda sc: 1)
    with pytest.raises(ValueError, match="unknown plant 'bogus'"):
        run(scenario, method="capf", steps=1, plant="bogus")


def test_a_plants_own_flags_go_into_meta_summary_and_the_printed_verdict(scenario, tmp_path, capsys):
    from drmpc.cli.common import print_verdict
    from drmpc.report import save_run

    log = run(scenario, method="capf", steps=3, plant=FlaggingPlant)
    p = log.meta["plant"]
    assert p["name"] == "FlaggingPlant" and p["substeps"] == 3
    assert p["collisions"] == [[True, False, False, False]] * 3 and p["collision_robot_steps"] == 3
    assert p["collision_objects"][0] == [["O1"], [], [], []]
    assert p["clipped"] == [{"step": 0, "agent": "a1", "u": [2.0, 0.0], "applied": [1.0, 0.0]}]
    s = metrics.summarize(log)
    assert s["plant_collision_flags"] == {
        "plant": "FlaggingPlant",
        "collision_robot_steps": 3,
        "collision_steps": 3,
        "objects": ["O1"],
        "clipped_inputs": 1,
    }
    # the plant's flags are reported next to drmpc's own verdict, not folded into it
    assert s["safety_events"]["sampled"]["collisions"] == 0
    save_run(log, tmp_path, figures=False)
    doc = json.loads((tmp_path / "summary.json").read_text())
    assert doc["meta"]["plant"]["collision_robot_steps"] == 3
    assert doc["metrics"]["plant_collision_flags"]["objects"] == ["O1"]
    print_verdict(s, None)
    assert "  ir-sim collision flags: 3 robot-steps (O1); 1 input clipped by ir-sim\n" in capsys.readouterr().out
    assert metrics.summarize(run(scenario, method="capf", steps=1))["plant_collision_flags"] is None


@needs_irsim
def test_irsim_plant_by_name_records_its_flags(scenario):
    log = run(scenario, method="capf", steps=3, plant="irsim")
    p = log.meta["plant"]
    assert p["name"] == "irsim" and p["substeps"] == auto_substeps(scenario) >= 10
    assert np.asarray(p["collisions"]).shape == (3, 4)
    # CAPF exceeds the input bounds by design: ir-sim clips those inputs, and each is recorded
    over = metrics.input_violation(log) > 0.0
    assert len(p["clipped"]) == int(over.sum()) > 0
    ids = list(log.agent_ids)
    bounds = np.array([scenario.robot.v_max, scenario.robot.omega_max])
    for c in p["clipped"]:
        i, t = ids.index(c["agent"]), c["step"]
        assert over[i, t] and c["u"] == log.inputs[i, t].tolist()
        assert np.all(np.abs(c["applied"]) <= bounds) and c["applied"] != c["u"]
    flags = metrics.summarize(log)["plant_collision_flags"]
    assert flags["plant"] == "irsim" and flags["clipped_inputs"] == len(p["clipped"])
    # the same first step as an IrsimPlant driven by hand
    hand = IrsimPlant(scenario)
    x1, _ = hand.step_all(log.states[:, 0], log.inputs[:, 0])
    np.testing.assert_array_equal(x1, log.states[:, 1])


@needs_irsim
@pytest.mark.slow
def test_drmpc_run_with_the_irsim_plant(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["run", "crossing", "--steps", "3", "--plant", "irsim", "--out", str(out), "--no-figures", "--quiet"])
    text = capsys.readouterr().out
    assert code in (0, 1), text
    assert "4 agents, 0 obstacles" in text and ", plant irsim" in text
    assert "  ir-sim collision flags: 0 robot-steps\n" in text
    assert "  min agent-obstacle distance: no obstacles\n" in text
    doc = json.loads((out / "summary.json").read_text())
    assert doc["meta"]["plant"]["name"] == "irsim" and len(doc["meta"]["plant"]["collisions"]) == 3
    assert doc["metrics"]["plant_collision_flags"]["collision_robot_steps"] == 0
    assert code == (0 if doc["metrics"]["verdict"] == "safe" else 1)


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "crossing", "--steps", "2"],
        ["compare", "crossing", "--steps", "2", "--methods", "capf"],
        ["montecarlo", "crossing", "--steps", "2", "--seeds", "1"],
    ],
    ids=["run", "compare", "montecarlo"],
)
def test_without_ir_sim_plant_irsim_is_a_clean_error(monkeypatch, tmp_path, capsys, argv):
    monkeypatch.setitem(sys.modules, "irsim", None)  # `import irsim` fails as if it were not installed
    code = main([*argv, "--plant", "irsim", "--out", str(tmp_path / "x")])
    cap = capsys.readouterr()
    assert code == 2
    assert cap.err.startswith("drmpc: error: --plant irsim: ") and 'pip install "drmpc[irsim]"' in cap.err
    assert "Traceback" not in cap.err and not (tmp_path / "x").exists()
