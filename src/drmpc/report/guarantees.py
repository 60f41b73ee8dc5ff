"""What the theory promises for a run, and an independent check of each promise on a :class:`RunLog`.

:func:`check_run` checks every promise: the safety ones with :func:`drmpc.report.safety.check_safety`, the
input-to-state stability with :func:`check_iss` (this module).

docs/formulation.md §8 lists the guarantees that hold when the sufficient conditions pass: recursive feasibility
(no solve ever *needs* the fallback), constraint satisfaction at every sampling instant, and input-to-state
stability: each head point converges to a region Upsilon_i around its goal. The paper's formula for
Upsilon_i was lost; :func:`iss_region` implements the bound derived in ``docs/theory.md``:

    b_i       = q sum_{k=0}^{N-2} d_p(k)^2 + p_f d_p(N-1)^2,   d_p(k) = gamma_p + k dt s_bar gamma_theta
    lambda_i  = sqrt(1 - q / p_f)
    V_inf     = sqrt(b_i) / (1 - lambda_i)
    Upsilon_i = lambda_i V_inf / sqrt(q) + gamma_p

It rests on three inequalities, which :func:`check_iss` verifies step by step on the closed loop:

* (C) candidate bound, a theorem once w is in W: J(candidate at t+1) <= (sqrt(J(t) - l(t)) + sqrt(b))^2;
* (A1) the solver returns no more than the candidate's cost: J(t+1) <= J(candidate at t+1);
* (A2) near the goal (inside the level set J <= V_inf^2) J(t) <= p_f ||e(t)||^2 on every solved step, which
  holds when the terminal controller's rollout from the measured state is feasible (then it costs at most
  p_f ||e||^2). It is checked inside the level set of the fallbacks alone, ((m_fb + 1) V_inf)^2 with m_fb the
  longest run of fallbacks: the wider level its own failures imply is not where it was claimed. On a
  fallback step A2 is not claimed; runs of up to m consecutive steps without the
  contraction (fallbacks, and solved steps where A2 fails) widen the region to
  ``ISSRegion.upsilon_with(m)`` = (m+1) V_inf / sqrt(q).

In the hold terminal mode (docs/theory.md §8) only the safety promises are made (collision-free at and between
samples; recursive feasibility): :func:`check_run` still computes the ISS inequalities (they are measured), but
``"iss"`` is not among the promises it judges (``"promises"`` in its result) and never sets ``"first"``.

J(t) is the cost (docs/formulation.md §6) of the plan the agent applied at t (the optimum, or the shifted candidate
on a fallback), l(t) its first stage cost, e(t) = p(t) - p_r the measured goal error.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core import inputs_from_states, plain, step_np
from ..design import AgentParams, ISSRegion, iss_regions, kappa_np, plan_cost
from .safety import SAFETY, FirstBreaks, check_safety, earliest_break

if TYPE_CHECKING:
    from ..log import RunLog


#: the "last part of the run" over which the goal errors are compared with Upsilon: the last quarter
TAIL_FRACTION = 0.25
#: relative tolerance of the cost inequalities (solver tolerance and rounding)
COST_RTOL = 1e-6
COST_ATOL = 1e-9
#: what the guarantee promises about the closed loop, in the order simultaneous breaks are reported
OUTCOMES = (*SAFETY, "iss")
#: the inequalities the ISS argument rests on (a break here is a gap in the argument, not yet a failure)
THEORY = ("candidate_bound", "solver_optimality", "upper_bound")
BREAK_ORDER = OUTCOMES + THEORY


# ---------------------------------------------------------------------------------------------------------
# costs along a run


def recover_inputs(X: np.ndarray, ell: float, dt: float, model: str = "euler") -> np.ndarray:
    """Inputs ``(N, 2)`` of a plan ``X (N+1, 3)`` of the named model (both steps are invertible)."""
    return inputs_from_states(model, np.asarray(X, float), ell, dt)


def _candidate(x: np.ndarray, U: np.ndarray, p: AgentParams, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The shifted candidate from the measured state ``x`` given the previous plan's inputs ``U``."""
    N = len(U)
    Xc = np.empty((N + 1, 3))
    Uc = np.empty((N, 2))
    Xc[0] = x
    for k in range(N):
        Uc[k] = U[k + 1] if k < N - 1 else kappa_np(Xc[k], p.goal, p.k_f, p.ell)
        Xc[k + 1] = step_np(p.model, Xc[k], Uc[k], p.ell, dt)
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
            U = plan_inputs[i, t] if plan_inputs is not None else recover_inputs(X, p.ell, dt, p.model)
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
# the ISS argument on one run


