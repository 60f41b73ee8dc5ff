"""Exact-geometry check of a plan against the rows of an agent's problem (fallbacks and suboptimal steps).

When a solve fails the agent applies its shifted candidate. The theory says that candidate is feasible for the
problem it replaces (docs/formulation.md §8); this module checks it, independently of the optimiser. The same
check decides whether the iterate of a solve that stopped early may be applied (a suboptimal step,
docs/theory.md §14). It uses the exact polygon distances of :mod:`drmpc.core` (disc growth, THEORY10 §3: un-grown
bodies, margins added to d_min) and the same bounds: the initial state (when given), model, inputs, tightened
workspace, compatibility per stage, terminal radius about the hold point, the hold point's box and hold rows
(hold mode), every (slot, stage) distance row of the slot table, the input-rate rows from u_prev and the
junction row (kappa about the hold point). Every violation is in metres (radians for headings, input units for
inputs and their changes); the worst one names the row with the problem's own labels.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core import polygon_distance, stagewise, step_np
from ..design import kappa_np
from ..exchange import AssumedPlan
from ..solve import SCALED_TOL, SolveResult
from .slots import SlotTable

if TYPE_CHECKING:  # pragma: no cover
    from .agent import Agent


#: a row counts as broken when it is violated by more than what an accepted solution may violate it by: the
#: solver's feasibility tolerance (metres, radians or input units), SCALED_TOL for the scaled rows
#: (compatibility, terminal), which the acceptance check measures in metres
CHECK_TOL = 1e-6


@dataclass(frozen=True)
class PlanCheck:
    """Outcome of :func:`check_plan`: the worst row (largest violation relative to its tolerance), its
    violation (> tolerance: broken), its tolerance and the number of rows checked."""

    worst: str
    violation: float
    rows: int
    tol: float = CHECK_TOL

    @property
    def ok(self) -> bool:
        return self.violation <= self.tol

    def describe(self) -> str:
        return f"worst row {self.worst} violated by {self.violation:.3g}"

    def as_dict(self) -> dict[str, Any]:
        return {
            "ok": self.ok,
            "worst": self.worst,
            "violation": float(self.violation),
            "tol": float(self.tol),
            "rows": int(self.rows),
        }


def check_plan(
    agent: Agent,
    X: np.ndarray,
    U: np.ndarray,
    plans: dict[str, AssumedPlan],
    table: SlotTable,
    *,
    compat: bool = True,
    h: np.ndarray | None = None,
    rows: list[Any] | None = None,
    x0: np.ndarray | None = None,
    u_prev: np.ndarray | None = None,
) -> PlanCheck:
    """Every row of ``agent``'s problem at this step (slot table ``table``, the neighbours' ``plans``, the hold
    rows ``rows``) at the plan ``X (N+1, 3)``, ``U (N, 2)`` with hold point ``h`` (default the agent's announced
    one), in exact geometry; ``compat = False`` skips the compatibility rows. ``x0``: the measured state the
    plan must start at (not checked when None); ``u_prev``: the input applied at the previous step, from which
    the rate rows start (default the agent's ``u_prev``)."""
    p, N = agent.p, agent.N
    sc = agent.scenario
    d_min = float(sc.controller.d_min)
    X = np.asarray(X, float)
    U = np.asarray(U, float)
    out: list[tuple[str, float]] = []
    scaled: set[str] = set()  # rows measured against SCALED_TOL
    if x0 is not None:
        out.append(("init", float(np.max(np.abs(X[0] - np.asarray(x0, float))))))
    for k in range(N):
        nxt = step_np(agent.model, X[k], U[k], p.ell, sc.dt)
        out.append((f"dynamics[k={k + 1}]", float(np.max(np.abs(X[k + 1] - nxt)))))
        out.append((f"input[k={k}].v", abs(float(U[k, 0])) - p.v_max))
        out.append((f"input[k={k}].omega", abs(float(U[k, 1])) - p.omega_max))
    x0, x1, y0, y1 = sc.workspace
    r_p = np.asarray(p.tube.r_p, float)
    for k in range(1, N + 1):
        x, y, r = X[k, 0], X[k, 1], r_p[k]
        out.append((f"workspace[k={k}]", float(max(x0 + r - x, x - x1 + r, y0 + r - y, y - y1 + r))))
    if compat:
        for k in range(1, N + 1):
            if np.isfinite(agent.eps_p[k]):
                dp = float(np.linalg.norm(X[k, :2] - agent.Xhat[k, :2]))
                out.append((f"compatibility[k={k}].position", dp - float(agent.eps_p[k])))
                scaled.add(out[-1][0])
            if np.isfinite(agent.eps_theta[k]):
                dth = abs(float(X[k, 2] - agent.Xhat[k, 2]))
                out.append((f"compatibility[k={k}].heading", dth - float(agent.eps_theta[k])))
                scaled.add(out[-1][0])
    hp = np.asarray(agent.h if h is None else h, float)
    beta = float(p.beta)
    out.append(("terminal", float(np.linalg.norm(X[N, :2] - hp)) - beta))
    scaled.add("terminal")
    hx0, hx1, hy0, hy1 = agent.hold_box()
    out.append(("hold.box", float(max(hx0 - hp[0], hp[0] - hx1, hy0 - hp[1], hp[1] - hy1))))
    for r, row in enumerate(rows or []):
        out.append((f"hold[{r}] ({row.what})", float(row.c - np.asarray(row.a) @ hp)))
    # input rates (docs/formulation.md §6): |u(k) - u(k-1)| <= Delta from u(-1) = u_prev, then the junction
    # |kappa(x_N) - u(N-1)| <= Delta - L dev with kappa about the hold point (inf bounds: rows off)
    prev = np.asarray(agent.u_prev if u_prev is None else u_prev, float)
    lim = np.asarray(p.delta, float)
    for k in range(N):
        du = np.abs(U[k] - prev)
        for c, name in enumerate(("v", "omega")):
            if np.isfinite(lim[c]):
                out.append((f"rate[k={k}].{name}", float(du[c] - lim[c])))
        prev = U[k]
    jb = np.asarray(p.junction, float)
    dj = np.abs(kappa_np(X[N], hp, p.k_f, p.ell) - U[N - 1])
    for c, name in enumerate(("v", "omega")):
        if np.isfinite(jb[c]):
            out.append((f"rate_junction.{name}", float(dj[c] - jb[c])))
    margins: dict[int, np.ndarray] = {}
    for row in table:
        for k0, key in enumerate(row):
            if key is None:
                continue
            k = k0 + 1
            kind, idx = key
            own = p.body.transform(X[k, :2], X[k, 2])
            if kind == "o":
                need = d_min + float(agent.m[k])
                d = polygon_distance(own, agent.obstacles[idx])
                name = f"avoid obstacle {sc.obstacles[idx].id}[k={k}].distance"
            else:
                plan = plans[agent.all[idx].id]
                if idx not in margins:
                    margins[idx] = stagewise(plan.margins, N)
                need = d_min + float(agent.m[k]) + float(margins[idx][k])
                xs = plan.states[k]
                d = polygon_distance(own, plan.body.transform(xs[:2], xs[2]))
                name = f"avoid agent {agent.all[idx].id}[k={k}].distance"
            out.append((name, need - d))
    tol = {name: (SCALED_TOL if name in scaled else CHECK_TOL) for name, _ in out}
    worst, viol = max(out, key=lambda r: r[1] / tol[r[0]])
    return PlanCheck(worst, float(viol), len(out), tol[worst])


def accept_early(
    agent: Agent, inp: dict[str, Any], res: SolveResult, measured: np.ndarray, plans: dict[str, AssumedPlan]
) -> dict[str, Any] | None:
    """The suboptimal test of docs/theory.md §14 for a solve of ``agent`` that stopped early (``inp``: the step's
    :meth:`Agent.build_inputs`): its iterate, returned within the step (solve time <= dt), passes the exact
    check of every row (a: :func:`check_plan` with the measured state and the rate rows from u_prev), and its
    cost is no greater than the candidate's (b: both by the problem's own objective at this step's parameters,
    no tolerance). Returns the ``suboptimal`` event to record when accepted; else None, with the reason of a
    refusal in ``res.extra["suboptimal_refused"]``."""
    if not res.stopped_early or res.time_ms > agent.scenario.dt * 1e3:
        return None
    prob, args, solver = inp["problem"], inp["args"], inp["solver"]
    X, U = prob.unpack(res.w)
    h = prob.split_h(res.w) if agent.hold_mode else agent.centre.copy()
    chk = agent.check_plan(X, U, plans, inp["table"], h=h, rows=inp["hold_rows"], x0=measured)
    if not chk.ok:
        res.extra["suboptimal_refused"] = chk.describe()
        return None
    cost, cand = solver.cost(res.w, args["p"]), solver.cost(args["x0"], args["p"])
    if not cost <= cand:
        res.extra["suboptimal_refused"] = f"cost {cost:.6g} above the candidate's {cand:.6g}"
        return None
    return {
        "kind": "suboptimal",
        "detail": f"{res.status}: iterate applied (every row within tolerance, largest excess {chk.violation:.3g} "
        f"at {chk.worst}; cost {cost:.6g} <= candidate {cand:.6g})",
        "cost": float(cost),
        "candidate_cost": float(cand),
    }
