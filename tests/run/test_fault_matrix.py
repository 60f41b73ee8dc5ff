"""The drills of ``drmpc launch`` on ``paper`` and ``swap`` (short runs over Zenoh on loopback, with the default
mutual TLS and with ``--insecure``): every drill ends with the documented exit code, a run folder with every
step up to the fault (or rebuilt from the agents' own records), every event the agents recorded in
summary.json, and - checked by the run's own verdict (by step index, between samples, and on the states
aligned by wall-clock time) and by an independent geometry check (:func:`drmpc.core.signed_distance` at the
recorded states and along each step's exact arc, :func:`drmpc.core.arc_poses`) - no collision and no d_min
violation.

The matrix: the drills whose outcome is an event of one agent (a malformed record, a forged plan, a killed
agent) run together in one launch per scenario and transport mode (paper and swap, TLS and --insecure: four
launches); the hang drill runs on paper (paced, --insecure) and on swap (lockstep, TLS); the killed recorder,
the absent agent, the partial start and SIGTERM once each.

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
from drmpc.core import arc_poses, signed_distance
from drmpc.exchange import RECORD, decode_tree
from drmpc.log import read_trajectory_csv
from drmpc.run import run
from drmpc.run.distributed import read_records
from drmpc.scenario import load_scenario

zenoh = pytest.importorskip("zenoh", reason='the distributed runtime needs the zenoh extra: pip install "drmpc[zenoh]"')

pytestmark = pytest.mark.slow

STEPS = 8
TIMEOUT = 180
#: between-samples check of the test: sub-samples per step along the exact arc (plus the blend of what it misses)
SUBSTEPS = 6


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


def scenario_file(tmp_path: Path, name: str, base: str = "paper", **network) -> str:
    doc = load_scenario(base).to_dict()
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


def geometry_safe(folder: Path, substeps: int = SUBSTEPS) -> tuple[bool, float]:
    """Independent check of the recorded motion: every pair of bodies and every body-obstacle pair at least d_min
    apart (signed_distance, not the run's metrics) at every recorded state and at ``substeps`` points of each
    step's motion (the exact arc of the applied input plus the linear blend of what it does not explain, the
    model of docs/formulation.md §8). Returns (safe, smallest distance)."""
    sc = load_scenario(str(folder / "scenario.yaml"))
    traj = read_trajectory_csv(folder / "trajectory.csv")
    X, U = traj["states"], np.nan_to_num(traj["inputs"])
    A, T1 = X.shape[0], X.shape[1]
    obstacles = [o.polytope for o in sc.obstacles]
    f = np.arange(substeps + 1) / substeps
    poses = np.repeat(X[:, :, None, :], substeps + 1, axis=2)  # (A, T1, S+1, 3); the last instant alone
    for i in range(A):
        for t in range(T1 - 1):
            arc = arc_poses(X[i, t], U[i, t], sc.agents[i].robot.offset, sc.dt, f)
            poses[i, t] = arc + f[:, None] * (X[i, t + 1] - arc[-1])
    smallest = np.inf
    for t in range(T1):
        for q in range(substeps + 1 if t < T1 - 1 else 1):
            P = poses[:, t, q]
            bodies = [sc.agents[i].body.transform(P[i, :2], float(P[i, 2])) for i in range(A)]
            for i in range(A):
                for j in range(i + 1, A):
                    smallest = min(smallest, signed_distance(bodies[i], bodies[j]))
                for ob in obstacles:
                    smallest = min(smallest, signed_distance(bodies[i], ob))
    return bool(smallest >= sc.controller.d_min), float(smallest)


def assert_safe(folder: Path) -> None:
    """The run's verdict (by step index, between samples, time-aligned) and the independent geometry check."""
    s = summary(folder)
    m = s["metrics"]
    ok, smallest = geometry_safe(folder)
    assert m["verdict"] == "safe" and m["collisions"] == 0 and m["safe_distance_violations"] == 0, m
    assert not any(m["safety_events"]["continuous"].values()), m["safety_events"]  # also no "possible" ones
    ta = m["time_aligned"]
    assert ta["checked"] and ta["verdict"] == "safe" and ta["collisions"] == ta["d_min_violations"] == 0, ta
    assert ok, f"smallest distance {smallest:.4g} m"


