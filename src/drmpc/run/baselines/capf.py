"""CAPF: the consensus-based artificial potential field baseline of the paper's comparison (docs/formulation.md §10).

Every agent computes a head-point velocity command from the measured states of the team,

    pdot_i = -k_a (p_i - p_ri) - sum_j a_ij k_c ((p_i - p_j) - (p_ri - p_rj))
             + sum_{obstacles and agents X with d_iX < D} k_r (D - d_iX) (n_iX + swirl * n_iX^cw),

where ``d_iX`` is the exact distance between agent i's body polygon and X (:mod:`drmpc.core.geometry`, never the
optimiser's dual form), ``n_iX`` the unit vector from the closest point of X to the closest point of the body
(:func:`drmpc.core.geometry.closest_points`), ``k_r (D - d) n`` is minus the gradient of the potential
``k_r/2 (D - d)^2`` that grows as the distance falls below the influence distance D, and ``n^cw`` is n turned
90 degrees clockwise. The command is mapped to the input by the exact inverse of the head-point model,
``u_i = B(theta_i)^-1 pdot_i`` (:func:`drmpc.core.model.head_velocity_to_input`), **without saturation**: CAPF has
no notion of the input set, so its violations of |v| <= v_max and |omega| <= omega_max are part of the
comparison (Figs. 8-10), and nothing downstream clips them (the plant integrates whatever input it receives).

Choices, made by measurement on ``paper`` (40 steps; the numbers are in the README):

* the potential: the classical ``1/2 k_r (1/d - 1/D)^2`` has an unbounded gradient, and with the paper's
  sample time (0.6 s) a robot that gets close is thrown metres away in one step (collisions and workspace
  exits with each of the 5 gain sets tried); the quadratic one has the bounded stiffness k_r, stable for
  dt k_r < 2;
* the vortex term (``swirl``): with the pure gradient (swirl 0) the head-on pairs a1/a3 and a2/a4 stop in
  front of each other and in front of the obstacles (with none of the 5 gain sets tried did every robot
  reach its goal in 80 steps); swirl 1 turns the push 45 degrees clockwise, so agents pass each other on the
  same side and slide round obstacles;
* the gains: k_a + 4 k_c = 0.14 keeps the goal-seeking part of the command inside v_max at the start
  (||p - p_r|| = 6.4 m), so CAPF's input violations come from its avoidance terms, not from a fast approach;
  k_r = 1.5 and D = 1.4 m are inside the region without collisions on 10 seeds (k_r 1.25-1.75, D 1.2-1.4).

The gains are ``controller.capf`` of the scenario (:class:`drmpc.scenario.CapfSpec`). CAPF has no terminal
ingredients of its own; ``params`` are the robust controller's (so metrics and figures show the same terminal
regions Omega_i for every method), and ``report`` says that no guarantee holds.
"""

from __future__ import annotations

import time

import numpy as np

from ...agents import AgentStep
from ...core import Polytope, closest_points, head_velocity_to_input, step_np
from ...design import AgentParams, Report, derive_params
from ...scenario import CapfSpec, Scenario, neighbour_graph


def repulsion_speed(d: float, gains: CapfSpec) -> float:
    """Size of the repulsive velocity at exact distance ``d``: ``k_r (D - d)`` for d < D (the influence
    distance), else 0 (minus the gradient of ``k_r/2 (D - d)^2``)."""
    D = float(gains.influence)
    if d >= D:
        return 0.0
    return float(gains.k_r) * (D - max(float(d), 0.0))


class CapfTeam:
    """The CAPF team controller (same ``start`` / ``step`` / ``close`` shape as the distributed MPC)."""

    method = "capf"

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.gains: CapfSpec = scenario.controller.capf
        robust_params, _ = derive_params(scenario, "robust")
        self.params: list[AgentParams] = robust_params
        self.report = Report()
        g = self.gains
        self.report.add(
            "C",
            "baseline with guarantees",
            False,
            f"CAPF (k_a = {g.k_a:g}, k_c = {g.k_c:g}, k_r = {g.k_r:g}, influence = {g.influence:g} m, swirl = "
            f"{g.swirl:g}) handles no "
            "constraint explicitly and does not saturate its inputs: no §8 guarantee applies",
        )
        self.report.notes.append("capf: terminal radii shown are the robust controller's, for comparison only")
        self.neighbours = neighbour_graph(scenario)
        self.goals = np.array([a.goal for a in scenario.agents], float).reshape(-1, 2)
        self.bodies: list[Polytope] = [a.body for a in scenario.agents]
        self.obstacles: list[Polytope] = [o.polytope for o in scenario.obstacles]
        self.ells = [a.robot.offset for a in scenario.agents]
        #: the one-step prediction recorded as X[1] uses each agent's prediction model
        self.models = [p.model for p in self.params]
        self.build_s = 0.0

    def start(self) -> None:
        return None

    def close(self) -> None:
        return None

    def head_velocity(self, i: int, states: np.ndarray) -> tuple[np.ndarray, dict[str, float]]:
        """Agent i's head-point velocity command and its parts (attraction, consensus, repulsion norms)."""
        g = self.gains
        P = np.asarray(states, float)[:, :2]
        e = P - self.goals
        attract = -g.k_a * e[i]
        consensus = np.zeros(2)
        for j in self.neighbours[i]:
            consensus -= g.k_c * (e[i] - e[j])
        body_i = self.bodies[i].transform(P[i], float(states[i, 2]))
        others = list(self.obstacles)
        others += [self.bodies[j].transform(P[j], float(states[j, 2])) for j in range(len(P)) if j != i]
        repulse = np.zeros(2)
        closest = np.inf
        for X in others:
            d, a, b = closest_points(body_i, X)
            closest = min(closest, d)
            speed = repulsion_speed(d, g)
            if speed == 0.0:
                continue
            n = a - b
            norm = float(np.linalg.norm(n))
            if norm < 1e-12:  # touching at a point, or overlapping (closest_points then gives the centroids)
                n = body_i.centroid - X.centroid
                norm = float(np.linalg.norm(n))
            if norm < 1e-12:
                continue
            n = n / norm
            repulse += speed * (n + g.swirl * np.array([n[1], -n[0]]))
        cmd = attract + consensus + repulse
        parts = {
            "attraction": float(np.linalg.norm(attract)),
            "consensus": float(np.linalg.norm(consensus)),
            "repulsion": float(np.linalg.norm(repulse)),
            "closest": float(closest),
        }
        return cmd, parts

    def step(self, t: int, states: np.ndarray) -> list[AgentStep]:
        states = np.asarray(states, float)
        N = self.scenario.horizon
        out: list[AgentStep] = []
        for i, ag in enumerate(self.scenario.agents):
            t0 = time.perf_counter()
            pdot, parts = self.head_velocity(i, states)
            u = head_velocity_to_input(float(states[i, 2]), pdot, self.ells[i])  # unsaturated, by design
            ms = (time.perf_counter() - t0) * 1e3
            X = np.full((N + 1, 3), np.nan)  # CAPF has no plan: the one-step prediction only
            X[0] = states[i]
            X[1] = step_np(self.models[i], states[i], u, self.ells[i], self.scenario.dt)
            U = np.full((N, 2), np.nan)
            U[0] = u
            out.append(
                AgentStep(
                    agent_id=ag.id,
                    step=t,
                    u=u,
                    X=X,
                    U=U,
                    status="ok",
                    solve_ms=ms,
                    iterations=0,
                    extra=parts,
                )
            )
        return out
