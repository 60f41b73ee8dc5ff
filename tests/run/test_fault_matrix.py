"""The drill matrix of ``drmpc launch``: every drill on ``paper`` and ``swap``, with the default mutual TLS and with
``--insecure`` (short runs over Zenoh on loopback). Every drill ends with the documented exit code, a run folder
with every step up to the fault (or rebuilt from the agents' own records), every event the agents recorded in
summary.json, and - checked by the run's own verdict (by step index, between samples, and on the states aligned
by wall-clock time) and by an independent geometry check (:func:`drmpc.core.signed_distance` at the recorded
states and along each step's exact arc, :func:`drmpc.core.arc_poses`) - no collision and no d_min violation.

Drills that do not interfere share a launch (each on its own agent or at its own step), four launches per
scenario and mode (16 in all):

* ``absent``: ``--absent`` with the default ``network.start: all`` - exit 3, nobody moved;
* ``partial``: ``--absent --start partial`` - exit 0, the missing robot parked; the folder rebuilt from the
  agents' logs equals the recorder's (initial plan, parked robots, report, events, every step);
* ``faults``: ``--bad-record``, ``--inject-bad``, ``--delay``, ``--forge`` without credentials, ``--forge`` with
  another agent's certificate (its own process), ``--kill`` and, last, ``--kill-recorder`` - exit 3, the
  recorder's folder has every step up to its kill, the folder rebuilt from the agents' logs every step;
* ``hang``: ``--hang`` and then SIGTERM to the launcher - exit 130, the folder written with every step the
  agents recorded.

They cannot all share one launch: the absent agent stops the start (nobody moves), a partial start parks the
robots the others' goals need, the recorder's kill and SIGTERM each end the run their own way (exit 3 and 130),
and a hung agent must stay alone in its fault for its neighbours' braking to be the thing tested.

Exit codes: 0 safe, 1 unsafe, 2 a bad flag (refused before any process starts), 3 the distributed run failed
(the team did not come up: nobody moved; the recorder was killed: rebuild the folder), 130 interrupted.
Every process a test starts is in its own process group, killed when the test ends.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, replace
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

STEPS = 9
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


CASES = [("paper", "tls"), ("paper", "insecure"), ("swap", "tls"), ("swap", "insecure")]


@dataclass(frozen=True)
class Drills:
    """One scenario's drills, each on its own agent or at its own step (``faults``: one launch)."""

    absent: str  # never started (abort; partial start)
    bad: tuple[str, int]  # --bad-record
    inject: tuple[str, int]  # --inject-bad
    delay: tuple[str, str]  # --delay
    forge: tuple[str, int]  # --forge VICTIM:STEP (no credentials)
    forge_by: tuple[str, int, str]  # --forge VICTIM:STEP:BY (BY's own process and certificate)
    kill: tuple[str, int]  # --kill
    kill_recorder: int  # --kill-recorder, after the drills of the launcher's own process (the forgery)
    hang: tuple[str, int, float]  # --hang, then SIGTERM


DRILLS = {
    "paper": Drills(
        "a2", ("a1", 2), ("a4", 2), ("a3", "2-3"), ("a2", 3), ("a1", 4, "a4"), ("a2", 6), 5, ("a3", 3, 2.5)
    ),
    "swap": Drills(
        "right",
        ("left", 2),
        ("right", 2),
        ("left", "2-3"),
        ("left", 3),
        ("right", 4, "left"),
        ("right", 6),
        5,
        ("right", 3, 2.5),
    ),
}


def scene(tmp_path: Path, base: str, **network) -> str:
    return scenario_file(tmp_path, base, base, **network) if network or base != "paper" else base


