"""What a Monte Carlo batch found, from its seed records: the pieces of ``summary.json`` and its printed form.

Each piece is a function of the records (:mod:`drmpc.studies.batch_files`), so each can be read, tested and
reused alone: :func:`batch_counts` (how often each promise broke), :func:`worst_cases` (the extreme runs,
each with the command that reproduces it), :func:`iss_per_agent` (observed goal errors against Upsilon),
:func:`theory_checks` (the inequalities of the ISS argument), :func:`first_breaks` (what breaks first, and
where) and :func:`batch_check` (PASS, FAIL or INCOMPLETE). :func:`summarize_batch` puts them together.
"""

from __future__ import annotations

from typing import Any

from ..core import plain
from ..design import AgentParams, iss_regions
from ..report import BREAK_ORDER, OUTCOMES, THEORY, earliest_break
from ..scenario import Scenario
from .batch_files import table_rows

Records = dict[int, dict[str, Any]]

#: the worst cases reported: row key -> whether low values are the bad ones
WORST_KEYS: tuple[tuple[str, bool], ...] = (
    ("min_agent_distance", True),
    ("min_obstacle_distance", True),
    ("max_input_violation", False),
    ("max_state_violation", False),
    ("total_cost", False),
    ("wall_s", False),
)

#: the counters of the ISS argument's inequalities summed over the seeds
THEORY_COUNTS: tuple[str, ...] = (
    "candidate_bound",
    "solver_optimality",
    "upper_bound",
    "upper_bound_checked",
    "fallbacks_in_level_set",
)


def batch_counts(rows: list[dict[str, Any]]) -> dict[str, int]:
    """Runs, verdicts and the breaks of each promise: totals over the rows, and how many seeds had any."""

    def tot(key: str) -> int:
        return int(sum(int(r.get(key) or 0) for r in rows))

    def nseeds(key: str) -> int:
        return int(sum(1 for r in rows if (r.get(key) or 0) > 0))

    return {
        "runs": len(rows),
        "safe": sum(r["verdict"] == "safe" for r in rows),
        "unsafe": sum(r["verdict"] != "safe" for r in rows),
        "guarantee_broken": sum(r["guarantee"] != "ok" for r in rows),
        "collisions": tot("collisions"),
        "seeds_with_collisions": nseeds("collisions"),
        "d_min_violations": tot("d_min_violations"),
        "seeds_with_d_min_violations": nseeds("d_min_violations"),
        "input_violations": tot("input_violations"),
        "state_violations": tot("state_violations"),
        "fallbacks": tot("fallbacks"),
        "injected_failures": tot("injected_failures"),
        "infeasible_steps": tot("infeasible_steps"),
        "seeds_with_infeasible_steps": nseeds("infeasible_steps"),
        "suboptimal_steps": tot("suboptimal_steps"),
        "iss_failures": sum(not r["iss_ok"] for r in rows),
    }


def _worst(rows: list[dict[str, Any]], key: str, *, low: bool) -> dict[str, Any] | None:
    vals = [r for r in rows if r.get(key) is not None]
    if not vals:
        return None
    r = (min if low else max)(vals, key=lambda r: r[key])
    return {"value": r[key], "seed": r["seed"]}


def worst_cases(rows: list[dict[str, Any]], reproduce: str) -> dict[str, dict[str, Any] | None]:
    """For each of :data:`WORST_KEYS` the worst row's value and seed (the first seed of a tie), with the step and
    pair of a closest approach, and the command that reproduces it (``reproduce`` with ``{seed}``); None
    when no row has the value."""
    by_seed = {r["seed"]: r for r in rows}
    worst: dict[str, dict[str, Any] | None] = {}
    for key, low in WORST_KEYS:
        w = _worst(rows, key, low=low)
        if w is not None:
            r = by_seed[w["seed"]]
            if key.startswith("min_"):
                stem = key[: -len("_distance")]
                w.update(step=r.get(f"{stem}_step"), pair=r.get(f"{stem}_pair"))
            w["reproduce"] = reproduce.format(seed=w["seed"])
        worst[key] = w
    return worst


