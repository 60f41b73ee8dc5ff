"""The command line: outputs, exit codes, clear errors, interrupts."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from drmpc.cli import main
from drmpc.core import geometry as geo
from drmpc.log import read_trajectory_csv
from drmpc.scenario import builtin_scenarios, load_scenario

OUTSIDER = Path(__file__).resolve().parents[2] / "benchmarks" / "outsider"
FILES = [
    "scenario.yaml",
    "trajectory.csv",
    "summary.json",
    "fig3_trajectories.png",
    "fig4_centre_distances.png",
    "fig5_vertex_distances.png",
    "fig6_inputs.png",
    "fig7_input_set.png",
]


def test_run_writes_every_output(tmp_path, capsys):
    out = tmp_path / "paper"
    code = main(["run", "paper", "--steps", "6", "--out", str(out), "--animate", "--quiet"])
    assert code == 0
    for f in FILES + ["animation.gif"]:
        assert (out / f).is_file(), f
    text = capsys.readouterr().out
    assert "verdict: SAFE" in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["metrics"]["verdict"] == "safe"
    assert summary["report"]["all_pass"] is True
    assert {c["id"] for c in summary["report"]["conditions"]} >= {"1", "2", "3", "4", "5", "6"}
    traj = read_trajectory_csv(out / "trajectory.csv")
    assert traj["states"].shape == (4, 7, 3)
    # the scenario as run, defaults filled in, loads back to the same scenario
    doc = yaml.safe_load((out / "scenario.yaml").read_text())
    assert load_scenario(doc) == load_scenario("paper").__class__(**{**load_scenario(doc).__dict__})
    assert doc["steps"] == 6 and doc["controller"]["weights"]["Q"] == 1.0


def test_short_paper_closed_loop_is_collision_free():
    from drmpc.run import run

    sc = load_scenario("paper")
    log = run(sc, steps=15)
    d_min = sc.controller.d_min
    for t in range(log.n_steps + 1):
        world = [a.body.transform(log.states[i, t, :2], log.states[i, t, 2]) for i, a in enumerate(sc.agents)]
        for i in range(len(world)):
            for j in range(i + 1, len(world)):
                assert geo.polygon_distance(world[i], world[j]) >= d_min
            for o in sc.obstacles:
                assert geo.polygon_distance(world[i], o.polytope) >= d_min
    assert np.all(np.abs(log.inputs[..., 0]) <= 1.0) and np.all(np.abs(log.inputs[..., 1]) <= 1.5)
    assert log.fallbacks == 0


def test_scenarios_lists_builtins(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    for name in ("paper", "crossing", "swap"):
        assert name in out and name in builtin_scenarios()


@pytest.mark.parametrize(
    "mutate, path",
    [
        (lambda d: d.update(horizn=12), "horizn"),
        (lambda d: d.update(dt=-0.1), "dt"),
        (lambda d: d["agents"][2].update(goal=[50.0, 1.0]), "agents[2].goal"),
        (
            lambda d: d["obstacles"][0].update(vertices=[[0, 0], [2, 0], [1, 0.2], [2, 2], [0, 2]]),
            "obstacles[0].vertices",
        ),
        (lambda d: d["controller"].update(method="magic"), "controller.method"),
        (lambda d: d["agents"][1].update(id="a1"), "agents[1].id"),
    ],
)
def test_check_refuses_bad_input_with_the_field_path(tmp_path, capsys, mutate, path):
    doc = load_scenario("paper").to_dict()
    mutate(doc)
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(doc))
    assert main(["check", str(f)]) == 2
    err = capsys.readouterr().err
    assert path in err and "Traceback" not in err


def test_check_prints_the_report(capsys):
    assert main(["check", "swap"]) == 0
    out = capsys.readouterr().out
    assert "PASS" in out and "HOLD" in out and "FAIL" not in out


@pytest.mark.parametrize(
    ("name", "says"),
    [
        ("warehouse", "navigation: team schedule (§9.1), priority "),
        ("circle8", "navigation: team roundabout about (0.00, 0.00)"),
        ("corridor", "navigation: team schedule (§9.1)"),
        (str(OUTSIDER / "doorway2.yaml"), "navigation: route rules"),
        (str(OUTSIDER / "doorway2.yaml"), "crossed one robot at a time by passage steps (§9.2, simulator and runtime)"),
        (str(OUTSIDER / "lcorridor_moved.yaml"), "a corridor about R_obs + D_ij + r_p(N) + beta = 3.83 m wide"),
    ],
)
def test_check_says_what_decides_who_goes_first_in_the_hold_mode(capsys, name, says):
    main(["check", name, "--no-initial"])
    out = capsys.readouterr().out
    assert says in out, out


@pytest.mark.parametrize("radius", [8.0, 30.0])
def test_check_says_whether_doors_are_crossed_with_a_communication_radius(tmp_path, capsys, radius):
    """With communication: {radius: r} passage steps run only when r reaches the handshake's radius
    (formulation §9.2): the navigation line says which, with the radius needed."""
    from drmpc.agents.passage import handshake_radius
    from drmpc.design import derive_params

    doc = yaml.safe_load((OUTSIDER / "doorway2.yaml").read_text())
    doc["communication"] = {"radius": radius}
    f = tmp_path / "door_radius.yaml"
    f.write_text(yaml.safe_dump(doc))
    sc = load_scenario(str(f))
    need = handshake_radius(derive_params(sc)[0], sc.dt, sc.horizon, sc.controller.d_min)
    assert 8.0 < need < 30.0
    main(["check", str(f), "--no-initial"])
    out = capsys.readouterr().out
    crossed = "crossed one robot at a time by passage steps" in out
    assert crossed == (radius >= need), out
    assert crossed or f"are not crossed: passage steps need communication.radius >= {need:.3g} m" in out


def test_check_asks_for_more_steps_when_the_schedule_needs_them(tmp_path, capsys):
    sc = load_scenario("warehouse")
    f = tmp_path / "short.yaml"
    builtin = Path(__file__).resolve().parents[2] / "src" / "drmpc" / "scenario" / "builtin" / "warehouse.yaml"
    doc = yaml.safe_load(builtin.read_text())
    doc["steps"] = 150
    f.write_text(yaml.safe_dump(doc))
    main(["check", str(f), "--no-initial"])
    out = capsys.readouterr().out
    assert "is shorter than it plus a horizon" in out and "raise steps" in out, out
    assert sc.steps > 150


def test_check_explains_a_failing_condition(tmp_path, capsys):
    doc = load_scenario("swap").to_dict()
    doc["plant"] = {"integrator": "rk4", "draw": "uniform", "scale": 1.0}
    f = tmp_path / "rk4.yaml"
    f.write_text(yaml.safe_dump(doc))
    assert main(["check", str(f), "--no-initial"]) == 1
    out = capsys.readouterr().out
    assert "FAIL  0a. plant disturbance inside W" in out and "DO NOT HOLD" in out
    # run refuses it unless forced
    assert main(["run", str(f), "--steps", "1", "--out", str(tmp_path / "o")]) == 2


def test_missing_file_is_a_clear_error(capsys):
    assert main(["run", "no/such/file.yaml"]) == 2
    assert "no/such/file.yaml" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_run_writes_what_was_computed(tmp_path, sig):
    out = tmp_path / "int"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "drmpc.cli",
            "run",
            "paper",
            "--steps",
            "20000",
            "--out",
            str(out),
            "--no-figures",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
        text=True,
        # a background shell ignores SIGINT and the child would inherit that; Ctrl-C at a terminal does not
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    # the header line is printed before the initial plan; a loaded machine may take seconds to get there
    first = proc.stdout.readline()
    assert first.startswith("drmpc run:"), first
    time.sleep(4.0)
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=120)
    stdout = first + stdout
    assert proc.returncode == 130, stderr
    assert "interrupted" in stdout
    traj = read_trajectory_csv(Path(out) / "trajectory.csv")
    steps = traj["states"].shape[1] - 1
    assert 0 < steps < 20000
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True


@pytest.mark.slow
def test_ctrl_c_during_the_initial_plan_stops_at_the_next_solve(tmp_path):
    """A SIGINT while grid32's initial plan is being solved (many solves, each of which used to swallow the
    KeyboardInterrupt, so the run went on and exited 0) stops the run at the next solve with exit 130."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "drmpc.cli", "run", "grid32", "--out", str(tmp_path / "g"), "--no-figures"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    first = proc.stdout.readline()
    assert first.startswith("drmpc run:"), first
    time.sleep(1.5)
    proc.send_signal(signal.SIGINT)
    t0 = time.perf_counter()
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert time.perf_counter() - t0 < 10.0
    assert "interrupted" in stdout + stderr and "Traceback" not in stderr


def test_check_stops_at_a_necessary_condition_instead_of_searching(tmp_path, capsys):
    """Goals out of one horizon's reach (N = 6 on paper): no initial plan can exist, so check says so at once,
    naming condition 6a once, instead of searching for a plan and then blaming reach and obstacles."""
    doc = load_scenario("paper").to_dict()
    doc["horizon"] = 6
    doc["controller"]["terminal"] = {"mode": "strict"}  # auto would take the hold mode, where 6a is not needed
    f = tmp_path / "short.yaml"
    f.write_text(yaml.safe_dump(doc))
    t0 = time.perf_counter()
    assert main(["check", str(f)]) == 1
    out = capsys.readouterr().out
    assert time.perf_counter() - t0 < 5.0
    assert "initial plan not searched: condition 6a fails for a1, a2, a3, a4" in out
    assert out.count("initial plan not searched") == 1 and "initial plan:" not in out
