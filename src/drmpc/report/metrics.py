"""Metrics of a closed-loop run: exact distances, constraint violations, cost, solve statistics, verdict.

Every function here is a pure function of a :class:`~drmpc.log.RunLog`. Distances are the exact Euclidean
(signed) distances of :mod:`drmpc.core.geometry` between the robots' body polygons and the obstacles; nothing here
uses the optimiser's (dual) formulation, so the verdict is an independent check of what the controller
promised.

Speed: the body-body and body-obstacle distances are first computed for every pair and instant by a
vectorised batch of the very algorithm :func:`drmpc.core.geometry.signed_distance` uses (separating axes, then
vertex-edge distances); every entry below ``exact_below`` metres -- everything that can matter for a minimum,
a safe-distance violation or a collision -- is then recomputed with :func:`drmpc.core.geometry.signed_distance`
itself. The two agree to rounding (about 1e-15 m; the tests check it), and the reported values are the
geometry module's.

Conventions: ``A`` agents, ``M`` obstacles, ``T`` steps; agents and obstacles can be named by index or id.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..core import Polytope, plain, signed_distance, stats_of
from ..design import rate_limits, rate_violations
from .batch import batch_signed_distance, pad_polygons, place_polygons
from .intersample import continuous_distances, continuous_minima, event_counts, intersample_info
from .timealigned import time_aligned
from .timing import solve_time_stats

if TYPE_CHECKING:
    from ..log import RunLog


#: entries of the distance arrays below this value [m] are computed with geometry.signed_distance itself
EXACT_BELOW = 0.5
#: pairs per vectorised batch (bounds the temporary memory to a few tens of MB)
_CHUNK = 16384


# ---------------------------------------------------------------------------------------------------------
# helpers


def agent_index(log: RunLog, agent: int | str) -> int:
    """Index of an agent given by index or id (KeyError/IndexError naming the valid choices)."""
    if isinstance(agent, str):
        ids = list(log.agent_ids)
        if agent not in ids:
            raise KeyError(f"unknown agent {agent!r}; the run has agents {ids}")
        return ids.index(agent)
    i = int(agent)
    if not 0 <= i < log.scenario.n_agents:
        raise IndexError(f"agent index {i} out of range for {log.scenario.n_agents} agents")
    return i


def obstacle_index(log: RunLog, obstacle: int | str) -> int:
    """Index of an obstacle given by index or id."""
    obs = log.scenario.obstacles
    if isinstance(obstacle, str):
        ids = [o.id for o in obs]
        if obstacle not in ids:
            raise KeyError(f"unknown obstacle {obstacle!r}; the scenario has obstacles {ids}")
        return ids.index(obstacle)
    m = int(obstacle)
    if not 0 <= m < len(obs):
        raise IndexError(f"obstacle index {m} out of range for {len(obs)} obstacles")
    return m


def body_vertices(log: RunLog) -> np.ndarray:
    """World-frame body polygons ``(A, T+1, K, 2)`` at every sampling instant (padded to K vertices).

    At state (x, y, theta) the body is ``p + R(theta) B`` with B in the robot frame (origin at the head
    point), the same map as :meth:`drmpc.core.geometry.Polytope.transform`.
    """
    local = pad_polygons([a.body.vertices for a in log.scenario.agents])  # (A, K, 2)
    return place_polygons(local[:, None], np.asarray(log.states, float))


def _world_body(log: RunLog, i: int, t: int) -> Polytope:
    """Agent i's body at instant t, exactly as the geometry module places it."""
    x, y, theta = (float(v) for v in log.states[i, t])
    return log.scenario.agents[i].body.transform((x, y), theta)


# ---------------------------------------------------------------------------------------------------------
# distances