def iss_per_agent(scenario: Scenario, params: list[AgentParams], records: Records) -> dict[str, dict[str, Any]]:
    """Per agent: its Upsilon (and the one widened by the longest run m of non-contracting steps of any seed),
    the largest final and last-quarter goal errors with their seeds, the latest entry into the level set, the
    largest J / (p_f ||e||^2) there, and whether every seed kept the goal error inside its Upsilon."""
    regions = {reg.agent: reg for reg in iss_regions(scenario, params)}
    iss: dict[str, dict[str, Any]] = {}
    for aid in scenario.agent_ids:
        per_seed = [records[s]["check"]["agents"][aid] for s in sorted(records)]
        fin = [(a["final_error"], s) for a, s in zip(per_seed, sorted(records), strict=True)]
        tail = [(a["tail_max_error"], s) for a, s in zip(per_seed, sorted(records), strict=True)]
        entry = [a["entry_step"] for a in per_seed]
        ratio = [a["max_J_over_pf_e2_in_level_set"] for a in per_seed]
        f_max = max(fin) if fin else (None, None)
        t_max = max(tail) if tail else (None, None)
        m = max((a.get("m", 0) for a in per_seed), default=0)
        iss[aid] = {
            "upsilon": regions[aid].upsilon,
            "max_consecutive_fallbacks": max((a.get("max_consecutive_fallbacks", 0) for a in per_seed), default=0),
            "m": m,
            "upsilon_with_m": regions[aid].upsilon_with(m),
            "max_final_error": f_max[0],
            "max_final_error_seed": f_max[1],
            "max_tail_error": t_max[0],
            "max_tail_error_seed": t_max[1],
            "latest_entry_step": None if not entry or None in entry else max(entry),
            "max_J_over_pf_e2": max(ratio) if ratio else None,
            "ok": bool(fin) and all(a["iss_ok"] for a in per_seed),
            "region": regions[aid].as_dict(),
        }
    return iss


def theory_checks(records: Records) -> dict[str, int]:
    """How often each inequality of the ISS argument failed (and how often A2 was checked), over every seed."""
    return {k: int(sum(records[s]["check"]["counts"].get(k, 0) for s in records)) for k in THEORY_COUNTS}


def first_breaks(records: Records, reproduce: str) -> dict[str, dict[str, Any]]:
    """Per metric of :data:`~drmpc.report.BREAK_ORDER` that broke: in how many seeds, and its earliest break over
    the seeds (earliest step, then lowest seed) with the command that reproduces it."""
    found: dict[str, dict[str, Any]] = {}
    for metric in BREAK_ORDER:
        hits = [
            (records[s]["check"]["first_break"][metric]["step"], s, records[s]["check"]["first_break"][metric])
            for s in sorted(records)
            if metric in records[s]["check"]["first_break"]
        ]
        if hits:
            step, s, b = min(hits, key=lambda h: (h[0], h[1]))
            found[metric] = {
                "seeds": len(hits),
                "first_seed": s,
                "step": step,
                "detail": b["detail"],
                "reproduce": reproduce.format(seed=s),
            }
    return found


def batch_check(counts: dict[str, int], iss: dict[str, dict[str, Any]], missing: list[int]) -> str:
    """``PASS``: at least one run, no promise broken in any; ``INCOMPLETE``: so far, with seeds missing; else
    ``FAIL``."""
    outcome_ok = (
        counts["runs"] > 0
        and counts["collisions"] == 0
        and counts["d_min_violations"] == 0
        and counts["input_violations"] == 0
        and counts["state_violations"] == 0
        and counts["infeasible_steps"] == 0
        and all(v["ok"] for v in iss.values())
    )
    return "PASS" if outcome_ok and not missing else ("INCOMPLETE" if outcome_ok else "FAIL")


def _setup(scenario: Scenario) -> dict[str, Any]:
    """The disturbance and the injected faults the batch ran with."""
    plant = scenario.plant
    return {
        "disturbance": {
            "draw": plant.draw,
            "scale": plant.scale,
            "jitter_deg": plant.jitter if plant.draw == "adversarial" else None,
            "position": scenario.disturbance.position,
            "heading": scenario.disturbance.heading,
            "integrator": plant.integrator,
        },
        "faults": {
            "fail": [f"{a}@{lo}" if lo == hi else f"{a}@{lo}-{hi}" for a, lo, hi in scenario.faults.fail],
            "probability": scenario.faults.probability,
        },
    }


def summarize_batch(
    scenario: Scenario,
    records: Records,
    *,
    seeds: list[int],
    reproduce: str,
    report: dict[str, Any],
    params: list[AgentParams],
    wall_s: float,
    workers: int,
    interrupted: bool = False,
) -> dict[str, Any]:
    """``summary.json``: counts, worst cases (each with the seed and the command that reproduces it), the ISS
    check per agent, the theory's assumption checks, and what broke first (plain JSON-able data)."""
    rows = table_rows(records)
    counts = batch_counts(rows)
    iss = iss_per_agent(scenario, params, records)
    breaks = first_breaks(records, reproduce)
    missing = sorted(set(seeds) - set(records))
    return plain(
        {
            "scenario": scenario.name,
            **_setup(scenario),
            "seeds": {
                "first": seeds[0] if seeds else None,
                "last": seeds[-1] if seeds else None,
                "requested": len(seeds),
                "completed": len(rows),
                "missing": missing,
                "rule": "seed = scenario seed + index",
            },
            "steps": scenario.steps,
            "guarantees_expected": bool(report.get("all_pass")),
            "check": batch_check(counts, iss, missing),
            "counts": counts,
            "worst": worst_cases(rows, reproduce),
            "iss": iss,
            "assumptions": theory_checks(records),
            "first_break": breaks,
            "first": earliest_break(breaks, OUTCOMES),
            "first_theory": earliest_break(breaks, THEORY),
            "workers": workers,
            "wall_s": wall_s,
            "interrupted": interrupted,
            "reproduce": reproduce,
        }
    )


