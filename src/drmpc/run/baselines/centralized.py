"""Centralised MPC: one joint problem over all agents per step, the optimal reference of the comparison.

Every step one NLP is solved over all agents' plans at once: the same costs, dynamics, input bounds, tightened
workspace, obstacle avoidance and terminal constraints as the distributed robust controller (docs/formulation.md §6),
and, instead of assumed trajectories, compatibility constraints and announced sets, the pairwise dual
avoidance (§5) between the agents' *own* planned bodies with their tube margins as discs (disc growth,
THEORY10 §3): agent i's un-grown body against agent j's un-grown planned body, kept d_min + m_i(k) + m_j(k)
apart. The true bodies lie inside the bodies plus these discs (§3), so this keeps the robots d_min apart.

The joint problem is :class:`drmpc.agents.initial.JointProblem` with ``margins = [m_j]``, built and compiled **once**;
each step passes the measured states as its parameters and warm-starts from the shifted previous solution
(primal: every agent's previous plan shifted, re-simulated from the measured state with kappa appended -- the
same candidate the distributed agents use; multipliers: stage-shifted). If the solve fails, every agent applies
that shifted candidate (feasible by the tube argument of §8) and the step is recorded with
``status = "fallback"``, as in the distributed controller.

Solve times: ``solve_ms[i, t]`` is the wall time of the whole joint solve at step t, recorded for *every*
agent i (the time each agent waits for its input), so per-agent-step statistics equal per-step statistics of
the joint solve; ``iterations[i, t]`` likewise. The t = 0 warm start is the distributed controller's initial
plan (:func:`drmpc.agents.initial.initial_plan`), which is feasible here too (its margins s_j >= m_j).

Acceleration limits: the joint problem's rate rows start from the inputs the agents applied at the previous
step (``u_prev``, a parameter of the joint NLP; at rest at t = 0), as in the distributed controller.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np

from ...agents import Agent, AgentStep, InitialPlan, JointProblem, SolverPool, plan_and_report
from ...design import AgentParams, derive_params, plan_cost
from ...scenario import Scenario, SolverSpec
from ...solve import CompiledSolver


def _joint_spec(spec: SolverSpec) -> SolverSpec:
    """The scenario's solver settings, with the joint problem's expression graph expanded (as for the initial
    plan) -- the user's own ``expand`` option wins."""
    opts = dict(spec.options)
    opts.setdefault("expand", True)
    return replace(spec, options=tuple(sorted(opts.items())))