def rebuild(tmp_path: Path, logs: Path, name: str = "rebuilt") -> Path:
    """``drmpc record --rebuild LOGS`` (in this process: no solve, the initial plan comes from the agents' logs)."""
    out = tmp_path / name
    assert main(["record", "--rebuild", str(logs), "--out", str(out), "--no-figures"]) == 0
    return out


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
        (["--forge", "a2:3:a2"], "'a2' must be the recorder or another agent"),
        (["--forge", "a2:3:zz"], "'zz' must be the recorder or another agent"),
        (["--forge", "a9:3"], "--forge: 'a9' is not an agent"),
        (["--run", "bad id!"], "--run: run id 'bad id!'"),
    ):
        logs = tmp_path / "logs"
        argv = ["launch", "paper", "--steps", str(STEPS), "--out", str(tmp_path / "o"), "--logs", str(logs), *flags]
        assert main(argv) == 2, flags
        assert message in capsys.readouterr().err, flags
        assert not logs.exists() and not (tmp_path / "o").exists()  # nothing was spawned, nothing written
    assert main(["agent", "paper", "--id", "a1", "--crash-at", "-5", "--listen", "tcp/127.0.0.1:0"]) == 2
    assert "--crash-at: the step must be >= 0" in capsys.readouterr().err
    assert main(["agent", "paper", "--id", "a1", "--forge-as", "a1:3", "--listen", "tcp/127.0.0.1:0"]) == 2
    assert "--forge-as: 'a1' is not another agent" in capsys.readouterr().err


@pytest.mark.parametrize(("base", "mode"), CASES)
def test_an_absent_agent_stops_the_start_and_nobody_moves(spawn, tmp_path, base, mode):
    absent = DRILLS[base].absent
    sc = scenario_file(tmp_path, "quick_start", base, first_deadline=4.0)
    code, out = launch(spawn, tmp_path, "absent", sc, "--absent", absent, *mode_flags(mode))
    assert code == 3, out
    assert f"{absent} not up within network.first_deadline = 4 s; nobody moved" in out
    assert not (tmp_path / "absent" / "trajectory.csv").exists()
    logs = tmp_path / "absent-logs"
    for aid in load_scenario(base).agent_ids:
        if aid == absent:
            assert not (logs / f"{aid}.log").exists()
            continue
        assert (logs / f"{aid}.records").stat().st_size == 0  # not one step
        assert f"the run does not start: {absent} not up" in (logs / f"{aid}.log").read_text()


#: the recorder's summary.json keys that only a live recorder has (the launcher's processes, the bus's statistics)
LIVE_ONLY = ("wall_s", "agent_exit_codes", "build_s", "records_from_agent_logs", "rebuilt_from")


def comparable(folder: Path) -> dict:
    s = summary(folder)
    for key in LIVE_ONLY:
        s["meta"].pop(key, None)
    for key in ("plan_bytes", "plan_latency_ms"):
        s["meta"]["network"]["recorder"].pop(key)
    return s


