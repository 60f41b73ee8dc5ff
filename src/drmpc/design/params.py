"""Deriving the controller's numbers from a scenario (docs/formulation.md §3–§5, §7–§8).

Tube and disc margins (with the inter-sample margin sigma), the shifted candidate's stage-wise deviation, the
stage-wise compatibility radii eps(k), the room around each goal, and the ``auto`` terminal ingredients: a
scan over the terminal gain k_f (a per-second floor, dt k_f <= 1) that, for each gain, finds the largest
radius conditions 3 and 5 allow (a fixed point, since eps(N) depends on the radius) and keeps the passing
choice with the smallest announced margin s(N). In the hold mode there is no goal room to fit: :func:`hold_scan`
picks, per gain, beta = HOLD_FACTOR times the smallest invariant radius (capped by condition 3) and keeps the
passing gain with the smallest hold disc beta + s(N). Every function here returns numbers;
:mod:`drmpc.design.conditions` judges them and writes the §8 report.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core import Polytope, euler_mismatch_bound, point_polygon_distance, speed_bound, stagewise
from ..scenario import AgentSpec, CompatibilitySpec, Scenario
from .rate import RateNumbers
from .terminal import AgentParams, terminal_contraction
from .tube import Tube, body_margins, compatibility_body_bound, intersample_margin, neighbour_margins, tube_radii

#: auto terminal gain: the scan's floor in s^-1 (a rate, independent of dt); the ceiling is 1 / dt
KF_MIN = 0.2
#: auto terminal gain: how many gains the scan tries between KF_MIN and 1 / dt (geometric grid)
KF_GRID = 40
#: auto terminal gain: choices whose largest s(N) is within this many metres of the smallest count as a tie
#: (the tie goes to the largest smallest beta)
SCAN_TIE = 1e-3
#: auto terminal radius uses this fraction of the geometric room of condition 5 (the rest is slack)
ROOM_FRACTION = 0.95
#: the radius fixed point stops after this many rounds or when no beta moves by more than FIXED_POINT_TOL
FIXED_POINT_ROUNDS = 30
FIXED_POINT_TOL = 1e-12
#: hold mode: beta is at least HOLD_FACTOR x beta_min(k_f), beta_min the smallest radius condition 2 admits
HOLD_FACTOR = 1.5
#: hold mode: beta = HOLD_ADMISSIBLE x the largest radius condition 3 admits (c_adm / k_f - d), when that is
#: above HOLD_FACTOR x beta_min. The tail of a hold-mode plan advances by at most eps_p(N) + dt k_f beta per step
#: (the compatibility row about the candidate's kappa step towards h_hat), so beta near the admissibility limit
#: moves it at about c_adm = min(v_max, ell omega_max); 1.5 beta_min alone crawled (0.06 m/s on a 0.3 m/s robot)
HOLD_ADMISSIBLE = 0.95
#: beta_min's fixed-point iteration stops after this many rounds (diverging: no invariant radius at that gain)
BETA_MIN_ROUNDS = 500


@dataclass(frozen=True)
class AgentTube:
    """Agent i's numbers that do not depend on the terminal ingredients."""

    spec: AgentSpec
    index: int
    body: Polytope
    rho: float  # largest distance of a body vertex from the head point
    s_bar: float  # largest head-point speed
    tube: Tube  # the tube the controller tightens with (zero for the nominal method)
    true_tube: Tube  # the disturbance's tube (the candidate's deviation, for the nominal method too)
    m: np.ndarray  # disc margins m(k), k = 0..N, including sigma
    c_adm: float  # min(v_max, ell omega_max): the speed the terminal controller may use (condition 3)
    sigma: float  # inter-sample margin (§5)
    model: str  # prediction model

    @property
    def r_p_N(self) -> float:
        return float(self.tube.r_p[-1])

    @property
    def R_m(self) -> float:
        """Radius of the body grown by the disc B(m(N)) around the head point: rho + m(N)."""
        return float(self.rho + self.m[-1])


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
    """The terminal ingredients chosen for one agent."""

    k_f: float
    beta: float
    eps_p: np.ndarray  # stage-wise compatibility radii, index 0 unused
    eps_theta: np.ndarray
    radius_from: str  # what set beta: "terminal.radius", "room" (condition 5), "admissibility" (condition 3) or
    # "acceleration limits" (condition 8)
    k_min: float  # the gain the auto radius was sized for (condition 3): the chosen k_f


