"""The runtime's protocol on the in-process bus (agents in threads, no Zenoh needed): the simulator's results,
lost plans replaced by shifted and grown ones, wall-clock pacing."""

from __future__ import annotations

import threading
from dataclasses import replace

import numpy as np

from drmpc.exchange import MemoryHub, decode_header
from drmpc.report import summarize
from drmpc.run import AgentNode, Recorder, prepare_initial, run
from drmpc.scenario import NetworkSpec, load_scenario


def team(sc, tap=None):
    hub = MemoryHub()
    hub.tap = tap
    rec = Recorder(sc, hub.connect("recorder"), prepare_initial(sc), run_id="mem")
    rec.start()
    nodes = [AgentNode(sc, a, hub.connect(a)) for a in sc.agent_ids]
    errors: list[BaseException] = []

    def go(node: AgentNode) -> None:
        try:
            node.start()
            node.run()
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)
        finally:
            node.close()

    threads = [threading.Thread(target=go, args=(n,), daemon=True) for n in nodes]
    for th in threads:
        th.start()
    rec.collect(120)
    for th in threads:
        th.join(timeout=30)
    assert not errors, errors
    return rec.runlog()


def test_memory_bus_team_reproduces_the_simulator_bit_for_bit():
    sc = replace(load_scenario("paper"), steps=5)
    log, ref = team(sc), run(sc)
    assert np.array_equal(log.states, ref.states) and np.array_equal(log.inputs, ref.inputs)
    assert log.events == [] and log.meta["network"]["lost_agents"] == []


def test_a_lost_plan_is_replaced_by_the_shifted_grown_one_and_the_run_stays_safe():
    sc = replace(load_scenario("paper"), steps=6, network=NetworkSpec(deadline=0.3))

    def drop_a2_step_2(sender: str, topic: str, payload: bytes) -> bytes | None:
        if topic == "agent/a2/plan" and decode_header(payload).step == 2:
            return None
        return payload

    log = team(sc, drop_a2_step_2)
    late = {(e["agent"], e["step"], e["neighbour"], e["missed"]) for e in log.events if e["kind"] == "late_plan"}
    expected = {("a1", 2, "a2", 1), ("a3", 2, "a2", 1), ("a4", 2, "a2", 1)}
    assert expected <= late
    # a2 itself did not wait at step 2, so at step 3 it may be a deadline ahead of the others (a race, safe)
    assert all(ev[0] == "a2" and ev[1] == 3 for ev in late - expected), late
    assert summarize(log)["verdict"] == "safe"
    assert log.meta["network"]["agents"]["a1"]["counters"]["late_plans"] == 1


def test_wall_clock_pacing():
    sc = replace(load_scenario("paper"), steps=3, network=NetworkSpec(deadline=0.2, period=0.3))
    log = team(sc)
    ref = run(sc)
    assert np.array_equal(log.states, ref.states)
    waits = log.meta["network"]["agents"]["a1"]["step_ms"]
    assert waits["n"] == 3