def pairwise_distances(log: RunLog, *, exact_below: float = EXACT_BELOW) -> np.ndarray:
    """Exact signed body-body distances ``(T+1, A, A)`` at every sampling instant.

    ``D[t, i, j]`` is the distance between the bodies of agents i and j at instant t (negative: the
    penetration depth); symmetric, ``inf`` on the diagonal. Entries below ``exact_below`` come from
    :func:`drmpc.core.geometry.signed_distance`; pass ``exact_below=np.inf`` to compute all of them that way.
    """
    A = log.scenario.n_agents
    T1 = log.states.shape[1]
    D = np.full((T1, A, A), np.inf)
    if A < 2 or T1 == 0:
        return D
    W = body_vertices(log)  # (A, T+1, K, 2)
    ii, jj = np.triu_indices(A, k=1)
    tt = np.repeat(np.arange(T1), len(ii))
    ii, jj = np.tile(ii, T1), np.tile(jj, T1)
    vals = np.empty(len(tt))
    for lo in range(0, len(tt), _CHUNK):
        sl = slice(lo, lo + _CHUNK)
        vals[sl] = batch_signed_distance(W[ii[sl], tt[sl]], W[jj[sl], tt[sl]])
    for n in np.flatnonzero(vals < exact_below):
        i, j, t = ii[n], jj[n], tt[n]
        vals[n] = signed_distance(_world_body(log, i, t), _world_body(log, j, t))
    D[tt, ii, jj] = vals
    D[tt, jj, ii] = vals
    return D


def obstacle_distances(log: RunLog, *, exact_below: float = EXACT_BELOW) -> np.ndarray:
    """Exact signed body-obstacle distances ``(T+1, A, M)`` (``M = 0``: an empty last axis)."""
    A = log.scenario.n_agents
    obs = [o.polytope.vertices for o in log.scenario.obstacles]
    M = len(obs)
    T1 = log.states.shape[1]
    D = np.full((T1, A, M), np.inf)
    if A == 0 or M == 0 or T1 == 0:
        return D
    W = body_vertices(log)
    O = pad_polygons(obs)  # noqa: E741  (M, K_o, 2)
    tt, aa, mm = (g.ravel() for g in np.meshgrid(np.arange(T1), np.arange(A), np.arange(M), indexing="ij"))
    vals = np.empty(len(tt))
    for lo in range(0, len(tt), _CHUNK):
        sl = slice(lo, lo + _CHUNK)
        vals[sl] = batch_signed_distance(W[aa[sl], tt[sl]], O[mm[sl]])
    for n in np.flatnonzero(vals < exact_below):
        a, t, m = aa[n], tt[n], mm[n]
        vals[n] = signed_distance(_world_body(log, a, t), obs[m])
    D[tt, aa, mm] = vals
    return D


def centre_distances(log: RunLog, i: int | str = 0) -> np.ndarray:
    """Head-point distances ``(T+1, A)`` from agent ``i`` to every agent (``inf`` in column i itself)."""
    i = agent_index(log, i)
    P = np.asarray(log.states, float)[..., :2]  # (A, T+1, 2)
    diff = P - P[i][None]
    d = np.hypot(diff[..., 0], diff[..., 1]).T.copy()  # (T+1, A)
    d[:, i] = np.inf
    return d


def vertex_distances(log: RunLog, agent: int | str = 0, obstacle: int | str = 0) -> np.ndarray:
    """Distances ``(T+1, n_vertices)`` from the agent's head point to each vertex of the obstacle (Fig. 5)."""
    i = agent_index(log, agent)
    m = obstacle_index(log, obstacle)
    V = log.scenario.obstacles[m].polytope.vertices
    P = np.asarray(log.states, float)[i, :, :2]
    diff = P[:, None, :] - V[None, :, :]
    return np.hypot(diff[..., 0], diff[..., 1])


def clearance(log: RunLog, *, exact_below: float = EXACT_BELOW) -> np.ndarray:
    """Smallest body-body or body-obstacle distance ``(T+1,)`` at each instant (``inf``: nothing to hit)."""
    T1 = log.states.shape[1]
    c = np.full(T1, np.inf)
    D = pairwise_distances(log, exact_below=exact_below)
    if D.size:
        c = np.minimum(c, D.reshape(T1, -1).min(axis=1))
    O = obstacle_distances(log, exact_below=exact_below)  # noqa: E741
    if O.size:
        c = np.minimum(c, O.reshape(T1, -1).min(axis=1))
    return c


# ---------------------------------------------------------------------------------------------------------
# constraints


def _input_bounds(log: RunLog) -> tuple[np.ndarray, np.ndarray]:
    agents = log.scenario.agents
    v_max = np.array([a.robot.v_max for a in agents], float)[:, None]
    w_max = np.array([a.robot.omega_max for a in agents], float)[:, None]
    return v_max, w_max


def input_violation(log: RunLog) -> np.ndarray:
    """``(A, T)``: ``max(0, |v| - v_max, |omega| - omega_max)`` with each agent's own bounds."""
    U = np.asarray(log.inputs, float)
    v_max, w_max = _input_bounds(log)
    return np.maximum(0.0, np.maximum(np.abs(U[..., 0]) - v_max, np.abs(U[..., 1]) - w_max))


