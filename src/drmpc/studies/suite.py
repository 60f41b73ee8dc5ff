"""``drmpc compare --suite nav``: every scenario of a navigation suite, for every method and seed, in one table.

A suite is a list of scenarios (:data:`SUITES`: ``nav`` is the public navigation suite of built-ins, generated
by ``benchmarks/make_suite.py``; any comma-separated list of built-in names or files works too). Each
(scenario, method, seed) is one closed-loop run of :func:`drmpc.run.run` with the scenario's ``seed``
replaced by ``scenario.seed + k`` (k = 0..K-1: every draw is seeded from the scenario) and the plant's draw set
to ``draw`` (default ``adversarial``: on the boundary of W, toward the nearest threat) unless ``draw`` is None
(the scenario's own). The runs go to worker processes like ``compare``'s (:func:`drmpc.studies.compare.run_tasks`)
and each row reuses ``compare``'s metrics (:func:`drmpc.studies.compare.run_metrics`, which reads
:func:`drmpc.report.metrics.summarize`: exact polygon distances at the sampling instants and over the
continuous motion between them, :mod:`drmpc.report.intersample`). What the suite adds per run:

* **success**: the run completed, every robot's head point is within ``goal_tolerance`` of its goal from some
  step on to the end (by the step limit, ``steps``), and no collision (distance <= 0) at or between samples;
* **makespan**: the first time from which every robot stays within the tolerance (None when not reached);
* **unsafe runs**: runs whose verdict (:func:`drmpc.report.metrics.summarize`, the same exact geometry for every
  method) is unsafe: a collision or a d_min violation at or between the samples;
* **path length**: each robot's head-point path along the arcs of its applied inputs
  (:func:`drmpc.studies.compare.path_lengths`: it does not depend on the control rate), mean over the robots;
* **cost**: the time-integrated stage cost ``cost ∫ dt`` (the stage costs times the run's own step, so a peer
  at dt / k is not charged k times per period), mean over the runs;
* **stalls** (:func:`stalls`): robot i is *stalled* at step t >= w (w = ``stall_window`` / dt steps) when it is
  not within the tolerance of its goal at t and its distance to the goal has fallen by less than
  ``stall_progress`` over the window (d(t - w) - d(t) < stall_progress: waiting, stuck, or oscillating); a stall is a
  maximal run of stalled steps of one robot, ``stalled_s`` their total length in robot-seconds;
* **solve times**: p50, p99 and max of the per-agent solve times of the run (solved steps, as ``summarize``).

A run that is refused (a §8 condition fails, no initial plan: :class:`~drmpc.errors.ScenarioError`) or raises
is a row whose ``status`` says why, never a crash of the suite. Outputs (:func:`write_suite`): ``suite.csv``
(one row per scenario and method), ``suite.md`` (the same as a table, with the definitions and every run that
did not complete) and ``suite_runs.csv`` (one row per scenario, method and seed).
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..core import write_text_atomic
from ..errors import ScenarioError
from ..report import save_run
from ..scenario import DRAWS, Scenario, load_scenario
from .compare import RUN_COLUMNS, csv_text, num, parse_methods, run_metrics, run_tasks, steps_within
from .compare import path_lengths as arc_lengths
from .progress import ProgressLine

#: the registered suites: name -> scenario names (built-ins)
SUITES: dict[str, tuple[str, ...]] = {
    "nav": ("circle8", "circle16", "circle32", "doorway", "doorway4", "warehouse", "forest", "corridor"),
}
DEFAULT_SUITE_METHODS: tuple[str, ...] = ("robust",)
GOAL_TOLERANCE = 0.1  # m
STALL_WINDOW = 5.0  # s
STALL_PROGRESS = 0.25  # m

#: what the suite adds to ``compare``'s run columns
EXTRA_COLUMNS: tuple[str, ...] = (
    "success",
    "reached",
    "makespan_s",
    "path_length",
    "stalls",
    "stalled_s",
    "solve_ms_p50",
    "solve_ms_p99",
    "solve_ms_max",
)

#: columns of ``suite_runs.csv``
SUITE_RUN_COLUMNS: tuple[str, ...] = ("scenario", *RUN_COLUMNS[:3], *EXTRA_COLUMNS, *RUN_COLUMNS[3:])

#: columns of ``suite.csv``
SUITE_COLUMNS: tuple[str, ...] = (
    "scenario",
    "method",
    "agents",
    "obstacles",
    "control_period",
    "seeds",
    "runs_ok",
    "success_runs",
    "success_rate",
    "unsafe_runs",
    "collisions_continuous_total",
    "d_min_violations_continuous_total",
    "collisions_sampled_total",
    "d_min_violations_sampled_total",
    "stalls_total",
    "stalled_s_total",
    "reached_runs",
    "makespan_s_mean",
    "makespan_s_max",
    "path_length_mean",
    "total_cost_mean",
    "cost_integral_mean",
    "min_agent_distance_continuous_min",
    "min_obstacle_distance_continuous_min",
    "fallbacks_total",
    "solve_ms_p50_median",
    "solve_ms_p99_max",
    "solve_ms_max",
    "wall_s_total",
    "not_run",
)


@dataclass
class SuiteResult:
    scenarios: tuple[Scenario, ...]  # as given (seed: the first one)
    methods: tuple[str, ...]
    seeds: int
    draw: str | None
    goal_tolerance: float
    rows: list[dict[str, Any]]  # one per (scenario, method, seed), in suite order
    table: list[dict[str, Any]]  # one per (scenario, method)
    out: Path | None = None
    command: str = ""
    wall_s: float = 0.0
    workers: int = 1
    files: dict[str, Path] = field(default_factory=dict)


# ---------------------------------------------------------------------------------------------------------
# the per-run measures


def goal_distances(states: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """(A, T+1) head-point distances to the goals."""
    P = np.asarray(states, float)[..., :2]
    return np.linalg.norm(P - np.asarray(goals, float).reshape(-1, 1, 2), axis=-1)


def stalls(
    states: np.ndarray,
    goals: np.ndarray,
    dt: float,
    *,
    tolerance: float = GOAL_TOLERANCE,
    window: float = STALL_WINDOW,
    progress: float = STALL_PROGRESS,
) -> tuple[np.ndarray, int]:
    """(stalled, episodes): the (A, T+1) mask of stalled robot-steps (module docstring) and the number of
    stalls (maximal runs of stalled steps, over all robots)."""
    d = goal_distances(states, goals)
    w = max(1, int(round(window / dt)))
    stalled = np.zeros(d.shape, dtype=bool)
    if d.shape[1] > w:
        stalled[:, w:] = (d[:, w:] > tolerance) & (d[:, :-w] - d[:, w:] < progress)
    starts = stalled & ~np.concatenate([np.zeros((d.shape[0], 1), bool), stalled[:, :-1]], axis=1)
    return stalled, int(starts.sum())


def path_lengths(states: np.ndarray) -> np.ndarray:
    """(A,) head-point path lengths over the sampled steps (chords: shorter at a coarser rate; the suite's
    column is :func:`drmpc.studies.compare.path_lengths`, the arcs of the applied inputs)."""
    P = np.asarray(states, float)[..., :2]
    return np.linalg.norm(np.diff(P, axis=1), axis=-1).sum(axis=1) if P.shape[1] > 1 else np.zeros(P.shape[0])


def suite_measures(log: Any, summary: dict[str, Any], *, tolerance: float = GOAL_TOLERANCE) -> dict[str, Any]:
    """The :data:`EXTRA_COLUMNS` of one finished run (``summary``: its ``summarize``)."""
    sc = log.scenario
    goals = np.array([a.goal for a in sc.agents], float).reshape(-1, 2)
    within = steps_within(log.states, goals, [tolerance] * sc.n_agents)
    stalled, episodes = stalls(log.states, goals, log.dt, tolerance=tolerance)
    ev = summary["safety_events"]
    collided = ev["sampled"]["collisions"] + ev["continuous"]["collisions"] > 0
    status = np.asarray(log.status).astype(str)
    ms = np.asarray(log.solve_ms, float)[np.isin(status, ["ok", "fallback"])]
    ms = ms[np.isfinite(ms)]
    pct = (lambda q: float(np.percentile(ms, q))) if ms.size else (lambda q: None)
    return {
        "success": bool(within is not None and not collided and not log.interrupted),
        "reached": within is not None,
        "makespan_s": None if within is None else within * float(log.dt),
        "path_length": float(arc_lengths(log).mean()) if sc.n_agents else None,
        "stalls": episodes,
        "stalled_s": float(stalled.sum() * log.dt),
        "solve_ms_p50": pct(50),
        "solve_ms_p99": pct(99),
        "solve_ms_max": float(ms.max()) if ms.size else None,
    }


def refusal(message: str) -> str:
    """The ``status`` of a refused run: ``refused:`` and the failing §8 conditions (their ids and names, once
    each) when the message lists them, else its first line."""
    failing: list[str] = []
    for line in message.splitlines():
        m = re.match(r"\s*FAIL\s+(\w+)\.\s+([^\[:]+)", line)
        if m and (item := f"{m.group(1)} ({m.group(2).strip()})") not in failing:
            failing.append(item)
    if failing:
        return "refused: condition " + ", ".join(failing) + " fails"
    return f"refused: {message.splitlines()[0] if message else ''}"


def suite_case(
    doc: dict[str, Any],
    method: str,
    seed: int,
    out_dir: str | None = None,
    *,
    force: bool = False,
    figures: bool = False,
    plant: str | None = None,
    goal_tolerance: float = GOAL_TOLERANCE,
) -> dict[str, Any]:
    """Run one (scenario document, method, seed) and return its ``suite_runs.csv`` row; a refused run (or
    one that raises) is a row whose ``status`` says why."""
    from ..report import metrics
    from ..run import run

    row: dict[str, Any] = dict.fromkeys(SUITE_RUN_COLUMNS)
    row.update(scenario=str(doc.get("name")), method=method, seed=int(seed), success=False)
    t0 = time.perf_counter()
    try:
        sc = load_scenario({**doc, "seed": int(seed)})
        log = run(sc, method=method, force=force, plant=plant)
        summary = metrics.summarize(log)
        row.update(run_metrics(log, sc, summary))
        row.update(suite_measures(log, summary, tolerance=goal_tolerance))
        if out_dir is not None:
            save_run(log, Path(out_dir), figures=figures)
    except ScenarioError as exc:  # refused by its conditions, no initial plan ...
        row["status"] = refusal(exc.message)
    except Exception as exc:  # noqa: BLE001 - a run that raises is a row of the table, not the end of the suite
        row["status"] = f"error: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
    row["wall_s"] = time.perf_counter() - t0
    return row


# ---------------------------------------------------------------------------------------------------------
# the suite


def suite_scenarios(suite: str | Sequence[str | Scenario]) -> tuple[Scenario, ...]:
    """A registered suite name, a comma-separated list of scenarios (built-in names or files), or a list of
    names, files and scenarios -> the scenarios (each validated; a bad one raises before anything runs)."""
    if isinstance(suite, str):
        items: list[str | Scenario] = list(SUITES[suite]) if suite in SUITES else [s.strip() for s in suite.split(",")]
    else:
        items = list(suite)
    items = [s for s in items if not (isinstance(s, str) and not s)]
    if not items:
        raise ScenarioError("--suite", f"expected a suite ({', '.join(SUITES)}) or a comma-separated list of scenarios")
    return tuple(s if isinstance(s, Scenario) else load_scenario(s) for s in items)


def run_suite(
    suite: str | Sequence[str | Scenario],
    methods: str | Sequence[str] = DEFAULT_SUITE_METHODS,
    *,
    seeds: int = 1,
    workers: int = 1,
    out: str | Path | None = None,
    draw: str | None = "adversarial",
    steps: int | None = None,
    goal_tolerance: float = GOAL_TOLERANCE,
    force: bool = False,
    figures: bool = False,
    plant: str | None = None,
    progress: Callable[[dict[str, Any], int, int], None] | None = None,
    command: str = "",
) -> SuiteResult:
    """Run every scenario of ``suite`` for every method on seeds ``seed .. seed + seeds - 1`` of each scenario,
    in ``workers`` processes; with ``out`` write :func:`write_suite`'s files and, for each scenario's first
    seed, every method's run folder ``<scenario>/<method>/`` (PNG figures only with ``figures``). ``draw``
    sets the plant's draw of w from W (None: the scenario's own); ``steps`` overrides every step limit."""
    t0 = time.perf_counter()
    methods = parse_methods(methods)
    for name, value in (("--seeds", seeds), ("--workers", workers)):
        if not (isinstance(value, int) and value >= 1):
            raise ScenarioError(name, f"expected a positive integer, found {value!r}")
    if steps is not None and not (isinstance(steps, int) and steps >= 1):
        raise ScenarioError("--steps", f"expected a positive integer, found {steps!r}")
    if draw is not None and draw not in DRAWS:
        raise ScenarioError("--disturbance", f"unknown draw {draw!r}; choose from {', '.join(DRAWS)}")
    if not (math.isfinite(goal_tolerance) and goal_tolerance > 0):
        raise ScenarioError("--goal-tolerance", f"expected a number > 0, found {goal_tolerance!r}")
    scenarios = suite_scenarios(suite)
    names = [sc.name for sc in scenarios]
    if len(set(names)) < len(names):
        raise ScenarioError("--suite", f"two scenarios share a name ({', '.join(names)}); the table is by name")
    out_path = Path(out) if out is not None else None
    tasks = []
    for sc in scenarios:
        doc = sc.to_dict()
        if steps is not None:
            doc["steps"] = int(steps)
        if draw is not None:
            doc["plant"] = {**doc.get("plant", {}), "draw": draw}
        for k in range(seeds):
            for m in methods:
                folder = str(out_path / sc.name / m) if out_path is not None and k == 0 else None
                tasks.append((doc, m, int(sc.seed) + k, folder))
    options = {"force": force, "figures": figures, "plant": plant, "goal_tolerance": float(goal_tolerance)}
    rows = run_tasks(suite_case, tasks, options, workers=workers, progress=progress)
    s_order, m_order = {n: k for k, n in enumerate(names)}, {m: k for k, m in enumerate(methods)}
    rows.sort(key=lambda r: (s_order[r["scenario"]], m_order[r["method"]], r["seed"]))
    res = SuiteResult(
        scenarios=scenarios,
        methods=methods,
        seeds=int(seeds),
        draw=draw,
        goal_tolerance=float(goal_tolerance),
        rows=rows,
        table=aggregate_suite(rows, scenarios, methods),
        out=out_path,
        command=command,
        wall_s=time.perf_counter() - t0,
        workers=int(workers),
    )
    if out_path is not None:
        res.files = write_suite(res, out_path)
    return res


def _vals(rows: list[dict[str, Any]], key: str) -> np.ndarray:
    return np.asarray([r[key] for r in rows if r.get(key) is not None], float)


def aggregate_suite(
    rows: list[dict[str, Any]], scenarios: Sequence[Scenario], methods: Sequence[str]
) -> list[dict[str, Any]]:
    """One ``suite.csv`` row per scenario and method: rates and totals over the seeds, means of the completed
    runs, the worst clearance (minimum), the median of the runs' p50 solve times and the largest p99 and max."""
    table = []
    for sc in scenarios:
        for m in methods:
            mine = [r for r in rows if r["scenario"] == sc.name and r["method"] == m]
            done = [r for r in mine if r["status"] == "ok"]

            def total(key: str, runs: list[dict[str, Any]] = done) -> int | None:
                v = _vals(runs, key)
                return int(v.sum()) if v.size else None

            def stat(key: str, how: Callable[[np.ndarray], Any], runs: list[dict[str, Any]] = done) -> float | None:
                v = _vals(runs, key)
                return float(how(v)) if v.size else None

            reasons = sorted({r["status"] for r in mine if r["status"] != "ok"})
            success = sum(bool(r["success"]) for r in mine)
            table.append(
                {
                    "scenario": sc.name,
                    "method": m,
                    "agents": sc.n_agents,
                    "obstacles": len(sc.obstacles),
                    "control_period": stat("control_period", np.mean),
                    "seeds": len(mine),
                    "runs_ok": len(done),
                    "success_runs": success,
                    "success_rate": success / len(mine) if mine else None,
                    "unsafe_runs": sum(r["verdict"] == "unsafe" for r in done),
                    "collisions_continuous_total": total("collisions_continuous"),
                    "d_min_violations_continuous_total": total("safe_distance_continuous"),
                    "collisions_sampled_total": total("collision_instants"),
                    "d_min_violations_sampled_total": total("safe_distance_instants"),
                    "stalls_total": total("stalls"),
                    "stalled_s_total": stat("stalled_s", np.sum),
                    "reached_runs": sum(bool(r["reached"]) for r in done),
                    "makespan_s_mean": stat("makespan_s", np.mean),
                    "makespan_s_max": stat("makespan_s", np.max),
                    "path_length_mean": stat("path_length", np.mean),
                    "total_cost_mean": stat("total_cost", np.mean),
                    "cost_integral_mean": stat("cost_integral", np.mean),
                    "min_agent_distance_continuous_min": stat("min_agent_distance_continuous", np.min),
                    "min_obstacle_distance_continuous_min": stat("min_obstacle_distance_continuous", np.min),
                    "fallbacks_total": total("fallbacks"),
                    "solve_ms_p50_median": stat("solve_ms_p50", np.median),
                    "solve_ms_p99_max": stat("solve_ms_p99", np.max),
                    "solve_ms_max": stat("solve_ms_max", np.max),
                    "wall_s_total": stat("wall_s", np.sum, mine),
                    "not_run": "; ".join(reasons),
                }
            )
    return table