@dataclass(frozen=True)
class Derived:
    """Agent i's parameters and the numbers the §8 conditions are evaluated on."""

    params: AgentParams
    c_adm: float
    d: float  # position deviation of the shifted candidate at step N-1
    d_theta: float  # its heading deviation
    eps_p_min: np.ndarray  # the stage-wise compatibility radii condition 1 asks for (index 0 unused)
    eps_theta_min: np.ndarray
    rho_kappa: float  # kappa's contraction factor on ||p - p_r|| <= beta + d (conditions 2 and 4)
    stage_bound: float  # q + k_f^2 max(r_v, r_w / ell^2): the stage cost along kappa per ||p - p_r||^2
    p_min: float  # the smallest P condition 4 admits
    room: Room  # for the final margins of every agent (what condition 5 is checked on)
    radius_from: str  # see TerminalChoice
    k_min: float
    scan_note: str | None = None  # what the auto gain scan found when nothing passed
    rate: RateNumbers | None = None  # condition 8's numbers (design.rate)

    @property
    def r_p_N(self) -> float:
        return float(self.params.tube.r_p[-1])

    @property
    def admissible_beta(self) -> float:
        """The largest beta condition 3 admits for the gain ``k_min``: c_adm / k_min - d."""
        return self.c_adm / self.k_min - self.d


def model_mismatch(scenario: Scenario, agent: AgentSpec) -> float:
    """Per-step position mismatch between the plant's integrator and the prediction model: 0 when they are the
    same (exact/exact, euler/euler), else the Euler-vs-arc bound omega_max s_bar dt^2 / 2 (RK4 integrates the
    arc, far closer than that bound)."""
    if scenario.plant.integrator == scenario.controller.model:
        return 0.0
    rb = agent.robot
    return euler_mismatch_bound(rb.v_max, rb.omega_max, rb.offset, float(scenario.dt))


def agent_tubes(scenario: Scenario, method: str) -> list[AgentTube]:
    """Tube, disc margins and body numbers of every agent; ``method`` ``nominal`` zeroes the tube (its sigma
    covers the motion between samples only, not the disturbance)."""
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
        sigma = 0.0
        if ctrl.intersample:
            w = (gp, gt) if method != "nominal" else (0.0, 0.0)
            sigma = intersample_margin(dt, sb, rho, rb.omega_max, *w)
        out.append(
            AgentTube(
                spec=ag,
                index=i,
                body=body,
                rho=rho,
                s_bar=sb,
                tube=tube,
                true_tube=true_tube,
                m=body_margins(tube, rho, sigma),
                c_adm=min(rb.v_max, rb.offset * rb.omega_max),
                sigma=sigma,
                model=ctrl.model,
            )
        )
    return out


def candidate_deviation(a: AgentTube) -> tuple[float, float]:
    """(d, d_theta): how far the shifted candidate deviates at step N-1 (the true disturbance tube)."""
    tt = a.true_tube
    return float(tt.d_p[-1]), float(tt.d_theta[-1])


