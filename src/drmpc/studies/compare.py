"""``drmpc compare``: every method on the same disturbance realisations, the paper's Table 1 and Figs. 8-10.

Each (method, seed) pair is one closed-loop run of :func:`drmpc.run.team.run` on the same scenario with
``seed`` replaced. The plant's disturbance streams are seeded by the seed and the agent id only
(:func:`drmpc.run.team.agent_rng`) and draw one sample per agent and step whatever the state, so seed s gives the
same w(0), w(1), ... to every method (``runs.csv`` records a hash of each run's disturbance sequence).

With ``disturbance_scale`` the scenario's disturbance bound W is scaled -- the plant's draws *and* the bound
the robust controller's tube assumes -- so the robust guarantees still apply (when §8 passes).

Outputs (:func:`write_outputs`): ``table1.csv`` and ``table1.md`` (one row per method: mean ± std over the
seeds, counts as totals), ``runs.csv`` (one row per method and seed) and, for the first seed, every method's
own run folder ``<method>/`` (:meth:`drmpc.log.RunLog.save`); CAPF's folder also holds the analogues of the
paper's Figs. 8-10 (``fig8_trajectories.png``, ``fig9_inputs.png``, ``fig10_input_index.png``).
"""

from __future__ import annotations

import csv
import io
import math
import time
import zlib
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..core import write_text_atomic
from ..errors import ScenarioError
from ..report import save_run
from ..scenario import METHODS, DisturbanceSpec, Scenario, load_scenario
from .progress import ProgressLine

DEFAULT_METHODS: tuple[str, ...] = ("robust", "nominal", "capf", "centralized")

#: columns whose worst run is the largest value
_WORST_MAX = ("time_to_goal", "max_input_violation_before_clipping")

#: an agent is deadlocked when it ends outside its goal radius having moved less than DEADLOCK_DISTANCE [m]
#: over the last DEADLOCK_WINDOW [s] of the run (the whole run when shorter)
DEADLOCK_DISTANCE = 0.1
DEADLOCK_WINDOW = 5.0


#: per-run metrics: key -> (markdown header, how K seeds are combined: "mean" = mean ± std, "count" = total)
METRICS: dict[str, tuple[str, str]] = {
    "total_cost": ("total cost", "mean"),
    "min_agent_distance": ("min agent–agent [m]", "mean"),
    "min_obstacle_distance": ("min agent–obstacle [m]", "mean"),
    "min_agent_distance_continuous": ("min agent–agent, continuous [m]", "mean"),
    "min_obstacle_distance_continuous": ("min agent–obstacle, continuous [m]", "mean"),
    "collision_instants": ("collision instants", "count"),
    "safe_distance_instants": ("d_min-violation instants", "count"),
    "collisions_continuous": ("collisions between samples", "count"),
    "safe_distance_continuous": ("d_min violations between samples", "count"),
    "max_state_violation": ("max workspace violation [m]", "mean"),
    "max_input_violation": ("max input-bound violation", "mean"),
    "steps_to_goal": ("steps to goal", "mean"),
    "solve_ms_median": ("solve ms/agent-step median", "mean"),
    "solve_ms_p95": ("solve ms/agent-step p95", "mean"),
    "fallbacks": ("fallbacks", "count"),
    # rate-independent columns (the peers run at their own control period, docs/formulation.md §10)
    "control_period": ("control period [s]", "mean"),
    "success": ("successes", "count"),
    "deadlocked_agents": ("deadlocked agents", "count"),
    "time_to_goal": ("time to goal [s]", "mean"),
    "path_length": ("path length per agent [m]", "mean"),
    "cost_integral": ("cost ∫ dt", "mean"),
    "max_input_violation_before_clipping": ("max input-bound violation before clipping", "mean"),
}

#: minimum distances whose worst run the table reports too
_WORST = (
    "min_agent_distance",
    "min_obstacle_distance",
    "min_agent_distance_continuous",
    "min_obstacle_distance_continuous",
)

#: columns of ``runs.csv``
RUN_COLUMNS: tuple[str, ...] = (
    "method",
    "seed",
    "status",
    *METRICS,
    "verdict",
    "guarantees_hold",
    "wall_s",
    "disturbance_crc32",
)