def _iss_agent(
    i: int,
    p: AgentParams,
    reg: ISSRegion,
    series: dict[str, np.ndarray],
    fallback: np.ndarray,
    tail_from: int,
    breaks: FirstBreaks,
    counts: dict[str, int],
) -> dict[str, Any]:
    """Agent ``i``'s inequalities (C), (A1), (A2) step by step and its goal error against Upsilon."""
    J, stage, J_cand, err = series["J"][i], series["stage"][i], series["J_cand"][i], series["err"][i]
    T = len(J)
    sb = math.sqrt(reg.b)
    worst_ratio = 0.0
    entry: int | None = None
    e2 = np.asarray(err[:T], float) ** 2
    a2 = np.array([_le(J[t], p.p_f * e2[t]) for t in range(T)], bool)
    # the contraction V+ <= lam V + sqrt(b) needs A2; where it is not available (fallback steps, and
    # solved steps inside the level set where A2 fails) only V+ <= V + sqrt(b) holds. Their longest run m
    # sets the level, which sets the steps that count: iterate to the (monotone) fixed point.
    # A2 itself is claimed (and checked) inside the level of the fallbacks alone, ((m_fb + 1) V_inf)^2: the
    # level the A2 failures widen is a consequence of them, not a place where the theory promised A2.
    m_fb = m = longest_run(fallback)
    claimed_level = reg.level_with(m_fb)
    claimed = J <= claimed_level
    while True:
        level = reg.level_with(m)
        inside = J <= level
        slow = fallback | (inside & ~a2)
        if longest_run(slow) <= m:
            break
        m = longest_run(slow)
    upsilon = float(reg.upsilon_with(m))
    for t in range(T):
        if entry is None and inside[t] and not slow[t]:
            entry = t
        if t + 1 < T:
            bound = (math.sqrt(max(J[t] - stage[t], 0.0)) + sb) ** 2
            if not _le(J_cand[t + 1], bound):
                counts["candidate_bound"] += 1
                breaks.hit(
                    "candidate_bound",
                    t + 1,
                    f"{p.id}: candidate cost {J_cand[t + 1]:.4g} > (sqrt(J - l) + sqrt(b))^2 = {bound:.4g} "
                    "(the disturbance left W)",
                )
            if not _le(J[t + 1], J_cand[t + 1]):
                counts["solver_optimality"] += 1
                breaks.hit(
                    "solver_optimality",
                    t + 1,
                    f"{p.id}: solver cost {J[t + 1]:.6g} > candidate cost {J_cand[t + 1]:.6g}",
                )
        if not inside[t]:
            continue
        if fallback[t]:
            counts["fallbacks_in_level_set"] += 1  # A2 is not claimed there (see ISSRegion.upsilon_with)
            continue
        if not claimed[t]:
            continue
        counts["upper_bound_checked"] += 1
        if e2[t] > 0:
            worst_ratio = max(worst_ratio, float(J[t] / (p.p_f * e2[t])))
        if not a2[t]:
            counts["upper_bound"] += 1
            after = bool(t > 0 and slow[t - 1])
            breaks.hit(
                "upper_bound",
                t,
                f"{p.id}: J = {J[t]:.4g} > p_f ||e||^2 = {p.p_f * e2[t]:.4g} on a solved step inside the "
                f"level set J <= {claimed_level:.4g}" + (" (right after a fallback)" if after else ""),
            )
    final = float(err[-1])
    tail = float(np.max(err[tail_from:])) if T else final
    ok = final <= upsilon and tail <= upsilon and entry is not None
    if not ok:
        beyond = [t for t in range(tail_from, T + 1) if err[t] > upsilon]
        step = beyond[0] if beyond else T
        why = "never entered the level set of J" if entry is None else f"||e|| = {err[step]:.4g} m"
        breaks.hit("iss", step, f"{p.id}: {why} > Upsilon = {upsilon:.4g} m" if beyond else f"{p.id}: {why}")
    return {
        "upsilon": upsilon,
        "upsilon_no_fallback": float(reg.upsilon),
        "max_consecutive_fallbacks": longest_run(fallback),
        "m": int(m),
        "non_contracting_steps": int(np.sum(slow)),
        "final_error": final,
        "tail_max_error": tail,
        "tail_from_step": int(tail_from),
        "entry_step": entry,
        "max_J_over_pf_e2_in_level_set": worst_ratio,
        "iss_ok": bool(ok),
        "region": reg.as_dict(),
    }