def assert_events_complete(folder: Path, logs: Path) -> None:
    """Every event in the agents' own record files is in summary.json (same agent, step, kind, detail)."""
    sc = load_scenario(str(logs / "scenario.yaml"))
    have = {(e["agent"], e["step"], e["kind"], e.get("detail")) for e in summary(folder)["events"]}
    for a in sc.agent_ids:
        path = logs / f"{a}.records"
        if not path.is_file():
            continue
        for payload in read_records(path):
            tree, _ = decode_tree(payload, sc.fingerprint(), RECORD)
            for e in tree.get("events", []):
                assert (e["agent"], e["step"], e["kind"], e.get("detail")) in have, e


def assert_every_step(folder: Path, steps: int, upto: dict[str, int] | None = None) -> None:
    """The folder has states 0..steps and, per agent, its own records at least up to ``upto[id]`` (a fault)."""
    s = summary(folder)
    traj = read_trajectory_csv(folder / "trajectory.csv")
    assert traj["states"].shape[1] == steps + 1
    for aid, a in s["meta"]["network"]["agents"].items():
        assert a["completed_steps"] >= (upto or {}).get(aid, steps), (aid, a["completed_steps"])


_REFS: dict[str, object] = {}


def same_as_simulator(folder: Path, steps: int = STEPS, base: str = "paper") -> None:
    """States 0..steps and statuses 0..steps-1 equal ``drmpc run`` of ``base`` (same seed) to 1e-9 (one
    simulator run of STEPS steps per scenario, shared by the tests: a run's first steps do not depend on its
    length)."""
    if base not in _REFS:
        _REFS[base] = run(replace(load_scenario(base), steps=STEPS))
    ref = _REFS[base]
    traj = read_trajectory_csv(folder / "trajectory.csv")
    assert np.max(np.abs(traj["states"][:, : steps + 1] - ref.states[:, : steps + 1])) <= 1e-9
    assert (traj["status"][:, :steps] == ref.status[:, :steps]).all()


