"""Monte Carlo batches: many closed-loop runs of one scenario under independent disturbance realisations.

Seed ``k`` of a batch of ``K`` is ``scenario.seed + k`` (k = 0..K-1): the run of that seed is exactly
``drmpc run SCENARIO --seed S`` with the batch's flags, so every row of the table can be reproduced alone.
Each seed's result is written atomically to ``DIR/seeds/seed_SSSSS.json`` as soon as it finishes; an
interrupted batch keeps every finished seed, and ``resume=True`` runs only the missing ones. The table
(``runs.csv``) and the summary (``summary.json``) are rebuilt from the seed files, sorted by seed, so an
interrupted-then-resumed batch gives the same files as an uninterrupted one (the wall times aside). The
files are :mod:`drmpc.studies.batch_files`, the summary :mod:`drmpc.studies.batch_summary`; this module runs
the seeds (in this process or in worker processes).

Within a process the compiled solvers and the t = 0 plan (which does not depend on the seed) are built once
and reused for every seed; the agents are re-initialised from that plan, so each seed computes exactly what
a fresh ``drmpc run`` computes.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import queue
import signal
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..core import plain, write_text_atomic
from ..design import AgentParams, derive_params, require_guarantees
from ..errors import BatchError, ScenarioError
from ..report import check_run
from ..run import DistributedTeam, run
from ..scenario import Scenario, load_scenario
from .batch_files import FORMAT_VERSION, batch_id, read_seed_files, table_rows, write_seed, write_table
from .batch_summary import summarize_batch
from .progress import ProgressLine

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


def run_seed(scenario: Scenario, seed: int, *, force: bool = False, plant: str | None = None) -> dict[str, Any] | None:
    """Run one seed of a batch and return its record (``None`` when the run was interrupted).

    The record holds the table ``row``, the guarantee ``check`` (:func:`drmpc.report.guarantees.check_run`) and
    the fallback ``events``. ``plant`` names the plant (:func:`drmpc.run.run`; None: the scenario's own).
    """
    from ..report import metrics

    sc = replace(scenario, seed=int(seed))
    team, params = _team(sc)
    team.reset_failures()
    plan_inputs: list[np.ndarray] = []

    def collect(done: int, total: int, results: list[Any]) -> None:
        plan_inputs.append(np.array([r.U for r in results], float))

    t0 = time.perf_counter()
    log = run(sc, controller=team, force=force, progress=collect, plant=plant)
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
        "suboptimal_steps": int(summ.get("suboptimal", 0)),
        "iss_ok": bool(chk["iss_ok"]),
        "total_cost": summ["total_cost"],
        "steps": log.n_steps,
        "wall_s": wall,
    }
    for aid, v in summ["final_goal_distance"].items():
        row[f"final_error_{aid}"] = v
    events = [e for e in log.events if e.get("kind") != "interrupted"]
    rec = {"seed": int(seed), "row": row, "check": chk, "events": events}
    if summ.get("plant_collision_flags") is not None:  # a plant that flags collisions itself (ir-sim)
        rec["plant_collision_flags"] = summ["plant_collision_flags"]
    return plain(rec, finite=True)


# ---------------------------------------------------------------------------------------------------------
# the batch


def _worker(
    doc: dict[str, Any], force: bool, out: str, bid: str, tasks: Any, results: Any, plant: str | None = None
) -> None:
    """A batch worker process: runs seeds from ``tasks``, writes each seed file, reports on ``results``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's business; it kills us
    try:
        scenario = load_scenario(doc)
        while True:
            seed = tasks.get()
            if seed is None:
                break
            try:
                rec = run_seed(scenario, seed, force=force, plant=plant)
            except ScenarioError as exc:
                results.put(("scenario_error", seed, exc.path, exc.message))
                break
            except Exception:  # reported to the parent, which stops the batch
                results.put(("error", seed, "", traceback.format_exc()))
                break
            if rec is None:  # interrupted (a signal sent to this process alone)
                break
            write_seed(Path(out), bid, rec)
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
    plant: str | None = None,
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
    if plant not in (None, "default"):  # another plant is another batch (the default's id is unchanged)
        bid = f"{bid}-{plant}"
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
            plain(
                {
                    "format": FORMAT_VERSION,
                    "batch": bid,
                    "force": force,
                    "scenario": scenario.to_dict(),
                    **({} if plant in (None, "default") else {"plant": plant}),
                }
            ),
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
                rec = run_seed(scenario, s, force=force, plant=plant)
                if rec is None:
                    interrupted = True
                    break
                write_seed(out, bid, rec)
                finished(rec)
        except KeyboardInterrupt:
            interrupted = True
    elif todo:
        try:
            interrupted = _run_parallel(scenario, todo, out, bid, force, min(workers, len(todo)), finished, plant)
        except KeyboardInterrupt:  # the signal came while the workers were being stopped
            interrupted = True
    if interrupted:
        # a seed whose file was written but whose result was not taken in when the interrupt came (a worker's
        # result still in the queue, or the signal between write_seed and finished) is finished all the same:
        # the table and the summary hold every seed file on disk, as a resume reads them
        wanted = set(todo)
        for s, rec in sorted(read_seed_files(out, bid).items()):
            if s in wanted and s not in ran:
                finished(rec)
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
    if plant not in (None, "default"):
        flags = [r["plant_collision_flags"] for r in records.values() if r.get("plant_collision_flags")]
        summary["plant"] = {
            "name": plant,
            "collision_robot_steps": sum(int(f["collision_robot_steps"]) for f in flags),
            "seeds_with_collision_flags": sorted(
                s for s, r in records.items() if (r.get("plant_collision_flags") or {}).get("collision_robot_steps")
            ),
        }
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
    plant: str | None = None,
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
        ctx.Process(target=_worker, args=(doc, force, str(out), bid, tasks, results, plant), daemon=True)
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
    """A one-line progress bar over seeds on stderr (a :class:`~drmpc.studies.progress.ProgressLine`)."""
    line = ProgressLine(enabled)
    state = {"unsafe": 0, "fallbacks": 0, "n": 0}

    def show(done: int, total: int, rec: dict[str, Any]) -> None:
        row = rec["row"]
        state["n"] += 1
        state["unsafe"] += row["guarantee"] != "ok"
        state["fallbacks"] += int(row["fallbacks"] or 0)
        if not enabled:
            return
        el = line.elapsed()
        eta = el / max(state["n"], 1) * (total - done)  # from the seeds this call ran (a resume skips the others)
        line.update(
            done,
            total,
            f"seeds  {el:6.1f}s  eta {eta:5.0f}s  broken {state['unsafe']}  fallbacks {state['fallbacks']}",
        )

    return show
