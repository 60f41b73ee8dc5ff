"""The runtime's protocol on the in-process bus (agents in threads, no Zenoh needed): the simulator's results,
lost plans replaced by shifted and grown ones (with the sender's stop set), wall-clock pacing, an agent behind
schedule stopping its robot."""

from __future__ import annotations

import threading
import time
from dataclasses import replace

import numpy as np
import pytest

from drmpc.exchange import MemoryHub, decode_header
from drmpc.report import summarize
from drmpc.run import AgentNode, Recorder, prepare_initial, run
from drmpc.scenario import CommunicationSpec, NetworkSpec, load_scenario


def team(sc, tap=None, adjust=None, log_dir=None, force=False):
    hub = MemoryHub()
    hub.tap = tap
    rec = Recorder(sc, hub.connect("recorder"), prepare_initial(sc, force=force), run_id="mem")
    rec.start()
    nodes = [AgentNode(sc, a, hub.connect(a), log_dir=log_dir) for a in sc.agent_ids]
    for node in nodes:
        if adjust is not None:
            adjust(node)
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
    if log_dir is not None:
        rec.merge_logs(log_dir)
    return rec.runlog()


def test_memory_bus_team_reproduces_the_simulator_bit_for_bit():
    sc = replace(load_scenario("paper"), steps=5)
    log, ref = team(sc), run(sc)
    assert np.array_equal(log.states, ref.states) and np.array_equal(log.inputs, ref.inputs)
    assert log.events == [] and log.meta["network"]["lost_agents"] == []


def test_a_communication_radius_is_applied_by_every_node_as_in_the_simulator():
    """Each node leaves out the neighbours whose announced position is beyond the radius: with r = 0.01 no pair
    of crossing is coupled, the nodes reproduce the simulator's radius run and differ from the complete graph."""
    base = replace(load_scenario("crossing"), steps=4)
    sc = replace(base, communication=CommunicationSpec(mode="radius", radius=0.01))
    log, ref, full = team(sc, force=True), run(sc, force=True), run(base)
    assert np.array_equal(log.states, ref.states) and np.array_equal(log.inputs, ref.inputs)
    assert np.max(np.abs(log.states - full.states)) > 1e-3


def test_a_solve_past_its_budget_falls_back_on_every_node_with_an_event():
    """A tiny budget (1e-6 s: every solve is stopped, whatever the machine) on the runtime: each node applies its
    fallback and records a solve_budget event, and the nodes still reproduce the simulator."""
    doc = load_scenario("paper").to_dict()
    doc["steps"] = 3
    doc["controller"]["solve_budget"] = 1e-6
    sc = load_scenario(doc)
    log, ref = team(sc), run(sc)
    assert np.array_equal(log.states, ref.states)
    hits = {(e["agent"], e["step"]) for e in log.events if e["kind"] == "solve_budget"}
    assert hits == {(a, t) for a in sc.agent_ids for t in range(3)}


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
    # silent for a step: its plan of step 1 shifted and its stop set together (docs/formulation.md §4.4); what
    # that costs (fallbacks, braking, slower steps, so other plans may miss a deadline too) is timing, not
    # asserted here
    assert all(
        "where its robot can be if it stopped" in e["detail"]
        for e in log.events
        if e["kind"] == "late_plan" and e["step"] == 2 and e["neighbour"] == "a2"
    )
    assert summarize(log)["verdict"] == "safe"
    assert log.meta["network"]["agents"]["a1"]["counters"]["late_plans"] >= 1


def test_wall_clock_pacing():
    sc = replace(load_scenario("paper"), steps=3, network=NetworkSpec(deadline=0.2, period=0.3))
    log = team(sc)
    ref = run(sc)
    assert np.array_equal(log.states, ref.states)
    waits = log.meta["network"]["agents"]["a1"]["step_ms"]
    assert waits["n"] == 3


def test_an_agent_behind_schedule_stops_its_robot_and_leaves_the_team(tmp_path):
    """a1's solve of step 2 takes 1.5 s (three periods): at step 3 it is behind schedule, so it stops its robot
    (zero input, the plant's disturbance only) for the rest of the run and leaves the team; its neighbours treat
    it as lost; its own record file fills the steps the bus no longer carries."""
    sc = replace(load_scenario("paper"), steps=6, network=NetworkSpec(deadline=0.2, period=0.5))

    def slow_a1(node: AgentNode) -> None:
        if node.id != "a1":
            return
        step = node.agent.step

        def late(t, x, plans):
            if t == 2:
                time.sleep(1.5)
            return step(t, x, plans)

        node.agent.step = late

    log = team(sc, adjust=slow_a1, log_dir=tmp_path)
    assert list(log.status[0]) == ["ok", "ok", "ok", "stopped", "stopped", "stopped"]
    assert np.all(log.inputs[0, 3:] == 0.0)
    # a stopped robot moves by the disturbance only
    np.testing.assert_allclose(log.states[0, 4:] - log.states[0, 3:-1], log.disturbance[0, 3:], atol=1e-12)
    kinds = {(e["agent"], e["kind"]) for e in log.events}
    assert {("a1", "overrun"), ("a1", "agent_stopped")} <= kinds
    stopped = [e for e in log.events if e["kind"] == "agent_stopped"]
    assert (
        len(stopped) == 1
        and stopped[0]["step"] == 3
        and "stays stopped for the rest of the run" in stopped[0]["detail"]
    )
    for aid in ("a2", "a3", "a4"):
        lost = [e for e in log.events if e["kind"] == "neighbour_lost" and e["agent"] == aid]
        assert [e["neighbour"] for e in lost] == ["a1"], lost
    assert log.meta["network"]["lost_agents"] == ["a1"]
    assert (log.status[1:] != "stopped").all()
    assert summarize(log)["verdict"] == "safe"


