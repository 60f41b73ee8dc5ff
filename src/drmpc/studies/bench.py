"""Benchmark harness (``drmpc bench``): how fast the agents solve, measured against a naive implementation.

Measured for a scenario, in one process (``workers=1``) or with worker processes:

* per-agent solve time (median, p95, p99, max) and iterations, slots used; the team step (per step the sum
  over the agents of their solve times, and that sum / 2 for 2 cores) and how often the solve budget
  (``controller.solve_budget``) stopped a solve;
* per-step wall time of the whole team (all agents' solves and the exchange) and the real-time factor
  dt / wall time of one closed-loop step;
* time to build the solvers and the initial plan; peak memory (this process and its children);
* **in the same run**, the same local problems solved the way most people first write them: a
  ``casadi.Opti`` problem rebuilt at every step, IPOPT with default options, no warm start, every obstacle and
  neighbour in the problem; its solve time and the ratio to ours, and the cost difference between the two
  solutions (same problem, so it should be ~0).

This is a benchmark, not a test: numbers depend on the machine. Tests assert behaviour only.
"""

from __future__ import annotations

import platform
import resource
import statistics
import time
from dataclasses import replace
from typing import Any

import casadi as ca
import numpy as np

from ..agents import Agent
from ..core import model_step, stats_of
from ..design import require_guarantees
from ..exchange import AssumedPlan
from ..plant import Plant
from ..report import TEAM_CORES, percentiles
from ..run import DistributedTeam
from ..scenario import Scenario, solve_budget_seconds
from ..solve import dual_avoidance


def machine() -> dict[str, Any]:
    """What the numbers were measured on."""
    info: dict[str, Any] = {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "system": platform.system(),
        "casadi": ca.__version__,
        "numpy": np.__version__,
    }
    try:
        import os

        info["cpus"] = os.cpu_count()
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    info["cpu"] = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return info


def naive_solve(agent: Agent, measured: np.ndarray, plans: dict[str, AssumedPlan]) -> dict[str, Any]:
    """Agent's Problem 2, written the usual way: a fresh ``casadi.Opti`` each call, IPOPT defaults,
    no warm start (states start at the measured state, everything else at zero), no culling."""
    t0 = time.perf_counter()
    sc, p, N = agent.scenario, agent.p, agent.N
    dt = sc.dt
    opti = ca.Opti()
    X = opti.variable(3, N + 1)
    U = opti.variable(2, N)
    opti.subject_to(X[:, 0] == measured)
    J = 0
    x0, x1, y0, y1 = sc.workspace
    G, g = ca.DM(p.body.A), ca.DM(p.body.b)
    polys = [(ca.DM(O.A), ca.DM(O.b), None) for O in agent.obstacles]
    for k in range(N):
        opti.subject_to(X[:, k + 1] == model_step(ca, p.model, X[:, k], U[:, k], p.ell, dt))
        opti.subject_to(opti.bounded(-p.v_max, U[0, k], p.v_max))
        opti.subject_to(opti.bounded(-p.omega_max, U[1, k], p.omega_max))
        J += p.q * ca.sumsqr(X[:2, k] - p.goal) + p.r_v * U[0, k] ** 2 + p.r_w * U[1, k] ** 2
    J += p.p_f * ca.sumsqr(X[:2, N] - p.goal)
    d_min = sc.controller.d_min
    for k in range(1, N + 1):
        r = p.tube.r_p[k]
        opti.subject_to(opti.bounded(x0 + r, X[0, k], x1 - r))
        opti.subject_to(opti.bounded(y0 + r, X[1, k], y1 - r))
        opti.subject_to(ca.sumsqr(X[:2, k] - agent.Xhat[k, :2]) <= p.eps_p[k] ** 2)
        opti.subject_to(opti.bounded(-p.eps_theta[k], X[2, k] - agent.Xhat[k, 2], p.eps_theta[k]))
        others = [(A, b, None, p.m[k]) for A, b, _ in polys]
        for j in agent.neighbours:
            plan = plans.get(agent.all[j].id)
            if plan is not None:
                A, b = plan.halfspaces()
                others.append((ca.DM(A[k - 1]), ca.DM(b[k - 1]), j, p.m[k] + plan.margins[k]))
        for A, b, _, margin in others:
            lam = opti.variable(A.shape[0])
            mu = opti.variable(G.shape[0])
            opti.subject_to(lam >= 0)
            opti.subject_to(mu >= 0)
            dist, eq, nrm = dual_avoidance(X[:2, k], X[2, k], G, g, A, b, lam, mu)  # disc growth: margins on the bound
            opti.subject_to(dist >= d_min + margin)
            opti.subject_to(eq == 0)
            opti.subject_to(nrm <= 1)
    if p.strict:
        opti.subject_to(ca.sumsqr(X[:2, N] - p.goal) <= p.beta**2)
    opti.minimize(J)
    opti.set_initial(X, np.repeat(np.asarray(measured, float)[:, None], N + 1, axis=1))
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes"})
    try:
        sol = opti.solve()
        ok, cost = True, float(sol.value(J))
    except RuntimeError:
        ok, cost = False, float("nan")
    return {"ms": (time.perf_counter() - t0) * 1e3, "ok": ok, "cost": cost}


