"""Deriving the controller's numbers from a scenario (docs/formulation.md §4, §7–§8).

Tube and margins, the shifted candidate's deviation, the compatibility bound, the room around each goal and
the terminal fixed point that chooses the ``auto`` gain k_f, radius, compatibility bound eps and weight P.
Every function here returns numbers; :mod:`drmpc.design.conditions` judges them and writes the §8 report.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core import Polytope, euler_mismatch_bound, point_polygon_distance, speed_bound
from ..scenario import AgentSpec, CompatibilitySpec, Scenario, neighbour_graph
from .terminal import AgentParams
from .tube import Tube, body_margins, compatibility_body_bound, grown_radius, neighbour_margins, tube_radii

#: auto terminal gain: the smallest with dt * k_f >= KF_MIN_DT (at least a 25 % contraction per step) that
#: passes condition 2; the auto radius is then the largest condition 3 admits for it (and the room allows)
KF_MIN_DT = 0.25
#: auto terminal radius uses this fraction of the geometric room of condition 5 (the rest is slack)
ROOM_FRACTION = 0.95
#: the terminal fixed point stops after this many rounds or when no beta or k_f moves by more than FIXED_POINT_TOL
FIXED_POINT_ROUNDS = 30
FIXED_POINT_TOL = 1e-12


@dataclass(frozen=True)
class AgentTube:
    """Agent i's numbers that do not depend on the terminal ingredients."""

    spec: AgentSpec
    index: int
    body: Polytope
    rho: float  # body radius
    s_bar: float  # speed bound of every body point
    tube: Tube  # the tube the controller tightens with (zero for the nominal method)
    true_tube: Tube  # the disturbance's tube (the candidate's deviation, for the nominal method too)
    m: np.ndarray  # body margins m(k), k = 0..N
    c_adm: float  # min(v_max, ell omega_max): the speed the terminal controller may use (condition 3)
    R_m: float  # radius of the body grown by m(N)

    @property
    def r_p_N(self) -> float:
        return float(self.tube.r_p[-1])


@dataclass(frozen=True)
class Room:
    """The largest beta each thing near the goal admits under condition 5, as (what, limit) pairs."""

    limits: tuple[tuple[str, float], ...]

    @property
    def value(self) -> float:
        return min(lim for _, lim in self.limits)

    @property
    def tightest(self) -> str:
        return min(self.limits, key=lambda kv: kv[1])[0]


@dataclass(frozen=True)
class TerminalChoice:
    """The terminal fixed point's outcome for one agent."""

    k_f: float
    beta: float
    eps_p: float
    eps_theta: float
    radius_from: str  # what set beta: "terminal.radius", "room" (condition 5) or "admissibility" (condition 3)
    k_min: float  # the gain the auto radius was sized for (condition 3)


@dataclass(frozen=True)
class Derived:
    """Agent i's parameters and the numbers the §8 conditions are evaluated on."""

    params: AgentParams
    c_adm: float
    d: float  # position deviation of the shifted candidate at step N-1
    d_theta: float  # its heading deviation
    eps_p_min: float  # the compatibility bound condition 1 asks for
    eps_theta_min: float
    stage_bound: float  # q + k_f^2 max(r_v, r_w / ell^2): the stage cost along kappa per ||p - p_r||^2
    p_min: float  # the smallest P condition 4 admits
    room: Room  # for the final eps of every agent (what condition 5 is checked on)
    radius_from: str  # see TerminalChoice
    k_min: float

    @property
    def r_p_N(self) -> float:
        return float(self.params.tube.r_p[-1])

    @property
    def admissible_beta(self) -> float:
        """The largest beta condition 3 admits for the gain ``k_min``: c_adm / k_min - d."""
        return self.c_adm / self.k_min - self.d


def model_mismatch(scenario: Scenario, agent: AgentSpec) -> float:
    """Per-step position mismatch between the plant's integrator and the Euler model (0 for Euler)."""
    rb = agent.robot
    if scenario.plant.integrator != "rk4":
        return 0.0
    return euler_mismatch_bound(rb.v_max, rb.omega_max, rb.offset, float(scenario.dt))


