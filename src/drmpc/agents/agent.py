"""Agent: one robot's distributed robust MPC (docs/formulation.md §4, §6, §9).

The agent owns its previous solution and its assumed trajectory; each step it takes the measured state and
the neighbours' assumed plans, solves Problem 2 with a warm start from the shifted previous solution and
returns the input to apply. A solve that stopped early (budget, max iterations, another non-success status with
a finite iterate, back within the step) is applied as a *suboptimal* step if its iterate passes the exact
check of every row (:meth:`Agent.check_plan`) and its cost is no greater than the candidate's (docs/theory.md
§14; status ``"ok"``, a ``suboptimal`` event). A failed solve never raises: the agent applies its assumed
(shifted) plan from the measured state, announces it, and reports ``status = "fallback"``; before it does, that
candidate is checked with exact geometry against the rows of the problem it replaces, and a candidate that
breaks one is still applied (nothing better exists) but reported (``fallback_infeasible``).

The prediction model is the agent's ``model`` (``exact`` ZOH or ``euler``): the problem's dynamics rows, the
candidate, the assumed trajectory's extension and the initial plan's guesses all use it. Margins follow disc
growth (THEORY10 §3): the own body and the neighbours' bodies are never grown, m_i(k) and s_j(k) are added to
d_min on the right-hand side of the distance rows. A measured heading is unwrapped to the branch of the
assumed one before use.

Which obstacles and neighbours enter the problem at which stage, and in which slot, is decided every step,
exactly, by the agent's :class:`~drmpc.agents.slots.SlotPlanner` (culling by the compatibility bound); what
the previous solution leaves for the next solve is its :class:`~drmpc.agents.warm.WarmStart`.

Every plan carries a hold point h (docs/formulation.md §6): the terminal row and kappa are centred on it. In
the strict mode h is the goal; in the hold mode it is a decision variable, the candidate keeps the announced
one (h_hat), and the hold rows (:mod:`drmpc.design.hold`) are built each step from the announced hold points of
the agent and its neighbours. The costs track :meth:`Agent.reference` (the goal unless overridden).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core import stagewise, step_np
from ..design import (
    HOLD_SIZES,
    AgentParams,
    HoldRow,
    hold_box,
    hold_distance,
    hold_rows,
    hold_size,
    hold_step,
    kappa_np,
    obstacle_clearance,
    pack_rows,
)
from ..exchange import AssumedPlan
from ..scenario import Scenario, neighbour_graph, solve_budget_seconds
from ..solve import LocalProblem, ProblemShape, ScaledRows, SolveResult
from . import passage_steps
from .check import PlanCheck, accept_early, check_plan
from .guess import dual_guess
from .passage import passages_in_range
from .pool import AgentStep, SolverPool
from .route import Router, routing_on, uses_schedule
from .slots import Key, SlotPlanner, SlotTable, slot_geometry
from .warm import SlotMemory, WarmStart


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
        passages: bool = True,
    ) -> None:
        self.scenario = scenario
        self.p = p = params[index]
        self.all = params
        self.index = index
        self.id = p.id
        self.pool = pool
        self.cull = cull
        #: wall-clock budget of one closed-loop solve [s] (None: none); the initial plan's solves have none
        self.budget = solve_budget_seconds(scenario)
        self.neighbours = neighbour_graph(scenario)[index]
        self.N = N = scenario.horizon
        self.obstacles = [o.polytope for o in scenario.obstacles]
        self.F = max([O.n_faces for O in self.obstacles] + [params[j].body.n_faces for j in self.neighbours] + [3])
        self.nG = p.body.n_faces
        #: the prediction model (DESIGN's AgentParams.model; the paper's Euler model for params without one)
        self.model = p.model
        #: stage-wise compatibility radii and disc margins, k = 0..N (index 0 of eps unused)
        self.eps_p = stagewise(p.eps_p, N)
        self.eps_theta = stagewise(p.eps_theta, N)
        self.m = stagewise(p.m, N)
        self.obs_A = np.zeros((len(self.obstacles), self.F, 2))
        self.obs_b = np.ones((len(self.obstacles), self.F))
        for o, O in enumerate(self.obstacles):
            self.obs_A[o], self.obs_b[o] = O.padded(self.F)
        # culling radii: the own un-grown body about the head point plus eps_p(k) (inf: no bound at that stage)
        self.R_own = float(p.body.radius()) + np.where(np.isfinite(self.eps_p), self.eps_p, np.inf)
        self.slots = SlotPlanner(
            N,
            self.obstacles,
            {j: params[j].body for j in self.neighbours},
            self.R_own,
            scenario.controller.d_min,
            self.m,
        )
        self.max_slots = self.slots.max_slots
        self.sizes = self.slots.sizes
        self.weights = (p.q, p.r_v, p.r_w, p.p_f)
        # input rates (design.rate): weights (the plan's changes, then the junction's), k_f for the junction row
        # (kappa about the terminal centre); u_prev is the input applied at the previous step (0: at rest)
        self.rate = (p.r_dv, p.r_dw, p.r_dv, p.r_dw, p.k_f)
        self.u_prev = np.zeros(2)
        self._force_fail: set[int] = set()
        #: True between initialise() and the first shift: the assumed plan is then the t = 0 plan itself
        self._fresh = False
        self.Xhat = np.zeros((N + 1, 3))
        self.Uhat = np.zeros((N, 2))
        #: the announced hold point h_hat (the hold point of the applied plan; the goal in the strict mode)
        self.h = np.array(p.goal, float)
        self.hold_mode = p.mode == "hold"
        #: Delta_i: how far the hold point can move in one step; R_obs_i: its clearance from obstacles
        self.hold_step = hold_step(p)
        self.R_obs = obstacle_clearance(p, scenario.controller.d_min)
        self.D = {j: hold_distance(p, params[j], scenario.controller.d_min) for j in self.neighbours}
        self.warm = WarmStart()
        #: the point the cost tracks (:meth:`reference`); a route's carrot when routing is on (agents/route.py)
        routed = routing_on(scenario, p) or uses_schedule(scenario, params) is not None
        self.router = Router(scenario, params, index) if routed else None
        self.ref = p.goal
        #: passage steps (agents/passage.py, formulation §9.2): hold mode with route rules; with a communication
        #: radius only one at least the handshake's (an agent out of range must be too far to need to commit)
        self.passages = (
            bool(passages)
            and self.hold_mode
            and self.router is not None
            and len(self.obstacles) > 0
            and passages_in_range(scenario, params)
        )
        #: (q, free) of :func:`~drmpc.agents.passage_steps.request`, announced with the next plan: q as the
        #: intent, and as the request when the way through is free; None without a passage ahead
        self.passage: tuple[np.ndarray, bool] | None = None
        self._pass_cool = self._pass_wait = 0
        self._granted = False  # its request was granted in its own view this step (agents/passage_steps.py)
        self._kept_for: str | None = None  # the requester it kept its candidate for at the last step
        self._kept_steps = 0  # ... and for how many steps in a row
        #: the requesters it commits to keep its candidate for at the next step (the handshake, §9.2)
        self.commit: tuple[str, ...] = ()

    def route_reference(self, t: int, measured: np.ndarray, plans: dict[str, AssumedPlan]) -> np.ndarray:
        """The reference point of the cost at step t: the route's carrot when routing is on, else the goal."""
        if self.router is None:
            return self.p.goal
        ref = self.router.reference(t, measured, plans, lead=self.Xhat[-1, :2])
        if self.passages:
            way = passage_steps.make_way(self, plans)
            if way is not None:
                self.router.last.update(mode="make_way", ref=way.copy())
                return way
        return ref

    # ------------------------------------------------------------------------------------------ state
    def shape(self, slots: int, holds: int = 0) -> ProblemShape:
        return ProblemShape(
            N=self.N,
            body_faces=self.nG,
            slots=slots,
            faces=self.F,
            model=self.model,
            holds=holds,
            free_hold=self.hold_mode,
        )

    @property
    def full_shape(self) -> ProblemShape:
        return self.shape(self.max_slots)

    def initialise(
        self,
        X: np.ndarray,
        U: np.ndarray,
        mem: dict[Key, SlotMemory] | None = None,
        base_lx: tuple[np.ndarray, np.ndarray] | None = None,
        base_lg: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
        h: np.ndarray | None = None,
    ) -> None:
        """Set the t = 0 assumed trajectory to the initial plan (and warm-start data when known). Its hold point
        ``h`` defaults to the goal (strict mode) or the plan's last head point (hold mode: the stationary plan
        holds where it starts)."""
        self.Xhat = np.array(X, float)
        self.Uhat = np.array(U, float)
        if h is not None:
            self.h = np.array(h, float).reshape(2)
        else:
            self.h = np.array(self.Xhat[-1, :2] if self.hold_mode else self.p.goal, float)
        self.warm = WarmStart(dict(mem or {}), base_lx, base_lg)
        self._fresh = True
        self.u_prev = np.zeros(2)  # robots start at rest

    def assumed_plan(self, step: int) -> AssumedPlan:
        return AssumedPlan(
            self.id,
            step,
            self.Xhat.copy(),
            self.p.s.copy(),
            self.p.body,
            self.centre.copy(),
            passage=self.passage[0].copy() if self.passage is not None and self.passage[1] else None,
            passage_intent=None if self.passage is None else self.passage[0].copy(),
            commit=self.commit,
        )

    def warm_up(self) -> int:
        """Build the solver of every slot count this agent can need (with the fewest hold rows in the hold
        mode) and its budgeted variant, before the run: a new shape met in the loop costs a build of tens to
        hundreds of milliseconds, which a real-time step cannot afford. Returns the number of shapes."""
        holds = HOLD_SIZES[0] if self.hold_mode else 0
        for S in self.sizes:
            _, solver = self.pool.get(self.shape(S, holds))
            solver.prepare(self.budget)
        return len(self.sizes)

    @property
    def centre(self) -> np.ndarray:
        """The terminal centre: the announced hold point h in the hold mode, the goal in the strict mode (read
        from the parameters each time, so a goal moved during the run, e.g. from ROS, is the centre at once)."""
        return self.h if self.hold_mode else np.asarray(self.p.goal, float)

    def reference(self) -> np.ndarray:
        """The point the stage and terminal costs track (the ``ref`` parameter) at this step: the goal, or the
        route's carrot when routing is on (:meth:`route_reference`, set at the start of :meth:`step`); the
        guarantees do not depend on it."""
        return np.asarray(self.ref, float)

    def kappa(self, xi: np.ndarray, centre: np.ndarray | None = None) -> np.ndarray:
        """Terminal controller about ``centre`` (default the announced hold point h_hat; the goal in the strict
        mode), saturated to U. Inside the terminal set kappa is admissible (condition 3), so the saturation never
        acts on a plan that satisfies the terminal row; it is a guard for plans that do not."""
        c = self.centre if centre is None else centre
        u = kappa_np(xi, c, self.p.k_f, self.p.ell)
        return np.clip(u, [-self.p.v_max, -self.p.omega_max], [self.p.v_max, self.p.omega_max])

    def candidate(self, measured: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The shifted plan from the measured state: u_hat(0..N-2), then kappa (docs/formulation.md §8).

        Before the first step the assumed plan is the feasible t = 0 plan itself (not a shifted one), so the
        candidate is that plan, its last input included. Its hold point is the announced one, :attr:`h`.
        """
        N = self.N
        X = np.empty((N + 1, 3))
        U = np.empty((N, 2))
        X[0] = measured
        for k in range(N):
            U[k] = self.Uhat[k] if (k < N - 1 or self._fresh) else self.kappa(X[k])
            X[k + 1] = step_np(self.model, X[k], U[k], self.p.ell, self.scenario.dt)
        return X, U

    def force_failure(self, steps: set[int]) -> None:
        """Make the solves at these steps fail (failure injection for tests and Monte Carlo)."""
        self._force_fail = set(steps)

    # ----------------------------------------------------------------------------------- slot choice
    @property
    def table(self) -> SlotTable:
        """The slot table of the last step."""
        return self.slots.table

    def relevance(self, plans: dict[str, AssumedPlan], compat: bool = True) -> dict[Key, np.ndarray]:
        """For every obstacle and neighbour with a plan: the stages k = 1..N (bool mask) where it can matter.

        Exact culling needs the compatibility constraint (``compat``) and a finite eps_p(k) (a stage without
        one keeps everything); without them, or with ``cull = False``, everything matters everywhere."""
        exact = self.cull and compat and bool(np.any(np.isfinite(self.eps_p[1:])))
        by_index = {j: plans.get(self.all[j].id) for j in self.neighbours}
        return self.slots.relevance(self.Xhat, {j: plan for j, plan in by_index.items() if plan is not None}, exact)

    def assign(self, rel: dict[Key, np.ndarray]) -> SlotTable:
        """Slot table ``table[s][k-1]``: the key slot s holds at stage k. Sticky: a key keeps the slot it
        had one stage later in the previous table, so its warm start shifts with it."""
        return self.slots.assign(rel)

    # ------------------------------------------------------------------------------------------- step
    def build_inputs(
        self,
        measured: np.ndarray,
        plans: dict[str, AssumedPlan],
        *,
        compat: bool = True,
        table: SlotTable | None = None,
        guess: tuple[np.ndarray, np.ndarray] | None = None,
        rows: list[HoldRow] | None = None,
        box: tuple[float, float, float, float] | None = None,
        h0: np.ndarray | None = None,
        solo: bool = False,
    ) -> dict[str, Any]:
        """Problem, solver, parameters, bounds and warm start of this step's problem.

        ``compat = False`` drops the compatibility constraint (initial plans); ``table`` forces a slot table;
        ``guess`` replaces the shifted candidate as the primal starting point; ``rows``, ``box`` and ``h0``
        replace the hold rows, the hold point's box and its starting point, and ``solo`` adds the passage
        step's pair margins (:func:`drmpc.agents.passage.solo_extra`; a passage step, §9.2).
        """
        p, N, F = self.p, self.N, self.F
        if table is None:
            table = self.assign(self.relevance(plans, compat))
        S = len(table)
        if rows is None:
            rows = self.hold_rows(plans) if self.hold_mode else []
        H = hold_size(len(rows)) if self.hold_mode else 0
        prob, solver = self.pool.get(self.shape(S, H))
        Xc, Uc = self.candidate(measured) if guess is None else guess
        slot_A, slot_b, active = slot_geometry(
            table, N, F, self.obs_A, self.obs_b, lambda j: plans[self.all[j].id].halfspaces(F)
        )
        D, LX, LG = self.warm.slot_starts(prob, table, lambda k0, key: self.dual_guess(Xc[k0 + 1], k0 + 1, key, plans))
        hA, hc = pack_rows(rows, H)
        pv = prob.param_vector(
            x0=measured,
            ref=self.reference(),
            xhat=self.Xhat,
            ell=p.ell,
            dt=self.scenario.dt,
            weights=self.weights,
            G=p.body.A,
            g=p.body.b,
            slot_A=slot_A,
            slot_b=slot_b,
            hold_A=hA,
            hold_c=hc,
            hold_weight=p.p_f if self.hold_mode else 0.0,
            hold=self.centre,
            u_prev=self.u_prev,
            rate=self.rate,
            **self.radii(compat),
        )
        margins = self.slot_margins(table, lambda j: plans[self.all[j].id].margins)
        if solo:
            margins = margins + passage_steps.solo_margins(self, table)
        lbx, ubx, lbg, ubg = self.bounds(prob, active, compat=compat, margins=margins, box=box)
        w0 = prob.join_w(Xc, Uc, D, self.h if h0 is None else h0)
        lam_x0, lam_g0 = self.warm.multipliers(prob, LX, LG)
        return dict(
            problem=prob,
            solver=solver,
            table=table,
            candidate=(Xc, Uc),
            margins=margins,
            hold_rows=rows,
            args=dict(
                x0=w0,
                p=pv,
                lbx=lbx,
                ubx=ubx,
                lbg=lbg,
                ubg=ubg,
                lam_g0=lam_g0,
                lam_x0=lam_x0,
                scaled=self.scaled(prob, compat),
            ),
        )

    def radii(self, compat: bool = True) -> dict[str, Any]:
        """The radii of the scaled rows (:meth:`LocalProblem.param_vector` keywords)."""
        p = self.p
        return dict(
            eps_p=self.eps_p if compat else np.inf,
            eps_theta=self.eps_theta if compat else np.inf,
            beta=p.beta,
        )

    def hold_box(self) -> tuple[float, float, float, float]:
        """The bounds of the hold point h: the goal twice (strict: h fixed) or the walls' box (hold mode)."""
        if not self.hold_mode:
            gx, gy = (float(v) for v in self.p.goal)
            return (gx, gx, gy, gy)
        return hold_box(self.p, self.scenario.workspace)

    def hold_rows(self, plans: dict[str, AssumedPlan]) -> list[HoldRow]:
        """This step's hold rows (docs/formulation.md §6), culled, at the announced hold point :attr:`h`: the
        half-gap row against every neighbour with a fresh plan, the spread row against one whose hold point is
        only known within a disc (late: its plan shifted; lost: its reachable set), and the supporting
        half-plane of every obstacle near enough to bind."""
        pairs = []
        for j in self.neighbours:
            plan = plans.get(self.all[j].id)
            if plan is None:
                continue
            spread = float(plan.hold_spread)
            if spread > 0:
                spread += hold_step(self.all[j])
            pairs.append((plan.hold_point, self.D[j], spread, f"agent {self.all[j].id}"))
        obstacles = [(O, f"obstacle {o.id}") for O, o in zip(self.obstacles, self.scenario.obstacles, strict=True)]
        return hold_rows(self.h, self.hold_step, pairs, obstacles, self.R_obs)

    def scaled(self, prob: LocalProblem, compat: bool = True) -> ScaledRows:
        """The scaled rows of this agent's problem ``prob`` with their radii (checked in metres)."""
        return prob.scaled(**self.radii(compat), compat=compat)

    def slot_margins(self, table: SlotTable, margins_of: Any) -> np.ndarray:
        """Disc margins ``(slots, N)`` added to d_min on the distance rows: m_i(k) for an obstacle,
        m_i(k) + s_j(k) for neighbour j (``margins_of(j)`` = its announced margins, k = 0..N)."""
        N = self.N
        out = np.zeros((len(table), N))
        cache: dict[int, np.ndarray] = {}
        for s, row in enumerate(table):
            for k0, key in enumerate(row):
                if key is None:
                    continue
                kind, idx = key
                out[s, k0] = self.m[k0 + 1]
                if kind == "a":
                    if idx not in cache:
                        cache[idx] = stagewise(margins_of(idx), N)
                    out[s, k0] += cache[idx][k0 + 1]
        return out

    def bounds(
        self,
        prob: LocalProblem,
        active: np.ndarray,
        *,
        compat: bool = True,
        margins: np.ndarray | None = None,
        box: tuple[float, float, float, float] | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(lbx, ubx, lbg, ubg) of this agent's problem ``prob`` with the slot activity ``active (slots, N)``
        and the slots' disc margins ``margins (slots, N)`` (see :meth:`slot_margins`); ``compat = False``
        drops the compatibility constraint."""
        p = self.p
        return prob.bounds(
            v_max=p.v_max,
            omega_max=p.omega_max,
            workspace=self.scenario.workspace,
            r_p=p.tube.r_p,
            eps_p=self.eps_p if compat else np.inf,
            eps_theta=self.eps_theta if compat else np.inf,
            beta=p.beta,
            d_min=self.scenario.controller.d_min,
            active=active,
            margins=margins,
            hold_box=self.hold_box() if box is None else box,
            rate_limit=p.delta,
            junction=p.junction,
        )

    def dual_guess(self, pose: np.ndarray, k: int, key: Key, plans: dict[str, AssumedPlan]) -> np.ndarray:
        """Exact duals of slot ``key`` at stage k for this agent's UN-GROWN body at ``pose`` and the un-grown
        obstacle or neighbour body (disc growth: the margins are not in the dual rows), a warm start without
        memory."""
        kind, idx = key
        if kind == "o":
            other = self.obstacles[idx]
        else:
            plan = plans[self.all[idx].id]
            xs = plan.states[k]
            other = plan.body.transform(xs[:2], xs[2])
        return dual_guess(self.p.body, pose, 0.0, other, self.F)

    def remember(self, prob: LocalProblem, table: SlotTable, res: SolveResult, *, shift: bool = True) -> None:
        """Keep the solution's duals and multipliers per key, shifted one stage for the next step
        (``shift=False``: as they are, for a solve whose stages the next one shares, the initial plan)."""
        self.warm.remember(prob, table, res.w, res.lam_x, res.lam_g, shift=shift)

    def unwrap(self, measured: np.ndarray) -> np.ndarray:
        """The measured state with its heading on the branch of the assumed one: theta_hat(0) + wrap(theta -
        theta_hat(0)) (a robot's heading reported modulo 2 pi is the same pose). Written as theta minus whole
        turns, so a heading already on the branch is returned bit for bit."""
        x = np.array(measured, float)
        turns = np.round((x[2] - float(self.Xhat[0, 2])) / (2.0 * np.pi))
        if turns != 0.0:
            x[2] = x[2] - 2.0 * np.pi * turns
        return x

    def check_plan(
        self,
        X: np.ndarray,
        U: np.ndarray,
        plans: dict[str, AssumedPlan],
        table: SlotTable,
        *,
        compat: bool = True,
        h: np.ndarray | None = None,
        rows: list[HoldRow] | None = None,
        x0: np.ndarray | None = None,
    ) -> PlanCheck:
        """The plan ``(X, U)`` with hold point ``h`` (default the announced one) against the rows of this step's
        problem with slot table ``table``, hold rows ``rows`` and (when given) initial state ``x0``, in exact
        geometry, rate rows from :attr:`u_prev` (:func:`drmpc.agents.check.check_plan`)."""
        h = self.centre if h is None else h
        return check_plan(self, X, U, plans, table, compat=compat, h=h, rows=rows, x0=x0)

    def step(self, t: int, measured: np.ndarray, plans: dict[str, AssumedPlan]) -> AgentStep:
        """Solve Problem 2 at time t and update the assumed trajectory for t + 1 (or, when a passage request is
        granted, the passage step of formulation §9.2: this agent's solo solve, or its candidate kept while a
        neighbour crosses)."""
        role, q, who = passage_steps.role(self, t, plans)
        if role == "solo":
            out = passage_steps.solo_step(self, t, measured, plans, q)
        elif role == "keep":
            out = passage_steps.keep_step(self, t, measured, plans, who)
        else:
            out = self._solve_step(t, measured, plans)
        passage_steps.announce(self, t, plans, role, out)
        return out

    def _finish(
        self,
        t: int,
        X: np.ndarray,
        U: np.ndarray,
        h: np.ndarray,
        status: str,
        table: SlotTable,
        extra: dict[str, Any],
        res: SolveResult | None = None,
        detail: str = "",
    ) -> AgentStep:
        """Apply the plan (X, U) with hold point h: the input, the rates' memory, the shift; the step's record."""
        if self.router is not None:
            extra.setdefault("events", []).extend(self.router.pop_events())
        self.slots.table = table
        # the input actually applied must lie in U (the solver honours bounds; guard anyway)
        u = np.clip(U[0], [-self.p.v_max, -self.p.omega_max], [self.p.v_max, self.p.omega_max])
        self.u_prev = np.array(u, float)  # the next step's rate rows start from the input applied now
        self.shift(X, U, h)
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
            cost=res.cost if res is not None and status == "ok" else float("nan"),
            slots=len(table),
            extra=extra,
            hold=h,
        )

    def _solve_step(self, t: int, measured: np.ndarray, plans: dict[str, AssumedPlan]) -> AgentStep:
        """Problem 2 at time t (the usual step)."""
        measured = self.unwrap(measured)
        self.ref = self.route_reference(t, measured, plans)
        inp = self.build_inputs(measured, plans)
        Xc, Uc = inp["candidate"]
        prob, table = inp["problem"], inp["table"]
        if t in self._force_fail:
            res = None
            detail = "injected failure"
        else:
            res = inp["solver"].solve(**inp["args"], budget=self.budget)
            detail = "" if res.ok else res.status
        extra: dict[str, Any] = {}
        if res is not None and res.over_budget:
            extra["events"] = [{"kind": "solve_budget", "detail": res.status}]
        early = None if res is None or res.ok else accept_early(self, inp, res, measured, plans)
        if res is not None and (res.ok or early is not None):
            X, U = prob.unpack(res.w)
            h = prob.split_h(res.w) if self.hold_mode else self.centre.copy()
            if early is None:
                self.remember(prob, table, res)
            else:  # an iterate stopped early: applied, but its multipliers are no guide (as a fallback's)
                self.warm.forget()
                extra.setdefault("events", []).append(early)
                detail = early["detail"]
            status = "ok"
        else:
            if res is not None and "suboptimal_refused" in res.extra:
                detail = f"{detail}; iterate refused: {res.extra['suboptimal_refused']}"
            X, U = Xc, Uc
            h = self.centre.copy()  # the candidate keeps the announced hold point (strict: the goal)
            self.warm.forget()  # a failed solve's multipliers are no guide
            status = "fallback"
            chk = self.check_plan(X, U, plans, table, h=h, rows=inp["hold_rows"])
            extra["fallback_check"] = chk.as_dict()
            if not chk.ok:
                # applied all the same (nothing better exists), but said
                detail = f"{detail}; fallback_infeasible: {chk.describe()}"
                extra.setdefault("events", []).append({"kind": "fallback_infeasible", "detail": chk.describe()})
        return self._finish(t, X, U, h, status, table, extra, res, detail)

    def shift(self, X: np.ndarray, U: np.ndarray, h: np.ndarray | None = None) -> None:
        """Assumed trajectory for t + 1 (docs/formulation.md §4): drop the first step, append kappa about the
        applied plan's hold point ``h``, which becomes the announced one (``None``: it stays)."""
        if h is not None:
            self.h = np.array(h, float).reshape(2)
        uN = self.kappa(X[-1])
        self.Xhat = np.vstack([X[1:], step_np(self.model, X[-1], uN, self.p.ell, self.scenario.dt)])
        self.Uhat = np.vstack([U[1:], uN])
        self._fresh = False

    def warm_state(self) -> dict[str, Any]:
        """Warm-start data (plain arrays) to hand an agent to another process."""
        return self.warm.state()
