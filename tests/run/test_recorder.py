"""The recorder trusts nothing it receives and loses nothing it kept: validated records (shape, step range,
sender), first valid record per (agent, step) kept, the run folder rewritten after every completed step, the
agents' own record files rebuilt into the same log, and the start barrier that waits for the whole team."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from drmpc.errors import RuntimeFailure
from drmpc.exchange import INITIAL, RECORD, MemoryHub, decode_tree, encode_tree, initial_topic
from drmpc.log import read_trajectory_csv
from drmpc.report import save_run
from drmpc.run import AgentNode, Recorder, prepare_initial, run
from drmpc.run.distributed import append_record, read_records, rebuild_log, record_log_path
from drmpc.scenario import NetworkSpec, load_scenario

STEPS = 4


@pytest.fixture(scope="module")
def case():
    sc = replace(load_scenario("paper"), steps=STEPS)
    return sc, prepare_initial(sc), run(sc)


def record(sc, ref, i: int, t: int, **change) -> dict:
    """Agent i's record of step t as the simulator computed it."""
    return {
        "step": t,
        "x": ref.states[i, t],
        "u": ref.inputs[i, t],
        "w": ref.disturbance[i, t],
        "x_next": ref.states[i, t + 1],
        "X": ref.plans[i, t],
        "status": str(ref.status[i, t]),
        "detail": "",
        "solve_ms": float(ref.solve_ms[i, t]),
        "iterations": int(ref.iterations[i, t]),
        "cost": 0.0,
        "wait_ms": 0.0,
        "step_ms": 1.0,
        "plan_bytes": 0,
        "events": [],
        "counters": {},
        "done": False,
        **change,
    }


def final(sc, ref, i: int) -> dict:
    x = ref.states[i, STEPS]
    return {"step": STEPS, "x": x, "done": True, "events": [], "counters": {}}


def message(sc, sender: str, step: int, tree: dict) -> bytes:
    return encode_tree(RECORD, sc.fingerprint(), sender, step, tree)


def test_every_bad_record_is_dropped_with_a_reason_and_the_first_valid_one_is_kept(case, tmp_path):
    sc, prepared, ref = case
    rec = Recorder(sc, None, prepared, run_id="t")
    good = message(sc, "a1", 1, record(sc, ref, 0, 1))
    bad = {
        "shape": message(sc, "a1", 2, record(sc, ref, 0, 2, X=np.zeros((2, 2)))),
        "step range": message(sc, "a1", 7, record(sc, ref, 0, 1, step=7)),
        "step mismatch": message(sc, "a1", 2, record(sc, ref, 0, 3)),
        "non-finite": message(sc, "a1", 2, record(sc, ref, 0, 2, x_next=np.array([np.nan, 0.0, 0.0]))),
        "status": message(sc, "a1", 2, record(sc, ref, 0, 2, status="teleported")),
        "events": message(sc, "a1", 2, record(sc, ref, 0, 2, events=["not an event"])),
        "missing key": message(sc, "a1", 2, {k: v for k, v in record(sc, ref, 0, 2).items() if k != "u"}),
        "event step": message(sc, "a1", 2, record(sc, ref, 0, 2, events=[{"kind": "x", "step": "2"}])),
        "event nan": message(sc, "a1", 2, record(sc, ref, 0, 2, events=[{"kind": "x", "step": 2, "v": np.nan}])),
        "counters": message(sc, "a1", 2, record(sc, ref, 0, 2, counters={"bad_messages": 1.5})),
        "plan bytes": message(sc, "a1", 2, record(sc, ref, 0, 2, plan_bytes=np.inf)),
        "garbage": b"\x00\xff" * 40,
    }
    assert rec.add("a1", good)
    for name, payload in bad.items():
        assert not rec.add("a1", payload), name
    # under another agent's key, and a later record for the same step that would change it
    assert not rec.add("a2", good)
    later = message(sc, "a1", 1, record(sc, ref, 0, 1, u=np.array([0.5, 0.5])))
    assert not rec.add("a1", later)
    assert set(rec.records["a1"]) == {1}
    np.testing.assert_array_equal(rec.records["a1"][1]["u"], ref.inputs[0, 1])
    assert rec.bad == {"content": 11, "magic": 1, "sender": 1, "duplicate": 1}, rec.bad
    assert [e["kind"] for e in rec.drops] == ["bad_record"] * 14
    assert all(e["detail"].startswith("record dropped:") for e in rec.drops)
    # they reach the log's events, and the log still builds and writes (never a crash)
    log = rec.runlog()
    save_run(log, tmp_path / "folder", figures=False)
    assert log.meta["network"]["event_counts"]["bad_record"] == 14
    assert log.meta["network"]["recorder"]["bad_records"] == rec.bad


def test_the_run_folder_is_rewritten_after_every_completed_step(case, tmp_path):
    sc, prepared, ref = case
    rec = Recorder(sc, None, prepared, run_id="t", out_dir=tmp_path)
    for t in range(STEPS):
        for i, aid in enumerate(sc.agent_ids):
            assert rec.add(aid, message(sc, aid, t, record(sc, ref, i, t)))
            done = json.loads((tmp_path / "progress.json").read_text())["completed_steps"] if t or i == 3 else 0
            assert done == (t + 1 if i == 3 else t)  # a step is written once every agent has recorded it
        traj = read_trajectory_csv(tmp_path / "trajectory.csv")
        np.testing.assert_array_equal(traj["states"], ref.states[:, : t + 2])
        np.testing.assert_array_equal(traj["inputs"], ref.inputs[:, : t + 1])