DOOR = {
    "name": "door-runtime",
    "dt": 0.2,
    "horizon": 20,
    "steps": 85,
    "seed": 0,
    "workspace": [0.0, 10.0, 0.0, 6.0],
    "disturbance": {"position": 0.005, "heading": 0.002},
    "robot": {"offset": 0.2, "footprint": {"box": {"length": 0.4, "width": 0.3, "center": [-0.15, 0.0]}}},
    "agents": [
        {"id": "a1", "start": [1.5, 2.0, 0.0], "goal": [8.5, 4.0]},
        {"id": "a2", "start": [8.5, 2.0, 3.1416], "goal": [1.5, 4.0]},
    ],
    "obstacles": [
        {"id": "wall_low", "vertices": [[4.85, 0.0], [5.15, 0.0], [5.15, 2.4], [4.85, 2.4]]},
        {"id": "wall_high", "vertices": [[4.85, 3.6], [5.15, 3.6], [5.15, 6.0], [4.85, 6.0]]},
    ],
    "controller": {"solve_budget": "none"},
    # lockstep with a deadline no loaded machine misses: every plan is on time, as in the simulator
    "network": {"deadline": 30.0},
}


@pytest.mark.slow
def test_a_door_swap_on_the_runtime_crosses_by_the_handshake_as_in_the_simulator():
    """formulation §9.2 on the wire: two robots swap rooms through a door narrower than two hold radii; each
    node announces its request, the other commits in its plan, the requester jumps a step later while the
    other keeps its candidate, and every receiver accepts the jump plan (no plan dropped). The memory-bus team
    reproduces the simulator's run bit for bit (no wall-clock budget: deterministic solves), jumps included."""
    sc = load_scenario(DOOR)
    log, ref = team(sc), run(sc)
    jumps = sorted((e["step"], e["agent"]) for e in log.events if e["kind"] == "passage")
    assert {a for _, a in jumps} == {"a1", "a2"}, jumps
    assert jumps == sorted((e["step"], e["agent"]) for e in ref.events if e["kind"] == "passage")
    kept = {(e["step"], e["agent"]) for e in log.events if e["kind"] == "passage_yield"}
    assert {t for t, _ in kept} == {t for t, _ in jumps}  # the other one kept its candidate at each jump
    assert not [e for e in log.events if e["kind"] in ("bad_message", "late_plan")]
    assert np.array_equal(log.states, ref.states) and np.array_equal(log.inputs, ref.inputs)
    s = summarize(log)
    assert s["verdict"] == "safe" and s["collisions"] == 0


@pytest.mark.slow
def test_a_request_waiting_for_room_stays_out_while_the_others_make_way():
    """Regression (the outsider doorway3, seed 8, adversarial W, with the two solves that ran past the budget
    on a loaded machine replayed as injected failures): a2's request at the door is not granted for 40 steps
    (a3's hold point near q) while a3 makes way. A first version of the handshake withdrew every request after
    6 steps, which stopped the making way and left a3 2.6 m short of its goal at the step limit; a request that
    is not granted must stay out. Simulator only (no wire needed): every robot reaches its goal, safely."""
    doc = {**DOOR, "steps": 250, "seed": 8, "plant": {"draw": "adversarial"}}
    doc["agents"] = [*DOOR["agents"], {"id": "a3", "start": [1.0, 4.8, 0.0], "goal": [8.8, 1.2]}]
    log = run(load_scenario(doc), failures={"a1": {21, 51}})
    s = summarize(log)
    assert s["verdict"] == "safe" and max(s["final_goal_distance"].values()) < 0.1, s["final_goal_distance"]


@pytest.mark.slow
def test_passage_steps_run_with_a_communication_radius_that_reaches_the_handshakes():
    """formulation §9.2: with communication: {radius: r} at least the handshake's radius, passage steps run (an
    agent out of range is beyond every solo radius); here r covers the whole room, so the run is the complete
    graph's, state for state. Below it they are off and the door is not crossed (the robots wait at it)."""
    from drmpc.agents.passage import handshake_radius
    from drmpc.design import derive_params

    base = load_scenario({**DOOR, "steps": 40})
    need = handshake_radius(derive_params(base)[0], base.dt, base.horizon, base.controller.d_min)
    wide = replace(base, communication=CommunicationSpec(mode="radius", radius=max(need, 12.0)))
    narrow = replace(base, communication=CommunicationSpec(mode="radius", radius=need - 0.5))
    ref, log, off = run(base), run(wide), run(narrow)
    assert [e["step"] for e in log.events if e["kind"] == "passage"] == [33]
    assert np.array_equal(log.states, ref.states) and np.array_equal(log.inputs, ref.inputs)
    assert not [e for e in off.events if e["kind"] == "passage"]
    assert summarize(log)["verdict"] == "safe" and summarize(off)["verdict"] == "safe"
