"""The initial plan (docs/formulation.md §9): a plan for every agent that is feasible *together*.

``joint`` (default): one centralised NLP over all agents' local problems, in which each agent's slots see
the other agents' *planned* (un-grown) bodies with their announced disc margins s_j(k) on the rows' lower
bounds (the same constraint the agents impose on themselves at t = 0), initialised by a priority-ordered
sequential solve.
``sequential``: the priority-ordered solve alone (agent 1 plans first; each later agent avoids the earlier
ones' plans), accepted only if the exact-geometry check of condition 6 passes.
``stationary`` (default in the hold mode): every agent holds where it starts, X(k) = start, U = 0, h = its start
head point. Feasible by construction when the starts' hold discs keep the hold rows' distances (pairs D_ij,
obstacles R_obs_i, the walls' hold box), which is checked exactly before anything else and refused with the pair
or obstacle and the numbers; it takes milliseconds (no NLP). In the strict mode it is feasible only for an
agent that starts within beta of its goal (condition 6 says).
``auto`` (the default): ``joint`` in the strict mode, ``stationary`` in the hold mode.

The joint problem is built from the very same symbolic local problems as the agents' own, so its solution
is, agent by agent, a feasible point of each agent's Problem 2 at t = 0 and a warm start for it. For large
teams only the pairs that come near each other in the sequential plans are coupled in the joint solve; the
exact check of condition 6 (every pair, every stage) then decides whether the plan is accepted.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..core import stagewise
from ..errors import InitialPlanError
from ..exchange import AssumedPlan
from ..scenario import Scenario, SolverSpec
from ..solve import CompiledSolver, LocalProblem, ScaledRows
from .agent import Agent
from .guess import ranked_guesses
from .slots import Key

#: pairs whose sequential plans stay this much farther apart than their bounding discs are not coupled
PAIR_MARGIN = 1.0
#: guesses tried per agent in the priority-ordered solve before moving on
TRIES = 3
#: priority orders tried for a group whose joint solve fails
ORDERS = 3
#: agents a refused stationary plan names (the worst first)
SHOWN = 5
#: rounds of constraint generation: pairs found too close by the exact check are coupled and planned again
ROUNDS = 3


@dataclass
class InitialPlan:
    X: np.ndarray  # (A, N+1, 3)
    U: np.ndarray  # (A, N, 2)
    warm: list[dict[str, Any]]  # per agent: {"mem", "base_lx", "base_lg"} for Agent.initialise
    method: str
    status: str
    time_s: float
    iterations: int = 0
    H: np.ndarray | None = None  # (A, 2) the plans' hold points (None: the goals, strict mode)


def _disc(ag: Agent, margins: np.ndarray) -> np.ndarray:
    """Radii (N+1,) of the discs about the head point holding ``ag``'s body plus ``margins`` (disc growth)."""
    return float(ag.p.body.radius()) + stagewise(margins, ag.N)


def _static_table(keys: list[Key], N: int) -> list[list[Key | None]]:
    return [[key] * N for key in keys]