def test_a_run_is_rebuilt_from_the_agents_own_record_files(case, tmp_path):
    sc, prepared, ref = case
    for i, aid in enumerate(sc.agent_ids):
        with open(record_log_path(tmp_path, aid), "wb") as fh:
            for t in range(STEPS):
                append_record(fh, message(sc, aid, t, record(sc, ref, i, t)))
            if aid != "a2":
                append_record(fh, message(sc, aid, STEPS, final(sc, ref, i)))
    # a2 was killed while writing its final record: the truncated message is left out, a2 is lost after 4 steps
    with open(record_log_path(tmp_path, "a2"), "ab") as fh:
        fh.write(message(sc, "a2", STEPS, final(sc, ref, 1))[:-7])
    assert len(list(read_records(record_log_path(tmp_path, "a2")))) == STEPS
    log = rebuild_log(sc, prepared, tmp_path, run_id="t")
    np.testing.assert_array_equal(log.states, ref.states)
    np.testing.assert_array_equal(log.inputs, ref.inputs)
    assert log.meta["network"]["lost_agents"] == ["a2"]
    assert log.meta["rebuilt_from"] == str(tmp_path)


def test_nobody_starts_while_an_agent_is_missing(case):
    """The start barrier: three agents up, the fourth never: after first_deadline every request gets an abort,
    the node refuses to start, and nothing was recorded."""
    sc, prepared, _ = case
    sc = replace(sc, network=NetworkSpec(first_deadline=0.5))
    hub = MemoryHub()
    rec = Recorder(sc, hub.connect("recorder"), prepared, run_id="t")
    rec.start()
    buses = {a: hub.connect(a) for a in ("a1", "a2", "a3")}
    for aid, bus in buses.items():
        bus.declare_alive(aid)
    assert buses["a1"].request(initial_topic("a1"), timeout=0.2) is None  # still waiting for a4
    rec.collect(10)
    assert rec.aborted == ["a4"] and rec.released is None
    tree, _ = decode_tree(buses["a1"].request(initial_topic("a1"), timeout=1.0), sc.fingerprint(), INITIAL)
    assert tree["abort"] == ["a4"] and "X" not in tree
    node = AgentNode(sc, "a1", buses["a1"])
    with pytest.raises(RuntimeFailure, match="a4 not up by the end of the start barrier"):
        node.initialise(tree)
    assert all(not r for r in rec.records.values())
    for bus in buses.values():
        bus.close()


def test_an_agent_whose_liveliness_goes_and_comes_back_is_recorded_as_lost_and_rejoined(case):
    sc, prepared, ref = case
    hub = MemoryHub()
    rec = Recorder(sc, hub.connect("recorder"), prepared, run_id="t")
    rec.start()
    first = hub.connect("a2")
    first.declare_alive("a2")
    rec.collect(0.3)
    assert rec.add("a2", message(sc, "a2", 0, record(sc, ref, 1, 0)))
    first.close()
    rec.collect(0.3)
    assert rec.lost_agents == {"a2"}
    again = hub.connect("a2")
    again.declare_alive("a2")
    rec.collect(0.3)
    assert rec.lost_agents == set()
    log = rec.runlog()
    net = log.meta["network"]
    assert net["lost_agents"] == ["a2"] and net["rejoined_agents"] == ["a2"]
    ev = {(e["agent"], e["kind"], e["step"]) for e in log.events}
    assert {("a2", "agent_lost", 1), ("a2", "agent_rejoined", 1)} <= ev
    again.close()


def test_refusals_are_counted_from_zenoh_trace_lines_and_only_messages_count(tmp_path):
    """count_refusals reads the TRACE lines of Zenoh's access-control interceptor in each agent's log: a put under
    a plan or record key and a query of an initial plan count; the checks Zenoh logs when a peer declares a key,
    and liveliness tokens peers pass on, do not; lines of another run do not."""
    from drmpc.run.distributed.refusals import count_refusals

    head = "2026-12-15T08:47:08.144954Z TRACE rx-1 ThreadId(12) zenoh::net::routing::interceptor::access_control: "
    who = "9fa7 on Interface(lo)+CertCommonName({cn})+Transport(Tls)+9fa7 is {verdict} to {what} (ingress) on {key}"
    lines = [
        head + who.format(cn="a4", verdict="unauthorized", what="Put", key="drmpc/r1/agent/a1/plan"),
        head + who.format(cn="a4", verdict="unauthorized", what="Put", key="drmpc/r1/agent/a1/plan"),
        head + who.format(cn="a3", verdict="unauthorized", what="Put", key="drmpc/r1/agent/a2/record"),
        head + who.format(cn="a3", verdict="unauthorized", what="Query", key="drmpc/r1/initial/a2"),
        head + who.format(cn="a4", verdict="authorized", what="Put", key="drmpc/r1/agent/a4/plan"),
        head + who.format(cn="a2", verdict="unauthorized", what="Delete", key="drmpc/r1/agent"),
        head + who.format(cn="a2", verdict="unauthorized", what="Put", key="drmpc/r1/alive/a1"),
        head
        + who.format(
            cn="a2", verdict="unauthorized", what="Declare/Undeclare Liveliness Token", key="drmpc/r1/alive/a1"
        ),
        head + who.format(cn="a4", verdict="unauthorized", what="Put", key="drmpc/r2/agent/a1/plan"),
        "a1: step 3 ok solve 12.0 ms",
    ]
    (tmp_path / "a1.log").write_text("\n".join(lines) + "\n")
    (tmp_path / "a2.log").write_text("\x1b[2m" + lines[4] + "\x1b[0m\n")
    got = count_refusals(tmp_path, ["a1", "a2", "a3"], "r1")
    assert got == {
        "a1": {
            "total": 4,
            "by": {"a4 put agent/a1/plan": 2, "a3 put agent/a2/record": 1, "a3 query initial/a2": 1},
        }
    }
