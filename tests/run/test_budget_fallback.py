"""A solve that runs past ``controller.solve_budget`` is stopped, with an event; its iterate is applied only if it
passes the exact check and costs no more than the candidate (a suboptimal step, docs/theory.md §14), else the
fallback applies. The budget is injected tiny (1e-6 s, shorter than any IPOPT call) so nothing here depends on
the machine's speed."""

from __future__ import annotations

from drmpc.report import summarize
from drmpc.run import run
from drmpc.scenario import load_scenario


def tiny_budget(name: str, steps: int):
    d = load_scenario(name).to_dict()
    d["steps"] = steps
    d["controller"]["solve_budget"] = 1e-6
    return load_scenario(d)


def test_every_solve_past_the_budget_is_a_checked_iterate_or_the_fallback_and_the_run_stays_safe():
    sc = tiny_budget("paper", 5)
    log = run(sc)
    A, T = sc.n_agents, sc.steps
    # stopped at IPOPT's first iteration check: the iterate is (next to) the warm start, the candidate, so it
    # passes the check at no higher cost, or it is refused and the candidate itself applies
    sub = {(e["agent"], e["step"]) for e in log.events if e["kind"] == "suboptimal"}
    for i, aid in enumerate(sc.agent_ids):
        for t in range(T):
            assert log.status[i, t] == ("ok" if (aid, t) in sub else "fallback")
    assert all(e["cost"] <= e["candidate_cost"] for e in log.events if e["kind"] == "suboptimal")
    hits = [e for e in log.events if e["kind"] == "solve_budget"]
    assert len(hits) == A * T and {e["agent"] for e in hits} == set(sc.agent_ids)
    assert all("against a budget of 0.001 ms" in e["detail"] for e in hits)
    assert not any(e["kind"] == "fallback_infeasible" for e in log.events)  # the candidate keeps every row
    m = summarize(log)
    assert m["suboptimal"] == len(sub) and m["fallbacks"] == A * T - len(sub)
    assert m["verdict"] == "safe"
    assert m["safety_events"]["continuous"]["collisions"] == 0
    assert m["safety_events"]["continuous"]["d_min_violations"] == 0
    st = m["solve_time"]
    assert st["budget_ms"] == 1e-3 and st["budget_hits"] == A * T and st["budget_hit_rate"] == 1.0


def test_the_initial_plan_is_not_budgeted():
    """The t = 0 plan is offline: a tiny budget does not stop it (the run starts, condition 6 holds)."""
    log = run(tiny_budget("crossing", 1))
    assert log.report["all_pass"] and log.n_steps == 1