def _bench_stats(x: object) -> dict[str, float]:
    """median/p95/max/mean of a series (NaN when empty: a benchmark row always has its columns)."""
    return {k: (float("nan") if v is None else v) for k, v in stats_of(x).items()}


def _peak_mb() -> dict[str, float]:
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    return {"process_mb": own, "largest_child_mb": kids}


def bench(
    scenario: Scenario,
    *,
    workers: int = 1,
    steps: int | None = None,
    naive_steps: int = 0,
    progress: Any = None,
    force: bool = False,
) -> dict[str, Any]:
    """Run the closed loop once, timing everything; solve the first ``naive_steps`` steps' problems also
    with :func:`naive_solve` (serial runs only; the naive solves are timed and compared, never applied)."""
    sc = replace(scenario, steps=int(steps)) if steps is not None else scenario
    T = sc.steps
    t0 = time.perf_counter()
    team = DistributedTeam(sc, workers=workers)
    require_guarantees(sc, team.method, team.report, force=force)
    team.plan_initial()
    t_init = time.perf_counter() - t0
    plant = Plant(sc)
    states = np.array([a.start_array for a in sc.agents])
    solve_ms: list[float] = []
    iters: list[int] = []
    slots: list[int] = []
    walls: list[float] = []
    naive: list[dict[str, Any]] = []
    ours_for_naive: list[float] = []
    cost_diffs: list[float] = []
    fallbacks = 0
    budget_hits = 0
    team_sum_ms: list[float] = []  # per step: the sum over the agents of their solve times
    team.start()
    try:
        for t in range(T):
            if t < naive_steps and workers == 1:
                per = team.neighbour_plans(team.announced(t))  # what each agent uses (the radius)
                for i, ag in enumerate(team.agents):
                    naive.append(naive_solve(ag, states[i], per[i]))
            w0 = time.perf_counter()
            res = team.step(t, states)
            walls.append(time.perf_counter() - w0)
            team_sum_ms.append(float(sum(r.solve_ms for r in res)))
            budget_hits += sum(
                1 for r in res for ev in (r.extra or {}).get("events", ()) if ev.get("kind") == "solve_budget"
            )
            for i, r in enumerate(res):
                solve_ms.append(r.solve_ms)
                iters.append(r.iterations)
                slots.append(r.slots)
                fallbacks += r.status != "ok"
                if t < naive_steps and workers == 1:
                    ours_for_naive.append(r.solve_ms)
                    nv = naive[t * len(res) + i]
                    if nv["ok"] and np.isfinite(r.cost):
                        cost_diffs.append(abs(nv["cost"] - r.cost) / max(abs(r.cost), 1e-9))
                states[i], _ = plant.step(i, states[i], r.u)
            if progress is not None:
                progress(t + 1, T, res)
    finally:
        team.close()
    build_s = team.build_s + team.pool.build_s
    step_stats = _bench_stats(np.asarray(walls) * 1e3)
    by_slots: dict[int, list[float]] = {}
    for ms, sl in zip(solve_ms, slots, strict=True):
        by_slots.setdefault(int(sl), []).append(ms)
    out: dict[str, Any] = {
        "scenario": sc.name,
        "agents": sc.n_agents,
        "obstacles": len(sc.obstacles),
        "horizon": sc.horizon,
        "dt": sc.dt,
        "steps": T,
        "workers": workers,
        "solve_ms": _bench_stats(solve_ms),
        # p50/p95/p99/max per agent-step (the budget's view) and of the team step: per step the sum over the
        # agents of their solve times, and that sum / TEAM_CORES (perfectly spread over 2 cores, no overhead)
        "solve_percentiles_ms": percentiles([x for x in solve_ms if x > 0.0]),
        "team_step_ms": percentiles(team_sum_ms),
        f"team_step_{TEAM_CORES}_cores_ms": percentiles(np.asarray(team_sum_ms) / TEAM_CORES),
        "solve_budget_ms": None if solve_budget_seconds(sc) is None else solve_budget_seconds(sc) * 1e3,
        "budget_hits": budget_hits,
        "iterations": {"median": float(np.median(iters)) if iters else float("nan"), "max": max(iters, default=0)},
        "slots": {"mean": float(np.mean(slots)) if slots else 0.0, "max": max(slots, default=0)},
        "solve_ms_by_slots": {str(k): _bench_stats(v) | {"count": len(v)} for k, v in sorted(by_slots.items())},
        "step_wall_ms": step_stats,
        "real_time_factor": {
            "median": sc.dt / (step_stats["median"] / 1e3),
            "worst": sc.dt / (step_stats["max"] / 1e3),
        },
        "build_s": build_s,
        "solvers_built": team.pool.n_solvers,
        "initial_plan_s": t_init,
        "initial_plan": None if team.init is None else {"method": team.init.method, "status": team.init.status},
        "guarantees": "hold" if team.report.all_pass else "do not hold",
        "fallbacks": fallbacks,
        "memory": _peak_mb(),
        "machine": machine(),
    }
    if naive:
        nv_ms = [n["ms"] for n in naive]
        out["naive"] = {
            "problems": len(naive),
            "solved": int(sum(n["ok"] for n in naive)),
            "solve_ms": _bench_stats(nv_ms),
            "ours_same_problems_ms": _bench_stats(ours_for_naive),
            "speedup_median": statistics.median(nv_ms) / max(statistics.median(ours_for_naive), 1e-9),
            "speedup_mean": float(np.mean(nv_ms)) / max(float(np.mean(ours_for_naive)), 1e-9),
            "max_relative_cost_difference": max(cost_diffs, default=float("nan")),
        }
    return out


