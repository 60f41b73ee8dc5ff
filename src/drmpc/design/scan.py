"""The ``auto`` terminal ingredients (docs/formulation.md §7): the scan over the terminal gain k_f with the
radius fixed point of the strict mode (:func:`terminal_scan`), the hold mode's choice (:func:`hold_scan`: beta =
HOLD_FACTOR times the smallest invariant radius, the gain with the smallest hold disc), condition 8's numbers
per agent, and :func:`derive_numbers`, which puts every agent's numbers together. The building blocks (tubes,
rooms, compatibility radii) are in :mod:`drmpc.design.params`.
"""

from __future__ import annotations

import numpy as np

from ..scenario import Scenario, neighbour_graph
from .hold import tail_radii
from .params import (
    BETA_MIN_ROUNDS,
    FIXED_POINT_ROUNDS,
    FIXED_POINT_TOL,
    HOLD_ADMISSIBLE,
    HOLD_FACTOR,
    SCAN_TIE,
    AgentTube,
    Derived,
    Room,
    TerminalChoice,
    agent_tubes,
    announced_margins,
    auto_radius,
    candidate_deviation,
    compatibility,
    compatibility_min,
    contraction_at,
    fixed_limits,
    gain_grid,
    goal_room,
    pair_rooms,
    terminal_stage_bound,
    terminal_weight_min,
)
from .rate import RateNumbers, kappa_change, rate_numbers, rate_radius, rate_stage_bound
from .terminal import AgentParams
from .tube import compatibility_body_bound, neighbour_margins


def terminal_fixed_point(
    scenario: Scenario,
    agents: list[AgentTube],
    neighbours: list[list[int]],
    k_f: float,
    fixed: list[float] | None = None,
) -> list[TerminalChoice]:
    """(eps, beta) of every agent for the terminal gain ``k_f``: eps(N) depends on beta (condition 1), beta on
    everybody's s(N) (condition 5); iterated from beta = 0 until nothing moves. ``fixed``: each agent's
    tightest wall or obstacle limit (computed when omitted)."""
    term, comp = scenario.controller.terminal, scenario.controller.compatibility
    dt, d_min = float(scenario.dt), float(scenario.controller.d_min)
    if fixed is None:
        fixed = [min(lim for _, lim in fixed_limits(scenario, a)) for a in agents]
    pairs = pair_rooms(scenario, agents, neighbours)
    rho = np.array([a.rho for a in agents])
    m_N = np.array([float(a.m[-1]) for a in agents])
    beta = [0.0 for _ in agents]
    by_rate = [_rate_radius(scenario, a, k_f) for a in agents]
    source = ["terminal.radius" if term.radius is not None else "room" for _ in agents]

    def all_eps() -> list[tuple[np.ndarray, np.ndarray]]:
        return [compatibility(comp, compatibility_min(a, k_f, b, dt)) for a, b in zip(agents, beta, strict=True)]

    for _ in range(FIXED_POINT_ROUNDS):
        eps = all_eps()
        s_N = np.array([float(announced_margins(a, e)[-1]) for a, e in zip(agents, eps, strict=True)])
        changed = 0.0
        new = []
        for i, a in enumerate(agents):
            if term.radius is not None:
                b = float(term.radius) - a.r_p_N
            else:
                idx, gap = pairs[i]
                need = rho[i] + rho[idx] + np.maximum(m_N[i] + s_N[idx], m_N[idx] + s_N[i])
                room = min([fixed[i], *((gap - need - d_min) / 2.0)])
                b, source[i] = auto_radius(room, a.c_adm, k_f, float(a.true_tube.d_p[-1]), by_rate[i])
            changed = max(changed, abs(b - beta[i]))
            new.append(b)
        beta = new
        if changed < FIXED_POINT_TOL:
            break
    eps = all_eps()
    return [
        TerminalChoice(k_f=k_f, beta=b, eps_p=e[0], eps_theta=e[1], radius_from=src, k_min=k_f)
        for b, e, src in zip(beta, eps, source, strict=True)
    ]


def _rate_args(scenario: Scenario, a: AgentTube, k_f: float) -> dict:
    """The keyword arguments of design.rate's functions for agent ``a`` and the terminal gain ``k_f``."""
    rb = a.spec.robot
    return dict(
        a_max=rb.a_max,
        alpha_max=rb.alpha_max,
        dt=float(scenario.dt),
        k_f=k_f,
        ell=rb.offset,
        omega_max=rb.omega_max,
        d=float(a.true_tube.d_p[-1]),
        d_theta=float(a.true_tube.d_theta[-1]),
        gamma_p=float(scenario.disturbance.position),
        gamma_theta=float(scenario.disturbance.heading),
    )


