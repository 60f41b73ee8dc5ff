"""Monte Carlo batches: many closed-loop runs of one scenario under independent disturbance realisations.

Seed ``k`` of a batch of ``K`` is ``scenario.seed + k`` (k = 0..K-1): the run of that seed is exactly
``drmpc run SCENARIO --seed S`` with the batch's flags, so every row of the table can be reproduced alone.
Each seed's result is written atomically to ``DIR/seeds/seed_SSSSS.json`` as soon as it finishes; an
interrupted batch keeps every finished seed, and ``resume=True`` runs only the missing ones. The table
(``runs.csv``) and the summary (``summary.json``) are rebuilt from the seed files, sorted by seed, so an
interrupted-then-resumed batch gives the same files as an uninterrupted one (the wall times aside).

Within a process the compiled solvers and the t = 0 plan (which does not depend on the seed) are built once
and reused for every seed; the agents are re-initialised from that plan, so each seed computes exactly what
a fresh ``drmpc run`` computes.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import multiprocessing as mp
import os
import queue
import signal
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..core import plain, write_text_atomic
from ..design import AgentParams, derive_params, iss_regions, require_guarantees
from ..errors import BatchError, ScenarioError
from ..report import BREAK_ORDER, OUTCOMES, THEORY, check_run
from ..run import DistributedTeam, run
from ..scenario import Scenario, load_scenario

FORMAT_VERSION = 1

#: columns of ``runs.csv`` before the per-agent final errors
TABLE_COLUMNS: tuple[str, ...] = (
    "seed",
    "verdict",
    "guarantee",
    "first_break",
    "first_theory_break",
    "min_agent_distance",
    "min_agent_step",
    "min_agent_pair",
    "min_obstacle_distance",
    "min_obstacle_step",
    "min_obstacle_pair",
    "collisions",
    "d_min_violations",
    "input_violations",
    "max_input_violation",
    "state_violations",
    "max_state_violation",
    "fallbacks",
    "injected_failures",
    "infeasible_steps",
    "iss_ok",
    "total_cost",
    "steps",
    "wall_s",
)

INPUT_TOL = 1e-6
STATE_TOL = 1e-9


@dataclass
class BatchResult:
    rows: list[dict[str, Any]]
    summary: dict[str, Any]
    ran: list[int] = field(default_factory=list)  # the seeds computed by this call (not read from disk)
    interrupted: bool = False


# ---------------------------------------------------------------------------------------------------------
# one seed


class _ReusableTeam(DistributedTeam):
    """A distributed team whose solvers and t = 0 plan serve many runs of the same scenario."""

    def plan_initial(self):  # type: ignore[no-untyped-def]  # same signature as the base class
        if self.init is None:
            super().plan_initial()
        return self.init

    def reset_failures(self) -> None:
        self._failures = {}
        for ag in self.agents:
            ag.force_failure(set())


_CACHE: dict[str, tuple[_ReusableTeam, list[AgentParams]]] = {}


def _team(scenario: Scenario) -> tuple[_ReusableTeam, list[AgentParams]]:
    key = replace(scenario, seed=0).fingerprint()
    if key not in _CACHE:
        _CACHE.clear()
        team = _ReusableTeam(scenario, workers=1)
        _CACHE[key] = (team, team.params)
    return _CACHE[key]


def _pair(names: list[str] | None) -> str:
    return "-".join(names) if names else ""


def run_seed(scenario: Scenario, seed: int, *, force: bool = False) -> dict[str, Any] | None:
    """Run one seed of a batch and return its record (``None`` when the run was interrupted).

    The record holds the table ``row``, the guarantee ``check`` (:func:`drmpc.report.guarantees.check_run`) and
    the fallback ``events``.
    """
    from ..report import metrics

    sc = replace(scenario, seed=int(seed))
    team, params = _team(sc)
    team.reset_failures()
    plan_inputs: list[np.ndarray] = []

    def collect(done: int, total: int, results: list[Any]) -> None:
        plan_inputs.append(np.array([r.U for r in results], float))

    t0 = time.perf_counter()
    log = run(sc, controller=team, force=force, progress=collect)
    wall = time.perf_counter() - t0
    if log.interrupted:
        return None
    U = np.array(plan_inputs).transpose(1, 0, 2, 3) if plan_inputs else None
    summ = metrics.summarize(log, input_tol=INPUT_TOL, state_tol=STATE_TOL)
    chk = check_run(log, params, plan_inputs=U, input_tol=INPUT_TOL, state_tol=STATE_TOL)
    iv = metrics.input_violation(log)
    sv = metrics.state_violation(log)
    ma, mo = summ["min_agent_distance"], summ["min_obstacle_distance"]
    counts = chk["counts"]
    ok = (
        summ["collisions"] == 0
        and summ["safe_distance_violations"] == 0
        and int(np.sum(iv > INPUT_TOL)) == 0
        and int(np.sum(sv > STATE_TOL)) == 0
        and counts["infeasible"] == 0
        and chk["iss_ok"]
    )
    first, first_t = chk["first"], chk["first_theory"]
    row: dict[str, Any] = {
        "seed": int(seed),
        "verdict": summ["verdict"],
        "guarantee": "ok" if ok else "broken",
        "first_break": f"{first['metric']}@{first['step']}" if first else "",
        "first_theory_break": f"{first_t['metric']}@{first_t['step']}" if first_t else "",
        "min_agent_distance": ma["value"],
        "min_agent_step": ma["step"],
        "min_agent_pair": _pair(ma["agents"]),
        "min_obstacle_distance": mo["value"],
        "min_obstacle_step": mo["step"],
        "min_obstacle_pair": _pair([mo["agent"], mo["obstacle"]] if mo["agent"] else None),
        "collisions": summ["collisions"],
        "d_min_violations": summ["safe_distance_violations"],
        "input_violations": int(np.sum(iv > INPUT_TOL)),
        "max_input_violation": summ["max_input_violation"],
        "state_violations": int(np.sum(sv > STATE_TOL)),
        "max_state_violation": summ["max_state_violation"],
        "fallbacks": summ["fallbacks"],
        "injected_failures": counts["injected"],
        "infeasible_steps": counts["infeasible"],
        "iss_ok": bool(chk["iss_ok"]),
        "total_cost": summ["total_cost"],
        "steps": log.n_steps,
        "wall_s": wall,
    }
    for aid, v in summ["final_goal_distance"].items():
        row[f"final_error_{aid}"] = v
    events = [e for e in log.events if e.get("kind") != "interrupted"]
    return plain({"seed": int(seed), "row": row, "check": chk, "events": events}, finite=True)


# ---------------------------------------------------------------------------------------------------------
# files


def batch_id(scenario: Scenario, force: bool) -> str:
    """Identifies a batch: the scenario as run (every default filled in, base seed included) and ``force``."""
    text = json.dumps({"scenario": scenario.to_dict(), "force": bool(force)}, sort_keys=True, default=float)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def seed_file(out: Path, seed: int) -> Path:
    return Path(out) / "seeds" / f"seed_{int(seed):05d}.json"


def read_seed_files(out: Path, bid: str) -> dict[int, dict[str, Any]]:
    """The finished seeds of batch ``bid`` in ``out/seeds`` (BatchError if a file belongs to another)."""
    folder = Path(out) / "seeds"
    found: dict[int, dict[str, Any]] = {}
    if not folder.is_dir():
        return found
    for f in sorted(folder.glob("seed_*.json")):
        try:
            rec = json.loads(f.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise BatchError("--resume", f"{f} is unreadable ({exc}); delete it and resume again") from None
        if not isinstance(rec, dict) or rec.get("batch") != bid:
            raise BatchError(
                "--out",
                f"{f} belongs to another batch (another scenario, disturbance, failures or --force); use a "
                "new --out folder or delete the old one",
            )
        found[int(rec["seed"])] = rec
    return found


def _write_seed(out: Path, bid: str, rec: dict[str, Any]) -> None:
    rec = {"format": FORMAT_VERSION, "batch": bid, **rec}
    write_text_atomic(seed_file(out, rec["seed"]), json.dumps(rec, indent=1, allow_nan=False) + "\n")


def table_rows(records: dict[int, dict[str, Any]]) -> list[dict[str, Any]]:
    return [records[s]["row"] for s in sorted(records)]


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def write_table(rows: list[dict[str, Any]], path: Path) -> Path:
    """``runs.csv``: one row per seed, sorted by seed; floats in their shortest exact form."""
    extra = sorted({k for r in rows for k in r if k not in TABLE_COLUMNS})
    cols = list(TABLE_COLUMNS) + extra
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in sorted(rows, key=lambda r: r["seed"]):
        w.writerow([_cell(r.get(c)) for c in cols])
    return write_text_atomic(path, buf.getvalue())


# ---------------------------------------------------------------------------------------------------------
# summary


def _worst(rows: list[dict[str, Any]], key: str, *, low: bool) -> dict[str, Any] | None:
    vals = [r for r in rows if r.get(key) is not None]
    if not vals:
        return None
    r = (min if low else max)(vals, key=lambda r: r[key])
    return {"value": r[key], "seed": r["seed"]}


def summarize_batch(
    scenario: Scenario,
    records: dict[int, dict[str, Any]],
    *,
    seeds: list[int],
    reproduce: str,
    report: dict[str, Any],
    params: list[AgentParams],
    wall_s: float,
    workers: int,
    interrupted: bool = False,
) -> dict[str, Any]:
    """Counts, worst cases (each with the seed and the command that reproduces it), the ISS check per
    agent, the theory's assumption checks, and what broke first."""
    rows = table_rows(records)
    ids = list(scenario.agent_ids)

    def cmd(seed: int) -> str:
        return reproduce.format(seed=seed)

    def tot(key: str) -> int:
        return int(sum(int(r.get(key) or 0) for r in rows))

    def nseeds(key: str) -> int:
        return int(sum(1 for r in rows if (r.get(key) or 0) > 0))

    counts = {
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
        "iss_failures": sum(not r["iss_ok"] for r in rows),
    }
    worst: dict[str, Any] = {}
    for key, low in (
        ("min_agent_distance", True),
        ("min_obstacle_distance", True),
        ("max_input_violation", False),
        ("max_state_violation", False),
        ("total_cost", False),
        ("wall_s", False),
    ):
        w = _worst(rows, key, low=low)
        if w is not None:
            r = records[w["seed"]]["row"]
            if key.startswith("min_"):
                stem = key[: -len("_distance")]
                w.update(step=r.get(f"{stem}_step"), pair=r.get(f"{stem}_pair"))
            w["reproduce"] = cmd(w["seed"])
        worst[key] = w
    iss: dict[str, Any] = {}
    regions = {reg.agent: reg for reg in iss_regions(scenario, params)}
    for aid in ids:
        fin = [(records[s]["check"]["agents"][aid]["final_error"], s) for s in sorted(records)]
        tail = [(records[s]["check"]["agents"][aid]["tail_max_error"], s) for s in sorted(records)]
        entry = [records[s]["check"]["agents"][aid]["entry_step"] for s in sorted(records)]
        ratio = [records[s]["check"]["agents"][aid]["max_J_over_pf_e2_in_level_set"] for s in sorted(records)]
        up = regions[aid].upsilon
        f_max = max(fin) if fin else (None, None)
        t_max = max(tail) if tail else (None, None)
        runs = [records[s]["check"]["agents"][aid].get("m", 0) for s in sorted(records)]
        fbs = [records[s]["check"]["agents"][aid].get("max_consecutive_fallbacks", 0) for s in sorted(records)]
        m = max(runs, default=0)
        iss[aid] = {
            "upsilon": up,
            "max_consecutive_fallbacks": max(fbs, default=0),
            "m": m,
            "upsilon_with_m": regions[aid].upsilon_with(m),
            "max_final_error": f_max[0],
            "max_final_error_seed": f_max[1],
            "max_tail_error": t_max[0],
            "max_tail_error_seed": t_max[1],
            "latest_entry_step": None if not entry or None in entry else max(entry),
            "max_J_over_pf_e2": max(ratio) if ratio else None,
            "ok": bool(fin) and all(records[s]["check"]["agents"][aid]["iss_ok"] for s in records),
            "region": regions[aid].as_dict(),
        }
    assumptions = {
        k: int(sum(records[s]["check"]["counts"].get(k, 0) for s in records))
        for k in (
            "candidate_bound",
            "solver_optimality",
            "upper_bound",
            "upper_bound_checked",
            "fallbacks_in_level_set",
        )
    }
    first_break: dict[str, Any] = {}
    for metric in BREAK_ORDER:
        hits = [
            (records[s]["check"]["first_break"][metric]["step"], s, records[s]["check"]["first_break"][metric])
            for s in sorted(records)
            if metric in records[s]["check"]["first_break"]
        ]
        if hits:
            step, s, b = min(hits, key=lambda h: (h[0], h[1]))
            first_break[metric] = {
                "seeds": len(hits),
                "first_seed": s,
                "step": step,
                "detail": b["detail"],
                "reproduce": cmd(s),
            }

    def earliest(group: tuple[str, ...]) -> dict[str, Any] | None:
        found = [m for m in group if m in first_break]
        if not found:
            return None
        m = min(found, key=lambda k: (first_break[k]["step"], group.index(k)))
        return {"metric": m, **first_break[m]}

    outcome_ok = (
        len(rows) > 0
        and counts["collisions"] == 0
        and counts["d_min_violations"] == 0
        and counts["input_violations"] == 0
        and counts["state_violations"] == 0
        and counts["infeasible_steps"] == 0
        and all(v["ok"] for v in iss.values())
    )
    missing = sorted(set(seeds) - set(records))
    plant = scenario.plant
    return plain(
        {
            "scenario": scenario.name,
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
            "check": "PASS" if outcome_ok and not missing else ("INCOMPLETE" if outcome_ok else "FAIL"),
            "counts": counts,
            "worst": worst,
            "iss": iss,
            "assumptions": assumptions,
            "first_break": first_break,
            "first": earliest(OUTCOMES),
            "first_theory": earliest(THEORY),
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
        f"solves in {c['seeds_with_infeasible_steps']} seeds)",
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


# ---------------------------------------------------------------------------------------------------------
# the batch


def _worker(doc: dict[str, Any], force: bool, out: str, bid: str, tasks: Any, results: Any) -> None:
    """A batch worker process: runs seeds from ``tasks``, writes each seed file, reports on ``results``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's business; it kills us
    try:
        scenario = load_scenario(doc)
        while True:
            seed = tasks.get()
            if seed is None:
                break
            try:
                rec = run_seed(scenario, seed, force=force)
            except ScenarioError as exc:
                results.put(("scenario_error", seed, exc.path, exc.message))
                break
            except Exception:  # reported to the parent, which stops the batch
                results.put(("error", seed, "", traceback.format_exc()))
                break
            if rec is None:  # interrupted (a signal sent to this process alone)
                break
            _write_seed(Path(out), bid, rec)
            results.put(("done", seed, "", rec))
    except (EOFError, OSError, KeyboardInterrupt):
        pass


def run_batch(
    scenario: Scenario,
    seeds: int,
    out: str | os.PathLike[str],
    *,
    workers: int = 1,
    resume: bool = False,
    force: bool = False,
    reproduce: str | None = None,
    progress: Callable[[int, int, dict[str, Any]], None] | None = None,
) -> BatchResult:
    """Run seeds ``scenario.seed + k`` (k < ``seeds``) into ``out``; see the module docstring.

    Raises :class:`BatchError` when ``out`` holds another batch or finished seeds without ``resume``,
    :class:`~drmpc.run.team.GuaranteeError` when a §8 condition fails and not ``force``. A KeyboardInterrupt
    (Ctrl-C, or SIGTERM through the CLI) stops the batch: the finished seeds stay on disk, the table and the
    summary are written for them, and the result says ``interrupted``.
    """

    if seeds < 1:
        raise BatchError("--seeds", f"must be a positive integer, got {seeds}")
    out = Path(out)
    t0 = time.perf_counter()
    params, report = derive_params(scenario)
    require_guarantees(scenario, scenario.controller.method, report, force=force)
    bid = batch_id(scenario, force)
    all_seeds = [int(scenario.seed) + k for k in range(int(seeds))]
    done = read_seed_files(out, bid)
    if done and not resume:
        raise BatchError(
            "--out",
            f"{out} already holds {len(done)} finished seeds of this batch; pass --resume to complete it, or "
            "choose another --out folder",
        )
    for tmp in (out / "seeds").glob(".seed_*.tmp") if (out / "seeds").is_dir() else []:
        tmp.unlink(missing_ok=True)  # a worker killed while writing
    (out / "seeds").mkdir(parents=True, exist_ok=True)
    write_text_atomic(
        out / "batch.json",
        json.dumps(
            plain({"format": FORMAT_VERSION, "batch": bid, "force": force, "scenario": scenario.to_dict()}),
            indent=1,
        )
        + "\n",
    )
    todo = [s for s in all_seeds if s not in done]
    reproduce = reproduce or f"drmpc run {scenario.name} --seed {{seed}}"
    records = {s: r for s, r in done.items() if s in set(all_seeds)}
    ran: list[int] = []
    interrupted = False
    n_total = len(all_seeds)

    def finished(rec: dict[str, Any]) -> None:
        records[rec["seed"]] = rec
        ran.append(rec["seed"])
        if progress is not None:
            progress(len(records), n_total, rec)

    if todo and workers <= 1:
        try:
            for s in todo:
                rec = run_seed(scenario, s, force=force)
                if rec is None:
                    interrupted = True
                    break
                _write_seed(out, bid, rec)
                finished(rec)
        except KeyboardInterrupt:
            interrupted = True
    elif todo:
        interrupted = _run_parallel(scenario, todo, out, bid, force, min(workers, len(todo)), finished)
    wall = time.perf_counter() - t0
    summary = summarize_batch(
        scenario,
        records,
        seeds=all_seeds,
        reproduce=reproduce,
        report=report.as_dict(),
        params=params,
        wall_s=wall,
        workers=workers,
        interrupted=interrupted,
    )
    write_table(table_rows(records), out / "runs.csv")
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2, allow_nan=False) + "\n")
    return BatchResult(rows=table_rows(records), summary=summary, ran=ran, interrupted=interrupted)


def _run_parallel(
    scenario: Scenario,
    todo: list[int],
    out: Path,
    bid: str,
    force: bool,
    workers: int,
    finished: Callable[[dict[str, Any]], None],
) -> bool:
    """Run ``todo`` over ``workers`` processes; returns True when interrupted."""
    ctx = mp.get_context("spawn")
    tasks: Any = ctx.Queue()
    results: Any = ctx.Queue()
    for s in todo:
        tasks.put(s)
    for _ in range(workers):
        tasks.put(None)
    doc = scenario.to_dict()
    procs = [
        ctx.Process(target=_worker, args=(doc, force, str(out), bid, tasks, results), daemon=True)
        for _ in range(workers)
    ]
    pending = set(todo)
    failure: tuple[str, int, str, str] | None = None
    try:
        for p in procs:
            p.start()
        while pending:
            try:
                kind, seed, path, payload = results.get(timeout=0.5)
            except queue.Empty:
                if not any(p.is_alive() for p in procs):
                    try:  # a result may have arrived just before the last worker left
                        kind, seed, path, payload = results.get(timeout=1.0)
                    except queue.Empty:
                        failure = ("error", min(pending), "", "every worker process exited early")
                        break
                else:
                    continue
            if kind == "done":
                pending.discard(seed)
                finished(payload)
            else:
                failure = (kind, seed, path, payload)
                break
    except KeyboardInterrupt:
        return True
    finally:
        started = [p for p in procs if p.pid is not None]
        for p in started:
            if p.is_alive():
                p.kill()
        for p in started:
            p.join(timeout=10)
        for q in (tasks, results):  # never block the exit on a queue nobody reads any more
            q.cancel_join_thread()
            q.close()
    if failure is not None:
        kind, seed, path, payload = failure
        if kind == "scenario_error":
            raise BatchError(path, f"seed {seed}: {payload}")
        raise RuntimeError(f"seed {seed} failed in a worker process:\n{payload}")
    return False


def batch_progress(enabled: bool) -> Callable[[int, int, dict[str, Any]], None]:
    """A one-line progress bar over seeds on stderr."""
    t0 = time.perf_counter()
    state = {"unsafe": 0, "fallbacks": 0, "n": 0}

    def show(done: int, total: int, rec: dict[str, Any]) -> None:
        row = rec["row"]
        state["n"] += 1
        state["unsafe"] += row["guarantee"] != "ok"
        state["fallbacks"] += int(row["fallbacks"] or 0)
        if not enabled:
            return
        width = 30
        frac = done / max(total, 1)
        bar = "#" * int(frac * width) + "-" * (width - int(frac * width))
        el = time.perf_counter() - t0
        rate = el / max(state["n"], 1)
        eta = rate * (total - done)
        sys.stderr.write(
            f"\r  [{bar}] {done}/{total} seeds  {el:6.1f}s  eta {eta:5.0f}s  broken {state['unsafe']}  "
            f"fallbacks {state['fallbacks']}"
        )
        sys.stderr.flush()
        if done == total:
            sys.stderr.write("\n")

    return show
