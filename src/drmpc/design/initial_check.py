"""Condition 6 (docs/formulation.md §8): the t = 0 plan checked for every agent with exact polygon distances of
the un-grown bodies, independent of the optimiser (the separations with the disc margins, the workspace, the
inputs, the terminal row about each agent's terminal centre and, with acceleration limits, the rate rows from
rest). The other conditions are in :mod:`drmpc.design.conditions`.
"""

from __future__ import annotations

import numpy as np

from ..core import Polytope, polygon_distance
from ..scenario import Scenario, neighbour_graph
from .conditions import Report
from .rate import plan_rate_excess
from .terminal import AgentParams


def at_least_zero(name: str, value: float, tol: float, fmt: str, unit: str = "") -> str:
    """``name value`` of a quantity that must be >= 0; a value in [-tol, 0) reads as within the tolerance."""
    if -tol <= value < 0:
        return f"{name} within the tolerance {tol:g}{unit}"
    return f"{name} {value:{fmt}}{unit}"


def at_most_zero(name: str, value: float, tol: float, fmt: str) -> str:
    """``name value`` of a quantity that must be <= 0; a value in (0, tol] reads as within the tolerance."""
    if 0 < value <= tol:
        return f"{name} within the tolerance {tol:g}"
    return f"{name} {value:{fmt}}"


def initial_feasibility(
    scenario: Scenario,
    params: list[AgentParams],
    states: np.ndarray,
    inputs: np.ndarray,
    report: Report,
    tol: float = 1e-6,
    holds: np.ndarray | None = None,
) -> None:
    """Condition 6, checked with exact polygon distances of the UN-GROWN bodies (independent of the optimiser).

    ``states (A, N+1, 3)`` and ``inputs (A, N, 2)`` form the t = 0 plan. At every stage k = 0..N (k = 0: the
    starts) every pair must be d_min + m_i(k) + s_j(k) apart and every body d_min + m_i(k) from the obstacles
    (disc growth: dist(E_i + B(m_i), E_j + B(s_j)) = dist(E_i, E_j) - m_i - s_j); at k = 0 the margins are the
    inter-sample ones, sigma_i + sigma_j and sigma_i. The head points must stay in the tightened workspace,
    the inputs in U, the last state in the terminal set (which must not be empty): within beta_i of the goal,
    or of the hold point ``holds[i]`` in the hold mode. Each may miss by ``tol``.
    """
    N = scenario.horizon
    d_min = scenario.controller.d_min
    obstacles = [(o.id, o.polytope) for o in scenario.obstacles]
    nb = neighbour_graph(scenario)
    x0, x1, y0, y1 = scenario.workspace
    placed: dict[tuple[int, int], Polytope] = {}

    # exact distances once per pair of poses (a plan that holds still repeats its pose at every stage)
    distances: dict[tuple[object, ...], float] = {}

    def body(i: int, k: int) -> Polytope:
        if (i, k) not in placed:
            placed[(i, k)] = params[i].body.transform(states[i, k, :2], states[i, k, 2])
        return placed[(i, k)]

    for i, p in enumerate(params):
        # lower bounds of every slack from the bodies' bounding discs; exact distances only where they can
        # set the minimum
        # (vectorised over stages and neighbours; the same numbers as one pair and stage at a time)
        mi = np.asarray(p.m, float)[: N + 1]
        lbs, kinds, idxs, ks = [], [], [], []
        Pi = states[i, :, :2]
        for o, (_, O) in enumerate(obstacles):
            lbs.append(np.max(Pi @ O.A.T - O.b, axis=1) - p.rho - (d_min + mi))
            kinds.append(np.zeros(N + 1, int))
            idxs.append(np.full(N + 1, o))
            ks.append(np.arange(N + 1))
        if nb[i]:
            J = np.asarray(nb[i], int)
            gap = np.linalg.norm(Pi[None, :, :] - states[J, :, :2], axis=2)  # (|J|, N+1)
            sj = np.stack([np.asarray(params[j].s, float)[: N + 1] for j in J])
            rj = np.array([params[j].rho for j in J])[:, None]
            lbs.append((gap - p.rho - rj - (d_min + mi[None, :] + sj)).ravel())
            kinds.append(np.ones(gap.size, int))
            idxs.append(np.repeat(J, N + 1))
            ks.append(np.tile(np.arange(N + 1), len(J)))
        worst, where = np.inf, ""
        lb_all = np.concatenate(lbs) if lbs else np.zeros(0)
        kind_all = np.concatenate(kinds) if lbs else np.zeros(0, int)
        idx_all = np.concatenate(idxs) if lbs else np.zeros(0, int)
        k_all = np.concatenate(ks) if lbs else np.zeros(0, int)
        for r in np.argsort(lb_all, kind="stable"):
            lb, kind, idx, k = float(lb_all[r]), "a" if kind_all[r] else "o", int(idx_all[r]), int(k_all[r])
            if lb >= worst:
                break
            key = (i, states[i, k].tobytes(), kind, idx, states[idx, k].tobytes() if kind == "a" else b"")
            if key not in distances:
                other = obstacles[idx][1] if kind == "o" else body(idx, k)
                distances[key] = polygon_distance(body(i, k), other)
            if kind == "o":
                dist = distances[key] - d_min - float(p.m[k])
                name = f"obstacle {obstacles[idx][0]} at k={k}"
            else:
                dist = distances[key] - d_min - float(p.m[k]) - float(params[idx].s[k])
                name = f"agent {params[idx].id} at k={k}"
            if dist < worst:
                worst, where = dist, name
        if not lb_all.size:
            worst, where = np.inf, "nothing to avoid"
        r = p.tube.r_p
        ws = min(
            np.min(states[i, :, 0] - (x0 + r)),
            np.min((x1 - r) - states[i, :, 0]),
            np.min(states[i, :, 1] - (y0 + r)),
            np.min((y1 - r) - states[i, :, 1]),
        )
        uv = max(np.max(np.abs(inputs[i, :, 0])) - p.v_max, np.max(np.abs(inputs[i, :, 1])) - p.omega_max)
        centre = p.goal if holds is None else np.asarray(holds[i], float)
        term = float(np.linalg.norm(states[i, N, :2] - centre)) - p.beta
        # the rate rows from rest and the junction row about the terminal centre (design.rate); -inf: no limit
        rate = plan_rate_excess(inputs[i], states[i, N], centre, p.k_f, p.ell, np.array(p.delta), np.array(p.junction))
        empty = p.terminal_empty
        ok = worst >= -tol and ws >= -tol and uv <= tol and term <= tol and rate <= tol and not empty
        detail = (
            f"{at_least_zero('separation slack', worst, tol, '.4g', ' m')} (tightest: {where}); "
            f"{at_least_zero('workspace slack', ws, tol, '.4g')}; {at_most_zero('input excess', uv, tol, '.3g')}"
        )
        detail += f"; {at_most_zero('terminal excess', term, tol, '.3g')}"
        if np.isfinite(rate):
            detail += f"; {at_most_zero('input-rate excess (from rest, junction)', rate, tol, '.3g')}"
        if empty:
            detail = f"terminal set is empty (beta = {p.beta:.4g} <= 0, see conditions 2-5); " + detail
        report.add(
            "6",
            "initial plan feasible for every agent",
            ok,
            detail,
            p.id,
            {"separation_slack": worst, "workspace_slack": ws, "input_excess": uv}
            | ({"rate_excess": rate} if np.isfinite(rate) else {}),
        )


# --- the report as text, and what it means for a run -------------------------------------------------------