def terminal_stage_need(
    d: float, d_theta: float, k_f: float, beta: float, dt: float, ell: float, model: str, omega_max: float
) -> tuple[float, float]:
    """(eps_p(N), eps_theta(N)) before the factor: the deviation of the candidate's kappa step at stage N.

    Heading: d_theta + dt (k_f/ell)(d + d_theta (beta + d)) (kappa's omega moves by at most the bracket).
    Position: Euler |1 - dt k_f| d; exact rho_kappa(beta + d) d + (dt k_f (beta + d) / 2) dt (k_f/ell)(...)
    (the held-input step's |S(a) - S(a')| <= |a - a'| / 2).
    """
    b = max(beta, 0.0)
    dw = (k_f / ell) * (d + d_theta * (b + d))
    rk = terminal_contraction(model, dt, k_f, ell, omega_max, b + d)
    p = rk * d + (dt * k_f * (b + d) / 2.0) * dt * dw if model == "exact" else rk * d
    return float(p), float(d_theta + dt * dw)


def compatibility_min(a: AgentTube, k_f: float, beta: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The stage-wise compatibility radii condition 1 asks for, index k = 0..N (index 0 unused, 0).

    Stage k < N: the shifted candidate's deviation (d_p(k), d_theta(k)); stage N: :func:`terminal_stage_need`.
    """
    tt = a.true_tube
    N = tt.N
    need_p, need_t = np.zeros(N + 1), np.zeros(N + 1)
    need_p[1:N], need_t[1:N] = tt.d_p[1:N], tt.d_theta[1:N]
    rb = a.spec.robot
    need_p[N], need_t[N] = terminal_stage_need(
        float(tt.d_p[-1]), float(tt.d_theta[-1]), k_f, beta, dt, rb.offset, a.model, rb.omega_max
    )
    return need_p, need_t


def compatibility(spec: CompatibilitySpec, need: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(eps_p(k), eps_theta(k)): ``factor`` times ``need`` when auto, else the scenario's numbers at every
    stage k >= 1 (index 0 is 0)."""
    if spec.auto:
        # the heading bound is the same at every stage, the kappa step's (the largest need): the proofs only
        # need eps(k) >= the candidate's deviation, and a bound as tight as gamma_theta at k < N keeps the
        # terminal controller's rollout from the measured state infeasible near the goal, which breaks
        # assumption A2 of the ISS argument (docs/theory.md; measured on paper: A2 failed on 63 % of the
        # solved steps with c gamma_theta, on none with this bound). The position bound stays stage-wise.
        eps_t = spec.factor * need[1]
        eps_t[1:] = float(np.max(eps_t[1:])) if len(eps_t) > 1 else 0.0
        return spec.factor * need[0], eps_t
    N = len(need[0]) - 1
    ep, et = stagewise(float(spec.position), N), stagewise(float(spec.heading), N)
    ep[0] = et[0] = 0.0
    return ep, et


def announced_margins(a: AgentTube, eps: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """s(k) of agent ``a`` for the compatibility radii ``eps``."""
    e = np.asarray(compatibility_body_bound(eps[0], eps[1], a.rho), float)
    return neighbour_margins(a.m, e)


def workspace_room(goal: np.ndarray, ws: tuple[float, float, float, float]) -> float:
    """Distance from the goal to the nearest workspace wall."""
    x0, x1, y0, y1 = ws
    return float(min(goal[0] - x0, x1 - goal[0], goal[1] - y0, y1 - goal[1]))


def fixed_limits(scenario: Scenario, a: AgentTube) -> list[tuple[str, float]]:
    """The limits of condition 5 that do not depend on the compatibility radii: walls and obstacles."""
    d_min = float(scenario.controller.d_min)
    goal = a.spec.goal_array
    limits = [("the workspace boundary", workspace_room(goal, scenario.workspace) - a.r_p_N)]
    for o in scenario.obstacles:
        limits.append((f"obstacle {o.id}", point_polygon_distance(goal, o.polytope) - a.R_m - d_min))
    return limits


def _pair_limit(scenario: Scenario, a: AgentTube, b: AgentTube, s_a: float, s_b: float) -> float:
    """beta_a = beta_b that the two goals' disc-grown terminal regions leave (condition 5), halved."""
    need = a.rho + b.rho + max(float(a.m[-1]) + s_b, float(b.m[-1]) + s_a)
    gap = float(np.linalg.norm(a.spec.goal_array - b.spec.goal_array))
    return (gap - need - float(scenario.controller.d_min)) / 2.0


def goal_room(
    scenario: Scenario,
    agents: list[AgentTube],
    eps: list[tuple[np.ndarray, np.ndarray]],
    i: int,
    neighbours: list[list[int]],
) -> Room:
    """The largest beta_i each wall, obstacle and neighbour's terminal region leaves (condition 5, disc
    growth), given the compatibility radii ``eps`` of every agent."""
    a = agents[i]
    limits = fixed_limits(scenario, a)
    s_N = [float(announced_margins(b, eps[j])[-1]) for j, b in enumerate(agents)]
    for j in neighbours[i]:
        limits.append(
            (f"the terminal region of agent {agents[j].spec.id}", _pair_limit(scenario, a, agents[j], s_N[i], s_N[j]))
        )
    return Room(tuple(limits))


def auto_radius(room: float, c_adm: float, k_min: float, d: float, by_rate: float = np.inf) -> tuple[float, str]:
    """beta = min(ROOM_FRACTION room, c_adm / k_min - d, by_rate) and which of them set it (``by_rate``: the
    largest beta condition 8 admits, design.rate.rate_radius)."""
    by_room, by_input = ROOM_FRACTION * room, c_adm / k_min - d
    b, what = (by_room, "room") if by_room <= by_input else (by_input, "admissibility")
    return (by_rate, "acceleration limits") if by_rate < b else (b, what)


def gain_grid(dt: float, gain: float | None = None) -> np.ndarray:
    """The terminal gains the auto scan tries: ``gain`` when given, else KF_GRID gains from
    min(KF_MIN, 1/dt) to 1/dt (geometric, both ends included; dt k_f <= 1)."""
    if gain is not None:
        return np.array([float(gain)])
    hi = 1.0 / dt
    lo = min(KF_MIN, hi)
    return np.array([hi]) if lo == hi else np.geomspace(lo, hi, KF_GRID)


def terminal_stage_bound(q: float, r_v: float, r_w: float, k_f: float, ell: float, rate: float = 0.0) -> float:
    """q + k_f^2 max(r_v, r_w / ell^2) (+ ``rate``, the rate cost of a kappa step, design.rate): the stage cost
    along kappa per unit ||p - p_r||^2 (condition 4)."""
    return q + k_f**2 * max(r_v, r_w / ell**2) + rate


def terminal_weight_min(
    q: float, r_v: float, r_w: float, k_f: float, ell: float, rho_kappa: float, rate: float = 0.0
) -> float:
    """The smallest P with P (1 - rho_kappa^2) >= the stage bound (condition 4)."""
    return terminal_stage_bound(q, r_v, r_w, k_f, ell, rate) / max(1.0 - rho_kappa**2, 1e-300)


def contraction_at(a: AgentTube, k_f: float, beta: float, dt: float) -> float:
    """rho_kappa(beta + d) of agent ``a``: kappa's contraction on the disc the candidate's last stage lies in."""
    d = float(a.true_tube.d_p[-1])
    rb = a.spec.robot
    return terminal_contraction(a.model, dt, k_f, rb.offset, rb.omega_max, max(beta, 0.0) + d)


def pair_rooms(
    scenario: Scenario, agents: list[AgentTube], neighbours: list[list[int]]
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per agent: the neighbours' indices and the goal gaps to them (what :func:`_pair_limit` needs)."""
    goals = np.array([a.spec.goal_array for a in agents])
    out = []
    for i in range(len(agents)):
        idx = np.asarray(neighbours[i], dtype=int)
        out.append((idx, np.linalg.norm(goals[idx] - goals[i], axis=1) if len(idx) else np.zeros(0)))
    return out