def test_bad_drill_values_are_refused_before_any_process_starts(tmp_path, capsys):
    for flags, message in (
        (["--delay", "a2:5-3"], "expected an increasing range"),
        (["--kill", "a2:-5"], "the step must be >= 0"),
        (["--inject-bad", "a1:x"], "expected a step number"),
        (["--bad-record", "a1:99"], f"below the run's {STEPS} steps"),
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


@pytest.mark.parametrize("mode", ["tls"])
def test_a_killed_recorder_leaves_the_steps_so_far_and_the_folder_is_rebuilt(spawn, tmp_path, mode):
    code, out = launch(spawn, tmp_path, "krec", "paper", "--kill-recorder", "5", *mode_flags(mode))
    assert code == 3, out
    assert "the recorder was killed at step 5" in out
    folder, logs = tmp_path / "krec", tmp_path / "krec-logs"
    done = json.loads((folder / "progress.json").read_text())["completed_steps"]
    assert done >= 5, done
    partial = read_trajectory_csv(folder / "trajectory.csv")
    assert partial["states"].shape[1] == done + 1
    same_as_simulator(folder, done)  # every step up to the fault, as the simulator has it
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
    assert_every_step(rebuilt, STEPS)
    assert_events_complete(rebuilt, logs)
    assert_safe(rebuilt)


@pytest.mark.parametrize(
    ("base", "clock", "mode", "hung"), [("paper", "period", "insecure", "a3"), ("swap", "lockstep", "tls", "right")]
)
def test_a_hung_agent_stops_its_robot_and_leaves_the_team(spawn, tmp_path, base, clock, mode, hung):
    """SIGSTOP an agent at step 4 for 6 s on paper with a 2 s period, or for 4 s on swap in lockstep with 0.5 s
    deadlines (its Zenoh token stays, the lease is 10 s): its neighbours avoid, from the first missed deadline
    on, both its last plan shifted and where its robot can be if it stopped (docs/formulation.md §4.4), and
    brake when their shifted plan enters that (docs/theory.md, "A peer that hangs"). When it resumes it is
    behind schedule (more than a period, or its neighbours already two steps ahead), stops its robot for the
    rest of the run and leaves the team; the folder has every step (its steps from its own records), every
    event, and is safe by its verdict (time-aligned too: its late steps are compared with where the others
    were at that time) and by the independent geometry check. (The period leaves room for the deadline plus an
    infeasible solve, about 1 s on a loaded machine: with less the neighbours overrun too and stop, which is
    safe but another drill.)"""
    sc = scenario_file(tmp_path, "paced", base, period=2.0) if clock == "period" else base
    steps = 8
    hang = f"{hung}:4:6" if clock == "period" else f"{hung}:4:4"  # 3 periods; or >= 2 steps of 0.5 s deadlines
    code, out = launch(spawn, tmp_path, "hang", sc, "--hang", hang, *mode_flags(mode), steps=steps)
    assert code == 0, out
    folder = tmp_path / "hang"
    s = summary(folder)
    kinds = {(e["agent"], e["kind"]) for e in s["events"]}
    assert (hung, "drill_hang") in kinds
    traj = read_trajectory_csv(folder / "trajectory.csv")
    silent = [e for e in s["events"] if e["kind"] == "late_plan" and e.get("neighbour") == hung and e["step"] > 0]
    assert silent and all("where its robot can be if it stopped" in e["detail"] for e in silent)
    # with a period it resumes 6 s = three periods late and must stop; in lockstep it stops when its
    # neighbours got two steps ahead meanwhile, which on a loaded machine (solves of several seconds) they may not
    h = list(load_scenario(base).agent_ids).index(hung)
    if clock == "period" or (hung, "overrun") in kinds:
        assert {(hung, "overrun"), (hung, "agent_stopped"), (hung, "agent_lost")} <= kinds
        stopped = np.flatnonzero(traj["status"][h] == "stopped")
        assert stopped.size and (traj["status"][h, stopped[0] :] == "stopped").all(), traj["status"][h]
        assert np.all(traj["inputs"][h, stopped[0] :] == 0.0)
        assert hung in s["meta"]["network"]["lost_agents"]
    if clock == "period":  # its late steps happened seconds after the others' steps of the same index
        assert s["metrics"]["time_aligned"]["max_skew_s"] >= 2.0, s["metrics"]["time_aligned"]  # > a period
    assert_every_step(folder, steps)
    assert_events_complete(folder, tmp_path / "hang-logs")
    assert_safe(folder)


#: per scenario: (bad record, forge, kill) drills of one launch, as (agent, step)
DRILLS = {"paper": (("a1", 2), ("a3", 3), ("a2", 5)), "swap": (("left", 2), ("right", 3), ("right", 5))}


@pytest.mark.parametrize(
    ("base", "mode"), [("paper", "tls"), ("paper", "insecure"), ("swap", "tls"), ("swap", "insecure")]
)
def test_a_bad_record_forged_plans_and_a_killed_agent_in_one_run(spawn, tmp_path, base, mode):
    """One launch, three drills: agent B publishes a record of step 2 with wrong shapes (the recorder drops it
    with a reason and keeps the real one); this process publishes replays of agent F's initial plan as F's plans
    of steps 3-7 under F's key (with the default mutual TLS and access rules its own certificate may not publish
    there, so no receiver sees them; with --insecure every receiver drops each one: its checks, or as stale when
    it arrives after its step, and none replaces a real plan); agent K's process is killed (SIGKILL) at step 5
    (held in the folder from its last record; the others avoid the set it can reach). Until the first drill that
    can change what anybody does (the forgery, step 3) the run is the simulator's, bit for bit (paper); the folder has
    every step, every agent's records up to its fault, every recorded event, and is safe."""
    (bad, at_bad), (forged, at_forge), (killed, at_kill) = DRILLS[base]
    sc = base if base == "paper" else scenario_file(tmp_path, base, base)
    extra = ["--bad-record", f"{bad}:{at_bad}", "--forge", f"{forged}:{at_forge}", "--kill", f"{killed}:{at_kill}"]
    code, out = launch(spawn, tmp_path, "drills", sc, *extra, *mode_flags(mode))
    assert code == 0, out
    folder, logs = tmp_path / "drills", tmp_path / "drills-logs"
    s = summary(folder)
    ev = s["events"]
    rec = [e for e in ev if e["kind"] == "bad_record"]
    assert len(rec) == 1 and (rec[0]["agent"], rec[0]["step"], rec[0]["reason"]) == (bad, at_bad, "content"), rec
    assert any(e["kind"] == "injected_bad_record" and e["agent"] == bad for e in ev)
    assert s["meta"]["network"]["recorder"]["bad_records"] == {"content": 1}
    assert any(e["kind"] == "drill_forge" and e["agent"] == forged and e["step"] == at_forge for e in ev)
    assert killed in s["meta"]["network"]["lost_agents"]
    assert any(e["kind"] == "agent_lost" and e["agent"] == killed for e in ev)
    agents = s["meta"]["network"]["agents"]
    for aid, a in agents.items():
        if aid == forged:
            continue
        c = a["counters"]
        assert c["replaced_plans"] == 0, (aid, c)
        if mode == "tls":
            assert c["bad_messages"] == 0, (aid, c)  # refused by the access rules before any receiver saw them
        else:
            assert set(c["bad_by_reason"]) <= {"incompatible", "future"}, (aid, c)
    if mode == "insecure":
        # the forged plans are dropped by some receiver's checks or as stale - or, where the forged agent is a
        # receiver's only neighbour (swap), their headers (steps ahead of it) make that receiver stop its robot
        # by the lockstep overrun rule before it reads them: safe, but a denial of service without TLS
        total = sum(
            a["counters"]["bad_messages"] + a["counters"]["stale_plans"] for k, a in agents.items() if k != forged
        )
        overrun = any(e["kind"] == "overrun" and e["agent"] != forged for e in ev)
        assert total >= 1 or overrun, agents
    # until the forgery the run is the simulator's, unless a solve hit the solve budget (timing); on paper only
    # (swap's simulator costs a build of its N = 36 solvers, and its 160 ms budget is often hit under load)
    if base == "paper" and not any(e["kind"] == "solve_budget" and e["step"] < at_forge for e in ev):
        same_as_simulator(folder, at_forge, base)
    assert_every_step(folder, STEPS, {killed: at_kill})
    assert_events_complete(folder, logs)
    assert_safe(folder)


def test_an_absent_agent_with_a_partial_start_is_parked_and_the_others_reach_their_goals(spawn, tmp_path):
    """network.start: partial (here from --start partial): a2 never starts; after first_deadline the recorder
    parks it at its start and makes the initial plan around it (docs/formulation.md §4.4). a4's goal is a2's
    start, so a4 is parked too and the summary says why (goal_blocked, agent_parked); a1 and a3 reach their
    goals' terminal sets. Exit 0, safe by the verdict and the geometry check, a2 and a4 held exactly at their
    starts in the folder, every event in summary.json."""
    sc = scenario_file(tmp_path, "partial", first_deadline=4.0)
    steps = 14
    code, out = launch(
        spawn, tmp_path, "partial", sc, "--absent", "a2", "--start", "partial", "--insecure", steps=steps
    )
    folder = tmp_path / "partial"
    s = summary(folder)
    missing = sorted((e["agent"], e["neighbour"]) for e in s["events"] if e["kind"] == "neighbour_missing")
    assert missing == [("a1", "a2"), ("a1", "a4"), ("a3", "a2"), ("a3", "a4"), ("a4", "a2")], out
    kinds = {(e["agent"], e["kind"]) for e in s["events"]}
    assert {
        ("recorder", "partial_start"),
        ("a4", "goal_blocked"),
        ("a4", "agent_parked"),
        ("a2", "drill_absent"),
    } <= kinds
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
    assert_every_step(folder, steps, {"a2": 0})
    assert_events_complete(folder, tmp_path / "partial-logs")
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
