"""Passages: crossing a gap too narrow for a hold disc in one solo step (docs/formulation.md §9.2).

A hold point keeps R_obs_i = beta_i + rho_i + m_i(N) + d_min from every obstacle, whatever the heading, and
moves at most Delta_i per step, so hold points cannot enter a door narrower than 2 R_obs_i: the plan's end
stops in front of it although the body, heading along the route, fits through (the route's smaller growth
levels, :func:`drmpc.agents.roadmap.route_levels`). A **passage step** lets the plan's end jump over the gap:

* **request** (:func:`find_passage`, :func:`drmpc.agents.passage_steps.request`): when the agent's route
  (route rules; not the team schedule) has a stretch with clearance below R_obs_i ahead, its announced hold
  point is at the stretch's entry and a hold point q past the stretch is within reach, the agent announces q
  with its plan;
* **making way** (:func:`drmpc.agents.passage_steps.make_way`, reference only): an agent whose announced hold
  point is within D_ij + ``PASS_PAD`` + ``WAY_PAD`` of an announced q or intent (of an earlier agent, or of
  anyone while it is parked at its own goal) takes a reference that far from q until it is gone;
* **grant** (:func:`grants`, the same on every agent: only announced data): requests in agent order whose q
  keeps D_ij + ``PASS_PAD`` from every other announced hold point (:func:`passage_clear`), each granted
  unless an earlier granted one is within :func:`solo_radius`;
* **the step**: a granted agent solves WITHOUT the compatibility constraint, its hold point boxed within
  ``PASS_BOX`` of q, with spread rows keeping D_ij from every neighbour's announced hold point and obstacle
  rows at q; every agent within :func:`solo_radius` of it applies its candidate (status ``kept``). Everyone
  else updates as usual.

Why this is safe (docs/theory.md §15): the agents that keep their candidates stay inside their announced
sets, which the solo plan avoids; at the next step every candidate is feasible again (the pair margins of the
solo plan cover both directions, :func:`solo_extra`); agents farther than the solo radius cannot reach the
solo plan within a horizon. A solo solve that fails applies the candidate (a fallback): nothing changed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core import Polytope, point_polygon_distance, points_polygon_distances
from ..design import AgentParams, hold_distance, hold_step
from ..exchange import AssumedPlan
from ..scenario import Scenario
from .roadmap import Route

#: a stretch is narrow where the route's clearance is below R_obs - NARROW_TOL (metres)
NARROW_TOL = 0.05
#: q keeps R_obs + PASS_PAD from the obstacles and D_ij + PASS_PAD from the neighbours' announced hold points
PASS_PAD = 0.05
#: q lies up to this far past the first point beyond the stretch that clears R_obs + PASS_PAD (metres)
PASS_BEYOND = 0.3
#: the announced hold point counts as arrived at the entry within beta + PASS_NEAR (metres)
PASS_NEAR = 0.6
#: the route from the robot to q at most this fraction of the horizon's reach N dt s_bar
PASS_REACH = 0.7
#: the hold point's box about q: q +- (2 beta + PASS_BOX) (metres)
PASS_BOX = 0.2
#: steps without a new request after a passage step that failed (or a request that waited PASS_WAIT steps)
PASS_COOLDOWN = 5
#: steps a request stays out without the commitments of every agent near it before it is withdrawn
PASS_WAIT = 6
#: making way: the reference keeps this much more than D_ij + PASS_PAD from a requested q (metres)
WAY_PAD = 0.2
#: route sampling step (metres)
SAMPLE = 0.05


@dataclass(frozen=True)
class Passage:
    """A narrow stretch of a route: its entry point, arc lengths of entry and exit, and the hold point q."""

    entry: np.ndarray
    s_entry: float
    s_q: float
    q: np.ndarray


def clearance(x: np.ndarray, obstacles: list[Polytope]) -> float:
    """Distance from the point x to the nearest obstacle (inf without obstacles)."""
    return min((point_polygon_distance(x, O) for O in obstacles), default=float("inf"))


def find_passage(
    route: Route,
    obstacles: list[Polytope],
    R: float,
    box: tuple[float, float, float, float],
    s_from: float,
) -> Passage | None:
    """The first narrow stretch of ``route`` from arc length ``s_from`` on (s_from may lie in it): where the
    clearance is below ``R - NARROW_TOL``, and q the first route point after it with clearance >= R + PASS_PAD
    inside the hold ``box``, moved on up to PASS_BEYOND while that holds. None without one (or without a q)."""
    L = float(route.arc[-1])
    if L <= 0 or not obstacles:
        return None
    S = np.arange(max(0.0, s_from), L + SAMPLE / 2, SAMPLE)
    P = route.points_at(S)
    c = np.min([points_polygon_distances(P, O) for O in obstacles], axis=0)
    narrow = np.nonzero(c < R - NARROW_TOL)[0]
    if len(narrow) == 0:
        return None
    k0 = int(narrow[0])
    inside = (P[:, 0] >= box[0]) & (P[:, 0] <= box[1]) & (P[:, 1] >= box[2]) & (P[:, 1] <= box[3])
    ok = (c >= R + PASS_PAD) & inside
    clear_after = np.nonzero(ok[k0:])[0]
    if len(clear_after) == 0:
        return None
    k = k1 = k0 + int(clear_after[0])
    while k1 + 1 < len(S) and ok[k1 + 1] and S[k1 + 1] - S[k] <= PASS_BEYOND:
        k1 += 1
    return Passage(entry=P[k0].copy(), s_entry=float(S[k0]), s_q=float(S[k1]), q=P[k1].copy())


def passage_box(p: AgentParams) -> float:
    """Half the side of the box about q that a passage step's hold point is kept in: 2 beta + PASS_BOX (its
    corners are sqrt 2 times that from q)."""
    return 2.0 * float(p.beta) + PASS_BOX


def solo_radius(p_i: AgentParams, p_j: AgentParams, dt: float, N: int, d_min: float) -> float:
    """How far apart (announced positions at stage 0) agent j must be from a solo agent i to update at the same
    step: the solo plan stays within N dt s_bar_i of i's position and its hold point within 2 beta_i + PASS_BOX
    of q, which is within N dt s_bar_i too; j's plan and hold point stay within N dt s_bar_j + Delta_j of its;
    D_ij and both hold radii on top keep every row of either from binding against the other."""
    reach = float(N) * float(dt) * (float(p_i.s_bar) + float(p_j.s_bar))
    holds = passage_box(p_i) + hold_step(p_j)
    return reach + hold_distance(p_i, p_j, d_min) + holds + float(p_i.s[-1]) + float(p_j.s[-1])


def handshake_radius(params: list[AgentParams], dt: float, N: int, d_min: float) -> float:
    """The communication radius the handshake needs (formulation §9.2): the largest solo radius of a pair plus
    one step's motion of both, so that an agent out of range (announced positions beyond it) is beyond the
    solo radius of every requester at the jump step and needs no commitment."""
    return max(
        (
            solo_radius(p, q, dt, N, d_min) + float(dt) * (float(p.s_bar) + float(q.s_bar))
            for p in params
            for q in params
            if q is not p
        ),
        default=0.0,
    )


def passages_in_range(scenario: Scenario, params: list[AgentParams]) -> bool:
    """Passage steps may run: always with the complete graph or edges, with ``communication: {radius: r}`` only
    when r >= :func:`handshake_radius`."""
    comm = scenario.communication
    if comm.mode != "radius":
        return True
    need = handshake_radius(params, float(scenario.dt), int(scenario.horizon), float(scenario.controller.d_min))
    return float(comm.radius) >= need


def grants(
    plans: dict[str, AssumedPlan], params: list[AgentParams], t: int, dt: float, N: int, d_min: float
) -> dict[int, np.ndarray]:
    """Granted passage requests of step ``t`` (agent index -> q): the fresh plans' requests in agent order, each
    granted unless an earlier granted one is within :func:`solo_radius`. Computed from announced data only, so
    every agent that sees the same plans grants the same ones."""
    out: dict[int, np.ndarray] = {}
    for i, p in enumerate(params):
        plan = plans.get(p.id)
        if plan is None or plan.passage is None or plan.step != t or plan.hold_spread > 0:
            continue
        if not passage_clear(np.asarray(plan.passage, float), i, plans, params, d_min):
            continue
        xi = plan.states[0, :2]
        clash = False
        for j in out:
            xj = plans[params[j].id].states[0, :2]
            if float(np.linalg.norm(xi - xj)) < solo_radius(params[j], p, dt, N, d_min):
                clash = True
                break
        if not clash:
            out[i] = np.asarray(plan.passage, float)
    return out


def passage_clear(
    q: np.ndarray, i: int, plans: dict[str, AssumedPlan], params: list[AgentParams], d_min: float
) -> bool:
    """q keeps D_ik + PASS_PAD (plus a late plan's spread) from every other agent's announced hold point."""
    for k, pk in enumerate(params):
        plan = plans.get(pk.id)
        if k == i or plan is None:
            continue
        need = hold_distance(params[i], pk, d_min) + PASS_PAD + float(plan.hold_spread)
        if float(np.linalg.norm(q - plan.hold_point)) < need:
            return False
    return True


def solo_extra(p_i: AgentParams, p_j: AgentParams) -> np.ndarray:
    """The margin a solo agent i adds to its row against a neighbour j at stages k = 1..N (index k - 1):
    max(0, s_i(k-1) + m_j(k+1) - m_i(k) - s_j(k)), m_j(N+1) = m_j(N) + e_j(N). The solo plan is not inside i's
    announced sets, so at the next step j's candidate (j kept its own) must clear i's new announcement
    E_i(x_i(k)) + B(s_i(k-1)) at stage k - 1: that asks s_i(k-1) + m_j(k+1) (j's candidate's deviation grows
    its margin by one stage). 0 for two robots of one kind (s(k) - s(k-1) = e(k) >= m(k+1) - m(k))."""
    N = len(p_i.m) - 1
    m_i, s_i = np.asarray(p_i.m, float), np.asarray(p_i.s, float)
    m_j, s_j = np.asarray(p_j.m, float), np.asarray(p_j.s, float)
    m_next = np.concatenate([m_j[2:], [m_j[N] + float(p_j.e[N])]])  # m_j(k+1), k = 1..N
    k = np.arange(1, N + 1)
    return np.maximum(0.0, s_i[k - 1] + m_next - m_i[k] - s_j[k])
