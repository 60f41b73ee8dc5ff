"""Braking out of a set the fallback must not enter (docs/formulation.md §4.4, docs/theory.md §"A peer that hangs").

When an agent's solve fails, its fallback is its shifted plan from the measured state (the candidate), checked
in exact geometry against the rows of the problem it replaces (:meth:`drmpc.agents.Agent.check_plan`). When the
candidate breaks a row - typically because a neighbour went silent or was lost and the set its robot can be in
now covers the candidate's path - the runtime replaces it by a **braking plan**: follow the candidate for m
steps, then stand (zero input; the model then keeps the state exactly), for the smallest m = 1..N (m >= 1: a
robot always completes the step it announced, assumption T of docs/theory.md) whose plan keeps, in exact
geometry (signed distances of the un-grown bodies, margins added to d_min), d_min + m_i(k) + s_j(l) from every
set a neighbour j can be in (:class:`BrakeRows`: a live one may brake as well, a silent or lost one is in its
stop set) and d_min + m_i(k) from every obstacle; the held pose with the smaller own margin of a standing
robot (:func:`hold_margins`: no inter-sample sweep, only the disturbance). When none does, the one with the
smallest worst violation is applied (nothing is certified) and reported.

Cheap: a braking plan's stage k is either the candidate's stage k (k <= m) or its stage m, so every row is one
of at most N^2 pose-stage pairs per neighbour, each computed once.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ...core import signed_distance, stagewise
from ...exchange import AssumedPlan

if TYPE_CHECKING:  # pragma: no cover
    from ...agents import Agent

#: a braking plan is certified when no row is violated by more than this (metres, as the fallback check)
BRAKE_TOL = 1e-6


@dataclass(frozen=True)
class Brake:
    """A braking plan: the candidate followed for ``m`` steps, then standing; its worst row and violation."""

    m: int
    X: np.ndarray  # (N+1, 3)
    U: np.ndarray  # (N, 2)
    worst: str
    violation: float

    @property
    def ok(self) -> bool:
        return self.violation <= BRAKE_TOL

    def describe(self) -> str:
        how = "stops now" if self.m == 0 else f"follows its shifted plan for {self.m} step(s), then stops"
        if self.ok:
            return f"braking plan: {how}; every row holds in exact geometry (worst {self.worst})"
        return f"braking plan: {how}; NOT certified: worst row {self.worst} violated by {self.violation:.3g} m"


def brake_plan(X: np.ndarray, U: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """The plan that follows ``(X, U)`` for ``m`` steps, then holds ``X[m]`` with zero input."""
    N = U.shape[0]
    idx = np.minimum(np.arange(N + 1), int(m))
    Xb = np.asarray(X, float)[idx].copy()
    Ub = np.zeros((N, 2))
    Ub[:m] = np.asarray(U, float)[:m]
    return Xb, Ub


class BrakeRows:
    """The exact distances a braking plan is judged by, for an agent at one step.

    ``plans``: the sets of this step (the fresh plans of its live neighbours); ``stops``: for its silent and
    lost neighbours, where their robots can be if they stopped (the inbox's stop sets), used instead of their
    ``plans`` entry. A live neighbour may brake too (at any stage l >= 1 of its plan, assumption T): so the own
    pose at stage k must clear its sets of stages 1..k, and a held pose every one of its sets. A stop set is
    indexed by time: stage k is compared with its stage k, a held pose with its stages from m on.
    Distances (signed, exact, un-grown bodies) are computed once per (own pose, stage), and only where a lower
    bound (the head points' distance less both bodies' radii) does not already show every row of the pair holds;
    the bound then stands in for the distance (the reported worst row is then no larger than the true one)."""

    def __init__(
        self,
        agent: Agent,
        X: np.ndarray,
        plans: dict[str, AssumedPlan],
        stops: dict[str, AssumedPlan] | None = None,
    ) -> None:
        stops = stops or {}
        self.N = N = int(agent.N)
        self.d_min = float(agent.scenario.controller.d_min)
        self.m = np.asarray(agent.m, float)
        self.hold = hold_margins(agent)
        body = agent.p.body
        own = [body.transform(np.asarray(x[:2], float), float(x[2])) for x in np.asarray(X, float)]
        self.others: list[tuple[str, bool, np.ndarray, np.ndarray]] = []  # id, is a stop set, s(l), D[p, l]
        X = np.asarray(X, float)
        rho = float(body.radius())
        need_max = self.d_min + float(np.max(self.m))
        for aid, plan in plans.items():
            if aid == agent.id:
                continue
            stop = aid in stops
            q = stops[aid] if stop else plan
            s = stagewise(q.margins, N)
            # a lower bound of every distance (bounding discs about the head points); exact where it may matter
            lb = np.hypot(X[:, None, 0] - q.states[None, :, 0], X[:, None, 1] - q.states[None, :, 1])
            lb = lb - rho - float(q.body.radius())
            D = np.full((N + 1, N + 1), np.inf)
            other: dict[int, Any] = {}
            for p_ in range(1, N + 1):
                for l in range(p_ if stop else 1, N + 1):  # a stop set: at its own time (stage >= the pose's)
                    if lb[p_, l] >= need_max + float(s[l]):
                        D[p_, l] = lb[p_, l]  # every row of this pair holds: the bound is enough
                        continue
                    if l not in other:
                        other[l] = q.body.transform(q.states[l, :2], float(q.states[l, 2]))
                    D[p_, l] = signed_distance(own[p_], other[l])
            self.others.append((aid, stop, s, D))
        self.obstacles = [
            (o.id, np.array([signed_distance(P, o.polytope) for P in own])) for o in agent.scenario.obstacles
        ]

    def moving(self, k: int) -> tuple[str, float]:
        """The worst row of the own pose of stage k (1..N) at time t + k: ``(name, need - distance)``."""
        name, worst = "none", -np.inf
        mk = self.d_min + float(self.m[k])
        for aid, stop, s, D in self.others:
            ls = [k] if stop else range(1, k + 1)
            for l in ls:
                v = mk + float(s[l]) - float(D[k, l])
                if v > worst:
                    name, worst = f"avoid agent {aid}[k={k}, its stage {l}]", v
        for oid, d in self.obstacles:
            v = mk - float(d[k])
            if v > worst:
                name, worst = f"avoid obstacle {oid}[k={k}]", v
        return name, float(worst)

    def held(self, m: int) -> tuple[str, float]:
        """The worst row of the own pose of stage m held from time t + m on (own margin :func:`hold_margins`)."""
        name, worst = "none", -np.inf
        mN = self.d_min + float(self.hold[m])
        for aid, stop, s, D in self.others:
            ls = range(max(m, 1), self.N + 1) if stop else range(1, self.N + 1)
            for l in ls:
                v = mN + float(s[l]) - float(D[m, l])
                if v > worst:
                    name, worst = f"avoid agent {aid}[held from k={m}, its stage {l}]", v
        for oid, d in self.obstacles:
            v = mN - float(d[m])
            if v > worst:
                name, worst = f"avoid obstacle {oid}[held from k={m}]", v
        return name, float(worst)


def hold_margins(agent: Agent) -> np.ndarray:
    """``(N+1,)``: the own margin of a pose held from stage m on, for m = 0..N: e(m) + (N - m + 1) w.

    e(m) = r_p(m) + rho r_theta(m) is the tube's bound on the body's deviation from the plan at stage m (the
    disc margin m(m) without the inter-sample margin sigma); a robot standing with zero input does not sweep
    (the model keeps the state exactly), only the disturbance moves each body point by at most
    w = gamma_p + rho gamma_theta per step, for at most N - m + 1 steps until the horizon's end, the last one
    included between its samples (docs/theory.md §12, Lemma 3). The inter-sample motion of a moving neighbour
    is in its own margins s_j. Never more than m(N), the margin of a moving pose at the horizon's end."""
    p = agent.p
    N = int(agent.N)
    dist = agent.scenario.disturbance
    w = float(dist.position) + float(p.rho) * float(dist.heading)
    e = np.asarray(p.tube.r_p, float) + float(p.rho) * np.asarray(p.tube.r_theta, float)
    held = e + (N - np.arange(N + 1) + 1) * w
    return np.minimum(held, float(np.asarray(agent.m, float)[N]))


def plan_worst(agent: Agent, X: np.ndarray, plans: dict[str, AssumedPlan]) -> tuple[str, float]:
    """The worst avoidance row of the plan ``X`` (stages 1..N) against ``plans`` (stage k against stage k, as
    the problem's rows) and the obstacles, in exact geometry."""
    N = int(agent.N)
    d_min = float(agent.scenario.controller.d_min)
    body = agent.p.body
    name, worst = "none", -np.inf
    for k in range(1, N + 1):
        own = body.transform(np.asarray(X[k, :2], float), float(X[k, 2]))
        mk = d_min + float(agent.m[k])
        for aid, plan in plans.items():
            if aid == agent.id:
                continue
            s = stagewise(plan.margins, N)
            xs = plan.states[k]
            v = mk + float(s[k]) - signed_distance(own, plan.body.transform(xs[:2], float(xs[2])))
            if v > worst:
                name, worst = f"avoid agent {aid}[k={k}]", v
        for o in agent.scenario.obstacles:
            v = mk - signed_distance(own, o.polytope)
            if v > worst:
                name, worst = f"avoid obstacle {o.id}[k={k}]", v
    return name, float(worst)


def choose_brake(
    agent: Agent,
    X: np.ndarray,
    U: np.ndarray,
    plans: dict[str, AssumedPlan],
    stops: dict[str, AssumedPlan] | None = None,
) -> Brake:
    """The braking plan from the candidate ``(X, U)`` that stops soonest (m = 1..N: it always completes the step
    it announced, assumption T) with every row of :class:`BrakeRows` holding, else the one with the smallest
    worst violation (the smaller m on ties)."""
    rows = BrakeRows(agent, X, plans, stops)
    N = rows.N
    best: Brake | None = None
    moving = ("none", -np.inf)
    for m in range(1, N + 1):
        mv = rows.moving(m)
        if mv[1] > moving[1]:
            moving = mv
        held = rows.held(m)
        worst = held if held[1] > moving[1] else moving
        Xb, Ub = brake_plan(X, U, m)
        b = Brake(m, Xb, Ub, worst[0], worst[1])
        if b.ok:
            return b
        if best is None or b.violation < best.violation:
            best = b
    assert best is not None
    return best