def input_index(log: RunLog) -> np.ndarray:
    """``(A, T)``: the constraint index ``max(|v| / v_max, |omega| / omega_max)``; <= 1 inside U."""
    U = np.asarray(log.inputs, float)
    v_max, w_max = _input_bounds(log)
    return np.maximum(np.abs(U[..., 0]) / v_max, np.abs(U[..., 1]) / w_max)


def input_rate_violations(log: RunLog) -> dict[str, Any]:
    """The applied inputs' changes from one step to the next against each robot's acceleration limits,
    |u(t) - u(t-1)| <= (a_max, alpha_max) dt (u(-1) = 0: robots start at rest; design.rate): how many
    agent-steps exceed them (by more than design.RATE_TOL), and the largest change of v and omega."""
    U = np.asarray(log.inputs, float)
    dt = float(log.scenario.dt)
    count, dv, dw = 0, 0.0, 0.0
    for i, a in enumerate(log.scenario.agents):
        Ui = U[i][np.all(np.isfinite(U[i]), axis=1)] if U.size else np.zeros((0, 2))
        if not len(Ui):
            continue
        du = np.abs(np.diff(np.vstack([np.zeros((1, 2)), Ui]), axis=0))
        dv, dw = max(dv, float(du[:, 0].max())), max(dw, float(du[:, 1].max()))
        count += rate_violations(Ui, rate_limits(a.robot.a_max, a.robot.alpha_max, dt))
    return {"count": int(count), "max_dv": dv, "max_domega": dw}


def state_violation(log: RunLog) -> np.ndarray:
    """``(A, T+1)``: Euclidean distance of the head point outside the workspace box (0 inside)."""
    x0, x1, y0, y1 = (float(v) for v in log.scenario.workspace)
    X = np.asarray(log.states, float)
    dx = np.maximum(0.0, np.maximum(x0 - X[..., 0], X[..., 0] - x1))
    dy = np.maximum(0.0, np.maximum(y0 - X[..., 1], X[..., 1] - y1))
    return np.hypot(dx, dy)


# ---------------------------------------------------------------------------------------------------------
# cost


def stage_costs(log: RunLog) -> np.ndarray:
    """``(A, T)``: ``Q ||p_i(t) - p_ri||^2 + r_v v_i(t)^2 + r_w w_i(t)^2`` for t = 0..T-1."""
    w = log.scenario.controller.weights
    q, (r_v, r_w) = float(w.Q), (float(r) for r in w.R)
    T = log.n_steps
    goals = np.array([a.goal for a in log.scenario.agents], float).reshape(-1, 2)
    P = np.asarray(log.states, float)[:, :T, :2]
    U = np.asarray(log.inputs, float)
    e = P - goals[:, None, :]
    return q * np.sum(e * e, axis=-1) + r_v * U[..., 0] ** 2 + r_w * U[..., 1] ** 2


def cost_per_agent(log: RunLog) -> np.ndarray:
    """``(A,)``: each agent's closed-loop cost summed over t = 0..T-1."""
    return stage_costs(log).sum(axis=1)


def total_cost(log: RunLog) -> float:
    """The paper's Table 1 cost: sum over t = 0..T-1 and agents of the stage cost."""
    return float(stage_costs(log).sum())


# ---------------------------------------------------------------------------------------------------------
# parameters the controller reported (missing keys are handled: None)


def d_min(log: RunLog) -> float:
    """Safe distance: ``params["d_min"]`` if the controller reported it, else the scenario's."""
    value = log.params.get("d_min") if isinstance(log.params, dict) else None
    if value is None:
        value = log.scenario.controller.d_min
    return float(value)


def _agent_params(log: RunLog, i: int) -> dict[str, Any]:
    agents = log.params.get("agents") if isinstance(log.params, dict) else None
    if not isinstance(agents, dict):
        return {}
    entry = agents.get(log.agent_ids[i])
    return entry if isinstance(entry, dict) else {}


def terminal_radii(log: RunLog) -> list[float | None]:
    """Terminal radius alpha per agent, or None where the controller did not report one."""
    out: list[float | None] = []
    for i in range(log.scenario.n_agents):
        alpha = _agent_params(log, i).get("alpha")
        out.append(None if alpha is None else float(alpha))
    return out


