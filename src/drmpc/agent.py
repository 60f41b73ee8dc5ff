"""Agent: one robot's distributed robust MPC (FORMULATION §4, §6, §9).

The agent owns its previous solution and its assumed trajectory; each step it takes the measured state and
the neighbours' assumed plans, solves Problem 2 with a warm start from the shifted previous solution and
returns the input to apply. A failed solve never raises: the agent applies its assumed (shifted) plan from the
measured state, announces it, and reports ``status = "fallback"``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .model import euler_np
from .plan import AssumedPlan
from .problem import LocalProblem, ProblemShape
from .scenario import Scenario, SolverSpec
from .solve import CompiledSolver
from .terminal import AgentParams, kappa_np, neighbour_graph

__all__ = ["Agent", "AgentStep", "SolverPool", "problem_shape"]


def problem_shape(scenario: Scenario, params: list[AgentParams], i: int) -> ProblemShape:
    nb = neighbour_graph(scenario)
    nG = params[i].body.n_faces
    return ProblemShape(
        N=scenario.horizon,
        body_faces=nG,
        obstacle_faces=tuple(o.polytope.n_faces for o in scenario.obstacles),
        neighbour_slots=len(nb[i]),
        neighbour_faces=max([params[j].body.n_faces for j in nb[i]], default=3),
    )


class SolverPool:
    """Problems and compiled solvers of one process, keyed by shape: agents of equal shape share them.

    Only for use within one thread: a CasADi function must not be called from two threads at once.
    """

    def __init__(self, spec: SolverSpec) -> None:
        self.spec = spec
        self._cache: dict[ProblemShape, tuple[LocalProblem, CompiledSolver]] = {}
        self.build_s = 0.0

    def get(self, shape: ProblemShape) -> tuple[LocalProblem, CompiledSolver]:
        if shape not in self._cache:
            prob = LocalProblem(shape)
            sol = CompiledSolver(
                prob.nlp(), self.spec, labels=prob.g_labels, name=f"agent_{len(self._cache)}"
            )
            self.build_s += sol.build_s
            self._cache[shape] = (prob, sol)
        return self._cache[shape]


@dataclass
class AgentStep:
    """What one agent did at one step."""

    agent_id: str
    step: int
    u: np.ndarray
    X: np.ndarray  # (N+1, 3) nominal plan applied
    U: np.ndarray  # (N, 2)
    status: str  # "ok" | "fallback"
    solve_ms: float
    iterations: int
    detail: str = ""
    cost: float = float("nan")
    extra: dict[str, Any] = field(default_factory=dict)


class Agent:
    """Agent i of a scenario. Build once, then call :meth:`step` every sampling instant."""

    def __init__(
        self,
        scenario: Scenario,
        params: list[AgentParams],
        index: int,
        pool: SolverPool,
        *,
        compatibility: bool = True,
    ) -> None:
        self.scenario = scenario
        self.p = params[index]
        self.all = params
        self.index = index
        self.id = self.p.id
        self.neighbours = neighbour_graph(scenario)[index]
        self.shape = problem_shape(scenario, params, index)
        self.problem, self.solver = pool.get(self.shape)
        self.compatibility = compatibility
        N = scenario.horizon
        self.N = N
        self.obstacles = [o.polytope.padded(o.polytope.n_faces) for o in scenario.obstacles]
        self.weights = (self.p.q, self.p.r_v, self.p.r_w, self.p.p_f)
        self._force_fail: set[int] = set()
        #: True between initialise() and the first shift: the assumed plan is then the t = 0 plan itself
        self._fresh = False
        # assumed trajectory xi_hat(.|t), u_hat(.|t) and shifted duals; set by initialise()
        self.Xhat = np.zeros((N + 1, 3))
        self.Uhat = np.zeros((N, 2))
        self.Dhat = np.zeros((N, self.shape.n_dual))
        self.lam_g: np.ndarray | None = None
        self.lam_x: np.ndarray | None = None
        self._fixed_bounds = self.problem.bounds(
            v_max=self.p.v_max,
            omega_max=self.p.omega_max,
            workspace=scenario.workspace,
            r_p=self.p.tube.r_p,
            eps_p=self.p.eps_p if compatibility else np.inf,
            eps_theta=self.p.eps_theta if compatibility else np.inf,
            beta=self.p.beta if self.p.strict else None,
            d_min=scenario.controller.d_min,
            neighbour_active=np.ones((self.shape.neighbour_slots, N), bool),
        )

    # ------------------------------------------------------------------------------------------ state
    def initialise(
        self,
        X: np.ndarray,
        U: np.ndarray,
        D: np.ndarray | None = None,
        lam_g: np.ndarray | None = None,
        lam_x: np.ndarray | None = None,
    ) -> None:
        """Set the t = 0 assumed trajectory to the initial plan (and warm-start data when known)."""
        self.Xhat = np.array(X, float)
        self.Uhat = np.array(U, float)
        if D is not None:
            self.Dhat = np.array(D, float)
        self.lam_g, self.lam_x = lam_g, lam_x
        self._fresh = True

    def assumed_plan(self, step: int) -> AssumedPlan:
        return AssumedPlan(self.id, step, self.Xhat.copy(), self.p.s.copy(), self.p.body)

    def kappa(self, xi: np.ndarray) -> np.ndarray:
        return kappa_np(xi, self.p.goal, self.p.k_f, self.p.ell)

    def candidate(self, measured: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The shifted plan from the measured state: u_hat(0..N-2), then kappa (FORMULATION §8).

        Before the first step the assumed plan is the feasible t = 0 plan itself (not a shifted one), so the
        candidate is that plan, its last input included.
        """
        N = self.N
        X = np.empty((N + 1, 3))
        U = np.empty((N, 2))
        X[0] = measured
        for k in range(N):
            U[k] = self.Uhat[k] if (k < N - 1 or self._fresh) else self.kappa(X[k])
            X[k + 1] = euler_np(X[k], U[k], self.p.ell, self.scenario.dt)
        return X, U

    def dual_warm_start(self, X: np.ndarray, plans: dict[str, AssumedPlan]) -> np.ndarray:
        """Dual variables ``(N, n_dual)`` consistent with the poses ``X`` (see :func:`guess.dual_guess`):
        exact for disjoint bodies, so a collision-free guess starts the solver at a feasible dual point."""
        from .guess import dual_guess

        sh, p = self.shape, self.p
        D = np.zeros((self.N, sh.n_dual))
        obstacles = [o.polytope for o in self.scenario.obstacles]
        for k in range(1, self.N + 1):
            parts = []
            for O in obstacles:
                parts.append(dual_guess(p.body, X[k], float(p.m[k]), O, O.n_faces))
            for j in self.neighbours:
                plan = plans.get(self.all[j].id)
                if plan is None:
                    parts.append(np.zeros(sh.neighbour_faces + sh.body_faces))
                    continue
                xs = plan.states[k]
                Q = plan.body.grow(float(plan.margins[k])).transform(xs[:2], xs[2])
                parts.append(dual_guess(p.body, X[k], float(p.m[k]), Q, sh.neighbour_faces))
            D[k - 1] = np.concatenate(parts) if parts else np.zeros(0)
        return D

    def force_failure(self, steps: set[int]) -> None:
        """Make the solves at these steps fail (failure injection for tests and Monte Carlo)."""
        self._force_fail = set(steps)

    # ------------------------------------------------------------------------------------------- step
    def neighbour_params(self, plans: dict[str, AssumedPlan]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        sh = self.shape
        N, F = self.N, sh.neighbour_faces
        A = np.zeros((sh.neighbour_slots, N, F, 2))
        b = np.ones((sh.neighbour_slots, N, F))
        active = np.zeros((sh.neighbour_slots, N), bool)
        for slot, j in enumerate(self.neighbours):
            plan = plans.get(self.all[j].id)
            if plan is None:
                continue
            A[slot], b[slot] = plan.halfspaces(F)
            active[slot] = True
        return A, b, active

    def build_inputs(self, measured: np.ndarray, plans: dict[str, AssumedPlan]) -> dict[str, Any]:
        """Parameter vector, bounds and warm start of this step's problem."""
        prob, p = self.problem, self.p
        nbA, nbb, active = self.neighbour_params(plans)
        pv = prob.param_vector(
            x0=measured,
            goal=p.goal,
            xhat=self.Xhat,
            ell=p.ell,
            dt=self.scenario.dt,
            weights=self.weights,
            G=p.body.A,
            g=p.body.b,
            m=p.m,
            obstacles=self.obstacles,
            nb_A=nbA,
            nb_b=nbb,
        )
        lbx, ubx, lbg, ubg = self._fixed_bounds
        if not active.all():
            lbg = lbg.copy()
            for slot in range(self.shape.neighbour_slots):
                for k in range(1, self.N + 1):
                    if not active[slot, k - 1]:
                        lbg[3 + (k - 1) * prob.stage_g + 5 + 4 * (self.shape.n_obs + slot)] = -np.inf
        Xc, Uc = self.candidate(measured)
        w0 = prob.pack(Xc, Uc, self.Dhat)
        return dict(
            x0=w0,
            p=pv,
            lbx=lbx,
            ubx=ubx,
            lbg=lbg,
            ubg=ubg,
            lam_g0=self.lam_g,
            lam_x0=self.lam_x,
            candidate=(Xc, Uc),
        )

    def step(self, t: int, measured: np.ndarray, plans: dict[str, AssumedPlan]) -> AgentStep:
        """Solve Problem 2 at time t and update the assumed trajectory for t + 1."""
        measured = np.asarray(measured, float)
        inp = self.build_inputs(measured, plans)
        Xc, Uc = inp.pop("candidate")
        if t in self._force_fail:
            res = None
            detail = "injected failure"
        else:
            res = self.solver.solve(**inp)
            detail = "" if res.ok else res.status
        if res is not None and res.ok:
            X, U = self.problem.unpack(res.w)
            D = self.problem.duals(res.w)
            self.lam_g = self.problem.shift_constraint_multipliers(res.lam_g)
            self.lam_x = self.problem.shift_variable_multipliers(res.lam_x)
            status = "ok"
        else:
            X, U = Xc, Uc
            D = self.Dhat
            self.lam_g = self.lam_x = None  # the multipliers of a failed solve are no guide
            status = "fallback"
        # the input actually applied must lie in U (the solver honours bounds; guard anyway)
        u = np.clip(U[0], [-self.p.v_max, -self.p.omega_max], [self.p.v_max, self.p.omega_max])
        self._shift(X, U, D)
        return AgentStep(
            agent_id=self.id,
            step=t,
            u=u,
            X=X,
            U=U,
            status=status,
            solve_ms=res.time_ms if res is not None else 0.0,
            iterations=res.iterations if res is not None else 0,
            detail=detail,
            cost=res.cost if res is not None and res.ok else float("nan"),
        )

    def _shift(self, X: np.ndarray, U: np.ndarray, D: np.ndarray) -> None:
        """Assumed trajectory for t + 1 (FORMULATION §4): drop the first step, append kappa."""
        uN = self.kappa(X[-1])
        self.Xhat = np.vstack([X[1:], euler_np(X[-1], uN, self.p.ell, self.scenario.dt)])
        self.Uhat = np.vstack([U[1:], uN])
        self.Dhat = np.vstack([D[1:], D[-1:]])
        self._fresh = False
