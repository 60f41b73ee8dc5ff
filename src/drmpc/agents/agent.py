"""Agent: one robot's distributed robust MPC (docs/formulation.md §4, §6, §9).

The agent owns its previous solution and its assumed trajectory; each step it takes the measured state and
the neighbours' assumed plans, solves Problem 2 with a warm start from the shifted previous solution and
returns the input to apply. A failed solve never raises: the agent applies its assumed (shifted) plan from the
measured state, announces it, and reports ``status = "fallback"``.

Which obstacles and neighbours enter the problem at which stage is decided every step, *exactly*: the
compatibility constraint keeps the new plan within eps_p of the agent's own assumed trajectory, so its grown
body at stage k lies in the disc of radius R_i(m_i(k)) + eps_p around p_hat_i(k). An obstacle or announced
set that keeps d_min from that disc cannot constrain any feasible plan and is left out. The rest is packed
into the smallest prebuilt slot count that fits (:data:`SLOT_SIZES`), so the problem grows with the agents
that matter, not with the team.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core import euler_np
from ..design import AgentParams, grown_radii, kappa_np
from ..exchange import AssumedPlan
from ..scenario import Scenario, SolverSpec, neighbour_graph
from ..solve import ROWS_PER_SLOT, CompiledSolver, LocalProblem, ProblemShape, SolveResult

#: slot counts for which a solver is built (lazily, once per process): the smallest that fits is used
SLOT_SIZES: tuple[int, ...] = (0, 1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256)

#: what a slot holds: ("o", obstacle index) or ("a", agent index)
Key = tuple[str, int]

_CULL_TOL = 1e-6


class SolverPool:
    """Problems and compiled solvers of one process, keyed by shape: agents of equal shape share them.

    Only for use within one thread: a CasADi function must not be called from two threads at once.
    """

    def __init__(self, spec: SolverSpec) -> None:
        self.spec = spec
        self._problems: dict[ProblemShape, LocalProblem] = {}
        self._solvers: dict[ProblemShape, CompiledSolver] = {}
        self.build_s = 0.0

    def problem(self, shape: ProblemShape) -> LocalProblem:
        if shape not in self._problems:
            self._problems[shape] = LocalProblem(shape)
        return self._problems[shape]

    def get(self, shape: ProblemShape) -> tuple[LocalProblem, CompiledSolver]:
        prob = self.problem(shape)
        if shape not in self._solvers:
            sol = CompiledSolver(prob.nlp(), self.spec, labels=prob.g_labels, name=f"agent_s{shape.slots}")
            self.build_s += sol.build_s
            self._solvers[shape] = sol
        return prob, self._solvers[shape]

    @property
    def n_solvers(self) -> int:
        return len(self._solvers)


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
    slots: int = 0
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass
class _Memory:
    """Warm-start data of one slot key, stage-indexed for the next solve: duals and their multipliers."""

    D: np.ndarray  # (N, slot_vars)
    LX: np.ndarray  # (N, slot_vars)
    LG: np.ndarray  # (N, ROWS_PER_SLOT)


class Agent:
    """Agent i of a scenario. Build once, then call :meth:`step` every sampling instant."""

    def __init__(
        self,
        scenario: Scenario,
        params: list[AgentParams],
        index: int,
        pool: SolverPool,
        *,
        cull: bool = True,
    ) -> None:
        self.scenario = scenario
        self.p = p = params[index]
        self.all = params
        self.index = index
        self.id = p.id
        self.pool = pool
        self.cull = cull
        self.neighbours = neighbour_graph(scenario)[index]
        self.N = N = scenario.horizon
        self.obstacles = [o.polytope for o in scenario.obstacles]
        self.F = max([O.n_faces for O in self.obstacles] + [params[j].body.n_faces for j in self.neighbours] + [3])
        self.nG = p.body.n_faces
        self.obs_A = np.zeros((len(self.obstacles), self.F, 2))
        self.obs_b = np.ones((len(self.obstacles), self.F))
        for o, O in enumerate(self.obstacles):
            self.obs_A[o], self.obs_b[o] = O.padded(self.F)
        self.max_slots = len(self.obstacles) + len(self.neighbours)
        self.sizes = sorted({s for s in SLOT_SIZES if s < self.max_slots} | {self.max_slots})
        # culling radii: own grown body about the head point plus eps_p; neighbours' announced sets
        self.R_own = grown_radii(p.body, p.m) + (p.eps_p if np.isfinite(p.eps_p) else np.inf)
        self._R_nb: dict[tuple[int, bytes], np.ndarray] = {}
        self.weights = (p.q, p.r_v, p.r_w, p.p_f)
        self._force_fail: set[int] = set()
        #: True between initialise() and the first shift: the assumed plan is then the t = 0 plan itself
        self._fresh = False
        self.Xhat = np.zeros((N + 1, 3))
        self.Uhat = np.zeros((N, 2))
        self.mem: dict[Key, _Memory] = {}
        self.base_lx: tuple[np.ndarray, np.ndarray] | None = None  # (X part (N+1,3), U part (N,2))
        self.base_lg: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # (init 3, base (N,5), term 1)
        self.table: list[list[Key | None]] = []

    # ------------------------------------------------------------------------------------------ state
    def shape(self, slots: int) -> ProblemShape:
        return ProblemShape(N=self.N, body_faces=self.nG, slots=slots, faces=self.F)

    @property
    def full_shape(self) -> ProblemShape:
        return self.shape(self.max_slots)

    def initialise(
        self,
        X: np.ndarray,
        U: np.ndarray,
        mem: dict[Key, _Memory] | None = None,
        base_lx: tuple[np.ndarray, np.ndarray] | None = None,
        base_lg: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    ) -> None:
        """Set the t = 0 assumed trajectory to the initial plan (and warm-start data when known)."""
        self.Xhat = np.array(X, float)
        self.Uhat = np.array(U, float)
        self.mem = dict(mem or {})
        self.base_lx, self.base_lg = base_lx, base_lg
        self._fresh = True

    def assumed_plan(self, step: int) -> AssumedPlan:
        return AssumedPlan(self.id, step, self.Xhat.copy(), self.p.s.copy(), self.p.body)

    def kappa(self, xi: np.ndarray) -> np.ndarray:
        """Terminal controller, saturated to U. Inside the terminal set kappa is admissible (condition 3), so
        the saturation only acts outside it: in the relaxed terminal mode, where far goals would otherwise
        give the assumed trajectory a tail no input can follow."""
        u = kappa_np(xi, self.p.goal, self.p.k_f, self.p.ell)
        return np.clip(u, [-self.p.v_max, -self.p.omega_max], [self.p.v_max, self.p.omega_max])

    def candidate(self, measured: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The shifted plan from the measured state: u_hat(0..N-2), then kappa (docs/formulation.md §8).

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

    def force_failure(self, steps: set[int]) -> None:
        """Make the solves at these steps fail (failure injection for tests and Monte Carlo)."""
        self._force_fail = set(steps)

    # ----------------------------------------------------------------------------------- slot choice
    def _nb_radii(self, j: int, margins: np.ndarray) -> np.ndarray:
        key = (j, np.asarray(margins, float).tobytes())
        r = self._R_nb.get(key)
        if r is None:
            if len(self._R_nb) > 64:
                self._R_nb.clear()
            r = grown_radii(self.all[j].body, margins)
            self._R_nb[key] = r
        return r

    def relevance(self, plans: dict[str, AssumedPlan], compat: bool = True) -> dict[Key, np.ndarray]:
        """For every obstacle and neighbour with a plan: the stages k = 1..N (bool mask) where it can matter."""
        N, d_min = self.N, self.scenario.controller.d_min
        rel: dict[Key, np.ndarray] = {}
        exact = self.cull and compat and np.isfinite(self.p.eps_p)
        P = self.Xhat[1:, :2]
        reach = self.R_own[1:] + d_min + _CULL_TOL
        for o, O in enumerate(self.obstacles):
            if exact:
                lb = np.max(P @ O.A.T - O.b[None, :], axis=1)  # lower bound of the point-polygon distance
                rel[("o", o)] = lb < reach
            else:
                rel[("o", o)] = np.ones(N, bool)
        for j in self.neighbours:
            plan = plans.get(self.all[j].id)
            if plan is None:
                continue
            if exact:
                d = np.linalg.norm(P - plan.states[1:, :2], axis=1)
                rel[("a", j)] = d < reach + self._nb_radii(j, plan.margins)[1:]
            else:
                rel[("a", j)] = np.ones(N, bool)
        return rel

    def assign(self, rel: dict[Key, np.ndarray]) -> list[list[Key | None]]:
        """Slot table ``table[s][k-1]``: the key slot s holds at stage k. Sticky: a key keeps the slot it
        had one stage later in the previous table, so its warm start shifts with it."""
        N = self.N
        need = max((sum(bool(m[k]) for m in rel.values()) for k in range(N)), default=0)
        S = next(s for s in self.sizes if s >= need)
        prev = self.table
        table: list[list[Key | None]] = [[None] * N for _ in range(S)]
        for k in range(N):
            keys = [key for key, m in rel.items() if m[k]]
            taken: set[int] = set()
            rest = []
            for key in keys:
                s = next((s for s in range(min(len(prev), S)) if k + 1 < N and prev[s][k + 1] == key), None)
                if s is not None and s not in taken:
                    table[s][k] = key
                    taken.add(s)
                else:
                    rest.append(key)
            free = (s for s in range(S) if s not in taken)
            for key in rest:
                table[next(free)][k] = key
        return table

    # ------------------------------------------------------------------------------------------- step
    def build_inputs(
        self,
        measured: np.ndarray,
        plans: dict[str, AssumedPlan],
        *,
        compat: bool = True,
        table: list[list[Key | None]] | None = None,
        guess: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> dict[str, Any]:
        """Problem, solver, parameters, bounds and warm start of this step's problem.

        ``compat = False`` drops the compatibility constraint (initial plans); ``table`` forces a slot table;
        ``guess`` replaces the shifted candidate as the primal starting point.
        """
        p, N, F = self.p, self.N, self.F
        if table is None:
            table = self.assign(self.relevance(plans, compat))
        S = len(table)
        prob, solver = self.pool.get(self.shape(S))
        Xc, Uc = self.candidate(measured) if guess is None else guess
        slot_A = np.zeros((S, N, F, 2))
        slot_b = np.ones((S, N, F))
        active = np.zeros((S, N), bool)
        D = np.zeros((N, S, prob.shape.slot_vars))
        LX = np.zeros((N, S, prob.shape.slot_vars))
        LG = np.zeros((N, S, ROWS_PER_SLOT))
        hs: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for s, row in enumerate(table):
            for k0, key in enumerate(row):
                if key is None:
                    continue
                kind, idx = key
                if kind == "o":
                    slot_A[s, k0], slot_b[s, k0] = self.obs_A[idx], self.obs_b[idx]
                else:
                    if idx not in hs:
                        hs[idx] = plans[self.all[idx].id].halfspaces(F)
                    slot_A[s, k0], slot_b[s, k0] = hs[idx][0][k0], hs[idx][1][k0]
                active[s, k0] = True
                m = self.mem.get(key)
                if m is not None and np.any(m.D[k0]):
                    D[k0, s], LX[k0, s], LG[k0, s] = m.D[k0], m.LX[k0], m.LG[k0]
                else:
                    D[k0, s] = self._dual_guess(Xc[k0 + 1], k0 + 1, key, plans)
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
            slot_A=slot_A,
            slot_b=slot_b,
        )
        lbx, ubx, lbg, ubg = self.bounds(prob, active, compat=compat)
        w0 = prob.join_w(Xc, Uc, D)
        lam_x0 = lam_g0 = None
        if self.base_lx is not None and self.base_lg is not None:
            lam_x0 = prob.join_w(self.base_lx[0], self.base_lx[1], LX)
            l0, base, term = self.base_lg
            lam_g0 = prob.join_lam_g(l0, base, LG, term)
        return dict(
            problem=prob,
            solver=solver,
            table=table,
            candidate=(Xc, Uc),
            args=dict(x0=w0, p=pv, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, lam_g0=lam_g0, lam_x0=lam_x0),
        )

    def bounds(
        self, prob: LocalProblem, active: np.ndarray, *, compat: bool = True
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(lbx, ubx, lbg, ubg) of this agent's problem ``prob`` with the slot activity ``active (slots, N)``;
        ``compat = False`` drops the compatibility constraint."""
        p = self.p
        return prob.bounds(
            v_max=p.v_max,
            omega_max=p.omega_max,
            workspace=self.scenario.workspace,
            r_p=p.tube.r_p,
            eps_p=p.eps_p if compat else np.inf,
            eps_theta=p.eps_theta if compat else np.inf,
            beta=p.beta if p.strict else None,
            d_min=self.scenario.controller.d_min,
            active=active,
        )

    def _dual_guess(self, pose: np.ndarray, k: int, key: Key, plans: dict[str, AssumedPlan]) -> np.ndarray:
        from .guess import dual_guess

        kind, idx = key
        if kind == "o":
            other = self.obstacles[idx]
        else:
            plan = plans[self.all[idx].id]
            xs = plan.states[k]
            other = plan.body.grow(float(plan.margins[k])).transform(xs[:2], xs[2])
        return dual_guess(self.p.body, pose, float(self.p.m[k]), other, self.F)

    def remember(
        self, prob: LocalProblem, table: list[list[Key | None]], res: SolveResult, *, shift: bool = True
    ) -> None:
        """Keep the solution's duals and multipliers per key, shifted one stage for the next step
        (``shift=False``: as they are, for a solve whose stages the next one shares, the initial plan)."""
        self.remember_arrays(prob, table, res.w, res.lam_x, res.lam_g, shift=shift)

    def remember_arrays(
        self,
        prob: LocalProblem,
        table: list[list[Key | None]],
        w: np.ndarray,
        lam_x: np.ndarray,
        lam_g: np.ndarray,
        *,
        shift: bool = True,
    ) -> None:
        N = self.N
        X, U, D = prob.split_w(w)
        LXx, LXu, LXd = prob.split_w(lam_x)
        l0, base, LGs, term = prob.split_lam_g(lam_g)
        mem: dict[Key, _Memory] = {}
        for s, row in enumerate(table):
            for k0, key in enumerate(row):
                if key is None:
                    continue
                m = mem.get(key)
                if m is None:
                    m = mem[key] = _Memory(
                        np.zeros((N, prob.shape.slot_vars)),
                        np.zeros((N, prob.shape.slot_vars)),
                        np.zeros((N, ROWS_PER_SLOT)),
                    )
                # stage k0+1 now is stage k0 at the next step; the last stage keeps its values
                if shift:
                    dsts = ([k0 - 1] if k0 > 0 else []) + ([k0] if k0 == N - 1 else [])
                else:
                    dsts = [k0]
                for dst in dsts:
                    m.D[dst], m.LX[dst], m.LG[dst] = D[k0, s], LXd[k0, s], LGs[k0, s]
        self.mem = mem
        if shift:
            vs = np.vstack
            self.base_lx = (vs([LXx[:1], LXx[2:], LXx[-1:]]), vs([LXu[1:], LXu[-1:]]))
            self.base_lg = (l0, vs([base[1:], base[-1:]]), term)
        else:
            self.base_lx, self.base_lg = (LXx, LXu), (l0, base, term)

    def step(self, t: int, measured: np.ndarray, plans: dict[str, AssumedPlan]) -> AgentStep:
        """Solve Problem 2 at time t and update the assumed trajectory for t + 1."""
        measured = np.asarray(measured, float)
        inp = self.build_inputs(measured, plans)
        Xc, Uc = inp["candidate"]
        prob, table = inp["problem"], inp["table"]
        if t in self._force_fail:
            res = None
            detail = "injected failure"
        else:
            res = inp["solver"].solve(**inp["args"])
            detail = "" if res.ok else res.status
        if res is not None and res.ok:
            X, U = prob.unpack(res.w)
            self.remember(prob, table, res)
            status = "ok"
        else:
            X, U = Xc, Uc
            self.mem, self.base_lx, self.base_lg = {}, None, None  # a failed solve's multipliers are no guide
            status = "fallback"
        self.table = table
        # the input actually applied must lie in U (the solver honours bounds; guard anyway)
        u = np.clip(U[0], [-self.p.v_max, -self.p.omega_max], [self.p.v_max, self.p.omega_max])
        self.shift(X, U)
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
            slots=len(table),
        )

    def shift(self, X: np.ndarray, U: np.ndarray) -> None:
        """Assumed trajectory for t + 1 (docs/formulation.md §4): drop the first step, append kappa."""
        uN = self.kappa(X[-1])
        self.Xhat = np.vstack([X[1:], euler_np(X[-1], uN, self.p.ell, self.scenario.dt)])
        self.Uhat = np.vstack([U[1:], uN])
        self._fresh = False

    def warm_state(self) -> dict[str, Any]:
        """Warm-start data (plain arrays) to hand an agent to another process."""
        return {"mem": self.mem, "base_lx": self.base_lx, "base_lg": self.base_lg}


