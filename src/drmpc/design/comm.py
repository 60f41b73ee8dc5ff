"""The communication radius (``communication: {radius: r}``): who is coupled at a step, and condition 7.

docs/formulation.md §4.5 and §8 (condition 7), docs/theory.md §10. At step t agents i and j are **coupled**
(each uses the other's assumed plan of step t) iff the first positions of their announced plans, which both
of them know, are within r:

    ||p_hat_i(0|t) - p_hat_j(0|t)|| <= r                                       (:func:`coupled`).

p_hat(0|t) is where the agent's previous plan put it at t, within gamma_p of where it is (w in W). The same
rule runs in the simulator (:class:`drmpc.run.DistributedTeam`) and in every process of the distributed
runtime (:class:`drmpc.run.distributed.AgentNode`), so both compute the same steps.

A pair that is not coupled at t imposes nothing on each other. What makes that safe is **condition 7**: if
they become coupled at t+1, agent i's candidate at t+1 must already satisfy every row against j's announced
sets, which it was never asked to. Every plan's inputs lie in U, so the head point moves at most dt s_bar per
stage (the plan's *reach*; :func:`plan_reach`): i's candidate at t+1 (stages 0..N, from the measured state at
t+1) lies within (N+1) dt s_bar_i + 2 gamma_p of p_hat_i(0|t), j's announced plan of t+1 within
(N+1) dt s_bar_j + gamma_p of p_hat_j(0|t). So every row holds when

    r >= R_i + R_j + rho_i + rho_j + max_k (m_i(k) + s_j(k)) + d_min,
    R_i = (N+1) dt s_bar_i + 2 gamma_p,   R_j = (N+1) dt s_bar_j + gamma_p,

for both orders of the pair; and a pair coupled at neither end of a step keeps d_min along the whole motion
of that step when r >= dt (s_bar_i + s_bar_j) + 4 gamma_p + rho_i + rho_j + d_min. Condition 7 asks r to be
at least the largest of these over every pair (:func:`radius_check`). The reach does not depend on the
terminal set (a goal set or a hold point): it only uses that every input, the terminal controller's included,
is in U.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: the report's name of condition 7 in radius mode
RADIUS_CONDITION = "communication radius covers what an uncoupled pair can close before it exchanges plans"


def plan_reach(N: int, dt: float, s_bar: float) -> float:
    """How far the head point of any plan of the prediction model gets from its first state: N dt s_bar.

    Each stage's input is in U (the solver's bounds; the candidate's and the assumed plan's terminal step use
    the terminal controller clipped to U), and one step of either model moves the head point by at most
    dt ||(v, l omega)|| <= dt s_bar (docs/formulation.md §1). Independent of the terminal mode.
    """
    return float(N) * float(dt) * float(s_bar)


def coupled(positions: np.ndarray, radius: float) -> np.ndarray:
    """``C (A, A)`` bool: ``C[i, j]`` iff i != j and ||positions[i] - positions[j]|| <= radius (symmetric).

    ``positions``: the head points p_hat(0|t) of the agents' announced plans of the step, ``(A, 2)``."""
    P = np.asarray(positions, float).reshape(-1, 2)
    d = P[:, None, :] - P[None, :, :]
    D = np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1])  # the formula of in_range, bit for bit
    C = D <= float(radius)
    np.fill_diagonal(C, False)
    return C


def in_range(own: np.ndarray, other: np.ndarray, radius: float) -> bool:
    """The same rule for one pair: ||own - other|| <= radius (head points p_hat(0|t), 2-vectors)."""
    d = np.asarray(own, float)[:2] - np.asarray(other, float)[:2]
    return bool(np.sqrt(d[0] * d[0] + d[1] * d[1]) <= float(radius))