def agent_rate(scenario: Scenario, a: AgentTube, k_f: float, beta: float) -> RateNumbers:
    """Condition 8's numbers of agent ``a`` for the terminal gain ``k_f`` and radius ``beta`` (design.rate)."""
    return rate_numbers(beta=beta, **_rate_args(scenario, a, k_f))


def _rate_radius(scenario: Scenario, a: AgentTube, k_f: float) -> float:
    """The largest beta condition 8 admits for agent ``a`` and the gain ``k_f`` (inf without limits)."""
    return rate_radius(**_rate_args(scenario, a, k_f))


def _rate_term(scenario: Scenario, a: AgentTube, k_f: float, beta: float) -> float:
    """The rate weights' term of condition 4 (design.rate.rate_stage_bound) on ||e|| <= beta + d."""
    wts = scenario.controller.weights
    r = max(beta, 0.0) + float(a.true_tube.d_p[-1])
    return rate_stage_bound(wts.rate[0], wts.rate[1], k_f, a.spec.robot.offset, float(scenario.dt), r)


def choice_miss(scenario: Scenario, agents: list[AgentTube], choices: list[TerminalChoice]) -> tuple[float, str]:
    """How far the choice misses conditions 2, 3 and 5 (and 4 when P is given), worst agent first: <= 0 passes."""
    dt = float(scenario.dt)
    wts = scenario.controller.weights
    q, r_v, r_w = float(wts.Q), float(wts.R[0]), float(wts.R[1])
    worst, what = -np.inf, ""
    for a, c in zip(agents, choices, strict=True):
        d = float(a.true_tube.d_p[-1])
        rk = contraction_at(a, c.k_f, c.beta, dt)
        misses = [
            (-c.beta, "beta <= 0"),
            (rk * (c.beta + d) - c.beta * (1 + 1e-12), "condition 2"),
            (c.k_f * (c.beta + d) - a.c_adm * (1 + 1e-9), "condition 3"),
        ]
        if wts.P is not None:
            ell, rt = a.spec.robot.offset, _rate_term(scenario, a, c.k_f, c.beta)
            p_min = terminal_weight_min(q, r_v, r_w, c.k_f, ell, rk, rt)
            misses.append(((p_min - float(wts.P)) / p_min, "condition 4"))
        rate = agent_rate(scenario, a, c.k_f, c.beta)
        if rate.limited:  # condition 8, relative to Delta: a gain fails when kappa's chain does not fit
            misses.append((rate.miss(), "condition 8"))
        for m, w in misses:
            if m > worst:
                worst, what = m, f"{w} for agent {a.spec.id}"
    return float(worst), what


def terminal_scan(
    scenario: Scenario, agents: list[AgentTube], neighbours: list[list[int]]
) -> tuple[list[TerminalChoice], str | None]:
    """The terminal ingredients of every agent: for each gain of :func:`gain_grid` the radius fixed point;
    keep the passing choice with the smallest largest s(N) (within SCAN_TIE: the largest smallest beta, then
    the smallest gain). When none
    passes, the closest miss and a note that says so."""
    dt = float(scenario.dt)
    grid = gain_grid(dt, scenario.controller.terminal.gain)
    fixed = [min(lim for _, lim in fixed_limits(scenario, a)) for a in agents]
    passing: list[tuple[float, float, list[TerminalChoice]]] = []
    closest: tuple[float, str, list[TerminalChoice]] | None = None
    for k_f in grid:
        choices = terminal_fixed_point(scenario, agents, neighbours, float(k_f), fixed)
        miss, what = choice_miss(scenario, agents, choices)
        if miss <= 0:
            s_N = max(
                float(announced_margins(a, (c.eps_p, c.eps_theta))[-1]) for a, c in zip(agents, choices, strict=True)
            )
            passing.append((s_N, min(c.beta for c in choices), choices))
        elif closest is None or miss < closest[0]:
            closest = (miss, what, choices)
    if passing:
        s_best = min(s for s, _, _ in passing)
        tied = [(b, -k, c) for k, (s, b, c) in enumerate(passing) if s <= s_best + SCAN_TIE]
        return max(tied, key=lambda t: (t[0], t[1]))[2], None
    assert closest is not None
    if len(grid) == 1:
        return closest[2], None
    note = (
        f"auto terminal gain: no passing parameters for any of {len(grid)} gains k_f in "
        f"[{grid[0]:.4g}, {grid[-1]:.4g}] 1/s; the closest miss is k_f = {closest[2][0].k_f:.4g} 1/s "
        f"({closest[1]} by {closest[0]:.3g})"
    )
    return closest[2], note


