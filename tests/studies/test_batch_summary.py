"""The pieces of a batch's summary on hand-built seed records (no run): counts, worst cases, ISS per agent,
theory checks, first breaks, the check, and that summarize_batch is made of them."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import pytest

from drmpc.design import derive_params, iss_regions
from drmpc.scenario import load_scenario
from drmpc.studies import (
    batch_check,
    batch_counts,
    first_breaks,
    iss_per_agent,
    summarize_batch,
    table_rows,
    theory_checks,
    worst_cases,
)

SC = replace(load_scenario("paper"), steps=8)
PARAMS, REPORT = derive_params(SC)
REPRODUCE = "drmpc run paper --seed {seed} --disturbance adversarial"


def agent_check(final: float, *, tail: float | None = None, entry: int | None = 2, m: int = 0, ok: bool = True):
    return {
        "final_error": final,
        "tail_max_error": final if tail is None else tail,
        "entry_step": entry,
        "max_J_over_pf_e2_in_level_set": 0.5 + final,
        "m": m,
        "max_consecutive_fallbacks": min(m, 1),
        "iss_ok": ok,
    }


def record(seed: int, *, breaks: dict[str, Any] | None = None, final: float = 0.01, **row: Any) -> dict[str, Any]:
    base = {
        "seed": seed,
        "verdict": "safe",
        "guarantee": "ok",
        "min_agent_distance": 0.5,
        "min_agent_step": 3,
        "min_agent_pair": "a1-a2",
        "min_obstacle_distance": 0.2,
        "min_obstacle_step": 4,
        "min_obstacle_pair": "a3-O1",
        "collisions": 0,
        "d_min_violations": 0,
        "input_violations": 0,
        "max_input_violation": 0.0,
        "state_violations": 0,
        "max_state_violation": 0.0,
        "fallbacks": 0,
        "injected_failures": 0,
        "infeasible_steps": 0,
        "iss_ok": True,
        "total_cost": 100.0 + seed,
        "wall_s": 1.0,
    }
    counts = {"candidate_bound": seed, "solver_optimality": 0, "upper_bound": 1, "upper_bound_checked": 10}
    check = {
        "agents": {aid: agent_check(final + 0.001 * k) for k, aid in enumerate(SC.agent_ids)},
        "first_break": breaks or {},
        "counts": counts,
    }
    return {"seed": seed, "row": {**base, **row}, "check": check}


def records(*recs: dict[str, Any]) -> dict[int, dict[str, Any]]:
    return {r["seed"]: r for r in recs}


def test_counts_are_totals_and_seeds_affected():
    rows = table_rows(
        records(
            record(2, collisions=3, d_min_violations=4, verdict="unsafe", guarantee="broken", iss_ok=False),
            record(0, collisions=1, d_min_violations=1, verdict="unsafe", guarantee="broken"),
            record(1, fallbacks=2, injected_failures=2, suboptimal_steps=3),
        )
    )
    assert [r["seed"] for r in rows] == [0, 1, 2]
    c = batch_counts(rows)
    assert (c["runs"], c["safe"], c["unsafe"], c["guarantee_broken"], c["iss_failures"]) == (3, 1, 2, 2, 1)
    assert (c["collisions"], c["seeds_with_collisions"]) == (4, 2)
    assert (c["d_min_violations"], c["seeds_with_d_min_violations"]) == (5, 2)
    assert (c["fallbacks"], c["injected_failures"], c["infeasible_steps"]) == (2, 2, 0)
    assert c["suboptimal_steps"] == 3  # a row without the column (an older batch) counts 0


def test_worst_cases_name_the_seed_the_step_the_pair_and_the_command():
    recs = records(
        record(0, min_obstacle_distance=0.05, min_obstacle_step=7, min_obstacle_pair="a2-O2"),
        record(1, min_obstacle_distance=0.05, min_obstacle_step=9),  # a tie: the first seed is reported
        record(2, min_agent_distance=None, total_cost=500.0),
    )
    w = worst_cases(table_rows(recs), REPRODUCE)
    assert w["min_obstacle_distance"] == {
        "value": 0.05,
        "seed": 0,
        "step": 7,
        "pair": "a2-O2",
        "reproduce": "drmpc run paper --seed 0 --disturbance adversarial",
    }
    assert w["min_agent_distance"]["seed"] == 0  # seed 2 has no agent distance
    assert w["total_cost"] == {"value": 500.0, "seed": 2, "reproduce": REPRODUCE.format(seed=2)}
    assert worst_cases([], REPRODUCE) == dict.fromkeys(w)


def test_first_breaks_take_the_earliest_step_then_the_lowest_seed():
    recs = records(
        record(0, breaks={"d_min": {"step": 9, "detail": "late"}}),
        record(1, breaks={"d_min": {"step": 4, "detail": "early"}, "candidate_bound": {"step": 2, "detail": "C"}}),
        record(2, breaks={"d_min": {"step": 4, "detail": "early too"}}),
    )
    fb = first_breaks(recs, REPRODUCE)
    assert list(fb) == ["d_min", "candidate_bound"]  # the report's BREAK_ORDER
    assert fb["d_min"] == {
        "seeds": 3,
        "first_seed": 1,
        "step": 4,
        "detail": "early",
        "reproduce": REPRODUCE.format(seed=1),
    }
    s = summarize_batch(
        SC, recs, seeds=[0, 1, 2], reproduce=REPRODUCE, report=REPORT.as_dict(), params=PARAMS, wall_s=1.0, workers=1
    )
    assert s["first"] == {"metric": "d_min", **fb["d_min"]}
    assert s["first_theory"] == {"metric": "candidate_bound", **fb["candidate_bound"]}


def test_theory_checks_sum_over_the_seeds():
    t = theory_checks(records(record(0), record(3), record(4)))
    assert t == {
        "candidate_bound": 7,
        "solver_optimality": 0,
        "upper_bound": 3,
        "upper_bound_checked": 30,
        "fallbacks_in_level_set": 0,  # missing from the records: counted as 0
    }


def test_iss_per_agent_reports_the_worst_seed_against_upsilon():
    recs = records(record(0, final=0.02), record(1, final=0.05), record(2, final=0.01))
    recs[2]["check"]["agents"]["a2"] = agent_check(0.3, tail=0.4, entry=None, m=3, ok=False)
    iss = iss_per_agent(SC, PARAMS, recs)
    regions = {r.agent: r for r in iss_regions(SC, PARAMS)}
    a1, a2 = iss["a1"], iss["a2"]
    assert a1["ok"] and a1["upsilon"] == regions["a1"].upsilon and a1["m"] == 0
    assert (a1["max_final_error"], a1["max_final_error_seed"]) == (0.05, 1)
    assert a1["latest_entry_step"] == 2 and a1["max_J_over_pf_e2"] == pytest.approx(0.55)
    assert not a2["ok"] and (a2["max_tail_error"], a2["max_tail_error_seed"]) == (0.4, 2)
    assert a2["latest_entry_step"] is None  # one seed never entered the level set
    assert a2["m"] == 3 and a2["upsilon_with_m"] == regions["a2"].upsilon_with(3)
    assert a2["region"] == regions["a2"].as_dict()


def test_the_check_passes_only_complete_batches_without_a_break():
    recs = records(record(0), record(1))
    iss = iss_per_agent(SC, PARAMS, recs)
    counts = batch_counts(table_rows(recs))
    assert batch_check(counts, iss, missing=[]) == "PASS"
    assert batch_check(counts, iss, missing=[2]) == "INCOMPLETE"
    assert batch_check({**counts, "infeasible_steps": 1}, iss, missing=[]) == "FAIL"
    assert batch_check(batch_counts([]), {}, missing=[]) == "FAIL"  # no run is no evidence
    iss["a4"]["ok"] = False
    assert batch_check(counts, iss, missing=[2]) == "FAIL"
