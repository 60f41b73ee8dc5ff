"""The distributed runtime over Zenoh on loopback: one process per agent, the simulator's results, faults.

Every process a test starts is in its own process group, killed (SIGKILL) when the test ends, pass or fail.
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

from builders import free_port_block  # noqa: E402
from drmpc.cli import main
from drmpc.log import read_trajectory_csv
from drmpc.run import run
from drmpc.scenario import load_scenario

zenoh = pytest.importorskip("zenoh", reason='the distributed runtime needs the zenoh extra: pip install "drmpc[zenoh]"')

from drmpc.exchange import ZenohBus, make_pki, write_configs  # noqa: E402
from drmpc.run import free_ports  # noqa: E402

LAUNCH_TIMEOUT = 240


@pytest.fixture
def spawn():
    """Start commands in their own process group; every group is killed at the end of the test."""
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


_SIM: dict[int, object] = {}


def sim(steps: int):
    if steps not in _SIM:
        _SIM[steps] = run(replace(load_scenario("paper"), steps=steps))
    return _SIM[steps]


def patient_paper(tmp_path: Path) -> str:
    """`paper` with deadlines long enough that no plan is late on a loaded test machine: the equivalence
    tests compare fault-free runs, and a plan late by CPU contention is a (correctly handled) fault. The
    network keys do not change what the agents compute."""
    doc = load_scenario("paper").to_dict()
    doc["network"] = {**doc["network"], "deadline": 10.0, "first_deadline": 60.0}
    path = tmp_path / "paper_patient.yaml"
    path.write_text(yaml.safe_dump(doc))
    return str(path)


def launch(
    spawn, tmp_path: Path, steps: int, *extra: str, name: str = "run", scenario: str = "paper"
) -> tuple[int, Path, dict]:
    out = tmp_path / name
    cmd = [sys.executable, "-m", "drmpc", "launch", scenario, "--steps", str(steps), "--out", str(out)]
    cmd += ["--no-figures", "--logs", str(tmp_path / f"{name}-logs"), *extra]
    t0 = time.perf_counter()
    p = spawn(cmd, tmp_path / f"{name}.out")
    code = p.wait(timeout=LAUNCH_TIMEOUT)
    text = (tmp_path / f"{name}.out").read_text()
    assert (out / "summary.json").is_file(), text
    summary = json.loads((out / "summary.json").read_text())
    summary["_wall_s"] = time.perf_counter() - t0
    summary["_out"] = text
    return code, out, summary


def max_diff(out: Path, steps: int) -> float:
    traj = read_trajectory_csv(out / "trajectory.csv")
    ref = sim(steps)
    assert traj["states"].shape == ref.states.shape
    assert (traj["status"] == ref.status).all()
    return float(max(np.max(np.abs(traj["states"] - ref.states)), np.max(np.abs(traj["inputs"] - ref.inputs))))


@pytest.mark.slow
def test_launch_reproduces_the_simulator(spawn, tmp_path):
    code, out, summary = launch(spawn, tmp_path, 8, scenario=patient_paper(tmp_path))
    assert code == 0, summary["_out"]
    diff = max_diff(out, 8)
    print(f"launch vs run, 8 steps: max |diff| = {diff:.3g}; launch took {summary['_wall_s']:.1f} s")
    assert diff <= 1e-9
    net = summary["meta"]["network"]
    assert net["bad_messages"] == 0 and net["lost_agents"] == [] and net["event_counts"] == {}
    assert all(a["completed_steps"] == 8 for a in net["agents"].values())
    assert net["recorder"]["plan_bytes"]["max"] == 539  # codec version 3: the hold point, an empty handshake
    for f in ("scenario.yaml", "trajectory.csv", "summary.json", "plans.csv"):
        assert (out / f).is_file()
    assert summary["metrics"]["verdict"] == "safe"


@pytest.mark.slow
def test_malformed_and_wrongly_signed_messages_are_dropped_and_counted(spawn, tmp_path):
    code, out, summary = launch(spawn, tmp_path, 6, "--inject-bad", "a3:2")
    assert code == 0, summary["_out"]
    net = summary["meta"]["network"]
    for aid in ("a1", "a2", "a4"):
        c = net["agents"][aid]["counters"]
        assert c["bad_messages"] == 11, c
        assert c["bad_by_reason"]["fingerprint"] == 1 and c["bad_by_reason"]["sender"] == 1
        assert {"magic", "version", "nonfinite", "shape", "step", "body", "commit"} <= set(c["bad_by_reason"])
    assert net["agents"]["a3"]["counters"]["bad_messages"] == 0
    assert net["event_counts"]["bad_message"] == 33
    # dropped, never used: the trajectories are still the simulator's
    assert max_diff(out, 6) <= 1e-9


@pytest.mark.slow
def test_a_killed_agent_is_recorded_and_the_others_go_on_safely(spawn, tmp_path):
    code, out, summary = launch(spawn, tmp_path, 20, "--kill", "a2:10")
    assert code == 0, summary["_out"]  # verdict safe
    net = summary["meta"]["network"]
    assert net["lost_agents"] == ["a2"]
    # it dies right after publishing its plan of step 10: its record of step 9 may still be in flight then
    done = net["agents"]["a2"]["completed_steps"]
    assert done in (9, 10)
    assert summary["meta"]["agent_exit_codes"]["a2"] == -signal.SIGKILL
    for aid in ("a1", "a3", "a4"):
        assert net["agents"][aid]["completed_steps"] == 20
        lost = [e for e in summary["events"] if e["kind"] == "neighbour_lost" and e["agent"] == aid]
        assert len(lost) == 1 and lost[0]["neighbour"] == "a2" and lost[0]["step"] in (10, 11)
    assert any(e["kind"] == "agent_lost" and e["agent"] == "a2" for e in summary["events"])
    m = summary["metrics"]
    assert m["verdict"] == "safe" and m["collisions"] == 0
    traj = read_trajectory_csv(out / "trajectory.csv")
    assert np.all(traj["states"][1, done + 1 :] == traj["states"][1, done])  # held where it was last recorded
    assert (traj["status"][1, done:] == "lost").all()


@pytest.mark.slow
def test_late_plans_use_grown_sets_and_the_team_resynchronises(spawn, tmp_path):
    code, out, summary = launch(spawn, tmp_path, 12, "--delay", "a2:3-5")
    assert code == 0, summary["_out"]
    ev = summary["events"]
    late = [e for e in ev if e["kind"] == "late_plan" and e.get("neighbour") == "a2"]
    # at step 3 a2's plan comes a whole deadline late: its neighbours use its step-2 plan shifted by the steps
    # missed, stage k taking the (larger) margin s(k + n) of that plan
    at3 = {e["agent"] for e in late if e["step"] == 3}
    assert len(at3) >= 2, late
    assert all(e["missed"] >= 1 and f"margin s(k + {e['missed']})" in e["detail"] for e in late)
    # silent: avoided as its shifted plan and its stop set together (docs/formulation.md §4.4); that makes its
    # neighbours fall back or brake, whose infeasible solves are slow (seconds on a loaded machine), so other
    # plans may miss a deadline after the delay too: when the team is back in step is timing, not asserted
    assert all("where its robot can be if it stopped" in e["detail"] for e in late)
    assert min(e["step"] for e in late) == 3
    assert summary["metrics"]["verdict"] == "safe" and summary["metrics"]["collisions"] == 0
    assert all(a["completed_steps"] == 12 for a in summary["meta"]["network"]["agents"].values())


@pytest.mark.slow
def test_recorder_and_agents_started_separately_as_on_several_machines(spawn, tmp_path):
    """drmpc record + one drmpc agent per robot, each with its own generated (plain TCP) config."""
    cfg = tmp_path / "cfg"
    # every listening port checked free (consecutive ports from one free one collided with an ephemeral port in CI)
    ids = load_scenario("paper").agent_ids
    write_configs(ids, cfg, run_id="multi", ports=free_ports(len(ids) + 1))
    out = tmp_path / "rec"
    common = ["--steps", "4", "--run", "multi"]
    scenario = patient_paper(tmp_path)
    rec = spawn(
        [
            sys.executable,
            "-m",
            "drmpc",
            "record",
            scenario,
            *common,
            "--zenoh",
            str(cfg / "recorder.json5"),
            "--out",
            str(out),
            "--no-figures",
        ],
        tmp_path / "recorder.out",
    )
    agents = [
        spawn(
            [sys.executable, "-m", "drmpc", "agent", scenario, "--id", a, *common, "--zenoh", str(cfg / f"{a}.json5")],
            tmp_path / f"{a}.out",
        )
        for a in ("a1", "a2", "a3", "a4")
    ]
    assert rec.wait(timeout=LAUNCH_TIMEOUT) == 0, (tmp_path / "recorder.out").read_text()
    for p in agents:
        assert p.wait(timeout=60) == 0
    assert max_diff(out, 4) <= 1e-9


def _json5(path: Path) -> dict:
    return json.loads("\n".join(line for line in path.read_text().splitlines() if not line.startswith("//")))


def test_access_control_refuses_an_agent_publishing_under_another_agents_key(tmp_path):
    """mTLS + ACL: the receivers drop what a2 publishes under a1's keys, whatever a2's own config says; a peer
    with a certificate from another CA cannot even connect; without the ACL the forgery would get through."""
    ids = load_scenario("paper").agent_ids
    ports = free_ports(len(ids) + 1)  # every listening port checked free
    write_configs(ids, tmp_path, run_id="acl", tls=True, ports=ports)
    ep = {n: f"tls/127.0.0.1:{ports[k]}" for k, n in enumerate(["recorder", *ids])}

    def received(victim_cfg: dict, attacker_cfg: dict) -> tuple[list[str], set[str]]:
        got: list[str] = []
        alive: set[str] = set()
        victim = ZenohBus("acl", victim_cfg, listen=[ep["recorder"]], connect=[])
        attacker = ZenohBus("acl", attacker_cfg, listen=[ep["a2"]], connect=[ep["recorder"]])
        try:
            victim.subscribe("agent/*/plan", lambda topic, payload: got.append(f"{topic}={payload.decode()}"))
            victim.watch_alive(lambda name, up: alive.add(name) if up else None)
            attacker.declare_alive("a2")
            attacker.declare_alive("a1")  # forged
            t_end = time.time() + 4.0  # connected once the victim sees a token (never, for a rogue peer)
            while not alive and time.time() < t_end:
                time.sleep(0.05)
            time.sleep(0.3)
            attacker.publish("agent/a2/plan", b"own")
            attacker.publish("agent/a1/plan", b"forged")
            attacker.publish("agent/a1/record", b"forged")
            time.sleep(1.0)
        finally:
            attacker.close()
            victim.close()
        return got, alive

    recorder = _json5(tmp_path / "recorder.json5")
    a2 = _json5(tmp_path / "a2.json5")
    a2.pop("access_control")  # the attacker controls its own configuration
    got, alive = received(recorder, a2)
    assert got == ["agent/a2/plan=own"]
    assert alive == {"a2"}
    # control: the same forgery reaches a receiver whose configuration has no access rules
    open_recorder = {k: v for k, v in recorder.items() if k != "access_control"}
    got, alive = received(open_recorder, a2)
    assert "agent/a1/plan=forged" in got and "a1" in alive
    # a certificate from another CA (even with the common name a2) gets nowhere
    files = make_pki(tmp_path / "rogue", {"a2": "127.0.0.1"})
    rogue = json.loads(json.dumps(a2))
    tls = rogue["transport"]["link"]["tls"]
    tls.update(
        root_ca_certificate=str(files["ca"]["cert"]),
        listen_private_key=str(files["a2"]["key"]),
        listen_certificate=str(files["a2"]["cert"]),
        connect_private_key=str(files["a2"]["key"]),
        connect_certificate=str(files["a2"]["cert"]),
    )
    got, alive = received(recorder, rogue)
    assert got == [] and alive == set()


@pytest.mark.slow
def test_launch_with_mutual_tls_and_access_control_reproduces_the_simulator(spawn, tmp_path):
    base = free_port_block(5)
    cfg = tmp_path / "tls"
    assert main(["zenoh-config", "paper", "--tls", "--out", str(cfg), "--run", "tlsrun", "--base-port", str(base)]) == 0
    code, out, summary = launch(
        spawn, tmp_path, 6, "--zenoh-dir", str(cfg), "--run", "tlsrun", scenario=patient_paper(tmp_path)
    )
    assert code == 0, summary["_out"]
    assert max_diff(out, 6) <= 1e-9


def test_commands_name_the_missing_extra(monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(sys.modules, "zenoh", None)
    for argv in (
        ["agent", "paper", "--id", "a1"],
        ["launch", "paper", "--out", str(tmp_path / "x")],
        ["record", "paper", "--run", "r"],
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert 'pip install "drmpc[zenoh]"' in err, err
    monkeypatch.setitem(sys.modules, "rosbags", None)  # the export's messages come from rosbags
    monkeypatch.setitem(sys.modules, "rosbags.typesys", None)
    assert main(["export", str(tmp_path), "--mcap", str(tmp_path / "x.mcap")]) == 2
    assert 'pip install "drmpc[mcap]"' in capsys.readouterr().err


def test_generated_configs_load_and_bad_inputs_are_clear(tmp_path, capsys):
    assert main(["zenoh-config", "paper", "--out", str(tmp_path), "--run", "r1", "--host", "a1:10.0.0.5"]) == 0
    for name in ("recorder", "a1", "a2", "a3", "a4"):
        zenoh.Config.from_file(str(tmp_path / f"{name}.json5"))
    a2 = _json5(tmp_path / "a2.json5")
    assert "tcp/10.0.0.5:7448" in a2["connect"]["endpoints"] and a2["scouting"]["multicast"]["enabled"] is False
    assert main(["agent", "paper", "--id", "zz", "--listen", "tcp/127.0.0.1:0"]) == 2
    assert "'zz' is not an agent" in capsys.readouterr().err
    assert main(["agent", "paper", "--id", "a1", "--zenoh", str(tmp_path / "missing.json5")]) == 2
    assert main(["launch", "paper", "--delay", "a9:1-2", "--out", str(tmp_path / "o")]) == 2


def test_record_needs_a_run_id_or_logs_to_rebuild_from(tmp_path, capsys):
    assert main(["record", "paper"]) == 2
    assert "record: --run is required" in capsys.readouterr().err
    assert main(["record", "--run", "r"]) == 2
    assert "record: name the scenario (or give --rebuild LOGS)" in capsys.readouterr().err
    assert main(["record", "--rebuild", str(tmp_path / "none"), "--out", str(tmp_path / "o")]) == 2
    assert "is not a folder of agent logs" in capsys.readouterr().err
    assert main(["record", "--rebuild", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "has no scenario.yaml; name the scenario" in capsys.readouterr().err
    assert main(["record", "paper", "--rebuild", str(tmp_path)]) == 2
    assert "give the run folder to write with --out" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