def _percentile_line(r: dict[str, Any]) -> str:
    """p99 and max per agent-step and of the team step (sum, and sum / cores), with the budget's hits."""
    p, t = r["solve_percentiles_ms"], r["team_step_ms"]
    c = r[f"team_step_{TEAM_CORES}_cores_ms"]

    def f(x: Any) -> str:
        return "n/a" if x is None else f"{x:.3g}"

    budget = "none" if r["solve_budget_ms"] is None else f"{r['solve_budget_ms']:.3g} ms"
    return (
        f"  per-agent solve [ms]: p99 {f(p['p99'])}, max {f(p['max'])}; team step = sum of the agents' solves "
        f"[ms]: p50 {f(t['p50'])}, p99 {f(t['p99'])}, max {f(t['max'])}; / {TEAM_CORES} cores: p50 {f(c['p50'])}, "
        f"p99 {f(c['p99'])}, max {f(c['max'])} (dt {r['dt'] * 1e3:.3g} ms); budget {budget}, "
        f"stopped {r['budget_hits']}"
    )


def format_bench(r: dict[str, Any]) -> str:
    s, w = r["solve_ms"], r["step_wall_ms"]
    lines = [
        f"scenario {r['scenario']}: {r['agents']} agents, {r['obstacles']} obstacles, N = {r['horizon']}, "
        f"dt = {r['dt']:g} s, {r['steps']} steps, workers = {r['workers']}",
        f"  per-agent solve [ms]: median {s['median']:.2f}, p95 {s['p95']:.2f}, max {s['max']:.2f}  "
        f"(iterations median {r['iterations']['median']:.0f}, max {r['iterations']['max']}; "
        f"slots mean {r['slots']['mean']:.1f}, max {r['slots']['max']})",
        _percentile_line(r),
        f"  team step wall [ms]: median {w['median']:.1f}, p95 {w['p95']:.1f}, max {w['max']:.1f}  -> real-time "
        f"factor dt/wall: median {r['real_time_factor']['median']:.1f}, worst {r['real_time_factor']['worst']:.1f}",
        f"  build {r['build_s']:.2f} s ({r['solvers_built']} solvers), initial plan {r['initial_plan_s']:.2f} s, "
        f"fallbacks {r['fallbacks']}, peak memory {r['memory']['process_mb']:.0f} MB "
        f"(largest child {r['memory']['largest_child_mb']:.0f} MB)",
    ]
    if "naive" in r:
        n = r["naive"]
        lines.append(
            f"  naive (Opti rebuilt each step, IPOPT defaults, no warm start) on the same {n['problems']} problems: "
            f"median {n['solve_ms']['median']:.1f} ms vs ours {n['ours_same_problems_ms']['median']:.2f} ms -> "
            f"{n['speedup_median']:.0f}x (mean {n['speedup_mean']:.0f}x); solved {n['solved']}/{n['problems']}, "
            f"max relative cost difference {n['max_relative_cost_difference']:.1e}"
        )
    return "\n".join(lines)