def rho(log: RunLog, i: int | str) -> float:
    """The body radius about the head point: ``params`` value if reported, else from the footprint."""
    i = agent_index(log, i)
    value = _agent_params(log, i).get("rho")
    return float(value) if value is not None else float(log.scenario.agents[i].robot.rho)


# ---------------------------------------------------------------------------------------------------------
# summary


def _f(x: float) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None


def summarize(
    log: RunLog,
    *,
    distance_tol: float = 1e-9,
    input_tol: float = 1e-6,
    state_tol: float = 1e-9,
    substeps: int | None = None,
) -> dict[str, Any]:
    """Everything a reader wants to know about a run, as JSON-able plain Python data (no numpy scalars).

    ``verdict`` is ``"safe"`` iff no collision (a distance <= 0) and no safe-distance violation (a distance
    < d_min - distance_tol), neither at the sampling instants nor over the continuous motion between them
    (:mod:`drmpc.report.intersample`, sub-sampled ``substeps`` times per step, default: enough for a bound
    of max(d_min / 10, 1 mm)), and no state violation (> state_tol) at the instants. A continuous distance
    that only the bound of sub-sampling brings below a threshold is counted as ``possible``, not as a
    violation. Inputs are reported separately as ``inputs_in_bounds`` (max violation <= input_tol, which
    absorbs solvers' bound relaxation), because baselines such as potential fields violate them by design.
    ``guarantees_hold`` is the §8 report's ``all_pass``.
    """
    sc = log.scenario
    ids = list(log.agent_ids)
    A, T, dt = sc.n_agents, log.n_steps, log.dt
    T1 = log.states.shape[1]
    dmin = d_min(log)

    # distances
    D = pairwise_distances(log)
    O = obstacle_distances(log)  # noqa: E741
    min_agent: dict[str, Any] = {"value": None, "step": None, "time": None, "agents": None}
    if A >= 2 and T1 > 0:
        t, i, j = np.unravel_index(int(np.argmin(D)), D.shape)
        i, j = sorted((int(i), int(j)))
        ids = log.scenario.agent_ids
        min_agent = {
            "value": float(D[t, i, j]),
            "step": int(t),
            "time": float(t * dt),
            "agents": [ids[i], ids[j]],
        }
    min_obs: dict[str, Any] = {"value": None, "step": None, "time": None, "agent": None, "obstacle": None}
    if O.size:
        t, a, m = np.unravel_index(int(np.argmin(O)), O.shape)
        min_obs = {
            "value": float(O[t, a, m]),
            "step": int(t),
            "time": float(t * dt),
            "agent": log.scenario.agent_ids[int(a)],
            "obstacle": log.scenario.obstacles[int(m)].id,
        }
    per_step = np.full(T1, np.inf)
    if D.size:
        per_step = np.minimum(per_step, D.reshape(T1, -1).min(axis=1))
    if O.size:
        per_step = np.minimum(per_step, O.reshape(T1, -1).min(axis=1))
    safe_viol = int(np.sum(per_step < dmin - distance_tol))
    collisions = int(np.sum(per_step <= 0.0))

    # the continuous motion between the instants (drmpc.report.intersample)
    cont = continuous_distances(log, D, O, d_min=dmin, substeps=substeps)
    cont_agent, cont_obs = continuous_minima(log, cont, D, O)
    events = event_counts(D, O, cont, d_min=dmin, distance_tol=distance_tol)
    cont_unsafe = events["continuous"]["collisions"] > 0 or events["continuous"]["d_min_violations"] > 0

    # constraints
    iv = input_violation(log)
    max_iv = float(iv.max()) if iv.size else 0.0
    sv = state_violation(log)
    max_sv = float(sv.max()) if sv.size else 0.0
    ii = input_index(log)
    rates = input_rate_violations(log)

    # cost
    cpa = cost_per_agent(log)

    # goals
    goals = np.array([a.goal for a in sc.agents], float).reshape(-1, 2)
    P = np.asarray(log.states, float)[..., :2]
    goal_dist = np.linalg.norm(P - goals[:, None, :], axis=-1) if T1 else np.zeros((A, 0))  # (A, T+1)
    final = {ids[k]: (_f(goal_dist[k, -1]) if T1 else None) for k in range(A)}
    alphas = terminal_radii(log)
    within = {ids[k]: (None if alphas[k] is None or not T1 else bool(goal_dist[k, -1] <= alphas[k])) for k in range(A)}
    steps_to_goal: int | None = None
    if A and T1 and all(a is not None for a in alphas):
        inside = np.all(goal_dist <= np.array(alphas, float)[:, None], axis=0)  # (T+1,)
        if inside[-1]:
            outside = np.flatnonzero(~inside)
            steps_to_goal = int(outside[-1] + 1) if outside.size else 0

    # solver statistics
    status = np.asarray(log.status).astype(str)
    solved = np.isin(status, ["ok", "fallback"])
    solve = stats_of(np.asarray(log.solve_ms, float)[solved])
    it = np.asarray(log.iterations, float)[solved]
    it = it[np.isfinite(it)]
    iterations = {"median": float(np.median(it)), "max": int(it.max())} if it.size else {"median": None, "max": None}

    sampled_safe = collisions == 0 and safe_viol == 0 and max_sv <= state_tol
    # a distributed run: the same on states aligned by wall-clock time (drmpc.report.timealigned)
    aligned = time_aligned(log, distance_tol=distance_tol)
    aligned_unsafe = bool(aligned.get("checked")) and aligned.get("verdict") == "unsafe"
    verdict = "safe" if sampled_safe and not cont_unsafe and not aligned_unsafe else "unsafe"
    report = log.report if isinstance(log.report, dict) else {}
    plant = log.meta.get("plant") if isinstance(log.meta, dict) else None
    plant_flags = None
    if isinstance(plant, dict) and "collisions" in plant:  # a plant that flags collisions itself (ir-sim)
        flags = np.asarray(plant["collisions"], dtype=bool).reshape(-1, A)
        hit = {n for step in plant.get("collision_objects", []) for names in step for n in names}
        plant_flags = {
            "plant": plant.get("name"),
            "collision_robot_steps": int(flags.sum()),
            "collision_steps": int(flags.any(axis=1).sum()),
            "objects": sorted(hit),
            "clipped_inputs": len(plant.get("clipped", [])),
        }
    summary = {
        "scenario": sc.name,
        "method": log.method,
        "n_agents": int(A),
        "n_obstacles": len(sc.obstacles),
        "n_steps": int(T),
        "dt": float(dt),
        "d_min": dmin,
        "min_agent_distance": min_agent,
        "min_obstacle_distance": min_obs,
        "safe_distance_violations": safe_viol,
        "collisions": collisions,
        "min_agent_distance_continuous": cont_agent,
        "min_obstacle_distance_continuous": cont_obs,
        "safety_events": {
            **events,
            "counted": "(step, pair) events, a pair being two agents or an agent and an obstacle; sampled: "
            "the instants 0..T; continuous: the motions t -> t+1, sub-sampled (see intersample)",
        },
        "intersample": {
            **intersample_info(cont, substeps),
            # whether the controller's margins covered the motion between the instants (THEORY §5)
            "controller_intersample": getattr(sc.controller, "intersample", None),
        },
        "max_input_violation": max_iv,
        "max_input_index": float(ii.max()) if ii.size else None,
        "inputs_in_bounds": bool(max_iv <= input_tol),
        "input_rate_violations": rates["count"],
        "max_input_change": {"v": rates["max_dv"], "omega": rates["max_domega"]},
        "max_state_violation": max_sv,
        "total_cost": float(cpa.sum()),
        "cost_per_agent": {ids[k]: float(cpa[k]) for k in range(A)},
        "final_goal_distance": final,
        "within_terminal_radius": within,
        "steps_to_goal": steps_to_goal,
        "solve_ms": solve,
        "solve_time": solve_time_stats(log),  # p50/p95/p99/max per agent, the team step, the budget (timing)
        "iterations": iterations,
        "fallbacks": int(np.sum(status == "fallback")),
        # candidates kept while a neighbour took a passage step (docs/formulation.md §9.2): no solve, no failure
        "kept": int(np.sum(status == "kept")),
        "passages": sum(1 for e in log.events if isinstance(e, dict) and e.get("kind") == "passage"),
        # solves stopped early whose iterate passed the exact check and the cost test (docs/theory.md §14)
        "suboptimal": sum(1 for e in log.events if isinstance(e, dict) and e.get("kind") == "suboptimal"),
        "interrupted": bool(log.interrupted),
        "tolerances": {"distance": distance_tol, "input": input_tol, "state": state_tol},
        "time_aligned": aligned,
        "verdict": verdict,
        "guarantees_hold": report.get("all_pass"),
        "plant_collision_flags": plant_flags,
    }
    return plain(summary, finite=False)  # plain Python numbers, whatever the log's arrays hold