@dataclass(frozen=True)
class PairNeed:
    """The radius pair (i, j) needs and its parts (metres)."""

    i: str
    j: str
    need: float
    reach_i: float  # R_i = (N+1) dt s_bar_i + 2 gamma_p
    reach_j: float  # R_j = (N+1) dt s_bar_j + gamma_p
    bodies: float  # rho_i + rho_j
    margins: float  # max_k m_i(k) + s_j(k)
    d_min: float
    step_need: float  # dt (s_bar_i + s_bar_j) + 4 gamma_p + rho_i + rho_j + d_min (uncoupled for one step)


def pair_need(a: Any, b: Any, *, N: int, dt: float, gamma_p: float, d_min: float) -> PairNeed:
    """The radius the ordered pair (a uses b) needs, from their :class:`~drmpc.design.AgentParams`."""
    # the candidate of t+1 spans N+1 steps from p(t), which is within gamma_p of p_hat(0|t); its first state is
    # measured (one more gamma_p); the announced plan of t+1 spans N+1 steps from j's measured p_j(t)
    reach_a = plan_reach(N + 1, dt, a.s_bar) + 2.0 * gamma_p
    reach_b = plan_reach(N + 1, dt, b.s_bar) + gamma_p
    bodies = float(a.rho) + float(b.rho)
    margins = float(np.max(np.asarray(a.m, float) + np.asarray(b.s, float)))
    step_need = float(dt) * (a.s_bar + b.s_bar) + 4.0 * gamma_p + bodies + d_min
    need = max(reach_a + reach_b + bodies + margins + d_min, step_need)
    return PairNeed(a.id, b.id, need, reach_a, reach_b, bodies, margins, d_min, step_need)


@dataclass(frozen=True)
class RadiusCheck:
    """Condition 7 in radius mode: the radius, the largest need and the pair that sets it."""

    radius: float
    worst: PairNeed | None
    failing: int  # ordered pairs whose need exceeds the radius
    pairs: int
    values: dict[str, float] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return self.failing == 0

    @property
    def detail(self) -> str:
        w = self.worst
        if w is None:
            return f"radius {self.radius:g} m; a single agent has no pair"
        parts = (
            f"R_{w.i} = (N+1) dt s_bar + 2 gamma_p = {w.reach_i:.4g}, R_{w.j} = (N+1) dt s_bar + gamma_p = "
            f"{w.reach_j:.4g}, rho_{w.i} + rho_{w.j} = {w.bodies:.4g}, max_k m_{w.i}(k) + s_{w.j}(k) = "
            f"{w.margins:.4g}, d_min = {w.d_min:.4g}"
        )
        head = f"communication.radius = {self.radius:.4g} m {'>=' if self.passed else '<'} {w.need:.4g} m needed"
        tail = (
            f"; {self.failing} of {self.pairs} ordered pairs need more: raise communication.radius to at least "
            f"{math.ceil(w.need * 100 - 1e-9) / 100:.2f} m (what is needed grows with the horizon in time, (N+1) dt)"
            if not self.passed
            else ""
        )
        return f"{head} for ({w.i} uses {w.j}): {parts}{tail}"


def radius_check(scenario: Any, params: list[Any]) -> RadiusCheck:
    """Condition 7 for ``communication: {radius: r}``: r >= the need of every ordered pair (:func:`pair_need`)."""
    r = float(scenario.communication.radius)
    N, dt = int(scenario.horizon), float(scenario.dt)
    gamma_p, d_min = float(scenario.disturbance.position), float(scenario.controller.d_min)
    needs = [pair_need(a, b, N=N, dt=dt, gamma_p=gamma_p, d_min=d_min) for a in params for b in params if a is not b]
    worst = max(needs, key=lambda n: n.need, default=None)
    failing = sum(1 for n in needs if n.need > r)
    values = {"radius": r}
    if worst is not None:
        values.update({"needed": worst.need, "reach_i": worst.reach_i, "reach_j": worst.reach_j})
        values.update({"bodies": worst.bodies, "margins": worst.margins, "d_min": worst.d_min})
    return RadiusCheck(r, worst, failing, len(needs), values)