def warm_to_tree(warm: dict[str, Any]) -> dict[str, Any]:
    """An agent's warm-start data (:meth:`Agent.warm_state`) as plain lists and arrays, for a message."""
    mem = warm.get("mem") or {}
    return {
        "mem": [{"kind": kind, "idx": int(idx), "D": m.D, "LX": m.LX, "LG": m.LG} for (kind, idx), m in mem.items()],
        "base_lx": list(warm["base_lx"]) if warm.get("base_lx") is not None else [],
        "base_lg": list(warm["base_lg"]) if warm.get("base_lg") is not None else [],
    }


def warm_from_tree(tree: dict[str, Any]) -> dict[str, Any]:
    """Inverse of :func:`warm_to_tree`: the keyword arguments of :meth:`Agent.initialise`."""
    mem = {
        (str(e["kind"]), int(e["idx"])): _Memory(
            np.asarray(e["D"], float), np.asarray(e["LX"], float), np.asarray(e["LG"], float)
        )
        for e in tree.get("mem") or []
    }
    lx = tree.get("base_lx") or []
    lg = tree.get("base_lg") or []
    return {
        "mem": mem,
        "base_lx": tuple(np.asarray(a, float) for a in lx) if len(lx) == 2 else None,
        "base_lg": tuple(np.asarray(a, float) for a in lg) if len(lg) == 3 else None,
    }
