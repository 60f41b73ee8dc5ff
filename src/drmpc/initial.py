"""The initial plan (FORMULATION §9): a plan for every agent that is feasible *together*.

``joint`` (default): one centralised NLP over all agents' local problems, in which each agent's neighbour
slots see the other agents' *planned* bodies grown by their announced margins s_j(k) (the same constraint
the agents impose on themselves at t = 0), initialised by a priority-ordered sequential solve.
``sequential``: the priority-ordered solve alone (agent 1 plans first; each later agent avoids the earlier
ones' plans), accepted only if the exact-geometry check of condition 6 passes.
``stationary``: every agent stays put (feasible only with a relaxed terminal constraint and a clear start).

The joint problem is built from the very same symbolic local problems as the agents' own, so its solution
is, agent by agent, a feasible point of each agent's Problem 2 at t = 0 and a warm start for it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .agent import Agent
from .guess import best_guess
from .model import euler_np
from .plan import AssumedPlan
from .problem import LocalProblem
from .scenario import Scenario, ScenarioError, SolverSpec
from .solve import CompiledSolver
from .terminal import AgentParams

__all__ = ["InitialPlan", "InitialPlanError", "initial_plan", "straight_guess", "JointProblem"]


class InitialPlanError(ScenarioError):
    """No initial plan feasible for all agents together was found."""


@dataclass
class InitialPlan:
    X: np.ndarray  # (A, N+1, 3)
    U: np.ndarray  # (A, N, 2)
    D: list[np.ndarray]  # per agent (N, n_dual)
    lam_g: list[np.ndarray | None]
    lam_x: list[np.ndarray | None]
    method: str
    status: str
    time_s: float
    iterations: int = 0


def straight_guess(p: AgentParams, N: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """A rough guess: turn toward the goal, then drive there at the speed that arrives at step N-2."""
    X = np.empty((N + 1, 3))
    U = np.zeros((N, 2))
    X[0] = p.start
    diff = p.goal - p.start[:2]
    heading = float(np.arctan2(diff[1], diff[0])) if np.linalg.norm(diff) > 1e-9 else float(p.start[2])
    dth = np.arctan2(np.sin(heading - p.start[2]), np.cos(heading - p.start[2]))
    k_turn = int(min(N // 3, np.ceil(abs(dth) / (p.omega_max * dt * 0.8)))) if abs(dth) > 0.05 else 0
    for k in range(N):
        if k < k_turn:
            U[k] = [0.0, np.clip(dth / (k_turn * dt), -p.omega_max, p.omega_max)]
        else:
            rem = p.goal - X[k, :2]
            steps_left = max(N - 2 - k, 1)
            c, s = np.cos(X[k, 2]), np.sin(X[k, 2])
            along = rem[0] * c + rem[1] * s
            lat = -rem[0] * s + rem[1] * c
            U[k] = [
                np.clip(along / (steps_left * dt), -p.v_max, p.v_max),
                np.clip(lat / (steps_left * dt * max(p.ell, 1e-3)) * 0.5, -p.omega_max, p.omega_max),
            ]
        X[k + 1] = euler_np(X[k], U[k], p.ell, dt)
    return X, U


class JointProblem:
    """All agents' local problems stacked, neighbours' announced sets expressed in their decision variables.

    ``margins[j]`` is the margin agent j's set is grown by (s_j for the initial plan, m_j for the
    centralised controller).
    """

    def __init__(self, agents: list[Agent], margins: list[np.ndarray]) -> None:
        self.agents = agents
        A = len(agents)
        probs: list[LocalProblem] = [a.problem for a in agents]
        self.offsets = np.cumsum([0] + [p.n_w for p in probs])
        W = ca.MX.sym("W", int(self.offsets[-1]))
        self.W = W
        ws = [W[int(self.offsets[i]) : int(self.offsets[i + 1])] for i in range(A)]
        P = ca.MX.sym("P", 3 * A)  # initial states
        self.P = P
        self.base_params: list[np.ndarray] = []
        g_all, f_all, labels = [], 0, []
        for i, ag in enumerate(agents):
            prob = probs[i]
            N, F = prob.shape.N, prob.shape.neighbour_faces
            base = ag.build_inputs(ag.p.start, {})["p"]
            self.base_params.append(base)
            p_i = ca.MX(ca.DM(base))
            p_i[prob.params.slices["x0"][0]] = P[3 * i : 3 * i + 3]
            for slot, j in enumerate(ag.neighbours):
                Xj = ca.horzcat(*[ws[j][probs[j].x_slice(k)] for k in range(1, N + 1)]).T  # (N, 3)
                Gj, gj = agents[j].p.body.A, agents[j].p.body.b
                nf = Gj.shape[0]
                Arows, brows = [], []
                for k in range(N):
                    c, s = ca.cos(Xj[k, 2]), ca.sin(Xj[k, 2])
                    a0 = Gj[:, 0] * c - Gj[:, 1] * s
                    a1 = Gj[:, 0] * s + Gj[:, 1] * c
                    a0 = ca.vertcat(a0, ca.DM.zeros(F - nf))
                    a1 = ca.vertcat(a1, ca.DM.zeros(F - nf))
                    bk = ca.vertcat(
                        gj + margins[j][k + 1] + a0[:nf] * Xj[k, 0] + a1[:nf] * Xj[k, 1], ca.DM.ones(F - nf)
                    )
                    Arows.append(ca.reshape(ca.horzcat(a0, a1).T, 2 * F, 1))  # row-major (F, 2)
                    brows.append(bk)
                p_i[prob.params.slices[f"nbA{slot}"][0]] = ca.vertcat(*Arows)
                p_i[prob.params.slices[f"nbb{slot}"][0]] = ca.vertcat(*brows)
            gf = ca.Function(f"g{i}", [prob.w, prob.p], [prob.g])
            ff = ca.Function(f"f{i}", [prob.w, prob.p], [prob.f])
            g_all.append(gf(ws[i], p_i))
            f_all = f_all + ff(ws[i], p_i)
            labels += [f"{ag.id}: {_label(ag, lab)}" for lab in prob.g_labels]
        self.nlp = {"x": W, "p": P, "f": f_all, "g": ca.vertcat(*g_all)}
        self.labels = labels

    def split(self, w: np.ndarray) -> list[np.ndarray]:
        return [w[int(self.offsets[i]) : int(self.offsets[i + 1])] for i in range(len(self.agents))]


def _sequential(
    agents: list[Agent], scenario: Scenario, alone: bool = False
) -> tuple[list[np.ndarray], str, int, list[str]]:
    """Priority-ordered plans: agent i avoids the plans of agents 0..i-1 (later ones inactive).

    With ``alone`` every agent plans as if it were alone (obstacles only). The last item lists, per agent,
    "" when its solve succeeded or the reason it did not.
    """
    N, dt = scenario.horizon, scenario.dt
    plans: dict[str, AssumedPlan] = {}
    ws: list[np.ndarray] = []
    iters = 0
    worst = "ok"
    fails: list[str] = []
    obstacles = [o.polytope for o in scenario.obstacles]
    done: list[tuple[AgentParams, np.ndarray]] = []
    for ag in agents:
        X, U = best_guess(
            ag.p, [] if alone else done, obstacles, N, dt, scenario.workspace, scenario.controller.d_min
        )
        visible = {} if alone else plans
        D0 = ag.dual_warm_start(X, visible)
        ag.initialise(X, U, D0)
        inp = ag.build_inputs(ag.p.start, visible)
        inp.pop("candidate")
        inp["x0"] = ag.problem.pack(X, U, D0)
        inp["lam_g0"] = inp["lam_x0"] = None
        # compatibility off for the initial plan
        lbg, ubg = inp["lbg"].copy(), inp["ubg"].copy()
        for k in range(1, N + 1):
            base = 3 + (k - 1) * ag.problem.stage_g
            lbg[base + 3], ubg[base + 3] = -np.inf, np.inf
            lbg[base + 4], ubg[base + 4] = -np.inf, np.inf
        inp["lbg"], inp["ubg"] = lbg, ubg
        res = ag.solver.solve(**inp)
        iters += res.iterations
        if not res.ok:
            worst = f"{ag.id}: {res.status} ({res.worst_constraint})"
        fails.append("" if res.ok else f"{res.status}; most violated: {_label(ag, res.worst_constraint)}")
        Xs, _ = ag.problem.unpack(res.w)
        ws.append(res.w)
        done.append((ag.p, Xs))
        plans[ag.id] = AssumedPlan(ag.id, 0, Xs, ag.p.s.copy(), ag.p.body)
    return ws, worst, iters, fails


def initial_plan(
    agents: list[Agent], scenario: Scenario, spec: SolverSpec | None = None, method: str | None = None
) -> InitialPlan:
    """Compute the t = 0 plan of every agent (see the module docstring). Raises InitialPlanError."""
    method = method or scenario.controller.initial_plan
    t0 = time.perf_counter()
    N = scenario.horizon
    if method == "stationary":
        X = np.stack([np.repeat(a.p.start[None], N + 1, axis=0) for a in agents])
        U = np.zeros((len(agents), N, 2))
        D = [np.full((N, a.shape.n_dual), 0.05) for a in agents]
        return InitialPlan(
            X,
            U,
            D,
            [None] * len(agents),
            [None] * len(agents),
            method,
            "stationary",
            time.perf_counter() - t0,
        )
    ws, seq_status, iters, seq_fails = _sequential(agents, scenario)
    if method == "sequential":
        parts = [a.problem.unpack(w) for a, w in zip(agents, ws, strict=True)]
        return InitialPlan(
            np.stack([p[0] for p in parts]),
            np.stack([p[1] for p in parts]),
            [a.problem.duals(w) for a, w in zip(agents, ws, strict=True)],
            [None] * len(agents),
            [None] * len(agents),
            method,
            seq_status,
            time.perf_counter() - t0,
            iters,
        )
    # duals of every coupling at the sequential plans (the later agents' slots were inactive there)
    seq = [a.problem.unpack(w) for a, w in zip(agents, ws, strict=True)]
    seq_plans = {
        a.id: AssumedPlan(a.id, 0, X, a.p.s.copy(), a.p.body) for a, (X, _) in zip(agents, seq, strict=True)
    }
    ws = [
        a.problem.pack(X, U, a.dual_warm_start(X, seq_plans)) for a, (X, U) in zip(agents, seq, strict=True)
    ]
    jp = JointProblem(agents, [a.p.s for a in agents])
    spec = spec or scenario.controller.solver
    jspec = SolverSpec(
        name="ipopt",
        tol=spec.tol,
        max_iter=max(spec.max_iter, 1000),
        warm_start=False,
        options=(("expand", True),),
    )
    solver = CompiledSolver(jp.nlp, jspec, labels=jp.labels, warm=False, name="joint")
    lbx, ubx, lbg, ubg = [], [], [], []
    for ag in agents:
        inp = ag.build_inputs(ag.p.start, {})
        lo_g, hi_g = inp["lbg"].copy(), inp["ubg"].copy()
        for k in range(1, N + 1):
            base = 3 + (k - 1) * ag.problem.stage_g
            lo_g[base + 3], hi_g[base + 3] = -np.inf, np.inf
            lo_g[base + 4], hi_g[base + 4] = -np.inf, np.inf
            for slot in range(ag.shape.neighbour_slots):
                lo_g[base + 5 + 4 * (ag.shape.n_obs + slot)] = scenario.controller.d_min
        lbx.append(inp["lbx"])
        ubx.append(inp["ubx"])
        lbg.append(lo_g)
        ubg.append(hi_g)
    p0 = np.concatenate([a.p.start for a in agents])
    res = solver.solve(
        x0=np.concatenate(ws),
        p=p0,
        lbx=np.concatenate(lbx),
        ubx=np.concatenate(ubx),
        lbg=np.concatenate(lbg),
        ubg=np.concatenate(ubg),
    )
    iters += res.iterations
    if not res.ok and not any(seq_fails):
        # the joint solve failed but the priority-ordered plans may already be feasible together: accept them
        # only if the exact-geometry check of condition 6 passes for every agent
        from .terminal import Report, initial_feasibility

        X = np.stack([x for x, _ in seq])
        U = np.stack([u for _, u in seq])
        rep = Report()
        initial_feasibility(scenario, [a.p for a in agents], X, U, rep)
        if rep.all_pass:
            return InitialPlan(
                X,
                U,
                [a.problem.duals(w) for a, w in zip(agents, ws, strict=True)],
                [None] * len(agents),
                [None] * len(agents),
                "sequential",
                f"sequential plans (joint solve: {res.status})",
                time.perf_counter() - t0,
                iters,
            )
    if not res.ok:
        raise InitialPlanError(
            "controller.initial_plan",
            _diagnose(agents, scenario, jp, solver, res, p0, np.concatenate(lbg), seq_fails),
        )
    wparts = jp.split(res.w)
    # per-agent multipliers for the warm start of the first distributed step
    lg_parts, lx_parts = [], []
    goff = 0
    for ag in agents:
        lg_parts.append(res.lam_g[goff : goff + ag.problem.n_g])
        goff += ag.problem.n_g
    for w in jp.split(res.lam_x):
        lx_parts.append(w)
    parts = [a.problem.unpack(w) for a, w in zip(agents, wparts, strict=True)]
    return InitialPlan(
        X=np.stack([p[0] for p in parts]),
        U=np.stack([p[1] for p in parts]),
        D=[a.problem.duals(w) for a, w in zip(agents, wparts, strict=True)],
        lam_g=lg_parts,
        lam_x=lx_parts,
        method="joint",
        status=res.status,
        time_s=time.perf_counter() - t0,
        iterations=iters,
    )


def _diagnose(
    agents: list[Agent],
    scenario: Scenario,
    jp: JointProblem,
    solver: CompiledSolver,
    res: object,
    p0: np.ndarray,
    lbg: np.ndarray,
    seq_fails: list[str],
) -> str:
    """Explain a failed joint solve: which agents cannot plan even alone, or which coupling blocks them."""
    _, _, _, alone = _sequential(agents, scenario, alone=True)
    blocked = [(a.id, why) for a, why in zip(agents, alone, strict=True) if why]
    head = f"no initial plan feasible for all agents together (joint solve: {getattr(res, 'status', '?')}). "
    if blocked:
        who = "; ".join(f"{aid} ({why})" for aid, why in blocked)
        return (
            head
            + f"These agents cannot find a plan even alone, with obstacles only: {who}. Bring their goals "
            "within reach of the horizon (N dt v_max), move them away from obstacles, or use "
            "terminal: {mode: relaxed}."
        )
    for i, why in enumerate(seq_fails):
        if why:
            earlier = ", ".join(a.id for a in agents[:i])
            return (
                head
                + f"Each agent can plan alone, but planning in priority order {agents[i].id} finds no plan "
                f"around the plans of {earlier} ({why}). Move these agents' starts or goals apart or give them "
                "more room (shorter trips relative to the horizon's reach N dt v_max, smaller disturbance or "
                "compatibility bounds, hence smaller announced margins)."
            )
    g = np.asarray(solver.g_fun(res.w, p0), float).ravel()
    rows = [k for k, lab in enumerate(jp.labels) if lab.endswith(".distance") and "avoid agent" in lab]
    if rows:
        k = max(rows, key=lambda r: lbg[r] - g[r])
        where = f"'{jp.labels[k]}' (short by {lbg[k] - g[k]:.3g} m)"
    else:
        where = f"'{getattr(res, 'worst_constraint', '?')}'"
    return (
        head + "Every agent can plan alone, so they block each other; the tightest coupling is "
        f"{where}. Move those agents' starts or goals apart, lower the disturbance bounds or the compatibility "
        "bound (smaller announced margins), or lengthen the horizon."
    )


def _label(ag: Agent, lab: str) -> str:
    """A local-problem constraint label with slot numbers replaced by agent and obstacle ids."""
    if not lab:
        return "bounds"
    if lab.startswith("neighbour["):
        slot = int(lab[len("neighbour[") : lab.index("]")])
        return f"avoid agent {ag.all[ag.neighbours[slot]].id}" + lab[lab.index("]") + 1 :]
    if lab.startswith("obstacle["):
        o = int(lab[len("obstacle[") : lab.index("]")])
        return f"avoid obstacle {ag.scenario.obstacles[o].id}" + lab[lab.index("]") + 1 :]
    return lab