#: the room of condition 5 is not used in the hold mode (condition 5h replaces it)
HOLD_ROOM = Room((("nothing: the hold mode has no goal room (condition 5h instead)", float("inf")),))


def beta_min(a: AgentTube, k_f: float, dt: float) -> float:
    """The smallest beta with rho_kappa(beta + d) (beta + d) <= beta (condition 2): the fixed point of
    b <- rho_kappa(b + d) (b + d) from b = 0 (increasing; ``inf`` when it does not converge)."""
    d, b = float(a.true_tube.d_p[-1]), 0.0
    for _ in range(BETA_MIN_ROUNDS):
        nb = contraction_at(a, k_f, b, dt) * (b + d)
        if not np.isfinite(nb) or nb > 1e6:
            return float("inf")
        if abs(nb - b) <= 1e-12 * max(1.0, nb):
            return float(nb)
        b = nb
    return float("inf")


def hold_scan(scenario: Scenario, agents: list[AgentTube]) -> tuple[list[TerminalChoice], str | None]:
    """Hold-mode terminal ingredients: for each gain of :func:`gain_grid`, beta_i = HOLD_ADMISSIBLE times the
    largest radius condition 3 admits (c_adm / k_f - d), or HOLD_FACTOR beta_min_i(k_f) when that is larger
    (capped by condition 3, and by condition 8's largest radius while that is at least HOLD_FACTOR beta_min)
    (``terminal.radius`` given: alpha - r_p(N)); keep the gain passing conditions 2-4 with
    the smallest hold disc max_i (beta_i + s_i(N)). When none passes, the closest miss and a note."""
    term, comp = scenario.controller.terminal, scenario.controller.compatibility
    dt = float(scenario.dt)
    grid = gain_grid(dt, term.gain)
    best: tuple[float, list[TerminalChoice]] | None = None
    closest: tuple[float, str, list[TerminalChoice]] | None = None
    # agents of one kind (same robot, tube and margins) get the same numbers: computed once per kind
    kinds = [_kind(a) for a in agents]
    firsts = {k: i for i, k in reversed(list(enumerate(kinds)))}  # each kind's first agent
    order = sorted(set(firsts.values()))
    reps = [agents[i] for i in order]
    which = [order.index(firsts[k]) for k in kinds]
    for k_f in grid:
        per_kind = []
        for a in reps:
            d = float(a.true_tube.d_p[-1])
            if term.radius is not None:
                b, src = float(term.radius) - a.r_p_N, "terminal.radius"
            else:
                cap = a.c_adm / float(k_f) - d
                b, src = HOLD_ADMISSIBLE * cap, "admissibility"
                # b >= HOLD_FACTOR beta_min when the increasing map g(x) = rho_kappa(x + d)(x + d) has g(x) <= x
                # at x = b / HOLD_FACTOR (the iteration from 0 then stays below x); else compute beta_min
                x = b / HOLD_FACTOR
                if not (x > 0 and contraction_at(a, float(k_f), x, dt) * (x + d) <= x):
                    low = HOLD_FACTOR * beta_min(a, float(k_f), dt)
                    if not b >= low:
                        b, src = (low, "hold") if low <= cap else (cap, "admissibility")
                # condition 8 (acceleration limits) caps the radius as in the strict scan, while the invariant
                # radius rule (HOLD_FACTOR beta_min) still holds there; below it condition 8 is reported failed
                rate = _rate_radius(scenario, a, float(k_f))
                if b > rate and rate >= HOLD_FACTOR * beta_min(a, float(k_f), dt):
                    b, src = rate, "rate limits"
            e = compatibility(comp, compatibility_min(a, float(k_f), b, dt))
            if comp.auto:  # the tail's speed (design.hold.tail_radius); given numbers win
                rb = a.spec.robot
                dv = None if rb.a_max is None else float(rb.a_max) * dt
                ldev = float(kappa_change(float(k_f), rb.offset, d, float(a.true_tube.d_theta[-1]), b + d)[0])
                tails = tail_radii(rb.v_max, float(k_f), b, d, dt, len(e[0]) - 1, dv, ldev)
                e = (np.maximum(e[0], tails), e[1])
            per_kind.append(TerminalChoice(float(k_f), b, e[0], e[1], src, float(k_f)))
        choices = [per_kind[w] for w in which]
        miss, what = choice_miss(scenario, reps, per_kind)
        if miss <= 0:
            size = max(
                c.beta + float(announced_margins(a, (c.eps_p, c.eps_theta))[-1])
                for a, c in zip(reps, per_kind, strict=True)
            )
            if best is None or size < best[0] - SCAN_TIE:
                best = (size, choices)
        elif closest is None or miss < closest[0]:
            closest = (miss, what, choices)
    if best is not None:
        return best[1], None
    assert closest is not None
    if len(grid) == 1:
        return closest[2], None
    note = (
        f"hold terminal gain: no passing parameters for any of {len(grid)} gains k_f in "
        f"[{grid[0]:.4g}, {grid[-1]:.4g}] 1/s; the closest miss is k_f = {closest[2][0].k_f:.4g} 1/s "
        f"({closest[1]} by {closest[0]:.3g})"
    )
    return closest[2], note