def _table_columns() -> tuple[str, ...]:
    cols = ["method", "seeds", "runs_ok", "unsafe_runs"]
    for key, (_, kind) in METRICS.items():
        if kind == "count":
            cols.append(f"{key}_total")
        else:
            cols += [f"{key}_mean", f"{key}_std"]
        if key in _WORST or key in _WORST_MAX:
            cols.append(f"{key}_worst")
        if key == "steps_to_goal":
            cols.append("goal_reached_runs")
    return tuple(cols)


#: columns of ``table1.csv``
TABLE_COLUMNS: tuple[str, ...] = _table_columns()


@dataclass
class CompareResult:
    scenario: Scenario  # as run (disturbance scaled), with the first seed
    methods: tuple[str, ...]
    seeds: tuple[int, ...]
    disturbance_scale: float
    rows: list[dict[str, Any]]  # one per (method, seed), sorted by method order then seed
    table: list[dict[str, Any]]  # one per method
    out: Path | None = None
    command: str = ""
    wall_s: float = 0.0
    workers: int = 1
    folders: dict[str, Path] = field(default_factory=dict)


# ---------------------------------------------------------------------------------------------------------
# set-up


def scaled_scenario(scenario: Scenario, scale: float) -> Scenario:
    """The scenario with its disturbance bound W scaled by ``scale`` (the plant's draws and the controllers'
    assumed bound together)."""
    if not (isinstance(scale, (int, float)) and math.isfinite(scale) and scale >= 0):
        raise ScenarioError("--disturbance-scale", f"expected a finite number >= 0, found {scale!r}")
    if scale == 1.0:
        return scenario
    d = scenario.disturbance
    return replace(scenario, disturbance=DisturbanceSpec(position=d.position * scale, heading=d.heading * scale))