@pytest.mark.parametrize(("base", "mode"), CASES)
def test_a_partial_start_parks_the_absent_robot_and_the_rebuilt_folder_equals_the_recorders(
    spawn, tmp_path, base, mode
):
    """network.start: partial (--start partial): the absent robot is parked at its start and the initial plan is
    made around it (docs/formulation.md §4.4). paper without a2: a4's goal is a2's start, so a4 is parked too and
    the summary says why (goal_blocked, agent_parked); a1 and a3 reach their goals' terminal sets. swap without
    right: left's goal is right's start, so nobody moves. Exit 0, safe by the verdict and the geometry check, the
    parked robots held exactly at their starts, every event in summary.json; and ``drmpc record --rebuild`` of
    the agents' logs gives the recorder's folder: the same trajectory, plans, events, report, initial plan (with
    its parked robots) and network statistics, only the live recorder's own (its processes, the bus) apart."""
    absent = DRILLS[base].absent
    sc = scenario_file(tmp_path, "partial", base, first_deadline=4.0)
    steps = 14 if base == "paper" else 4
    extra = ["--absent", absent, "--start", "partial", *mode_flags(mode)]
    code, out = launch(spawn, tmp_path, "partial", sc, *extra, steps=steps)
    folder, logs = tmp_path / "partial", tmp_path / "partial-logs"
    s = summary(folder)
    ids = list(load_scenario(base).agent_ids)
    parked = {"paper": {"a2", "a4"}, "swap": {"left", "right"}}[base]
    blocked = next(iter(parked - {absent}))
    missing = sorted((e["agent"], e["neighbour"]) for e in s["events"] if e["kind"] == "neighbour_missing")
    assert missing == sorted((a, b) for a in ids if a != absent for b in parked if b != a), out
    kinds = {(e["agent"], e["kind"]) for e in s["events"]}
    assert {("recorder", "partial_start"), (blocked, "goal_blocked"), (blocked, "agent_parked")} <= kinds
    assert (absent, "drill_absent") in kinds
    why = next(e for e in s["events"] if e["kind"] == "goal_blocked")["detail"]
    assert f"start of {absent}, which is parked there" in why and why.startswith(f"{blocked} does not start")
    assert s["meta"]["network"]["lost_agents"] == [absent]
    assert f"parked {sorted(parked)}" in s["meta"]["initial_plan"]["status"]
    paper = load_scenario(base)
    traj = read_trajectory_csv(folder / "trajectory.csv")
    X = traj["states"]
    assert X.shape[1] == steps + 1
    for i in [ids.index(a) for a in parked]:  # never commanded: exactly at the start
        assert np.all(X[i] == np.asarray(paper.agents[i].start_array)), i
    b = ids.index(blocked)
    assert (traj["status"][b] == "stopped").all() and np.all(traj["inputs"][b] == 0.0)
    for aid in set(ids) - parked:  # inside their terminal sets
        assert s["metrics"]["final_goal_distance"][aid] <= s["params"]["agents"][aid]["beta"], aid
    assert_every_step(folder, steps, {absent: 0})
    assert_events_complete(folder, logs)
    assert_safe(folder)
    assert code == 0, out
    rebuilt = rebuild(tmp_path, logs)
    assert summary(rebuilt)["meta"]["rebuilt_from"] == str(logs)
    assert comparable(rebuilt) == comparable(folder)
    for name in ("trajectory.csv", "plans.csv", "scenario.yaml"):
        assert (rebuilt / name).read_bytes() == (folder / name).read_bytes(), name