class JointProblem:
    """All agents' local problems stacked; each agent's neighbour slots hold the other agents' bodies at
    their *planned* poses, un-grown, with ``margins[j]`` (s_j for the initial plan, m_j for a centralised MPC)
    added to the rows' lower bounds (disc growth).

    ``pairs[i]`` lists the agents coupled to agent i (default: all its neighbours). Parameters of the
    joint NLP are the agents' initial states ``(3 A,)``, and with ``u_prev = True`` then the inputs applied at the
    previous step ``(2 A,)`` (the rate rows' u(-1); without it they start from rest, as the t = 0 plan does).
    """

    def __init__(
        self,
        agents: list[Agent],
        margins: list[np.ndarray],
        pairs: list[list[int]] | None = None,
        *,
        u_prev: bool = False,
    ) -> None:
        self.agents = agents
        self.margins = [np.asarray(m, float) for m in margins]
        A = len(agents)
        # keys and pairs use the agents' own (global) indices; pos maps them to their place in this problem
        pos = {a.index: n for n, a in enumerate(agents)}
        self.pos = pos
        self.pairs = pairs if pairs is not None else [[j for j in a.neighbours if j in pos] for a in agents]
        self.keys: list[list[Key]] = [
            [("o", o) for o in range(len(a.obstacles))] + [("a", j) for j in self.pairs[i]]
            for i, a in enumerate(agents)
        ]
        self.tables = [_static_table(keys, a.N) for keys, a in zip(self.keys, agents, strict=True)]
        self.problems: list[LocalProblem] = [
            a.pool.problem(a.shape(len(k))) for a, k in zip(agents, self.keys, strict=True)
        ]
        self.offsets = np.cumsum([0] + [p.n_w for p in self.problems])
        W = ca.MX.sym("W", int(self.offsets[-1]))
        self.W = W
        ws = [W[int(self.offsets[i]) : int(self.offsets[i + 1])] for i in range(A)]
        # parameters: the measured states (3 per agent); with ``u_prev`` also the inputs applied at the previous
        # step (2 per agent, after the states), from which the rate rows start (else from rest)
        P = ca.MX.sym("P", (5 if u_prev else 3) * A)
        self.P = P
        g_all, f_all, labels = [], 0, []
        for i, ag in enumerate(agents):
            prob = self.problems[i]
            N, F, S = ag.N, ag.F, prob.shape.slots
            slot_A = np.zeros((S, N, F, 2))
            slot_b = np.ones((S, N, F))
            for s, (kind, idx) in enumerate(self.keys[i]):
                if kind == "o":
                    slot_A[s, :], slot_b[s, :] = ag.obs_A[idx], ag.obs_b[idx]
            base = prob.param_vector(
                x0=ag.p.start,
                goal=ag.p.goal,
                xhat=np.zeros((N + 1, 3)),
                ell=ag.p.ell,
                dt=ag.scenario.dt,
                weights=ag.weights,
                G=ag.p.body.A,
                g=ag.p.body.b,
                slot_A=slot_A,
                slot_b=slot_b,
                rate=ag.rate,  # the rate rows from rest (u_prev = 0) and the junction row
                **ag.radii(compat=False),
            )
            p_i = ca.MX(ca.DM(base))
            p_i[prob.params.slices["x0"][0]] = P[3 * i : 3 * i + 3]
            if u_prev:
                p_i[prob.params.slices["u_prev"][0]] = P[3 * A + 2 * i : 3 * A + 2 * i + 2]
            a_sl, b_sl = prob.params.slices["slotA"][0], prob.params.slices["slotb"][0]
            for s, (kind, j) in enumerate(self.keys[i]):
                if kind != "a":
                    continue
                pj = self.problems[pos[j]]
                Xj = ca.horzcat(*[ws[pos[j]][pj.x_slice(k)] for k in range(1, N + 1)]).T  # (N, 3)
                Gj, gj = agents[pos[j]].p.body.A, agents[pos[j]].p.body.b
                nf = Gj.shape[0]
                Arows, brows = [], []
                for k in range(N):
                    c, sn = ca.cos(Xj[k, 2]), ca.sin(Xj[k, 2])
                    a0 = ca.vertcat(Gj[:, 0] * c - Gj[:, 1] * sn, ca.DM.zeros(F - nf))
                    a1 = ca.vertcat(Gj[:, 0] * sn + Gj[:, 1] * c, ca.DM.zeros(F - nf))
                    # un-grown body of j at its planned pose (its margin is on the row's lower bound)
                    bk = ca.vertcat(gj + a0[:nf] * Xj[k, 0] + a1[:nf] * Xj[k, 1], ca.DM.ones(F - nf))
                    Arows.append(ca.reshape(ca.horzcat(a0, a1).T, 2 * F, 1))  # row-major (F, 2)
                    brows.append(bk)
                p_i[a_sl.start + s * N * F * 2 : a_sl.start + (s + 1) * N * F * 2] = ca.vertcat(*Arows)
                p_i[b_sl.start + s * N * F : b_sl.start + (s + 1) * N * F] = ca.vertcat(*brows)
            gf = ca.Function(f"g{i}", [prob.w, prob.p], [prob.g])
            ff = ca.Function(f"f{i}", [prob.w, prob.p], [prob.f])
            g_all.append(gf(ws[i], p_i))
            f_all = f_all + ff(ws[i], p_i)
            labels += [f"{ag.id}: {_label(ag, lab, self.keys[i])}" for lab in prob.g_labels]
        self.nlp = {"x": W, "p": P, "f": f_all, "g": ca.vertcat(*g_all)}
        self.labels = labels

    def split(self, w: np.ndarray) -> list[np.ndarray]:
        return [np.asarray(w[int(self.offsets[i]) : int(self.offsets[i + 1])]) for i in range(len(self.agents))]

    def split_g(self, g: np.ndarray) -> list[np.ndarray]:
        out, off = [], 0
        for p in self.problems:
            out.append(np.asarray(g[off : off + p.n_g]))
            off += p.n_g
        return out

    def bounds(self, *, compat: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Stacked (lbx, ubx, lbg, ubg); compatibility off by default (no assumed trajectory). The distance
        rows' lower bounds carry the disc margins: d_min + m_i(k), and + margins_j(k) for agent j."""
        parts = []
        for i, (ag, prob) in enumerate(zip(self.agents, self.problems, strict=True)):
            marg = ag.slot_margins(self.tables[i], lambda j: self.margins[self.pos[j]])
            parts.append(ag.bounds(prob, np.ones((prob.shape.slots, ag.N), bool), compat=compat, margins=marg))
        return tuple(np.concatenate([b[i] for b in parts]) for i in range(4))  # type: ignore[return-value]

    def scaled(self) -> ScaledRows:
        """The stacked problems' scaled rows (terminal radii; compatibility is off), for the check in metres."""
        parts, off = [], 0
        for ag, prob in zip(self.agents, self.problems, strict=True):
            parts.append(ag.scaled(prob, compat=False).offset(off))
            off += prob.n_g
        return ScaledRows.stack(parts)

    def warm_start(self, X: list[np.ndarray], U: list[np.ndarray]) -> np.ndarray:
        """Primal start: the given plans (one per agent of this problem) and exact duals at their poses."""
        plans = {a.id: AssumedPlan(a.id, 0, X[i], a.p.s.copy(), a.p.body) for i, a in enumerate(self.agents)}
        parts = []
        for i, (ag, prob) in enumerate(zip(self.agents, self.problems, strict=True)):
            D = np.zeros((ag.N, prob.shape.slots, prob.shape.slot_vars))
            for s, key in enumerate(self.keys[i]):
                for k in range(1, ag.N + 1):
                    D[k - 1, s] = ag.dual_guess(X[i][k], k, key, plans)
            parts.append(prob.join_w(X[i], U[i], D, ag.p.goal))
        return np.concatenate(parts)


def _label(ag: Agent, lab: str, keys: list[Key] | None = None, table: list[list[Key | None]] | None = None) -> str:
    """A local-problem constraint label with the slot replaced by the agent or obstacle it held."""
    if not lab.startswith("slot["):
        return lab or "bounds"
    s = int(lab[len("slot[") : lab.index("]")])
    rest = lab[lab.index("]") + 1 :]
    key: Key | None = None
    if keys is not None and s < len(keys):
        key = keys[s]
    elif table is not None and s < len(table):
        k = int(rest[rest.index("k=") + 2 : rest.index("]")])
        key = table[s][k - 1]
    if key is None:
        return lab
    kind, idx = key
    name = f"obstacle {ag.scenario.obstacles[idx].id}" if kind == "o" else f"agent {ag.all[idx].id}"
    return f"avoid {name}{rest}"


def _near_pairs(
    agents: list[Agent], X: list[np.ndarray], candidates: list[list[int]], margin: float
) -> list[list[int]]:
    """For every agent, the candidates whose plans come within their bounding discs plus ``margin``."""
    out = []
    for i, ag in enumerate(agents):
        Ri = _disc(ag, ag.p.m)[1:]
        keep = []
        for j in candidates[i]:
            Rj = _disc(agents[j], agents[j].p.s)[1:]
            d = np.linalg.norm(X[i][1:, :2] - X[j][1:, :2], axis=1)
            if np.any(d < Ri + Rj + ag.scenario.controller.d_min + margin):
                keep.append(j)
        out.append(keep)
    return out


def _sequential(
    agents: list[Agent], scenario: Scenario, alone: bool = False
) -> tuple[list[np.ndarray], list[np.ndarray], str, int, list[str]]:
    """Priority-ordered plans: agent i avoids the plans of agents 0..i-1 (later ones are not seen).

    With ``alone`` every agent plans as if it were alone (obstacles only). Returns states, inputs, a status
    line, the iteration count and, per agent, "" when its solve succeeded or the reason it did not.
    """
    N, dt = scenario.horizon, scenario.dt
    plans: dict[str, AssumedPlan] = {}
    placed: dict[int, np.ndarray] = {}  # global agent index -> planned states
    Xs: list[np.ndarray] = []
    Us: list[np.ndarray] = []
    iters = 0
    worst = "ok"
    fails: list[str] = []
    obstacles = [o.polytope for o in scenario.obstacles]
    d_min = scenario.controller.d_min
    for ag in agents:
        earlier = [] if alone else [j for j in ag.neighbours if j in placed]
        others = [(ag.all[j], placed[j]) for j in earlier]
        guesses = ranked_guesses(ag.p, others, obstacles, N, dt, scenario.workspace, d_min)
        Ri = _disc(ag, ag.p.m)[1:]
        for attempt, (X, U) in enumerate(guesses[:TRIES]):
            keep = []
            for j in earlier:
                Rj = ag.all[j].body.radius() + stagewise(ag.all[j].s, N)[1:]
                d = np.linalg.norm(X[1:, :2] - placed[j][1:, :2], axis=1)
                if np.any(d < Ri + Rj + d_min + 2 * PAIR_MARGIN):
                    keep.append(j)
            keys: list[Key] = [("o", o) for o in range(len(obstacles))] + [("a", j) for j in keep]
            ag.initialise(X, U)
            inp = ag.build_inputs(ag.p.start, plans, compat=False, table=_static_table(keys, N), guess=(X, U))
            res = inp["solver"].solve(**inp["args"])
            iters += res.iterations
            if res.ok or attempt == min(TRIES, len(guesses)) - 1:
                break
        if not res.ok:
            worst = f"{ag.id}: {res.status}"
        fails.append(
            "" if res.ok else f"{res.status}; most violated: {_label(ag, res.worst_constraint, table=inp['table'])}"
        )
        Xi, Ui = inp["problem"].unpack(res.w) if res.ok else (X, U)
        Xs.append(Xi)
        Us.append(Ui)
        placed[ag.index] = Xi
        plans[ag.id] = AssumedPlan(ag.id, 0, Xi, ag.p.s.copy(), ag.p.body)
    return Xs, Us, worst, iters, fails


def initial_plan(
    agents: list[Agent], scenario: Scenario, spec: SolverSpec | None = None, method: str | None = None
) -> InitialPlan:
    """Compute the t = 0 plan of every agent (see the module docstring). Raises InitialPlanError."""
    method = method or scenario.controller.initial_plan
    hold = bool(agents) and agents[0].hold_mode
    if method == "auto":
        method = "stationary" if hold else "joint"
    t0 = time.perf_counter()
    N = scenario.horizon
    A = len(agents)
    if hold and method != "stationary":
        raise InitialPlanError(
            "controller.initial_plan",
            f"initial_plan: {method} plans toward the goals, but the hold terminal mode starts every agent holding "
            "where it starts: use initial_plan: stationary (or auto)",
        )
    if method == "stationary":
        X = np.stack([np.repeat(a.p.start[None], N + 1, axis=0) for a in agents])
        H = X[:, -1, :2].copy() if hold else np.stack([a.p.goal for a in agents])
        if hold:
            refuse_unclear_starts(agents, scenario, H)
        return InitialPlan(
            X, np.zeros((A, N, 2)), [{} for _ in agents], method, "stationary", time.perf_counter() - t0, H=H
        )
    Xs, Us, seq_status, iters, seq_fails = _sequential(agents, scenario)
    if method == "sequential":
        if any(seq_fails):
            raise InitialPlanError("controller.initial_plan", _diagnose(agents, scenario, seq_fails, None))
        return InitialPlan(
            np.stack(Xs), np.stack(Us), [{} for _ in agents], method, seq_status, time.perf_counter() - t0, iters
        )
    pairs = _near_pairs(agents, Xs, [list(a.neighbours) for a in agents], PAIR_MARGIN)
    spec = spec or scenario.controller.solver
    jspec = SolverSpec(
        name="ipopt", tol=spec.tol, max_iter=max(spec.max_iter, 1000), warm_start=False, options=(("expand", True),)
    )
    from ..design import Report, initial_feasibility

    last: tuple[Any, ...] | None = None
    for _round in range(ROUNDS):
        # agents coupled (directly or through others) are planned together; the groups are independent problems
        X = [x.copy() for x in Xs]
        U = [u.copy() for u in Us]
        warm: list[dict[str, Any]] = [{} for _ in agents]
        statuses, failed_groups = [], []
        for group in _components(pairs):
            if len(group) == 1 and not seq_fails[group[0]]:
                continue  # alone and already planned
            # the joint solve is local: when it fails, plan the group again in other priority orders
            orders = [group, group[::-1]] + [group[r:] + group[:r] for r in range(1, min(len(group), ORDERS - 1))]
            for attempt, order in enumerate(orders[:ORDERS]):
                sub = [agents[i] for i in group]
                if attempt > 0:
                    sx, su, _, it, sf = _sequential([agents[i] for i in order], scenario)
                    iters += it
                    for i, x, u, f in zip(order, sx, su, sf, strict=True):
                        Xs[i], Us[i], seq_fails[i] = x, u, f
                jp = JointProblem(sub, [a.p.s for a in sub], [pairs[i] for i in group])
                solver = CompiledSolver(jp.nlp, jspec, labels=jp.labels, warm=False, name="joint")
                lbx, ubx, lbg, ubg = jp.bounds()
                p0 = np.concatenate([a.p.start for a in sub])
                x0 = jp.warm_start([Xs[i] for i in group], [Us[i] for i in group])
                res = solver.solve(x0=x0, p=p0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, scaled=jp.scaled())
                iters += res.iterations
                if res.ok:
                    break
            statuses.append(res.status)
            if not res.ok:
                failed_groups.append(group)
                last = (res, jp, solver, p0, lbg)
                for i in group:  # keep the latest sequential plans of the failed group
                    X[i], U[i] = Xs[i].copy(), Us[i].copy()
                continue
            wparts, lxparts, lgparts = jp.split(res.w), jp.split(res.lam_x), jp.split_g(res.lam_g)
            for n, i in enumerate(group):
                prob = jp.problems[n]
                X[i], U[i] = prob.unpack(wparts[n])
                agents[i].warm.remember(prob, jp.tables[n], wparts[n], lxparts[n], lgparts[n], shift=False)
                warm[i] = agents[i].warm_state()
        status = ", ".join(sorted(set(statuses))) or "no coupled agents"
        # the joint problems couple only nearby pairs: every pair is checked exactly (condition 6) before use; a
        # group whose joint solve failed keeps its sequential plans, accepted only if they pass the same check

        rep = Report()
        initial_feasibility(scenario, [a.p for a in agents], np.stack(X), np.stack(U), rep)
        if rep.all_pass and not (failed_groups and any(seq_fails[i] for g in failed_groups for i in g)):
            how = "joint" if not failed_groups else "joint/sequential"
            groups = len(_components(pairs))
            return InitialPlan(
                np.stack(X), np.stack(U), warm, how, f"{status} ({groups} groups)", time.perf_counter() - t0, iters
            )
        # constraint generation: couple every pair the exact check found too close, and plan again
        added = 0
        for i, j in _violating_pairs(scenario, agents, np.stack(X)):
            if j not in pairs[i]:
                pairs[i].append(j)
                added += 1
        if not added:
            break
        Xs, Us = [x.copy() for x in X], [u.copy() for u in U]
    res, jp, solver, p0, lbg = last if last is not None else (None, None, None, None, None)
    raise InitialPlanError("controller.initial_plan", _diagnose(agents, scenario, seq_fails, res, jp, solver, p0, lbg))


def refuse_unclear_starts(agents: list[Agent], scenario: Scenario, H: np.ndarray) -> None:
    """Raise InitialPlanError unless every agent's start hold disc keeps the hold rows' distances (the
    stationary plan's feasibility, condition 5h), naming each agent that fails, what it fails against, the
    distance now and the distance needed."""
    from ..design import start_clearance

    obstacles = [(o.polytope, o.id) for o in scenario.obstacles]
    nb = [list(a.neighbours) for a in agents]
    rows = start_clearance([a.p for a in agents], H, obstacles, scenario.workspace, nb, scenario.controller.d_min)
    bad = sorted(((slack, aid, what) for aid, slack, what in rows if slack < -1e-9), key=lambda r: r[0])
    if bad:
        who = "; ".join(f"{aid}: {what} (short by {-slack:.4g} m)" for slack, aid, what in bad[:SHOWN])
        if len(bad) > SHOWN:
            who += f"; and {len(bad) - SHOWN} more agents"
        raise InitialPlanError(
            "controller.initial_plan",
            "the stationary initial plan (every agent holding where it starts) is not feasible, the starts are too "
            f"close for the hold margins: {who}. Move these starts apart (or away from the obstacle / wall), or "
            "lower the disturbance or compatibility bounds (smaller margins).",
        )


def _violating_pairs(
    scenario: Scenario, agents: list[Agent], X: np.ndarray, tol: float = 1e-6
) -> list[tuple[int, int]]:
    """(i, j) where agent i's body comes closer than d_min + m_i(k) + s_j(k) to j's announced body at some
    stage (disc growth; exact polygon distances of the un-grown bodies, bounding discs first)."""
    from ..core import polygon_distance

    d_min = scenario.controller.d_min
    out = []
    for i, ag in enumerate(agents):
        mi = stagewise(ag.p.m, ag.N)
        Ri = float(ag.p.body.radius())
        for j in ag.neighbours:
            sj = stagewise(agents[j].p.s, ag.N)
            Rj = float(agents[j].p.body.radius())
            for k in range(1, ag.N + 1):
                need = d_min + mi[k] + sj[k]
                if np.linalg.norm(X[i, k, :2] - X[j, k, :2]) >= Ri + Rj + need:
                    continue
                Di = ag.p.body.transform(X[i, k, :2], X[i, k, 2])
                Qj = agents[j].p.body.transform(X[j, k, :2], X[j, k, 2])
                if polygon_distance(Di, Qj) < need - tol:
                    out.append((i, j))
                    break
    return out


def _components(pairs: list[list[int]]) -> list[list[int]]:
    """Connected components of the (symmetrised) pair graph, as sorted index lists."""
    n = len(pairs)
    parent = list(range(n))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for i, js in enumerate(pairs):
        for j in js:
            ri, rj = find(i), find(j)
            if ri != rj:
                parent[ri] = rj
    groups: dict[int, list[int]] = {}
    for i in range(n):
        groups.setdefault(find(i), []).append(i)
    return sorted(groups.values())


#: the way out when no joint plan exists: the hold mode needs none (condition 5h on the starts instead); a longer
#: horizon is not offered, since every margin grows with N (the tube, s(N)) and long trips then fail more
HOLD_ADVICE = (
    "terminal: {mode: hold} (every agent starts holding where it is and moves when it can: collision-free, no ISS "
    "certificate)."
)


def _diagnose(
    agents: list[Agent],
    scenario: Scenario,
    seq_fails: list[str],
    res: Any,
    jp: JointProblem | None = None,
    solver: CompiledSolver | None = None,
    p0: np.ndarray | None = None,
    lbg: np.ndarray | None = None,
) -> str:
    """Explain a failed initial plan: who cannot plan even alone, or which coupling blocks whom."""
    status = getattr(res, "status", "not attempted") if res is not None else "not attempted"
    head = f"no initial plan feasible for all agents together (joint solve: {status}). "
    _, _, _, _, alone = _sequential(agents, scenario, alone=True)
    blocked = [(a.id, why) for a, why in zip(agents, alone, strict=True) if why]
    if blocked:
        reach = scenario.horizon * float(scenario.dt)
        who = "; ".join(
            f"{a.id}: goal {float(np.linalg.norm(a.p.goal - a.p.start[:2])):.3g} m away, one horizon drives at most "
            f"N dt v_max = {reach * a.p.v_max:.3g} m ({why})"
            for a, why in zip(agents, alone, strict=True)
            if why
        )
        return (
            head + f"These agents cannot find a plan even alone, with obstacles only: {who}. Move their goals "
            "closer (or away from the obstacles in the way), or use " + HOLD_ADVICE
        )
    for i, why in enumerate(seq_fails):
        if why and i == 0:
            return (
                head + f"{agents[0].id} plans first, with nothing but the obstacles to avoid, and its solve fails "
                f"({why}), yet the same problem solved again (as if alone) has a plan: the solver failed from its "
                "first guess, not the scenario (the joint initial plan does not retry it). Use "
                + HOLD_ADVICE
                + " Or change the horizon by a step or two, or move the goal closer."
            )
        if why:
            earlier = ", ".join(a.id for a in agents[:i])
            return (
                head + f"Each agent can plan alone, but planning in priority order {agents[i].id} finds no plan "
                f"around the plans of {earlier} ({why}). Move these agents' starts or goals apart, give them "
                "smaller announced margins (smaller disturbance or compatibility bounds), or use " + HOLD_ADVICE
            )
    where = "unknown"
    if jp is not None and solver is not None and res is not None and lbg is not None:
        g = np.asarray(solver.g_fun(res.w, p0), float).ravel()
        rows = [k for k, lab in enumerate(jp.labels) if lab.endswith(".distance") and "avoid agent" in lab]
        if rows:
            k = max(rows, key=lambda r: lbg[r] - g[r])
            where = f"'{jp.labels[k]}' (short by {lbg[k] - g[k]:.3g} m)"
    return (
        head + "Every agent can plan alone and in priority order, but no plan satisfies every pair in both "
        f"directions; the tightest coupling is {where}. Move those agents' starts or goals apart by at least "
        "that much, lower the disturbance or compatibility bounds (smaller announced margins), or use " + HOLD_ADVICE
    )


def plan_and_report(agents: list[Agent], scenario: Scenario, report: Any) -> InitialPlan:
    """:func:`initial_plan`, with condition 6 added to ``report`` (a FAIL naming the blockers when none is
    found, then the exception; otherwise the exact-geometry check of every agent)."""
    from ..design import initial_feasibility

    try:
        init = initial_plan(agents, scenario)
    except InitialPlanError as exc:
        report.add("6", "initial plan feasible for every agent", False, exc.message)
        raise
    initial_feasibility(scenario, [a.p for a in agents], init.X, init.U, report, holds=init.H)
    return init