class CentralizedTeam:
    """Centralised MPC for the whole team (same ``start`` / ``step`` / ``close`` shape as the distributed one)."""

    method = "centralized"

    def __init__(self, scenario: Scenario, *, params: tuple[list[AgentParams], Any] | None = None) -> None:
        self.scenario = scenario
        self.params, self.report = params or derive_params(scenario, "robust")
        self.report.notes.append(
            "centralized: one joint MPC per step with pairwise avoidance between the agents' own bodies, kept "
            "d_min + m_i(k) + m_j(k) apart (disc growth); no assumed trajectories, so the compatibility bound "
            "(condition 1) is not used"
        )
        t0 = time.perf_counter()
        self.pool = SolverPool(scenario.controller.solver)
        # the agents' problems are used for their costs and constraints only (no compatibility constraint)
        self.agents = [
            Agent(scenario, self.params, i, self.pool, cull=False, passages=False) for i in range(scenario.n_agents)
        ]
        # u_prev a parameter: the rate rows start from the inputs applied at the previous step (from rest at t = 0)
        self.joint = JointProblem(self.agents, [a.p.m for a in self.agents], u_prev=True)
        self.solver = CompiledSolver(
            self.joint.nlp, _joint_spec(scenario.controller.solver), labels=self.joint.labels, name="centralized"
        )
        self.lbx, self.ubx, self.lbg, self.ubg = self.joint.bounds(compat=False)
        self.scaled = self.joint.scaled()
        self.build_s = time.perf_counter() - t0
        self.init: InitialPlan | None = None
        self.lam_g: np.ndarray | None = None
        self.lam_x: np.ndarray | None = None
        self.D: list[np.ndarray] = []
        self._force_fail: set[int] = set()

    def plan_initial(self) -> InitialPlan:
        """The t = 0 warm start: the distributed controller's joint initial plan (condition 6 reported)."""
        self.init = plan_and_report(self.agents, self.scenario, self.report)
        return self.init

    def force_failure(self, steps: set[int]) -> None:
        """Make the joint solves at these steps fail (failure injection for tests)."""
        self._force_fail = set(steps)

    def start(self) -> None:
        init = self.init or self.plan_initial()
        for i, ag in enumerate(self.agents):
            ag.initialise(init.X[i], init.U[i])
        # exact duals at the initial plan's poses; no multipliers yet
        w0 = self.joint.warm_start(list(init.X), list(init.U))
        self.D = [prob.split_w(w)[2] for prob, w in zip(self.joint.problems, self.joint.split(w0), strict=True)]
        self.lam_g = self.lam_x = None

    def close(self) -> None:
        return None

    @staticmethod
    def _shift_stage(a: np.ndarray) -> np.ndarray:
        return np.concatenate([a[1:], a[-1:]], axis=0)

    def step(self, t: int, states: np.ndarray) -> list[AgentStep]:
        states = np.asarray(states, float)
        probs = self.joint.problems
        cands = [ag.candidate(states[i]) for i, ag in enumerate(self.agents)]
        w0 = np.concatenate([pr.join_w(X, U, D) for pr, (X, U), D in zip(probs, cands, self.D, strict=True)])
        if t in self._force_fail:
            res = None
            detail = "injected failure"
        else:
            res = self.solver.solve(
                x0=w0,
                p=np.concatenate([states.reshape(-1), np.concatenate([ag.u_prev for ag in self.agents])]),
                lbx=self.lbx,
                ubx=self.ubx,
                lbg=self.lbg,
                ubg=self.ubg,
                lam_g0=self.lam_g,
                lam_x0=self.lam_x,
                scaled=self.scaled,
            )
            detail = "" if res.ok else res.status
        ok = res is not None and res.ok
        if ok:
            assert res is not None
            parts = [pr.split_w(w) for pr, w in zip(probs, self.joint.split(res.w), strict=True)]
            plans = [(X, U) for X, U, _ in parts]
            self.D = [self._shift_stage(D) for _, _, D in parts]
            sh = self._shift_stage
            lx, lg = [], []
            for pr, x, g in zip(probs, self.joint.split(res.lam_x), self.joint.split_g(res.lam_g), strict=True):
                LX, LU, LD = pr.split_w(x)
                lx.append(pr.join_w(np.concatenate([LX[:1], sh(LX[1:])]), sh(LU), sh(LD)))
                l0, base, slots, term = pr.split_lam_g(g)
                lg.append(pr.join_lam_g(l0, sh(base), sh(slots), term))
            self.lam_g, self.lam_x = np.concatenate(lg), np.concatenate(lx)
        else:
            plans = cands
            self.D = [self._shift_stage(D) for D in self.D]
            self.lam_g = self.lam_x = None  # the multipliers of a failed solve are no guide
        ms = res.time_ms if res is not None else 0.0
        iters = res.iterations if res is not None else 0
        out: list[AgentStep] = []
        for ag, (X, U) in zip(self.agents, plans, strict=True):
            p = ag.p
            # the applied input lies in U (the solver honours bounds, kappa is admissible; guard anyway)
            u = np.clip(U[0], [-p.v_max, -p.omega_max], [p.v_max, p.omega_max])
            ag.u_prev = np.array(u, float)  # the next joint solve's rate rows start from the input applied now
            ag.shift(X, U)
            out.append(
                AgentStep(
                    agent_id=ag.id,
                    step=t,
                    u=u,
                    X=X,
                    U=U,
                    status="ok" if ok else "fallback",
                    solve_ms=ms,
                    iterations=iters,
                    detail=detail,
                    cost=plan_cost(p, X, U) if ok else float("nan"),
                )
            )
        return out