def _kind(a: AgentTube) -> tuple[object, ...]:
    """What the hold-mode numbers of agent ``a`` depend on (agents with equal keys get equal numbers)."""
    rb, tt = a.spec.robot, a.true_tube
    arrays = (tt.d_p, tt.d_theta, a.m, a.tube.r_p)
    return (
        a.model,
        a.rho,
        a.s_bar,
        a.c_adm,
        a.sigma,
        rb.offset,
        rb.v_max,
        rb.omega_max,
        rb.a_max,
        rb.alpha_max,
        *(tuple(x) for x in arrays),
    )


def derive_numbers(scenario: Scenario, method: str | None = None, mode: str | None = None) -> list[Derived]:
    """Every agent's :class:`AgentParams` with the numbers its §8 conditions are checked on, for the terminal
    ``mode`` ``strict`` or ``hold`` (default: the scenario's; ``auto`` is resolved by
    :func:`~drmpc.design.derive_params`, here it means strict)."""
    method = method or scenario.controller.method
    ctrl = scenario.controller
    mode = mode or ctrl.terminal.mode
    if mode not in ("strict", "hold"):
        mode = "strict"
    dt = float(scenario.dt)
    wts = ctrl.weights
    q, r_v, r_w = float(wts.Q), float(wts.R[0]), float(wts.R[1])
    agents = agent_tubes(scenario, method)
    neighbours = neighbour_graph(scenario)
    if mode == "hold":
        choices, note = hold_scan(scenario, agents)
    else:
        choices, note = terminal_scan(scenario, agents, neighbours)
    eps = [(c.eps_p, c.eps_theta) for c in choices]
    out = []
    for i, (a, c) in enumerate(zip(agents, choices, strict=True)):
        ag, ell = a.spec, a.spec.robot.offset
        e = np.asarray(compatibility_body_bound(c.eps_p, c.eps_theta, a.rho), float)
        e[0] = 0.0
        rk = contraction_at(a, c.k_f, c.beta, dt)
        rate_term = _rate_term(scenario, a, c.k_f, c.beta)
        p_min = terminal_weight_min(q, r_v, r_w, c.k_f, ell, rk, rate_term)
        rate = agent_rate(scenario, a, c.k_f, c.beta)
        params = AgentParams(
            id=ag.id,
            index=i,
            body=a.body,
            ell=ell,
            v_max=ag.robot.v_max,
            omega_max=ag.robot.omega_max,
            rho=a.rho,
            s_bar=a.s_bar,
            tube=a.tube,
            m=a.m,
            eps_p=c.eps_p,
            eps_theta=c.eps_theta,
            e=e,
            s=neighbour_margins(a.m, e),
            k_f=c.k_f,
            alpha=c.beta + a.r_p_N,
            beta=c.beta,
            strict=mode == "strict",
            q=q,
            r_v=r_v,
            r_w=r_w,
            p_f=float(wts.P) if wts.P is not None else p_min * (1.0 + 1e-9),
            goal=ag.goal_array,
            start=ag.start_array,
            sigma=a.sigma,
            model=a.model,
            mode=mode,
            delta=(float(rate.delta[0]), float(rate.delta[1])),
            junction=(float(rate.junction[0]), float(rate.junction[1])),
            r_dv=float(wts.rate[0]),
            r_dw=float(wts.rate[1]),
        )
        d, dth = candidate_deviation(a)
        lp, lt = compatibility_min(a, c.k_f, c.beta, dt)
        out.append(
            Derived(
                params=params,
                c_adm=a.c_adm,
                d=d,
                d_theta=dth,
                eps_p_min=lp,
                eps_theta_min=lt,
                rho_kappa=rk,
                stage_bound=terminal_stage_bound(q, r_v, r_w, c.k_f, ell, rate_term),
                p_min=p_min,
                room=goal_room(scenario, agents, eps, i, neighbours) if mode == "strict" else HOLD_ROOM,
                radius_from=c.radius_from,
                k_min=c.k_min,
                scan_note=note,
                rate=rate,
            )
        )
    return out