def check_iss(log: RunLog, params: list[AgentParams], *, plan_inputs: np.ndarray | None = None) -> dict[str, Any]:
    """The ISS argument of docs/theory.md checked inequality by inequality, and each goal error against its
    Upsilon over the last :data:`TAIL_FRACTION` of the run.

    Returns ``{"agents": {id: {...}}, "first_break": {metric: {"step", "detail"}} (metrics of :data:`THEORY`
    and ``"iss"``), "first_theory": the earliest break of :data:`THEORY` or None, "iss_ok": bool,
    "counts": {...}}``. ``plan_inputs`` as in :func:`cost_series`.
    """
    T = log.n_steps
    regions = iss_regions(log.scenario, params)
    series = cost_series(log, params, plan_inputs)
    status = np.asarray(log.status).astype(str)
    tail_from = max(0, int(math.ceil((1.0 - TAIL_FRACTION) * T)))
    breaks = FirstBreaks()
    counts = {
        "candidate_bound": 0,
        "solver_optimality": 0,
        "upper_bound": 0,
        "upper_bound_checked": 0,
        "fallbacks_in_level_set": 0,
    }
    # steps without a claimed contraction: fallbacks, and suboptimal steps (A1 by their acceptance test, A2 not
    # claimed: docs/theory.md §14)
    slow = status == "fallback"
    ids = [p.id for p in params]
    for e in log.events:
        if isinstance(e, dict) and e.get("kind") == "suboptimal" and e.get("agent") in ids:
            if 0 <= int(e.get("step", -1)) < slow.shape[1]:
                slow[ids.index(e["agent"]), int(e["step"])] = True
    agents = {
        p.id: _iss_agent(i, p, reg, series, slow[i], tail_from, breaks, counts)
        for i, (p, reg) in enumerate(zip(params, regions, strict=True))
    }
    found = breaks.ordered(THEORY + ("iss",))
    return {
        "agents": agents,
        "first_break": found,
        "first_theory": earliest_break(found, THEORY),
        "iss_ok": all(a["iss_ok"] for a in agents.values()),
        "counts": counts,
    }


# ---------------------------------------------------------------------------------------------------------
# every promise on one run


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
    break of a promised outcome (:data:`OUTCOMES`; in the hold mode the safety ones only, see ``"promises"``
    and ``"mode"``) or None, "first_theory": the earliest break of an
    inequality of the ISS argument (:data:`THEORY`) or None, "iss_ok": bool, "counts": {...}}``: the safety
    checks of :func:`drmpc.report.safety.check_safety` (exact polygon distances of :mod:`drmpc.report.metrics`,
    not the optimiser's constraints) and the ISS checks of :func:`check_iss`, as plain Python data.
    """
    safety = check_safety(log, distance_tol=distance_tol, input_tol=input_tol, state_tol=state_tol)
    iss = check_iss(log, params, plan_inputs=plan_inputs)
    breaks = {**safety["first_break"], **iss["first_break"]}
    mode = "hold" if any(getattr(p, "mode", "strict") == "hold" for p in params) else "strict"
    promised = OUTCOMES if mode == "strict" else tuple(SAFETY)
    result = {
        "agents": iss["agents"],
        "first_break": {m: breaks[m] for m in BREAK_ORDER if m in breaks},
        "first": earliest_break(breaks, promised),
        "mode": mode,
        "promises": list(promised),
        "first_theory": iss["first_theory"],
        "iss_ok": bool(iss["iss_ok"]),
        "counts": {**iss["counts"], **safety["counts"]},
    }
    return plain(result, finite=False)