# ---------------------------------------------------------------------------------------------------------
# output


def _md_cells(t: dict[str, Any]) -> list[str]:
    """The cells of one ``suite.csv`` row in ``suite.md`` (the order of :data:`MD_HEADERS`)."""

    def n(key: str, digits: int = 4) -> str:
        return num(t[key], digits)

    def count(key: str) -> str:
        return "n/a" if t[key] is None else str(t[key])

    ms = "/".join(n(k, 3) for k in ("solve_ms_p50_median", "solve_ms_p99_max", "solve_ms_max"))
    mk = "n/a" if t["makespan_s_mean"] is None else f"{n('makespan_s_mean', 3)} (max {n('makespan_s_max', 3)})"
    if t["runs_ok"] and t["reached_runs"] < t["runs_ok"]:
        mk += f"; {t['runs_ok'] - t['reached_runs']} of {t['runs_ok']} not reached"
    stall = "n/a" if t["stalls_total"] is None else f"{t['stalls_total']} ({n('stalled_s_total', 3)} s)"
    return [
        t["scenario"],
        t["method"],
        f"{t['agents']}/{t['obstacles']}",
        n("control_period", 3),
        f"{t['success_runs']}/{t['seeds']}",
        f"{t['unsafe_runs']}/{t['runs_ok']}",
        count("collisions_continuous_total"),
        count("d_min_violations_continuous_total"),
        stall,
        mk,
        n("path_length_mean"),
        n("cost_integral_mean"),
        n("min_agent_distance_continuous_min"),
        n("min_obstacle_distance_continuous_min"),
        count("fallbacks_total"),
        ms,
        "; ".join(_short(x) for x in t["not_run"].split("; ")) if t["not_run"] else "",
    ]