@pytest.mark.parametrize(("base", "mode"), CASES)
def test_bad_records_malformed_late_and_forged_plans_a_killed_agent_and_a_killed_recorder(spawn, tmp_path, base, mode):
    """One launch, seven drills: agent B publishes a record of step 2 with wrong shapes (the recorder drops it with a
    reason and keeps the real one); agent I publishes one malformed plan of each kind at step 2 (every receiver
    drops each); agent D's plans of steps 2-3 go out two deadlines late (its neighbours use its shifted plan); a
    process with no credentials publishes replays of agent F's initial plan as F's plans of steps 3-7 (under mutual
    TLS it connects to nobody; with --insecure every receiver drops each: its checks, or as stale, and none
    replaces a real plan); agent G's own process publishes replays under agent V's key at step 4 (with access
    rules its certificate may not: every receiver's Zenoh refuses them, counted from its log; with --insecure the
    receivers' checks drop them); the recorder is killed at step 5 (exit 3: its folder holds every step up to
    there, the agents go on); agent K's process is killed (SIGKILL) at step 6 (the others avoid the set it can
    reach). The folder rebuilt from the agents' logs has every step, every agent's records up to its fault, every
    recorded event and every drill, and is safe. Until the first drill that changes what anybody does (the late
    plans, step 2) the run is the simulator's, bit for bit (paper)."""
    d = DRILLS[base]
    (bad, at_bad), (inj, at_inj), (late, late_steps) = d.bad, d.inject, d.delay
    (forged, at_forge), (victim, at_by, by), (killed, at_kill) = d.forge, d.forge_by, d.kill
    extra = ["--bad-record", f"{bad}:{at_bad}", "--inject-bad", f"{inj}:{at_inj}", "--delay", f"{late}:{late_steps}"]
    extra += ["--forge", f"{forged}:{at_forge}", "--forge", f"{victim}:{at_by}:{by}", "--kill", f"{killed}:{at_kill}"]
    extra += ["--kill-recorder", str(d.kill_recorder)]
    code, out = launch(spawn, tmp_path, "drills", scene(tmp_path, base), *extra, *mode_flags(mode))
    assert code == 3, out
    assert f"the recorder was killed at step {d.kill_recorder}" in out
    folder, logs = tmp_path / "drills", tmp_path / "drills-logs"
    progress = json.loads((folder / "progress.json").read_text())
    assert progress["completed_steps"] >= d.kill_recorder, progress["completed_steps"]
    assert read_trajectory_csv(folder / "trajectory.csv")["states"].shape[1] == progress["completed_steps"] + 1
    assert not (folder / "summary.json").exists()
    rec = [e for e in progress["events"] if e["kind"] == "bad_record"]  # the recorder's own drops, up to its kill
    assert len(rec) == 1 and (rec[0]["agent"], rec[0]["step"], rec[0]["reason"]) == (bad, at_bad, "content"), rec
    assert progress["bad_records"] == {"content": 1}
    rebuilt = rebuild(tmp_path, logs)
    s = summary(rebuilt)
    ev = s["events"]
    net = s["meta"]["network"]
    kinds = {(e["agent"], e["kind"]) for e in ev}
    assert {(bad, "injected_bad_record"), (inj, "injected_bad"), (late, "delayed_plan")} <= kinds
    assert {(forged, "drill_forge"), (by, "drill_forge"), ("recorder", "drill_recorder_killed")} <= kinds
    assert any(e["kind"] == "late_plan" and e.get("neighbour") == late and e["step"] in (2, 3) for e in ev), ev
    nocred = next(e for e in ev if e["kind"] == "drill_forge" and e["agent"] == forged)["detail"]
    peers = int(re.search(r"connected to (\d+) of", nocred).group(1))
    assert peers == 0 if mode == "tls" else peers >= 1, nocred  # no certificate: no connection under TLS
    assert killed in net["lost_agents"] and (killed, "agent_lost") in kinds
    honest = [a for a in net["agents"] if a not in (by, killed)]
    for aid in honest:
        c = net["agents"][aid]["counters"]
        assert c["replaced_plans"] == 0, (aid, c)  # no forgery ever replaced a real plan
        drops = [e for e in ev if e["kind"] == "bad_message" and e["agent"] == aid]
        if aid != inj:  # the malformed plans: every one dropped
            assert sum(e.get("topic") == f"agent/{inj}/plan" for e in drops) >= 10, (aid, drops)
        # everything else dropped: forged plans (--insecure), or - when a receiver missed the plans of a sender
        # that braked in between - an honest plan its check cannot tie to the older plan it has (treated as late)
        others = [e for e in drops if e.get("topic") != f"agent/{inj}/plan"]
        assert all(e["reason"] in ("incompatible", "future") for e in others), (aid, others)
        if mode == "tls":
            assert all(e["reason"] == "incompatible" for e in others), (aid, others)
    if mode == "tls":  # another agent's certificate under the victim's key: refused by every receiver's Zenoh
        refused = net["access_refused"]
        for aid in [a for a in net["agents"] if a != by]:
            assert refused[aid]["by"].get(f"{by} put agent/{victim}/plan", 0) >= 1, (aid, refused)
        assert any(e["kind"] == "access_refused" for e in ev)
    else:
        assert "access_refused" not in net
    if base == "paper" and not any(e["kind"] == "solve_budget" and e["step"] < 2 for e in ev):
        same_as_simulator(rebuilt, 2, base)
    assert_every_step(rebuilt, STEPS, {killed: at_kill})
    assert_events_complete(rebuilt, logs)
    assert_safe(rebuilt)


