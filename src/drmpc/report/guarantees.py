"""What the theory promises for a run, and an independent check of each promise on a :class:`RunLog`.

docs/formulation.md §8 lists the guarantees that hold when the sufficient conditions pass: recursive feasibility
(no solve ever *needs* the fallback), constraint satisfaction at every sampling instant, and input-to-state
stability: each head point converges to a region Upsilon_i around its goal. The paper's formula for
Upsilon_i was lost; :func:`iss_region` implements the bound derived in ``docs/theory.md``:

    b_i       = q sum_{k=0}^{N-2} d_p(k)^2 + p_f d_p(N-1)^2,   d_p(k) = gamma_p + k dt s_bar gamma_theta
    lambda_i  = sqrt(1 - q / p_f)
    V_inf     = sqrt(b_i) / (1 - lambda_i)
    Upsilon_i = lambda_i V_inf / sqrt(q) + gamma_p

It rests on three inequalities, which :func:`check_run` verifies step by step on the closed loop:

* (C) candidate bound, a theorem once w is in W: J(candidate at t+1) <= (sqrt(J(t) - l(t)) + sqrt(b))^2;
* (A1) the solver returns no more than the candidate's cost: J(t+1) <= J(candidate at t+1);
* (A2) near the goal (inside the level set J <= V_inf^2) J(t) <= p_f ||e(t)||^2 on every solved step, which
  holds when the terminal controller's rollout from the measured state is feasible (then it costs at most
  p_f ||e||^2). On a fallback step A2 is not claimed; runs of up to m consecutive steps without the
  contraction (fallbacks, and solved steps where A2 fails) widen the region to
  ``ISSRegion.upsilon_with(m)`` = (m+1) V_inf / sqrt(q).

J(t) is the cost (docs/formulation.md §6) of the plan the agent applied at t (the optimum, or the shifted candidate
on a fallback), l(t) its first stage cost, e(t) = p(t) - p_r the measured goal error.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core import euler_np, head_velocity_to_input
from ..design import AgentParams, iss_regions, kappa_np, plan_cost

if TYPE_CHECKING:
    from ..log import RunLog


#: the "last part of the run" over which the goal errors are compared with Upsilon: the last quarter
TAIL_FRACTION = 0.25
#: relative tolerance of the cost inequalities (solver tolerance and rounding)
COST_RTOL = 1e-6
COST_ATOL = 1e-9
#: what the guarantee promises about the closed loop, in the order simultaneous breaks are reported
OUTCOMES = ("collision", "d_min", "state", "input", "infeasible", "iss")
#: the inequalities the ISS argument rests on (a break here is a gap in the argument, not yet a failure)
THEORY = ("candidate_bound", "solver_optimality", "upper_bound")
BREAK_ORDER = OUTCOMES + THEORY


# ---------------------------------------------------------------------------------------------------------
# costs along a run


def recover_inputs(X: np.ndarray, ell: float, dt: float) -> np.ndarray:
    """Inputs ``(N, 2)`` of an Euler plan ``X (N+1, 3)`` (the head-point step is invertible: det B = ell)."""
    X = np.asarray(X, float)
    return np.array([head_velocity_to_input(X[k, 2], (X[k + 1, :2] - X[k, :2]) / dt, ell) for k in range(len(X) - 1)])


def _candidate(x: np.ndarray, U: np.ndarray, p: AgentParams, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The shifted candidate from the measured state ``x`` given the previous plan's inputs ``U``."""
    N = len(U)
    Xc = np.empty((N + 1, 3))
    Uc = np.empty((N, 2))
    Xc[0] = x
    for k in range(N):
        Uc[k] = U[k + 1] if k < N - 1 else kappa_np(Xc[k], p.goal, p.k_f, p.ell)
        Xc[k + 1] = euler_np(Xc[k], Uc[k], p.ell, dt)
    return Xc, Uc