def agent_tubes(scenario: Scenario, method: str) -> list[AgentTube]:
    """Tube, margins and body numbers of every agent; ``method`` ``nominal`` zeroes the tube and margins."""
    ctrl = scenario.controller
    dt, N = float(scenario.dt), int(scenario.horizon)
    gp, gt = float(scenario.disturbance.position), float(scenario.disturbance.heading)
    tube_kind = ctrl.tube if method != "nominal" else "none"
    out = []
    for i, ag in enumerate(scenario.agents):
        rb = ag.robot
        sb = speed_bound(rb.v_max, rb.omega_max, rb.offset)
        true_tube = tube_radii(N, gp, gt, dt, sb, ctrl.tube if ctrl.tube != "none" else "componentwise")
        tube = tube_radii(N, gp, gt, dt, sb, tube_kind)
        body = ag.body
        rho = body.radius()
        m = body_margins(tube, rho)
        out.append(
            AgentTube(
                spec=ag,
                index=i,
                body=body,
                rho=rho,
                s_bar=sb,
                tube=tube,
                true_tube=true_tube,
                m=m,
                c_adm=min(rb.v_max, rb.offset * rb.omega_max),
                R_m=grown_radius(body, float(m[N])),
            )
        )
    return out


def candidate_deviation(a: AgentTube) -> tuple[float, float]:
    """(d, d_theta): how far the shifted candidate deviates at step N-1 (the true disturbance tube)."""
    tt = a.true_tube
    return float(tt.d_p[-1]), float(tt.d_theta[-1])


def compatibility_min(d: float, d_theta: float, k_f: float, beta: float, dt: float, ell: float) -> tuple[float, float]:
    """The compatibility bound condition 1 asks for: (d, d_theta + dt (k_f/ell)(d + d_theta (beta + d)))."""
    beta = max(beta, 0.0)
    return d, d_theta + dt * (k_f / ell) * (d + d_theta * (beta + d))


def compatibility(spec: CompatibilitySpec, bound: tuple[float, float]) -> tuple[float, float]:
    """(eps_p, eps_theta): ``factor`` times ``bound`` when auto, else the scenario's numbers."""
    if spec.auto:
        return spec.factor * bound[0], spec.factor * bound[1]
    return float(spec.position), float(spec.heading)


def workspace_room(goal: np.ndarray, ws: tuple[float, float, float, float]) -> float:
    """Distance from the goal to the nearest workspace wall."""
    x0, x1, y0, y1 = ws
    return float(min(goal[0] - x0, x1 - goal[0], goal[1] - y0, y1 - goal[1]))


def goal_room(
    scenario: Scenario,
    agents: list[AgentTube],
    eps: list[tuple[float, float]],
    i: int,
    neighbours: list[list[int]],
) -> Room:
    """The largest beta_i each wall, obstacle and neighbour's terminal region leaves (condition 5), given the
    compatibility bound ``eps`` of every agent."""
    a = agents[i]
    N = a.tube.N
    d_min = float(scenario.controller.d_min)
    goal = a.spec.goal_array
    limits = [("the workspace boundary", workspace_room(goal, scenario.workspace) - a.r_p_N)]
    for o in scenario.obstacles:
        limits.append((f"obstacle {o.id}", point_polygon_distance(goal, o.polytope) - a.R_m - d_min))
    e_i = compatibility_body_bound(eps[i][0], eps[i][1], a.rho)
    s_iN = float(a.m[N] + N * e_i)
    for j in neighbours[i]:
        b = agents[j]
        e_j = compatibility_body_bound(eps[j][0], eps[j][1], b.rho)
        s_jN = float(b.m[N] + N * e_j)
        need = max(a.R_m + grown_radius(b.body, s_jN), b.R_m + grown_radius(a.body, s_iN))
        gap = float(np.linalg.norm(goal - b.spec.goal_array))
        limits.append((f"the terminal region of agent {b.spec.id}", (gap - need - d_min) / 2.0))
    return Room(tuple(limits))


def auto_radius(room: float, c_adm: float, k_min: float, d: float) -> tuple[float, str]:
    """beta = min(ROOM_FRACTION room, c_adm / k_min - d) and which of the two set it."""
    by_room, by_input = ROOM_FRACTION * room, c_adm / k_min - d
    return (by_room, "room") if by_room <= by_input else (by_input, "admissibility")


def auto_gain(d: float, beta: float, dt: float) -> float:
    """The smallest gain that keeps the terminal set invariant (condition 2) and contracts by at least
    KF_MIN_DT per step, at most 1/dt: a smaller gain means a smaller heading compatibility bound (condition 1),
    hence smaller announced margins; condition 3 caps it from above."""
    k2 = d / (dt * (beta + d)) if beta > 0 else 1.0 / dt
    return min(max(KF_MIN_DT / dt, k2), 1.0 / dt)