def _short(reason: str, limit: int = 160) -> str:
    """A reason's first sentence (at most ``limit`` characters), for a table cell."""
    first = reason.split(". ", 1)[0]
    return first if len(first) <= limit else first[: limit - 1] + "…"


MD_HEADERS: tuple[str, ...] = (
    "scenario",
    "method",
    "robots/obstacles",
    "period [s]",
    "success",
    "unsafe runs",
    "collisions (continuous)",
    "d_min violations (continuous)",
    "stalls (robot-s)",
    "makespan [s]",
    "path length/robot [m]",
    "cost ∫ dt",
    "min agent–agent [m]",
    "min agent–obstacle [m]",
    "fallbacks",
    "solve ms p50/p99/max",
    "not run",
)


def suite_markdown(res: SuiteResult) -> str:
    """``suite.md``: the set-up, the table, the definitions and every run that did not complete."""
    draw = res.draw or "the scenario's own"
    head = ["# Navigation suite", ""]
    if res.command:
        head += [f"`{res.command}`", ""]
    head += [
        f"{len(res.scenarios)} scenarios x {len(res.methods)} methods ({', '.join(res.methods)}) x {res.seeds} "
        f"seed(s) per scenario (the scenario's seed + 0..{res.seeds - 1}); disturbance draw: {draw}, inside W "
        f"unless the scenario scales it; goal tolerance {res.goal_tolerance:g} m; {res.workers} worker process(es), "
        f"{res.wall_s:.0f} s.",
        "",
    ]
    rule = "|" + "|".join(["---"] * 2 + ["---:"] * (len(MD_HEADERS) - 3) + ["---"]) + "|"
    lines = ["| " + " | ".join(MD_HEADERS) + " |", rule]
    lines += ["| " + " | ".join(_md_cells(t)) + " |" for t in res.table]
    notes = [
        "",
        f"Success: the run completed, every robot's head point stays within {res.goal_tolerance:g} m of its goal "
        "from some step on to the step limit, and no collision (body distance <= 0) at the sampling instants or "
        "over the continuous motion between them. Collisions and d_min violations: (step, pair) events over the "
        "continuous motion (exact arcs, sub-sampled with a bound; drmpc.report.intersample), totals over the "
        f"completed runs. Stalls: a robot not within the tolerance whose distance to its goal fell by less than "
        f"{STALL_PROGRESS:g} m over the last {STALL_WINDOW:g} s; a stall is a maximal run of such steps (count, and "
        "their total in robot-seconds). Makespan: the first time from which every robot stays within the "
        "tolerance (mean and max over the runs that reached). Unsafe runs: runs whose verdict is unsafe (a "
        "collision or a d_min violation at or between the samples, the same exact geometry for every method). "
        "Period: the method's control period (orca and cbf run k steps of dt / k per sampling period, each "
        "period's draw from W spread evenly over them). Path length: head-point path per robot along the arcs "
        "of the applied inputs, mean (rate-independent). Cost ∫ dt: Σ_t Σ_i (‖p_i − p_ri‖²_Q + ‖u_i‖²_R) × the "
        "control period, mean (rate-independent). Minimum distances: exact body distances over the "
        "continuous motion, the worst run. Solve ms: the median of the runs' p50, the largest p99 and max of the "
        "per-agent solve times (wall time on the machine that produced this table).",
    ]
    failed = [r for r in res.rows if r["status"] != "ok"]
    if failed:
        notes += ["", "Runs that did not complete:"]
        notes += [f"* {r['scenario']} {r['method']} seed {r['seed']}: {r['status']}" for r in failed]
    return "\n".join(head + lines + notes) + "\n"


def write_suite(res: SuiteResult, out: str | Path) -> dict[str, Path]:
    """Write ``suite.csv``, ``suite.md`` and ``suite_runs.csv`` into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    return {
        "suite.csv": write_text_atomic(out / "suite.csv", csv_text(SUITE_COLUMNS, res.table)),
        "suite.md": write_text_atomic(out / "suite.md", suite_markdown(res)),
        "suite_runs.csv": write_text_atomic(out / "suite_runs.csv", csv_text(SUITE_RUN_COLUMNS, res.rows)),
    }


def print_suite_progress(row: dict[str, Any], done: int, total: int) -> None:
    """A line per finished run on stderr."""
    what = row["status"] if row["status"] != "ok" else ("success" if row["success"] else "no success")
    if row["status"] == "ok":
        what += f", {row['verdict']}, {row['stalls']} stalls"
    text = f"{row['scenario']} {row['method']} seed {row['seed']}: {what} ({row['wall_s']:.1f} s)"
    ProgressLine(True, bar=False).update(done, total, text)