def cost_series(log: RunLog, params: list[AgentParams], plan_inputs: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Per agent and step: ``J`` (cost of the applied plan), ``stage`` (its first stage cost l(t)),
    ``J_cand`` (cost of the shifted candidate at t; NaN at t = 0), ``err`` (||e(t)||, t = 0..T).

    ``plan_inputs (A, T, N, 2)``: the plans' inputs; recovered from the planned states when omitted.
    """
    A, T = log.scenario.n_agents, log.n_steps
    dt = float(log.scenario.dt)
    J = np.full((A, T), np.nan)
    stage = np.full((A, T), np.nan)
    J_cand = np.full((A, T), np.nan)
    goals = np.array([p.goal for p in params], float)
    err = np.linalg.norm(np.asarray(log.states, float)[..., :2] - goals[:, None, :], axis=-1)
    for i, p in enumerate(params):
        Us = []
        for t in range(T):
            X = np.asarray(log.plans[i, t], float)
            U = plan_inputs[i, t] if plan_inputs is not None else recover_inputs(X, p.ell, dt)
            Us.append(U)
            J[i, t] = plan_cost(p, X, U)
            e0 = X[0, :2] - p.goal
            stage[i, t] = p.q * float(e0 @ e0) + p.r_v * U[0, 0] ** 2 + p.r_w * U[0, 1] ** 2
            if t > 0:
                Xc, Uc = _candidate(np.asarray(log.states[i, t], float), Us[t - 1], p, dt)
                J_cand[i, t] = plan_cost(p, Xc, Uc)
    return {"J": J, "stage": stage, "J_cand": J_cand, "err": err}


def longest_run(flags: np.ndarray) -> int:
    """Length of the longest run of True in a 1-d boolean array."""
    best = cur = 0
    for f in np.asarray(flags, bool):
        cur = cur + 1 if f else 0
        best = max(best, cur)
    return best


def _le(a: float, b: float) -> bool:
    return a <= b + COST_ATOL + COST_RTOL * max(abs(a), abs(b))


# ---------------------------------------------------------------------------------------------------------
# the check of one run


def check_run(
    log: RunLog,
    params: list[AgentParams],
    *,
    plan_inputs: np.ndarray | None = None,
    distance_tol: float = 1e-9,
    input_tol: float = 1e-6,
    state_tol: float = 1e-9,
) -> dict[str, Any]:
    """Every promise of §8 checked on a run, with the step at which each one first breaks.

    Returns ``{"agents": {id: {...}}, "first_break": {metric: {"step", "detail"}}, "first": the earliest
    break of a promised outcome (:data:`OUTCOMES`) or None, "first_theory": the earliest break of an
    inequality of the ISS argument (:data:`THEORY`) or None, "iss_ok": bool, "counts": {...}}``.
    Safety metrics use the exact polygon distances of :mod:`drmpc.report.metrics` (not the optimiser's
    constraints).
    """
    from . import metrics

    sc = log.scenario
    ids = list(sc.agent_ids)
    T = log.n_steps
    regions = iss_regions(sc, params)
    series = cost_series(log, params, plan_inputs)
    J, stage, J_cand, err = series["J"], series["stage"], series["J_cand"], series["err"]
    breaks: dict[str, dict[str, Any]] = {}

    def hit(metric: str, step: int, detail: str) -> None:
        if metric not in breaks or step < breaks[metric]["step"]:
            breaks[metric] = {"step": int(step), "detail": detail}

    # --- safety, from exact geometry ---------------------------------------------------------------
    dmin = metrics.d_min(log)
    D = metrics.pairwise_distances(log)
    O = metrics.obstacle_distances(log)  # noqa: E741
    obs_ids = [o.id for o in sc.obstacles]
    for t in range(log.states.shape[1]):
        for i in range(len(ids)):
            for j in range(i + 1, len(ids)):
                d = float(D[t, i, j])
                if d <= 0.0:
                    hit("collision", t, f"{ids[i]} and {ids[j]} overlap by {-d:.3g} m")
                if d < dmin - distance_tol:
                    hit("d_min", t, f"{ids[i]}-{ids[j]} distance {d:.4g} m < d_min {dmin:g}")
            for m in range(O.shape[2]):
                d = float(O[t, i, m])
                if d <= 0.0:
                    hit("collision", t, f"{ids[i]} touches obstacle {obs_ids[m]} ({d:.3g} m)")
                if d < dmin - distance_tol:
                    hit("d_min", t, f"{ids[i]}-{obs_ids[m]} distance {d:.4g} m < d_min {dmin:g}")
        if "d_min" in breaks and "collision" in breaks:
            break
    sv = metrics.state_violation(log)
    for i, t in zip(*np.nonzero(sv > state_tol), strict=True):
        hit("state", int(t), f"{ids[i]} {sv[i, t]:.3g} m outside the workspace")
    iv = metrics.input_violation(log)
    for i, t in zip(*np.nonzero(iv > input_tol), strict=True):
        hit("input", int(t), f"{ids[i]} input {iv[i, t]:.3g} beyond its bound")
    injected = {(e.get("agent"), e.get("step")) for e in log.events if e.get("detail") == "injected failure"}
    status = np.asarray(log.status).astype(str)
    n_injected = n_infeasible = 0
    for i, t in zip(*np.nonzero(status == "fallback"), strict=True):
        if (ids[i], int(t)) in injected:
            n_injected += 1
            continue
        n_infeasible += 1
        why = next((e.get("detail") for e in log.events if e.get("agent") == ids[i] and e.get("step") == int(t)), "")
        hit("infeasible", int(t), f"{ids[i]} solve failed ({why}); fallback applied")

    # --- the ISS argument, inequality by inequality --------------------------------------------------
    tail_from = max(0, int(math.ceil((1.0 - TAIL_FRACTION) * T)))
    agents: dict[str, Any] = {}
    counts = {
        "candidate_bound": 0,
        "solver_optimality": 0,
        "upper_bound": 0,
        "upper_bound_checked": 0,
        "fallbacks_in_level_set": 0,
    }
    iss_ok = True
    for i, (p, reg) in enumerate(zip(params, regions, strict=True)):
        sb = math.sqrt(reg.b)
        worst_ratio = 0.0
        entry: int | None = None
        fallback = status[i] == "fallback"
        e2 = np.asarray(err[i, :T], float) ** 2
        a2 = np.array([_le(J[i, t], p.p_f * e2[t]) for t in range(T)], bool)
        # the contraction V+ <= lam V + sqrt(b) needs A2; where it is not available (fallback steps, and
        # solved steps inside the level set where A2 fails) only V+ <= V + sqrt(b) holds. Their longest run m
        # sets the level, which sets the steps that count: iterate to the (monotone) fixed point.
        m = longest_run(fallback)
        while True:
            level = reg.level_with(m)
            inside = J[i] <= level
            slow = fallback | (inside & ~a2)
            if longest_run(slow) <= m:
                break
            m = longest_run(slow)
        upsilon = reg.upsilon_with(m)
        for t in range(T):
            if entry is None and inside[t] and not slow[t]:
                entry = t
            if t + 1 < T:
                bound = (math.sqrt(max(J[i, t] - stage[i, t], 0.0)) + sb) ** 2
                if not _le(J_cand[i, t + 1], bound):
                    counts["candidate_bound"] += 1
                    hit(
                        "candidate_bound",
                        t + 1,
                        f"{p.id}: candidate cost {J_cand[i, t + 1]:.4g} > (sqrt(J - l) + sqrt(b))^2 = {bound:.4g} "
                        "(the disturbance left W)",
                    )
                if not _le(J[i, t + 1], J_cand[i, t + 1]):
                    counts["solver_optimality"] += 1
                    hit(
                        "solver_optimality",
                        t + 1,
                        f"{p.id}: solver cost {J[i, t + 1]:.6g} > candidate cost {J_cand[i, t + 1]:.6g}",
                    )
            if not inside[t]:
                continue
            if fallback[t]:
                counts["fallbacks_in_level_set"] += 1  # A2 is not claimed there (see ISSRegion.upsilon_with)
                continue
            counts["upper_bound_checked"] += 1
            if e2[t] > 0:
                worst_ratio = max(worst_ratio, J[i, t] / (p.p_f * e2[t]))
            if not a2[t]:
                counts["upper_bound"] += 1
                after = bool(t > 0 and slow[t - 1])
                hit(
                    "upper_bound",
                    t,
                    f"{p.id}: J = {J[i, t]:.4g} > p_f ||e||^2 = {p.p_f * e2[t]:.4g} on a solved step inside the "
                    "level set" + (" (right after a fallback)" if after else ""),
                )
        final = float(err[i, -1])
        tail = float(np.max(err[i, tail_from:])) if T else final
        ok = final <= upsilon and tail <= upsilon and entry is not None
        if not ok:
            iss_ok = False
            beyond = [t for t in range(tail_from, T + 1) if err[i, t] > upsilon]
            step = beyond[0] if beyond else T
            why = "never entered the level set of J" if entry is None else f"||e|| = {err[i, step]:.4g} m"
            hit("iss", step, f"{p.id}: {why} > Upsilon = {upsilon:.4g} m" if beyond else f"{p.id}: {why}")
        agents[p.id] = {
            "upsilon": upsilon,
            "upsilon_no_fallback": reg.upsilon,
            "max_consecutive_fallbacks": longest_run(fallback),
            "m": m,
            "non_contracting_steps": int(np.sum(slow)),
            "final_error": final,
            "tail_max_error": tail,
            "tail_from_step": tail_from,
            "entry_step": entry,
            "max_J_over_pf_e2_in_level_set": worst_ratio,
            "iss_ok": bool(ok),
            "region": reg.as_dict(),
        }
    counts["injected"] = n_injected
    counts["infeasible"] = n_infeasible

    def earliest(group: tuple[str, ...]) -> dict[str, Any] | None:
        found = [m for m in group if m in breaks]
        if not found:
            return None
        metric = min(found, key=lambda m: (breaks[m]["step"], group.index(m)))
        return {"metric": metric, **breaks[metric]}

    return {
        "agents": agents,
        "first_break": {m: breaks[m] for m in BREAK_ORDER if m in breaks},
        "first": earliest(OUTCOMES),
        "first_theory": earliest(THEORY),
        "iss_ok": iss_ok,
        "counts": counts,
    }