@pytest.mark.parametrize(("base", "mode"), CASES)
def test_a_hung_agent_stops_its_robot_and_sigterm_writes_the_folder(spawn, tmp_path, base, mode):
    """SIGSTOP agent H at step 3 for 2.5 s (lockstep, 0.5 s deadlines; its Zenoh token stays, the lease is 10 s):
    its neighbours avoid, from the first missed deadline on, both its last plan shifted and where its robot can be
    if it stopped (docs/formulation.md §4.4), and brake when their plan enters that (docs/theory.md, "A peer that
    hangs"). When it resumes with its neighbours two steps ahead it stops its robot for the rest of the run and
    leaves the team (on a loaded machine they may not be two steps ahead; then it goes on). Then SIGTERM to the
    launcher: exit 130, the folder written with every step the agents recorded (the agents are stopped first,
    their own records merged), every event, and safe by the verdict (time-aligned too: H's late steps are compared
    with where the others were at that time) and by the independent geometry check."""
    hung, at, seconds = DRILLS[base].hang
    # long enough that the SIGTERM, sent once the team is 3 steps past the hang, comes before the end even on an
    # idle machine (in CI, idle, both swap cases once ran all 30 steps before it: two robots in lockstep are fast)
    steps = 200
    out_dir, logs = tmp_path / "hang", tmp_path / "hang-logs"
    cmd = ["launch", scene(tmp_path, base), "--steps", str(steps), "--out", str(out_dir), "--no-figures"]
    cmd += ["--logs", str(logs), "--hang", f"{hung}:{at}:{seconds:g}", *mode_flags(mode)]
    p = spawn([sys.executable, "-m", "drmpc", *cmd], tmp_path / "hang.out")
    t_end = time.time() + TIMEOUT
    while time.time() < t_end and p.poll() is None:  # past the hang: H recorded again, or was lost
        progress = out_dir / "progress.json"
        if progress.is_file() and json.loads(progress.read_text())["completed_steps"] >= at + 3:
            break
        time.sleep(0.05)
    p.send_signal(signal.SIGTERM)
    assert p.wait(timeout=60) == 130, (tmp_path / "hang.out").read_text()
    s = summary(out_dir)
    assert s["meta"]["stopped_by"] == "signal or Ctrl-C"
    agents = s["meta"]["network"]["agents"]
    done = {a: v["completed_steps"] for a, v in agents.items()}
    # the others went on past the hang; H recorded every step up to it (and, stopped, more until the SIGTERM).
    # The SIGTERM stops the agents one after another, so the last one may first see all its neighbours go at once:
    # it then stops its robot (the documented rule, an agent_stopped event past the hang) and records its stopped
    # steps to the end (seen in CI: a2 stopped at step 7 and recorded all 200)
    stopped_at = {e["agent"]: e["step"] for e in s["events"] if e["kind"] == "agent_stopped"}

    def went_on(a: str) -> bool:
        return at + 3 <= done[a] < steps or (done[a] == steps and stopped_at.get(a, -1) >= at + 3)

    assert all(went_on(a) for a in agents if a != hung) and done[hung] >= at, (done, stopped_at)
    kinds = {(e["agent"], e["kind"]) for e in s["events"]}
    assert (hung, "drill_hang") in kinds
    silent = [e for e in s["events"] if e["kind"] == "late_plan" and e.get("neighbour") == hung and e["step"] > 0]
    assert silent and all("where its robot can be if it stopped" in e["detail"] for e in silent)
    if (hung, "overrun") in kinds:  # it resumed behind the team: stopped, zero input, lost
        h = list(load_scenario(base).agent_ids).index(hung)
        traj = read_trajectory_csv(out_dir / "trajectory.csv")
        assert {(hung, "agent_stopped"), (hung, "agent_lost")} <= kinds
        stopped = np.flatnonzero(traj["status"][h] == "stopped")
        assert stopped.size and (traj["status"][h, stopped[0] : done[hung]] == "stopped").all(), traj["status"][h]
        assert np.all(traj["inputs"][h, stopped[0] : done[hung]] == 0.0)
        assert hung in s["meta"]["network"]["lost_agents"]
        assert s["metrics"]["time_aligned"]["max_skew_s"] >= 1.0, s["metrics"]["time_aligned"]  # its late steps
    assert_every_step(out_dir, steps, done)
    assert_events_complete(out_dir, logs)
    assert_safe(out_dir)
