"""Injected solver failures: the fallback of docs/formulation.md §9 keeps the team safe, and the log says so."""

import json
from dataclasses import replace

import numpy as np
import pytest

from drmpc.cli import main
from drmpc.core import geometry as geo
from drmpc.design import derive_params
from drmpc.errors import ScenarioError
from drmpc.report import check_run, metrics
from drmpc.run import DistributedTeam, failure_steps, run
from drmpc.scenario import FaultSpec, load_scenario

# the paper scenario up to just after the crossing (closest approaches at steps 5-7)
SC = replace(load_scenario("paper"), steps=12)
PARAMS, _ = derive_params(SC)


def _exact_min_distances(log):
    """Smallest body-body and body-obstacle distances, straight from the geometry module."""
    sc = log.scenario
    agent, obstacle = np.inf, np.inf
    for t in range(log.states.shape[1]):
        bodies = [a.body.transform(log.states[i, t, :2], log.states[i, t, 2]) for i, a in enumerate(sc.agents)]
        for i in range(len(bodies)):
            for j in range(i + 1, len(bodies)):
                agent = min(agent, geo.polygon_distance(bodies[i], bodies[j]))
            for o in sc.obstacles:
                obstacle = min(obstacle, geo.polygon_distance(bodies[i], o.polytope))
    return agent, obstacle


def _assert_safe_with_fallbacks(log, expected):
    d_min = SC.controller.d_min
    agent, obstacle = _exact_min_distances(log)
    assert agent >= d_min and obstacle >= d_min
    s = metrics.summarize(log)
    assert s["verdict"] == "safe" and s["collisions"] == 0 and s["safe_distance_violations"] == 0
    assert s["inputs_in_bounds"] and s["max_state_violation"] == 0
    assert s["fallbacks"] == sum(len(v) for v in expected.values())
    got = {(e["agent"], e["step"]) for e in log.events if e["detail"] == "injected failure"}
    assert got == {(a, t) for a, steps in expected.items() for t in steps}
    status = np.asarray(log.status)
    for i, aid in enumerate(SC.agent_ids):
        assert {int(t) for t in np.flatnonzero(status[i] == "fallback")} == set(expected.get(aid, ()))
    chk = check_run(log, PARAMS)
    assert chk["counts"]["injected"] == s["fallbacks"] and chk["counts"]["infeasible"] == 0
    # the ISS argument treats a fallback as the candidate: its cost bound still holds, A2 is not claimed there
    assert chk["counts"]["candidate_bound"] == chk["counts"]["solver_optimality"] == 0
    assert chk["counts"]["upper_bound"] == 0
    for aid, a in chk["agents"].items():
        steps = sorted(expected.get(aid, ()))
        runs = max((len(r) for r in np.split(steps, np.flatnonzero(np.diff(steps) != 1) + 1)), default=0)
        assert a["max_consecutive_fallbacks"] == (runs if steps else 0)


@pytest.mark.parametrize(
    "failures",
    [
        {"a1": {5}},  # one agent, once, right at its closest approach to the obstacle
        {"a2": {3, 4, 5, 6, 7}},  # one agent, five steps in a row through the crossing
        {"a2": {4, 5, 6}, "a4": {4, 5, 6}},  # the two closest neighbours, together
    ],
    ids=["one-agent-once", "one-agent-five-in-a-row", "two-neighbours-together"],
)
def test_injected_failures_keep_the_team_safe(failures):
    log = run(SC, failures=failures)
    _assert_safe_with_fallbacks(log, failures)


def test_a_failure_at_step_zero_applies_the_initial_plan():
    team = DistributedTeam(SC)
    init = team.plan_initial()
    team.inject_failures({"a1": {0}})
    team.start()
    res = team.step(0, np.array([a.start_array for a in SC.agents]))
    assert res[0].status == "fallback"
    np.testing.assert_allclose(res[0].X, init.X[0], atol=1e-6)
    np.testing.assert_array_equal(res[0].U, init.U[0])


def test_probabilistic_failures_are_seeded_per_agent_and_leave_the_disturbance_alone():
    sc = replace(SC, faults=FaultSpec(probability=0.2))
    steps = failure_steps(sc, SC.steps)
    assert steps == failure_steps(sc, SC.steps) and sum(len(v) for v in steps.values()) > 0
    assert steps != failure_steps(replace(sc, seed=1), SC.steps)
    assert failure_steps(replace(sc, faults=FaultSpec(probability=0.0)), SC.steps) == {}
    assert failure_steps(replace(sc, faults=FaultSpec(probability=1.0)), 5) == {a: set(range(5)) for a in SC.agent_ids}
    log = run(sc)
    plain = run(SC)
    np.testing.assert_array_equal(log.disturbance[:, 0], plain.disturbance[:, 0])
    _assert_safe_with_fallbacks(log, steps)


def test_scenario_key_faults_is_validated_and_round_trips():
    doc = SC.to_dict()
    doc["faults"] = {"fail": ["a1@3", "a2@4-6"], "probability": 0.05}
    sc = load_scenario(doc)
    assert sc.faults == FaultSpec(fail=(("a1", 3, 3), ("a2", 4, 6)), probability=0.05)
    assert load_scenario(sc.to_dict()) == sc
    assert failure_steps(replace(sc, faults=replace(sc.faults, probability=0.0)), 12) == {
        "a1": {3},
        "a2": {4, 5, 6},
    }
    for bad, path, text in [
        ({"fail": ["a9@3"]}, "faults.fail[0]", "unknown agent id 'a9'"),
        ({"fail": ["a1@6-2"]}, "faults.fail[0]", "empty"),
        ({"fail": ["a1:3"]}, "faults.fail[0]", "ID@STEP"),
        ({"fail": "a1@3"}, "faults.fail", "a list"),
        ({"probability": 1.5}, "faults.probability", "[0, 1]"),
        ({"probabilty": 0.1}, "faults.probabilty", "did you mean 'probability'"),
    ]:
        with pytest.raises(ScenarioError, match=None) as err:
            load_scenario({**doc, "faults": bad})
        assert err.value.path == path and text in err.value.message


def test_cli_run_with_injected_failures_says_so(tmp_path, capsys):
    out = tmp_path / "f"
    args = ["run", "paper", "--steps", "8", "--fail", "a1@3", "--fail", "a2@4-6", "--out", str(out)]
    assert main([*args, "--no-figures", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "injected solver failures (4): a1@3, a2@4, a2@5, a2@6" in text
    assert "fallbacks: 4 (4 injected failures)" in text and "verdict: SAFE" in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["metrics"]["fallbacks"] == 4
    assert main(["run", "paper", "--steps", "2", "--fail", "a9@1", "--out", str(out)]) == 2
    assert "--fail: unknown agent id 'a9'" in capsys.readouterr().err
    assert main(["run", "paper", "--steps", "2", "--fail-prob", "2", "--out", str(out)]) == 2
