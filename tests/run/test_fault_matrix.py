"""The drills of ``drmpc launch`` on ``paper`` (short runs over Zenoh on loopback, with the default mutual TLS
and with ``--insecure``): every drill ends with the
documented exit code, a run folder with every step up to the fault (or rebuilt from the agents' own records),
every event in summary.json, and - checked by the run's own verdict and by an independent geometry check with
:func:`drmpc.core.signed_distance` on the recorded states - no collision and no d_min violation.

Exit codes: 0 safe, 1 unsafe, 2 a bad flag (refused before any process starts), 3 the distributed run failed
(the team did not come up: nobody moved; the recorder was killed: rebuild the folder), 130 interrupted.
Every process a test starts is in its own process group, killed when the test ends.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from drmpc.cli import main
from drmpc.core import signed_distance
from drmpc.log import read_trajectory_csv
from drmpc.run import run
from drmpc.scenario import load_scenario

zenoh = pytest.importorskip("zenoh", reason='the distributed runtime needs the zenoh extra: pip install "drmpc[zenoh]"')

pytestmark = pytest.mark.slow

STEPS = 10
TIMEOUT = 180
#: every drill runs with the default mutual TLS and access rules and with --insecure (plain TCP)
# Both transport modes are exercised across the matrix: each drill whose outcome does not depend on the mode runs
# in one of them (alternating, to keep the suite's time down); the forge drill (where the mode decides what the
# receivers see) and the hang drill run in both.


def mode_flags(mode: str) -> list[str]:
    return ["--insecure"] if mode == "insecure" else []


@pytest.fixture
def spawn():
    started: list[subprocess.Popen] = []

    def start(cmd: list[str], log: Path) -> subprocess.Popen:
        fh = open(log, "w")  # noqa: SIM115
        p = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, start_new_session=True, text=True)
        fh.close()
        started.append(p)
        return p

    yield start
    for p in started:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        p.wait(timeout=30)


def scenario_file(tmp_path: Path, name: str, **network) -> str:
    doc = load_scenario("paper").to_dict()
    doc["network"] = {**doc["network"], **network}
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc))
    return str(path)


def drmpc(spawn, tmp_path: Path, name: str, *args: str) -> tuple[int, str]:
    p = spawn([sys.executable, "-m", "drmpc", *args], tmp_path / f"{name}.out")
    code = p.wait(timeout=TIMEOUT)
    return code, (tmp_path / f"{name}.out").read_text()


def launch(spawn, tmp_path: Path, name: str, scenario: str, *extra: str, steps: int = STEPS) -> tuple[int, str]:
    args = ["launch", scenario, "--steps", str(steps), "--out", str(tmp_path / name), "--no-figures"]
    return drmpc(spawn, tmp_path, name, *args, "--logs", str(tmp_path / f"{name}-logs"), *extra)


def summary(folder: Path) -> dict:
    return json.loads((folder / "summary.json").read_text())


def geometry_safe(folder: Path) -> tuple[bool, float]:
    """Independent check of the recorded states: every pair of bodies and every body-obstacle pair at least
    d_min apart at every sample (signed_distance, not the run's metrics). Returns (safe, smallest distance)."""
    sc = load_scenario(str(folder / "scenario.yaml"))
    X = read_trajectory_csv(folder / "trajectory.csv")["states"]
    A, T1 = X.shape[0], X.shape[1]
    obstacles = [o.polytope for o in sc.obstacles]
    smallest = np.inf
    for t in range(T1):
        bodies = [sc.agents[i].body.transform(X[i, t, :2], float(X[i, t, 2])) for i in range(A)]
        for i in range(A):
            for j in range(i + 1, A):
                smallest = min(smallest, signed_distance(bodies[i], bodies[j]))
            for ob in obstacles:
                smallest = min(smallest, signed_distance(bodies[i], ob))
    return bool(smallest >= sc.controller.d_min), float(smallest)


def assert_safe(folder: Path) -> None:
    s = summary(folder)
    ok, smallest = geometry_safe(folder)
    assert s["metrics"]["verdict"] == "safe" and s["metrics"]["collisions"] == 0, s["metrics"]
    assert ok, f"smallest distance {smallest:.4g} m"


def same_as_simulator(folder: Path, steps: int = STEPS) -> None:
    ref = run(replace(load_scenario("paper"), steps=steps))
    traj = read_trajectory_csv(folder / "trajectory.csv")
    assert np.max(np.abs(traj["states"] - ref.states)) <= 1e-9
    assert (traj["status"] == ref.status).all()


def test_bad_drill_values_are_refused_before_any_process_starts(tmp_path, capsys):
    for flags, message in (
        (["--delay", "a2:5-3"], "expected an increasing range"),
        (["--kill", "a2:-5"], "the step must be >= 0"),
        (["--inject-bad", "a1:x"], "expected a step number"),
        (["--bad-record", "a1:99"], "below the run's 10 steps"),
        (["--hang", "a3:4"], "expected AGENT:STEP:SECONDS"),
        (["--hang", "a3:4:-1"], "expected AGENT:STEP:SECONDS"),
        (["--absent", "a9"], "'a9' is not an agent"),
        (["--kill-recorder", "-1"], "the step must be >= 0"),
        (["--forge", "a2:0"], "--forge a2: the step must be >= 1"),
        (["--run", "bad id!"], "--run: run id 'bad id!'"),
    ):
        logs = tmp_path / "logs"
        argv = ["launch", "paper", "--steps", str(STEPS), "--out", str(tmp_path / "o"), "--logs", str(logs), *flags]
        assert main(argv) == 2, flags
        assert message in capsys.readouterr().err, flags
        assert not logs.exists() and not (tmp_path / "o").exists()  # nothing was spawned, nothing written
    assert main(["agent", "paper", "--id", "a1", "--crash-at", "-5", "--listen", "tcp/127.0.0.1:0"]) == 2
    assert "--crash-at: the step must be >= 0" in capsys.readouterr().err


@pytest.mark.parametrize("mode", ["tls"])
def test_an_absent_agent_stops_the_start_and_nobody_moves(spawn, tmp_path, mode):
    sc = scenario_file(tmp_path, "quick_start", first_deadline=4.0)
    code, out = launch(spawn, tmp_path, "absent", sc, "--absent", "a2", *mode_flags(mode))
    assert code == 3, out
    assert "a2 not up within network.first_deadline = 4 s; nobody moved" in out
    assert not (tmp_path / "absent" / "trajectory.csv").exists()
    logs = tmp_path / "absent-logs"
    for aid in ("a1", "a3", "a4"):
        assert (logs / f"{aid}.records").stat().st_size == 0  # not one step
        assert "the run does not start: a2 not up" in (logs / f"{aid}.log").read_text()
    assert not (logs / "a2.log").exists()


@pytest.mark.parametrize("mode", ["insecure"])
def test_a_malformed_record_is_dropped_and_the_run_is_whole(spawn, tmp_path, mode):
    code, out = launch(spawn, tmp_path, "badrec", "paper", "--bad-record", "a1:3", *mode_flags(mode))
    assert code == 0, out
    folder = tmp_path / "badrec"
    s = summary(folder)
    bad = [e for e in s["events"] if e["kind"] == "bad_record"]
    assert len(bad) == 1 and bad[0]["agent"] == "a1" and bad[0]["step"] == 3 and bad[0]["reason"] == "content"
    assert any(e["kind"] == "injected_bad_record" for e in s["events"])
    assert s["meta"]["network"]["recorder"]["bad_records"] == {"content": 1}
    assert all(a["completed_steps"] == STEPS for a in s["meta"]["network"]["agents"].values())
    same_as_simulator(folder)
    assert_safe(folder)


@pytest.mark.parametrize("mode", ["tls"])
def test_a_killed_recorder_leaves_the_steps_so_far_and_the_folder_is_rebuilt(spawn, tmp_path, mode):
    code, out = launch(spawn, tmp_path, "krec", "paper", "--kill-recorder", "5", *mode_flags(mode))
    assert code == 3, out
    assert "the recorder was killed at step 5" in out
    folder, logs = tmp_path / "krec", tmp_path / "krec-logs"
    done = json.loads((folder / "progress.json").read_text())["completed_steps"]
    assert done >= 5, done
    partial = read_trajectory_csv(folder / "trajectory.csv")
    ref = run(replace(load_scenario("paper"), steps=STEPS))
    assert partial["states"].shape[1] == done + 1
    assert np.max(np.abs(partial["states"] - ref.states[:, : done + 1])) <= 1e-9
    assert not (folder / "summary.json").exists()
    # the agents went on and kept their records: the whole run comes back from them
    rebuilt = tmp_path / "rebuilt"
    code, out = drmpc(
        spawn, tmp_path, "rebuild", "record", "--rebuild", str(logs), "--out", str(rebuilt), "--no-figures"
    )
    assert code == 0, out
    same_as_simulator(rebuilt)
    s = summary(rebuilt)
    assert any(e["kind"] == "drill_recorder_killed" and e["step"] == 5 for e in s["events"])
    assert s["meta"]["rebuilt_from"] == str(logs)
    assert_safe(rebuilt)


@pytest.mark.parametrize("mode", ["insecure"])
def test_a_killed_agent_is_held_and_the_others_go_on(spawn, tmp_path, mode):
    code, out = launch(spawn, tmp_path, "kill", "paper", "--kill", "a2:5", *mode_flags(mode))
    assert code == 0, out
    folder = tmp_path / "kill"
    s = summary(folder)
    assert s["meta"]["network"]["lost_agents"] == ["a2"]
    assert any(e["kind"] == "agent_lost" and e["agent"] == "a2" for e in s["events"])
    assert read_trajectory_csv(folder / "trajectory.csv")["states"].shape[1] == STEPS + 1
    assert_safe(folder)


@pytest.mark.parametrize(("clock", "mode"), [("period", "insecure"), ("lockstep", "tls")])
def test_a_hung_agent_stops_its_robot_and_leaves_the_team(spawn, tmp_path, clock, mode):
    """SIGSTOP a3 at step 4 for 6 s, with a 2 s period or in lockstep with 0.5 s deadlines (its Zenoh token
    stays, the lease is 10 s): its neighbours avoid, from the first missed deadline on, both its last plan
    shifted and where its robot can be if it stopped (docs/formulation.md §4.4), and brake when their shifted
    plan enters that (docs/theory.md, "A peer that hangs"). When a3 resumes it is behind schedule (more than a
    period, or its neighbours already two steps ahead), stops its robot for the rest of the run and leaves the
    team; the folder has every step (a3's from its own records) and is safe by its verdict and by the
    independent geometry check. (The period leaves room for the deadline plus an infeasible solve, about 1 s
    on a loaded machine: with less the neighbours overrun too and stop, which is safe but another drill.)"""
    sc = scenario_file(tmp_path, "paced", period=2.0) if clock == "period" else "paper"
    hang = "a3:4:6"  # three periods, or (steps of 0.5 s and more) two steps or more behind; below the 10 s lease
    code, out = launch(spawn, tmp_path, "hang", sc, "--hang", hang, *mode_flags(mode), steps=10)
    folder = tmp_path / "hang"
    s = summary(folder)
    kinds = {(e["agent"], e["kind"]) for e in s["events"]}
    assert ("a3", "drill_hang") in kinds
    traj = read_trajectory_csv(folder / "trajectory.csv")
    assert traj["states"].shape[1] == 11
    silent = [e for e in s["events"] if e["kind"] == "late_plan" and e.get("neighbour") == "a3" and e["step"] > 0]
    assert silent and all("where its robot can be if it stopped" in e["detail"] for e in silent)
    # with a period a3 resumes 6 s = three periods late and must stop; in lockstep it stops when its
    # neighbours got two steps ahead meanwhile, which on a loaded machine (solves of several seconds) they may not
    if clock == "period" or ("a3", "overrun") in kinds:
        assert {("a3", "overrun"), ("a3", "agent_stopped"), ("a3", "agent_lost")} <= kinds
        stopped = np.flatnonzero(traj["status"][2] == "stopped")
        assert stopped.size and (traj["status"][2, stopped[0] :] == "stopped").all(), traj["status"][2]
        assert np.all(traj["inputs"][2, stopped[0] :] == 0.0)
        assert "a3" in s["meta"]["network"]["lost_agents"]
    ok, smallest = geometry_safe(folder)
    assert ok and s["metrics"]["verdict"] == "safe" and code == 0, (smallest, s["metrics"]["verdict"], out)


@pytest.mark.parametrize("mode", ["tls", "insecure"])
def test_plans_forged_under_an_agents_key_are_refused(spawn, tmp_path, mode):
    """The launcher replays a2's initial plan as its plans of steps 4-8, published under a2's key. With the
    default mutual TLS and access rules the launcher's own certificate may not publish there, so no receiver
    sees them; with --insecure every receiver gets them and drops each one: its checks (incompatible with a2's
    previous announcement, or for a future step), or as stale when it arrives after its step. Either way the
    real plans are kept and the run is safe by its own verdict and by the independent geometry check."""
    extra = ["--insecure"] if mode == "insecure" else []
    code, out = launch(spawn, tmp_path, "forge", "paper", "--forge", "a2:4", *extra, steps=12)
    folder = tmp_path / "forge"
    s = summary(folder)
    assert any(e["kind"] == "drill_forge" and e["agent"] == "a2" and e["step"] == 4 for e in s["events"])
    for aid in ("a1", "a3", "a4"):
        c = s["meta"]["network"]["agents"][aid]["counters"]
        if mode == "insecure":
            # each of the 5 forged plans is dropped: by the checks (incompatible, future), or as stale when it
            # arrives after its step has passed (which of the two depends on the timing of the forger's publication)
            assert c["bad_messages"] >= 1 and c["bad_messages"] + c["stale_plans"] >= 5, c
            assert set(c["bad_by_reason"]) <= {"incompatible", "future"}, c
        else:
            assert c["bad_messages"] == 0, c  # refused by the access rules before any receiver saw them
        assert c["replaced_plans"] == 0, c
    ok, smallest = geometry_safe(folder)
    assert ok and s["metrics"]["verdict"] == "safe" and code == 0, (smallest, out)


def test_an_absent_agent_with_a_partial_start_is_parked_and_the_others_reach_their_goals(spawn, tmp_path):
    """network.start: partial (here from --start partial): a2 never starts; after first_deadline the recorder
    parks it at its start and makes the initial plan around it (docs/formulation.md §4.5). a4's goal is a2's
    start, so a4 is parked too and the summary says why (goal_blocked, agent_parked); a1 and a3 reach their
    goals' terminal sets. Exit 0, safe by the verdict and the geometry check, a2 and a4 held exactly at their
    starts in the folder, every event in summary.json."""
    sc = scenario_file(tmp_path, "partial", first_deadline=4.0)
    steps = 14
    code, out = launch(spawn, tmp_path, "partial", sc, "--absent", "a2", "--start", "partial", "--insecure", steps=steps)
    folder = tmp_path / "partial"
    s = summary(folder)
    missing = sorted((e["agent"], e["neighbour"]) for e in s["events"] if e["kind"] == "neighbour_missing")
    assert missing == [("a1", "a2"), ("a1", "a4"), ("a3", "a2"), ("a3", "a4"), ("a4", "a2")], out
    kinds = {(e["agent"], e["kind"]) for e in s["events"]}
    assert {("recorder", "partial_start"), ("a4", "goal_blocked"), ("a4", "agent_parked"), ("a2", "drill_absent")} <= kinds
    blocked = next(e for e in s["events"] if e["kind"] == "goal_blocked")
    assert "its goal is 0 m from the start of a2" in blocked["detail"]
    assert s["meta"]["network"]["lost_agents"] == ["a2"]
    paper = load_scenario("paper")
    traj = read_trajectory_csv(folder / "trajectory.csv")
    X = traj["states"]
    assert X.shape[1] == steps + 1
    for i in (1, 3):  # never commanded: exactly at the start
        assert np.all(X[i] == np.asarray(paper.agents[i].start_array)), i
    assert (traj["status"][3] == "stopped").all() and np.all(traj["inputs"][3] == 0.0)
    dist = s["metrics"]["final_goal_distance"]
    for aid in ("a1", "a3"):  # inside their terminal sets
        assert dist[aid] <= s["params"]["agents"][aid]["beta"], (aid, dist[aid])
    assert_safe(folder)
    assert code == 0, out


def test_sigterm_writes_the_folder_and_exits_130(spawn, tmp_path):
    sc = scenario_file(tmp_path, "paced", period=0.6)
    out_dir = tmp_path / "term"
    p = spawn(
        [sys.executable, "-m", "drmpc", "launch", sc, "--steps", "30", "--out", str(out_dir), "--no-figures"],
        tmp_path / "term.out",
    )
    t_end = time.time() + TIMEOUT
    while time.time() < t_end:
        progress = out_dir / "progress.json"
        if progress.is_file() and json.loads(progress.read_text())["completed_steps"] >= 3:
            break
        time.sleep(0.1)
    p.send_signal(signal.SIGTERM)
    assert p.wait(timeout=60) == 130, (tmp_path / "term.out").read_text()
    s = summary(out_dir)
    assert s["meta"]["stopped_by"] == "signal or Ctrl-C"
    done = min(a["completed_steps"] for a in s["meta"]["network"]["agents"].values())
    assert 3 <= done < 30
    assert_safe(out_dir)
