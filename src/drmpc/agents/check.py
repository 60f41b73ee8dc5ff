"""Exact-geometry check of a plan against the rows of an agent's problem (the fallback's feasibility).

When a solve fails the agent applies its shifted candidate. The theory says that candidate is feasible for the
problem it replaces (docs/formulation.md §8); this module checks it, independently of the optimiser, with
the exact polygon distances of :mod:`drmpc.core` (disc growth, THEORY10 §3: un-grown bodies, margins added to
d_min) and the same bounds: model, inputs, tightened workspace, compatibility per stage, terminal radius about
the hold point, the hold point's box and hold rows (hold mode), and every (slot, stage) distance row of the slot
table. Every violation is in metres (radians for headings,
input units for inputs); the worst one names the row with the problem's own labels.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core import polygon_distance, stagewise, step_np
from ..exchange import AssumedPlan
from ..solve import SCALED_TOL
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
) -> PlanCheck:
    """Every row of ``agent``'s problem at this step (slot table ``table``, the neighbours' ``plans``, the hold
    rows ``rows``) at the plan ``X (N+1, 3)``, ``U (N, 2)`` with hold point ``h`` (default the agent's announced
    one), in exact geometry; ``compat = False`` skips the compatibility rows."""
    p, N = agent.p, agent.N
    sc = agent.scenario
    d_min = float(sc.controller.d_min)
    X = np.asarray(X, float)
    U = np.asarray(U, float)
    out: list[tuple[str, float]] = []
    scaled: set[str] = set()  # rows measured against SCALED_TOL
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