def terminal_stage_bound(q: float, r_v: float, r_w: float, k_f: float, ell: float) -> float:
    """q + k_f^2 max(r_v, r_w / ell^2): the stage cost along kappa per unit ||p - p_r||^2 (condition 4)."""
    return q + k_f**2 * max(r_v, r_w / ell**2)


def terminal_weight_min(q: float, r_v: float, r_w: float, k_f: float, dt: float, ell: float) -> float:
    """The smallest P with P (1 - (1 - dt k_f)^2) >= the stage bound (condition 4)."""
    a = dt * k_f
    return terminal_stage_bound(q, r_v, r_w, k_f, ell) / max(1.0 - (1.0 - a) ** 2, 1e-300)


def terminal_fixed_point(
    scenario: Scenario, agents: list[AgentTube], neighbours: list[list[int]]
) -> list[TerminalChoice]:
    """(eps, k_f, beta) of every agent: eps depends on k_f and beta (condition 1), beta on everybody's eps
    (condition 5) and k_f on beta (condition 2); iterated until nothing moves."""
    ctrl = scenario.controller
    term, comp = ctrl.terminal, ctrl.compatibility
    dt = float(scenario.dt)
    dev = [candidate_deviation(a) for a in agents]
    k_min = term.gain if term.gain is not None else KF_MIN_DT / dt
    k_f = [term.gain if term.gain is not None else 1.0 / dt for _ in agents]
    beta = [0.0 for _ in agents]
    source = ["terminal.radius" if term.radius is not None else "room" for _ in agents]

    def all_eps() -> list[tuple[float, float]]:
        return [
            compatibility(comp, compatibility_min(d, dth, kf, b, dt, a.spec.robot.offset))
            for a, (d, dth), kf, b in zip(agents, dev, k_f, beta, strict=True)
        ]

    for _ in range(FIXED_POINT_ROUNDS):
        eps = all_eps()
        changed = 0.0
        for i, a in enumerate(agents):
            d = dev[i][0]
            if term.radius is not None:
                b = float(term.radius) - a.r_p_N
            else:
                b, source[i] = auto_radius(goal_room(scenario, agents, eps, i, neighbours).value, a.c_adm, k_min, d)
            kf = float(term.gain) if term.gain is not None else auto_gain(d, b, dt)
            changed = max(changed, abs(b - beta[i]), abs(kf - k_f[i]))
            beta[i], k_f[i] = b, kf
        if changed < FIXED_POINT_TOL:
            break
    eps = all_eps()
    return [
        TerminalChoice(k_f=kf, beta=b, eps_p=e[0], eps_theta=e[1], radius_from=src, k_min=k_min)
        for kf, b, e, src in zip(k_f, beta, eps, source, strict=True)
    ]


def derive_numbers(scenario: Scenario, method: str | None = None) -> list[Derived]:
    """Every agent's :class:`AgentParams` with the numbers its §8 conditions are checked on."""
    method = method or scenario.controller.method
    ctrl = scenario.controller
    dt = float(scenario.dt)
    wts = ctrl.weights
    q, r_v, r_w = float(wts.Q), float(wts.R[0]), float(wts.R[1])
    agents = agent_tubes(scenario, method)
    neighbours = neighbour_graph(scenario)
    choices = terminal_fixed_point(scenario, agents, neighbours)
    eps = [(c.eps_p, c.eps_theta) for c in choices]
    out = []
    for i, (a, c) in enumerate(zip(agents, choices, strict=True)):
        ag, ell = a.spec, a.spec.robot.offset
        e = compatibility_body_bound(c.eps_p, c.eps_theta, a.rho)
        p_min = terminal_weight_min(q, r_v, r_w, c.k_f, dt, ell)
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
            strict=ctrl.terminal.mode == "strict",
            q=q,
            r_v=r_v,
            r_w=r_w,
            p_f=float(wts.P) if wts.P is not None else p_min * (1.0 + 1e-9),
            goal=ag.goal_array,
            start=ag.start_array,
        )
        d, dth = candidate_deviation(a)
        lp, lt = compatibility_min(d, dth, c.k_f, c.beta, dt, ell)
        out.append(
            Derived(
                params=params,
                c_adm=a.c_adm,
                d=d,
                d_theta=dth,
                eps_p_min=lp,
                eps_theta_min=lt,
                stage_bound=terminal_stage_bound(q, r_v, r_w, c.k_f, ell),
                p_min=p_min,
                room=goal_room(scenario, agents, eps, i, neighbours),
                radius_from=c.radius_from,
                k_min=c.k_min,
            )
        )
    return out