def parse_methods(text: str | Sequence[str]) -> tuple[str, ...]:
    """``"robust,nominal"`` (or a list) -> validated method names, in the given order, without repeats."""
    items = [m.strip() for m in text.split(",")] if isinstance(text, str) else [str(m).strip() for m in text]
    items = [m for m in items if m]
    if not items:
        raise ScenarioError("--methods", f"expected a comma-separated list of methods from {', '.join(METHODS)}")
    out: list[str] = []
    for m in items:
        if m not in METHODS:
            import difflib

            close = difflib.get_close_matches(m, METHODS, n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise ScenarioError("--methods", f"unknown method {m!r}; {hint}choose from {', '.join(METHODS)}")
        if m not in out:
            out.append(m)
    return tuple(out)


# ---------------------------------------------------------------------------------------------------------
# one run


def steps_within(states: np.ndarray, goals: np.ndarray, radii: Sequence[float]) -> int | None:
    """First step from which every agent stays within its radius of its goal to the end (None: not at the end)."""
    P = np.asarray(states, float)[..., :2]
    dist = np.linalg.norm(P - np.asarray(goals, float)[:, None, :], axis=-1)  # (A, T+1)
    inside = np.all(dist <= np.asarray(radii, float)[:, None], axis=0)
    if not inside.size or not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    return int(outside[-1] + 1) if outside.size else 0


def _save_capf_figures(log: Any, out: Path) -> None:
    from ..report.plots import plot_input_set, plot_inputs, plot_trajectories, save_figure

    for stem, fn in (
        ("fig8_trajectories", plot_trajectories),
        ("fig9_inputs", plot_inputs),
        ("fig10_input_index", plot_input_set),
    ):
        save_figure(fn(log), out / f"{stem}.png", 120)


def deadlocked_agents(
    states: np.ndarray,
    goals: np.ndarray,
    radii: Sequence[float],
    dt: float,
    *,
    distance: float = DEADLOCK_DISTANCE,
    window: float = DEADLOCK_WINDOW,
) -> int:
    """How many agents end outside their goal radius having moved less than ``distance`` [m] (head point,
    straight line) over the last ``window`` seconds of ``states (A, T+1, 3)`` sampled every ``dt``."""
    P = np.asarray(states, float)[..., :2]
    if P.shape[1] < 2:
        return 0
    back = min(P.shape[1] - 1, max(1, int(round(window / dt))))
    moved = np.linalg.norm(P[:, -1] - P[:, -1 - back], axis=-1)
    away = np.linalg.norm(P[:, -1] - np.asarray(goals, float), axis=-1) > np.asarray(radii, float)
    return int(np.sum(away & (moved < distance)))


def path_lengths(log: Any) -> np.ndarray:
    """``(A,)``: each head point's path length along the arcs of the applied inputs, ``sum dt |(v, ell omega)|``
    (the exact unicycle's head point moves at the constant speed |B(theta) u| within a step, so this does not
    depend on the rate; the disturbance's jumps are not counted)."""
    U = np.asarray(log.inputs, float)
    ell = np.array([a.robot.offset for a in log.scenario.agents], float)[:, None]
    return np.sum(np.hypot(U[..., 0], ell * U[..., 1]), axis=1) * float(log.dt)


def run_metrics(log: Any, sc: Scenario, summary: dict[str, Any] | None = None) -> dict[str, Any]:
    """The metric columns of a ``runs.csv`` row (``status`` and the :data:`METRICS` keys, the verdict, the
    disturbance hash) of a finished run ``log`` of ``sc``; ``summary`` is its
    :func:`drmpc.report.metrics.summarize` when already computed."""
    from ..design import derive_params
    from ..report import metrics

    m = metrics.summarize(log) if summary is None else summary
    robust_params, _ = derive_params(sc, "robust")
    goals = np.array([a.goal for a in sc.agents], float).reshape(-1, 2)
    radii = [p.alpha for p in robust_params]
    steps = steps_within(log.states, goals, radii)
    collisions = m["collisions"] + m["safety_events"]["continuous"]["collisions"]
    ctrl_meta = log.meta.get("controller", {}) if isinstance(log.meta, dict) else {}
    plant_meta = log.meta.get("plant", {}) if isinstance(log.meta, dict) else {}
    crc = plant_meta.get("disturbance_crc32") if isinstance(plant_meta, dict) else None
    if crc is None:
        crc = f"{zlib.crc32(np.ascontiguousarray(log.disturbance, dtype=np.float64).tobytes()):08x}"
    return dict(
        status="interrupted" if log.interrupted else "ok",
        total_cost=m["total_cost"],
        min_agent_distance=(m["min_agent_distance"] or {}).get("value"),
        min_obstacle_distance=(m["min_obstacle_distance"] or {}).get("value"),
        min_agent_distance_continuous=(m.get("min_agent_distance_continuous") or {}).get("value"),
        min_obstacle_distance_continuous=(m.get("min_obstacle_distance_continuous") or {}).get("value"),
        collision_instants=m["collisions"],
        safe_distance_instants=m["safe_distance_violations"],
        collisions_continuous=m["safety_events"]["continuous"]["collisions"],
        safe_distance_continuous=m["safety_events"]["continuous"]["d_min_violations"],
        max_state_violation=m["max_state_violation"],
        max_input_violation=m["max_input_violation"],
        steps_to_goal=steps,
        solve_ms_median=(m["solve_ms"] or {}).get("median"),
        solve_ms_p95=(m["solve_ms"] or {}).get("p95"),
        fallbacks=m["fallbacks"],
        verdict=m["verdict"],
        guarantees_hold=m["guarantees_hold"],
        disturbance_crc32=crc,
        control_period=float(log.dt),
        success=int(steps is not None and collisions == 0 and not log.interrupted),
        deadlocked_agents=deadlocked_agents(log.states, goals, radii, log.dt),
        time_to_goal=None if steps is None else steps * float(log.dt),
        path_length=float(np.mean(path_lengths(log))) if sc.n_agents else None,
        cost_integral=float(metrics.stage_costs(log).sum() * log.dt),
        max_input_violation_before_clipping=float(
            ctrl_meta.get("max_input_violation_before_clipping", m["max_input_violation"])
        ),
    )


def run_case(
    doc: dict[str, Any],
    method: str,
    seed: int,
    out_dir: str | None = None,
    *,
    force: bool = False,
    figures: bool = True,
    plant: str | None = None,
) -> dict[str, Any]:
    """Run one method on one seed; return its ``runs.csv`` row (``status`` says why a run did not complete).

    ``doc`` is the scenario document (plain data, so this runs in a worker process); with ``out_dir`` the run
    folder is written there (with figures; CAPF's also with Figs. 8-10). ``plant`` names the plant
    (:func:`drmpc.run.run`: None or ``"default"`` the scenario's own, ``"irsim"``).
    """
    from ..run import run

    row: dict[str, Any] = {k: None for k in RUN_COLUMNS}
    row.update(method=method, seed=int(seed))
    t0 = time.perf_counter()
    sc = load_scenario({**doc, "seed": int(seed)})
    try:
        log = run(sc, method=method, force=force, plant=plant)
    except ScenarioError as exc:  # guarantees fail (robust), no initial plan ...
        row.update(
            status=f"error: {type(exc).__name__}: {exc.message.splitlines()[0]}", wall_s=time.perf_counter() - t0
        )
        return row
    row.update(run_metrics(log, sc))
    if out_dir is not None:
        out = Path(out_dir)
        save_run(log, out, figures=figures)
        if figures and method == "capf":
            _save_capf_figures(log, out)
    row["wall_s"] = time.perf_counter() - t0
    return row


# ---------------------------------------------------------------------------------------------------------
# many runs


def run_tasks(
    fn: Callable[..., dict[str, Any]],
    tasks: Sequence[tuple[Any, ...]],
    options: dict[str, Any],
    *,
    workers: int = 1,
    progress: Callable[[dict[str, Any], int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """``fn(*task, **options)`` for every task, in this process (``workers`` 1) or in ``workers`` spawned
    processes (``fn`` a module-level function, the tasks plain data); the rows in the order they finished,
    ``progress(row, done, total)`` after each."""
    rows: list[dict[str, Any]] = []
    if workers == 1 or len(tasks) == 1:
        for n, task in enumerate(tasks, start=1):
            rows.append(fn(*task, **options))
            if progress is not None:
                progress(rows[-1], n, len(tasks))
        return rows
    import multiprocessing as mp

    with ProcessPoolExecutor(max_workers=int(workers), mp_context=mp.get_context("spawn")) as ex:
        futs = [ex.submit(fn, *task, **options) for task in tasks]
        for n, fut in enumerate(as_completed(futs), start=1):
            rows.append(fut.result())
            if progress is not None:
                progress(rows[-1], n, len(tasks))
    return rows


def compare(
    scenario: Scenario,
    methods: Sequence[str] = DEFAULT_METHODS,
    *,
    seeds: int = 1,
    out: str | Path | None = None,
    workers: int = 1,
    disturbance_scale: float = 1.0,
    force: bool = False,
    figures: bool = True,
    progress: Callable[[dict[str, Any], int, int], None] | None = None,
    command: str = "",
    plant: str | None = None,
) -> CompareResult:
    """Run every method on seeds ``scenario.seed, scenario.seed + 1, ...`` (``seeds`` of them), in ``workers``
    processes, and aggregate; with ``out`` also write the outputs (:func:`write_outputs`). ``plant`` names the
    plant every run drives (:func:`run_case`)."""
    t0 = time.perf_counter()
    methods = parse_methods(methods)
    if seeds < 1:
        raise ScenarioError("--seeds", f"expected a positive integer, found {seeds}")
    if workers < 1:
        raise ScenarioError("--workers", f"expected a positive integer, found {workers}")
    if "orca" in methods:  # a missing extra is an error before any run, not a failed run per seed
        from ..errors import MissingExtra
        from ..run import import_pyrvo

        try:
            import_pyrvo()
        except MissingExtra as exc:
            raise ScenarioError("--methods", str(exc)) from None
    sc = scaled_scenario(scenario, float(disturbance_scale))
    doc = sc.to_dict()
    seed_list = tuple(int(sc.seed) + k for k in range(int(seeds)))
    out_path = Path(out) if out is not None else None
    tasks = []
    for s in seed_list:
        for m in methods:
            folder = str(out_path / m) if out_path is not None and s == seed_list[0] else None
            tasks.append((doc, m, s, folder))
    options = {"force": force, "figures": figures, "plant": plant}
    rows = run_tasks(run_case, tasks, options, workers=workers, progress=progress)
    order = {m: k for k, m in enumerate(methods)}
    rows.sort(key=lambda r: (order[r["method"]], r["seed"]))
    res = CompareResult(
        scenario=sc,
        methods=methods,
        seeds=seed_list,
        disturbance_scale=float(disturbance_scale),
        rows=rows,
        table=aggregate(rows, methods),
        out=out_path,
        command=command,
        wall_s=time.perf_counter() - t0,
        workers=int(workers),
    )
    if out_path is not None:
        res.folders = {m: out_path / m for m in methods}
        write_outputs(res, out_path)
    return res


def _values(rows: list[dict[str, Any]], key: str) -> np.ndarray:
    vals = [r[key] for r in rows if r.get(key) is not None]
    return np.asarray(vals, float)


def aggregate(rows: list[dict[str, Any]], methods: Sequence[str]) -> list[dict[str, Any]]:
    """One ``table1`` row per method: mean and (population) std over its completed runs, totals for counts."""
    table = []
    for m in methods:
        mine = [r for r in rows if r["method"] == m]
        done = [r for r in mine if r["status"] == "ok"]
        t: dict[str, Any] = {
            "method": m,
            "seeds": len(mine),
            "runs_ok": len(done),
            "unsafe_runs": sum(r["verdict"] == "unsafe" for r in done),
        }
        for key, (_, kind) in METRICS.items():
            v = _values(done, key)
            if kind == "count":
                t[f"{key}_total"] = int(v.sum()) if v.size else None
            else:
                t[f"{key}_mean"] = float(v.mean()) if v.size else None
                t[f"{key}_std"] = float(v.std()) if v.size else None
            if key in _WORST:
                t[f"{key}_worst"] = float(v.min()) if v.size else None
            if key in _WORST_MAX:
                t[f"{key}_worst"] = float(v.max()) if v.size else None
            if key == "steps_to_goal":
                t["goal_reached_runs"] = int(v.size)
        table.append(t)
    return table


# ---------------------------------------------------------------------------------------------------------
# output


def num(x: float | None, digits: int = 4) -> str:
    if x is None or not math.isfinite(float(x)):
        return "n/a"
    x = float(x)
    if x == 0:
        return "0"
    if abs(x) >= 1000:
        return f"{x:.0f}"
    return f"{x:.{digits}g}"


def _cell(t: dict[str, Any], key: str, kind: str, k: int) -> str:
    if kind == "count":
        return str(t[f"{key}_total"]) if t[f"{key}_total"] is not None else "n/a"
    mean, std = t[f"{key}_mean"], t[f"{key}_std"]
    text = num(mean) if k == 1 or mean is None else f"{num(mean)} ± {num(std, 2)}"
    if key in _WORST and k > 1 and t[f"{key}_worst"] is not None:
        text += f" (min {num(t[f'{key}_worst'])})"
    if key in _WORST_MAX and k > 1 and t[f"{key}_worst"] is not None:
        text += f" (max {num(t[f'{key}_worst'])})"
    if key in ("steps_to_goal", "time_to_goal") and t["goal_reached_runs"] < t["runs_ok"]:
        text += f" ({t['runs_ok'] - t['goal_reached_runs']} of {t['runs_ok']} not reached)"
    return text


def table_markdown(res: CompareResult) -> str:
    """``table1.md``: the set-up, the table and what each column means."""
    sc, k = res.scenario, len(res.seeds)
    seeds = f"seed {res.seeds[0]}" if k == 1 else f"{k} seeds ({res.seeds[0]}–{res.seeds[-1]}), mean ± std"
    head = [f"# Table 1 — {sc.name}", ""]
    if res.command:
        head += [f"`{res.command}`", ""]
    head += [
        f"{sc.n_agents} agents, {len(sc.obstacles)} obstacles, dt = {sc.dt:g} s, N = {sc.horizon}, {sc.steps} steps, "
        f"{seeds}; disturbance ‖w_p‖ ≤ {sc.disturbance.position:g} m, |w_θ| ≤ {sc.disturbance.heading:g} rad"
        + (f" (scale {res.disturbance_scale:g})" if res.disturbance_scale != 1.0 else "")
        + f"; d_min = {sc.controller.d_min:g} m.",
        "",
    ]
    cols = ["method", *[h for h, _ in METRICS.values()]]
    if k > 1:
        cols.insert(1, "unsafe runs")
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join(["---"] + ["---:"] * (len(cols) - 1)) + "|"]
    for t in res.table:
        cells = [t["method"]]
        if k > 1:
            cells.append(f"{t['unsafe_runs']}/{t['runs_ok']}")
        cells += [_cell(t, key, kind, k) for key, (_, kind) in METRICS.items()]
        if t["runs_ok"] < t["seeds"]:
            cells[0] += f" ({t['seeds'] - t['runs_ok']} runs failed, see runs.csv)"
        lines.append("| " + " | ".join(cells) + " |")
    notes = [
        "",
        "Total cost: Σ_t Σ_i (‖p_i − p_ri‖²_Q + ‖u_i‖²_R) over the closed loop. Distances: exact polygon distances "
        "between the bodies (and to the obstacles) at the sampling instants; an instant counts as a collision at "
        "distance ≤ 0 and as a d_min violation below d_min, collisions included (counts are totals over the runs; "
        "'min' is the worst run). Workspace violation: "
        "how far a head point left the workspace. Input-bound violation: max(0, |v| − v̄, |ω| − ω̄). Steps to goal: "
        "first step from which every agent stays within the robust controller's terminal radius α_i (the same "
        "radius for every method). Solve time per agent-step: each agent's own solve (robust, nominal), the "
        "field evaluation (capf), the whole joint solve (centralized, recorded for every agent), wall time with "
        f"{res.workers} run(s) in parallel on the machine that produced this table. Every method ran on the same "
        "disturbance sequence per seed.",
        "",
        "Methods with their own control rate (orca, cbf) run k steps of dt / k per sampling period (control "
        "period column), each period's draw from W spread evenly over its k steps; their steps are their own, "
        "so compare them in the rate-independent columns: successes (every agent within its radius α_i by the "
        "end, no collision at or between samples), deadlocked agents (outside α_i at the end, moved less than "
        f"{DEADLOCK_DISTANCE:g} m in the last {DEADLOCK_WINDOW:g} s), time to goal (steps to goal × control "
        "period), path length (head point, Σ dt |(v, ℓω)| per agent, mean over agents), cost ∫ dt (the stage "
        "costs × control period), input-bound violation before clipping (orca and cbf saturate their commands; "
        "the other methods apply theirs as computed). Solve time per agent-step: orca's do_step divided by the "
        "agents, cbf's whole QP recorded for every agent.",
    ]
    failed = [r for r in res.rows if r["status"] != "ok"]
    if failed:
        notes += ["", "Runs that did not complete:"]
        notes += [f"* {r['method']} seed {r['seed']}: {r['status']}" for r in failed]
    return "\n".join(head + lines + notes) + "\n"


def csv_text(columns: Sequence[str], rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow(
            ["" if r.get(c) is None else (repr(float(r[c])) if isinstance(r[c], float) else r[c]) for c in columns]
        )
    return buf.getvalue()


def write_outputs(res: CompareResult, out: str | Path) -> dict[str, Path]:
    """Write ``table1.csv``, ``table1.md`` and ``runs.csv`` into ``out`` (the run folders are written by the runs)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    return {
        "table1.csv": write_text_atomic(out / "table1.csv", csv_text(TABLE_COLUMNS, res.table)),
        "table1.md": write_text_atomic(out / "table1.md", table_markdown(res)),
        "runs.csv": write_text_atomic(out / "runs.csv", csv_text(RUN_COLUMNS, res.rows)),
    }


def print_progress(row: dict[str, Any], done: int, total: int) -> None:
    """A line per finished run on stderr (a :class:`~drmpc.studies.progress.ProgressLine` without a bar: the
    runs finish out of order in parallel, and each line says which one it was)."""
    what = row["status"] if row["status"] != "ok" else f"cost {num(row['total_cost'])}, {row['verdict']}"
    text = f"{row['method']} seed {row['seed']}: {what} ({row['wall_s']:.1f} s)"
    ProgressLine(True, bar=False).update(done, total, text)