def format_summary(s: dict[str, Any]) -> str:
    """The printed summary of a batch."""
    c = s["counts"]
    d = s["disturbance"]
    draw = d["draw"] + (f" (jitter +-{d['jitter_deg']:g} deg)" if d.get("jitter_deg") is not None else "")
    lines = [
        f"Monte Carlo '{s['scenario']}': {c['runs']} of {s['seeds']['requested']} seeds "
        f"({s['seeds']['first']}..{s['seeds']['last']}), disturbance {draw} x {d['scale']:g}, "
        f"{s['steps']} steps, {s['workers']} workers, {s['wall_s']:.1f} s",
        "  §8 conditions: "
        + (
            "PASS (guarantees expected to hold)"
            if s["guarantees_expected"]
            else "FAIL (the guarantees are not expected to hold)"
        ),
        f"  verdicts: {c['safe']} safe, {c['unsafe']} unsafe",
        f"  collisions: {c['collisions']} (in {c['seeds_with_collisions']} seeds); d_min violations: "
        f"{c['d_min_violations']} (in {c['seeds_with_d_min_violations']} seeds)",
        f"  input violations: {c['input_violations']}; state violations: {c['state_violations']}",
        f"  fallbacks: {c['fallbacks']} ({c['injected_failures']} injected, {c['infeasible_steps']} infeasible "
        f"solves in {c['seeds_with_infeasible_steps']} seeds); suboptimal steps (early-stopped solves whose "
        f"iterate passed the exact check): {c.get('suboptimal_steps', 0)}",
    ]
    w = s["worst"]

    def fmt(x: Any, spec: str = ".4g") -> str:
        return "n/a" if x is None else format(x, spec)

    for key, label in (
        ("min_agent_distance", "closest agent pair"),
        ("min_obstacle_distance", "closest obstacle approach"),
    ):
        v = w.get(key)
        if v:
            lines.append(
                f"  {label}: {fmt(v['value'])} m ({v['pair']}, step {v['step']}, seed {v['seed']}): {v['reproduce']}"
            )
    for key, label in (("total_cost", "highest total cost"), ("wall_s", "slowest run [s]")):
        v = w.get(key)
        if v:
            lines.append(f"  {label}: {fmt(v['value'])} (seed {v['seed']}): {v['reproduce']}")
    lines.append("  ISS region (docs/theory.md) vs observed goal errors:")
    for aid, v in s["iss"].items():
        extra = ""
        if v.get("m"):
            fb = v["max_consecutive_fallbacks"]
            extra = (
                f" ({fmt(v['upsilon_with_m'])} m allowing for runs of up to m = {v['m']} steps without the "
                "contraction" + (f"; at most {fb} fallbacks in a row" if fb else "") + ")"
            )
        lines.append(
            f"    {'PASS' if v['ok'] else 'FAIL'} {aid}: Upsilon = {fmt(v['upsilon'])} m{extra}; final error max "
            f"{fmt(v['max_final_error'])} m (seed {v['max_final_error_seed']}); last-quarter max "
            f"{fmt(v['max_tail_error'])} m (seed {v['max_tail_error_seed']}); in the level set from step "
            f"{v['latest_entry_step']}"
        )
    a = s["assumptions"]
    lines.append(
        f"  theory checks: candidate bound (C) violated {a['candidate_bound']}x, solver above candidate (A1) "
        f"{a['solver_optimality']}x, J > p_f||e||^2 in the level set (A2) {a['upper_bound']}x of "
        f"{a['upper_bound_checked']} solved steps"
        + (
            f" ({a['fallbacks_in_level_set']} fallback steps there, where A2 is not claimed)"
            if a.get("fallbacks_in_level_set")
            else ""
        )
    )
    for key, label in (("first", "breaks first"), ("first_theory", "first gap in the ISS argument")):
        f = s.get(key)
        if f:
            lines.append(
                f"  {label}: {f['metric']} at step {f['step']} (seed {f['first_seed']}): {f['detail']}; "
                f"reproduce: {f['reproduce']}"
            )
    if s["first_break"]:
        lines.append("  every break (metric: seeds affected, earliest):")
        for m, v in s["first_break"].items():
            lines.append(
                f"    {m}: {v['seeds']} seeds, earliest step {v['step']} (seed {v['first_seed']}): {v['detail']}"
            )
    if s["seeds"]["missing"]:
        miss = s["seeds"]["missing"]
        lines.append(f"  missing seeds: {len(miss)} (resume with --resume)")
    lines.append(f"  guarantee check: {s['check']}")
    return "\n".join(lines)
