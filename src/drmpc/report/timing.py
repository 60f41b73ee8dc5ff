"""Solve-time statistics of a run: per-agent percentiles, the team step, and the solve budget's hits.

What is computed (docs/formulation.md §9, "Solve budget"):

* **per-agent solve** [ms]: p50, p95, p99 and max over every agent-step in which a solve ran (status ``ok`` or
  ``fallback`` with a recorded time > 0; an injected failure runs no solve and is left out);
* **team step** [ms]: per step t the sum over the agents of their solve times, S(t) = sum_i solve_ms(i, t) --
  the time one core would need to solve the whole team -- and S(t) / 2, the time on 2 cores with the solves
  spread perfectly (a lower bound for 2 worker processes; exchange and process overhead are not in it). For
  the centralised baseline, whose one joint solve is recorded for every agent, S(t) is that solve;
* **agent step** [ms] (in-process runs of the MPC methods): each agent-step's whole compute -- the route
  reference, the problem's set-up (slots, hold rows, candidate), the solve, the checks and the shift -- and per
  step its sum over the agents / 2 (``team_compute_2_cores_ms``): what a robot's computer spends per step and
  what the team needs on 2 cores (the solve is one part of it; ``None`` when not measured);
* **budget**: the budget of ``controller.solve_budget`` in ms (``None``: none) and how many agent-steps it
  stopped (``solve_budget`` events).

The numbers depend on the machine and its load: they are measurements, not guarantees.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..scenario import solve_budget_seconds

if TYPE_CHECKING:
    from ..log import RunLog

#: the percentiles reported, by name
PERCENTILES = (("p50", 50.0), ("p95", 95.0), ("p99", 99.0))

#: the core count the team step is also divided by
TEAM_CORES = 2


def percentiles(values: object) -> dict[str, float | None]:
    """``{n, p50, p95, p99, max}`` of the finite entries of ``values`` (``None`` entries when there are none)."""
    x = np.asarray(values, float).ravel()
    x = x[np.isfinite(x)]
    out: dict[str, Any] = {"n": int(x.size)}
    for name, q in PERCENTILES:
        out[name] = float(np.percentile(x, q)) if x.size else None
    out["max"] = float(np.max(x)) if x.size else None
    return out


def team_step_ms(log: RunLog) -> np.ndarray:
    """S(t) = sum over the agents of their solve times at step t [ms], ``(T,)`` (centralised: the joint solve)."""
    ms = np.nan_to_num(np.asarray(log.solve_ms, float), nan=0.0)
    if ms.ndim != 2 or ms.shape[1] == 0:
        return np.zeros(0)
    if log.method == "centralized":
        return ms.max(axis=0)
    return ms.sum(axis=0)


def solve_time_stats(log: RunLog) -> dict[str, Any]:
    """The solve-time block of ``summary.json`` (see the module docstring for what each number is)."""
    ms = np.asarray(log.solve_ms, float)
    status = np.asarray(log.status).astype(str)
    ran = np.isin(status, ["ok", "fallback"]) & (ms > 0.0) if ms.size else np.zeros(0, bool)
    team = team_step_ms(log)
    try:
        budget = solve_budget_seconds(log.scenario)
    except ValueError:  # a log of a scenario whose budget is refused now: report none
        budget = None
    hits = sum(1 for e in log.events if isinstance(e, dict) and e.get("kind") == "solve_budget")
    solves = int(np.sum(ran)) if ms.size else 0
    comp = np.asarray(log.compute_ms if log.compute_ms is not None else np.full(ms.shape, np.nan), float)
    measured = bool(comp.size) and bool(np.isfinite(comp).any())
    return {
        "per_agent_ms": percentiles(ms[ran] if ms.size else []),
        "team_step_ms": percentiles(team),
        f"team_step_{TEAM_CORES}_cores_ms": percentiles(team / TEAM_CORES),
        "per_agent_compute_ms": percentiles(comp[np.isfinite(comp)] if measured else []),
        f"team_compute_{TEAM_CORES}_cores_ms": percentiles(
            np.nansum(comp, axis=0) / TEAM_CORES if measured and comp.ndim == 2 else []
        ),
        "budget_ms": None if budget is None else budget * 1e3,
        "budget_hits": int(hits),
        "budget_hit_rate": (hits / solves) if solves else None,
        "dt_ms": float(log.dt) * 1e3,
        "definition": (
            "per_agent_ms: each agent-step's solve; team_step_ms: per step the sum over the agents of their "
            f"solve times; team_step_{TEAM_CORES}_cores_ms: that sum / {TEAM_CORES} (perfectly spread, no "
            "overhead); per_agent_compute_ms: each agent-step's whole compute (reference, set-up, solve, checks); "
            f"team_compute_{TEAM_CORES}_cores_ms: per step its sum over the agents / {TEAM_CORES} (one-off solver "
            "builds left out); budget_hits: solves stopped by controller.solve_budget (each applied its checked "
            "iterate as a suboptimal step, or else the fallback)"
        ),
    }


def solve_time_line(stats: dict[str, Any]) -> str:
    """One line for ``drmpc run``: p50/p95/p99/max per agent, the team step, the budget's hits."""

    def f(x: Any) -> str:
        return "n/a" if x is None else f"{x:.3g}"

    a, s = stats["per_agent_ms"], stats[f"team_step_{TEAM_CORES}_cores_ms"]
    budget = "none" if stats["budget_ms"] is None else f"{stats['budget_ms']:.3g} ms"
    line = (
        f"  solve [ms] per agent p50 {f(a['p50'])}, p95 {f(a['p95'])}, p99 {f(a['p99'])}, max {f(a['max'])}; "
        f"team step (sum / {TEAM_CORES} cores) p50 {f(s['p50'])}, p99 {f(s['p99'])}, max {f(s['max'])} "
        f"(dt {stats['dt_ms']:.3g} ms); budget {budget}, stopped {stats['budget_hits']}"
    )
    c = stats.get("per_agent_compute_ms") or {}
    tc = stats.get(f"team_compute_{TEAM_CORES}_cores_ms") or {}
    if c.get("p50") is not None:
        line += (
            f"\n  agent step, all compute [ms] (route, set-up, solve, checks): p50 {f(c['p50'])}, p99 {f(c['p99'])}, "
            f"max {f(c['max'])}; team (sum / {TEAM_CORES} cores) p50 {f(tc['p50'])}, p99 {f(tc['p99'])}, "
            f"max {f(tc['max'])}"
        )
    return line
