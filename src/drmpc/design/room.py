"""What condition 5 (docs/formulation.md §8) asks of the scene, in the scene's terms: for every wall, obstacle and
neighbour's goal that leaves an agent's terminal region too little room, the distance now and the distance
needed with the margins the controller would use, so that the report says what to move and by how much.

Condition 5 passes for agent i when beta_i <= room_i (formulation §8, "Room of condition 5"), i.e. when

* every wall is at least r_p(N) + beta_i from the goal p_ri;
* every obstacle is at least rho_i + m_i(N) + d_min + beta_i from it;
* every neighbour's goal is at least rho_i + rho_j + max(m_i(N) + s_j(N), m_j(N) + s_i(N)) + d_min + 2 beta_i
  away (both agents' conditions: 2 max(beta_i, beta_j)).

With ``terminal.radius`` given, beta and the margins are the derived ones. With the automatic radius
(beta = ROOM_FRACTION room, which is empty when the room is), the distances are sized for a radius that
conditions 2 and 3 accept: beta_i = SIZING_FACTOR times the smallest radius condition 2 admits (beta_min),
at the terminal gain of the grid that needs the least (the margins s(N) are evaluated at that radius), and
divided by ROOM_FRACTION. Following the numbers gives a room in which the radius fixed point stays at or
above that beta (the room is a decreasing function of the radii), so conditions 2, 3 and 5 pass at that gain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..core import free_width, point_polygon_distance, points_polygon_distances
from ..scenario import Scenario, neighbour_graph
from .hold import hold_distance, obstacle_clearance
from .params import (
    BETA_MIN_ROUNDS,
    ROOM_FRACTION,
    AgentTube,
    Derived,
    agent_tubes,
    announced_margins,
    compatibility,
    compatibility_min,
    contraction_at,
    gain_grid,
)
from .rate import rate_radius
from .scan import agent_rate
from .terminal import AgentParams

#: the distances are sized for this multiple of the smallest radius condition 2 admits (slack for rounding)
SIZING_FACTOR = 1.5
#: how many limits one report line names (the rest are counted)
SHOWN = 4


def up(x: float, step: float = 1e-3) -> float:
    """``x`` rounded up to a multiple of ``step`` (a needed distance is never printed below what it is)."""
    return math.ceil(x / step - 1e-9) * step


@dataclass(frozen=True)
class RoomNeed:
    """One wall, obstacle or neighbour's goal that leaves agent ``agent``'s terminal region too little room."""

    agent: str
    kind: str  # "wall", "obstacle" or "pair"
    other: str  # the wall ("x = 6"), the obstacle's id or the other agent's id
    now: float  # the distance now (goal to wall / obstacle / other goal) [m]
    need: float  # the distance condition 5 needs with these margins [m]
    parts: str  # what the needed distance is made of

    @property
    def short(self) -> float:
        return self.need - self.now

    def text(self) -> str:
        need = f"{up(self.need):.3f}".rstrip("0").rstrip(".")
        if self.kind == "pair":
            return (
                f"goals of `{self.agent}` and `{self.other}` are {self.now:.3g} m apart; with these margins they need "
                f">= {need} m ({self.parts})"
            )
        where = f"obstacle `{self.other}`" if self.kind == "obstacle" else f"the wall {self.other}"
        return f"goal of `{self.agent}` is {self.now:.3g} m from {where}; it needs >= {need} m ({self.parts})"


@dataclass(frozen=True)
class Sizing:
    """The radii and margins the needed distances are computed with."""

    k_f: float
    beta: tuple[float, ...]  # per agent
    s_N: tuple[float, ...]
    m_N: tuple[float, ...]
    rho: tuple[float, ...]
    r_p_N: tuple[float, ...]
    fraction: float  # ROOM_FRACTION for the automatic radius, 1 with terminal.radius
    given: bool  # terminal.radius given: the derived numbers
    ids: tuple[str, ...] = ()  # the agents, in the order of the tuples above
    floor: tuple[float, ...] = ()  # terminal.radius given: SIZING_FACTOR x the smallest radius condition 2 admits

    def describe(self) -> str:
        if self.given:
            return "with the derived radii and margins"
        b = sorted(set(round(v, 4) for v in self.beta))
        return (
            f"sized for k_f = {self.k_f:.4g} 1/s and beta = {', '.join(f'{v:.4g}' for v in b)} m "
            f"({SIZING_FACTOR:g} x the smallest radius condition 2 admits), the automatic radius taking "
            f"{ROOM_FRACTION:.0%} of the room"
        )


def _walls(goal: np.ndarray, ws: tuple[float, float, float, float]) -> list[tuple[str, float]]:
    x0, x1, y0, y1 = (float(v) for v in ws)
    return [
        (f"x = {x0:g}", float(goal[0] - x0)),
        (f"x = {x1:g}", float(x1 - goal[0])),
        (f"y = {y0:g}", float(goal[1] - y0)),
        (f"y = {y1:g}", float(y1 - goal[1])),
    ]


@dataclass(frozen=True)
class Scene:
    """The distances condition 5 compares, which do not depend on the radii: goal to walls, obstacles, goals."""

    ids: tuple[str, ...]
    walls: tuple[tuple[tuple[str, float], ...], ...]  # per agent: (wall, distance)
    obstacles: tuple[tuple[tuple[str, float], ...], ...]  # per agent: (obstacle id, distance)
    pairs: tuple[tuple[tuple[int, float], ...], ...]  # per agent: (neighbour index, goal distance)
    d_min: float


def scene(scenario: Scenario, neighbours: list[list[int]]) -> Scene:
    goals = [ag.goal_array for ag in scenario.agents]
    polys = [(o.id, o.polytope) for o in scenario.obstacles]
    return Scene(
        ids=tuple(ag.id for ag in scenario.agents),
        walls=tuple(tuple(_walls(g, scenario.workspace)) for g in goals),
        obstacles=tuple(tuple((oid, float(point_polygon_distance(g, P))) for oid, P in polys) for g in goals),
        pairs=tuple(
            tuple((j, float(np.linalg.norm(g - goals[j]))) for j in neighbours[i]) for i, g in enumerate(goals)
        ),
        d_min=float(scenario.controller.d_min),
    )


def _needs(sc: Scene, sz: Sizing, failing_only: bool = False) -> list[RoomNeed]:
    """Every limit of every agent with its distance now and needed (only those short of it: ``failing_only``)."""
    f, d_min, ids = sz.fraction, sc.d_min, sc.ids
    out = []
    for i in range(len(ids)):
        b = sz.beta[i] / f
        need = sz.r_p_N[i] + b
        for name, now in sc.walls[i]:
            if not failing_only or now < need:
                out.append(RoomNeed(ids[i], "wall", name, now, need, f"r_p(N) {sz.r_p_N[i]:.3g} + beta {b:.3g}"))
        need = sz.rho[i] + sz.m_N[i] + d_min + b
        for oid, now in sc.obstacles[i]:
            if not failing_only or now < need:
                parts = f"rho {sz.rho[i]:.3g} + m(N) {sz.m_N[i]:.3g} + d_min {d_min:g} + beta {b:.3g}"
                out.append(RoomNeed(ids[i], "obstacle", oid, now, need, parts))
        for j, now in sc.pairs[i]:
            cross = max(sz.m_N[i] + sz.s_N[j], sz.m_N[j] + sz.s_N[i])
            bb = max(sz.beta[i], sz.beta[j]) / f
            need = sz.rho[i] + sz.rho[j] + cross + d_min + 2 * bb
            if failing_only and now >= need:
                continue
            parts = (
                f"bodies rho {sz.rho[i]:.3g} + {sz.rho[j]:.3g}, margins max(m_i(N) + s_j(N), m_j(N) + s_i(N)) = "
                f"{cross:.3g}, d_min {d_min:g}, terminal radii 2 x {bb:.3g}; s(N) = {sz.s_N[i]:.3g}"
                + (" each" if abs(sz.s_N[i] - sz.s_N[j]) < 5e-4 else f", {sz.s_N[j]:.3g}")
            )
            out.append(RoomNeed(ids[i], "pair", ids[j], now, need, parts))
    return out


def smallest_radius(a: AgentTube, k_f: float, dt: float, rtol: float = 1e-5) -> float:
    """beta_min of :func:`~drmpc.design.scan.beta_min` (the smallest beta condition 2 admits), to the relative
    tolerance ``rtol`` (enough to size a distance for SIZING_FACTOR times it); ``inf`` when it diverges."""
    d, b = float(a.true_tube.d_p[-1]), 0.0
    for _ in range(BETA_MIN_ROUNDS):
        nb = contraction_at(a, k_f, b, dt) * (b + d)
        if not np.isfinite(nb) or nb > 1e6:
            return float("inf")
        if abs(nb - b) <= rtol * max(nb, 1e-9):
            return float(nb)
        b = nb
    return float("inf")


def _given_sizing(scenario: Scenario, method: str, derived: list[Derived]) -> Sizing:
    ps = [x.params for x in derived]
    dt = float(scenario.dt)
    tubes = agent_tubes(scenario, method)
    floor = tuple(SIZING_FACTOR * smallest_radius(a, float(p.k_f), dt) for a, p in zip(tubes, ps, strict=True))
    return Sizing(
        k_f=float(ps[0].k_f) if ps else 0.0,
        beta=tuple(float(p.beta) for p in ps),
        s_N=tuple(float(p.s[-1]) for p in ps),
        m_N=tuple(float(p.m[-1]) for p in ps),
        rho=tuple(float(p.rho) for p in ps),
        r_p_N=tuple(float(x.r_p_N) for x in derived),
        fraction=1.0,
        given=True,
        ids=tuple(p.id for p in ps),
        floor=floor,
    )


def _auto_sizing(scenario: Scenario, method: str, sc: Scene) -> Sizing | None:
    """The gain of the grid whose workable radii need the fewest limits moved, then the least total moving;
    ``None`` when no gain has a radius that conditions 2, 3 (and 8) accept."""
    dt = float(scenario.dt)
    comp = scenario.controller.compatibility
    agents = agent_tubes(scenario, method)
    best: tuple[tuple[int, float], Sizing] | None = None
    cache: dict[tuple[object, ...], tuple[float, float] | None] = {}
    for k in (float(v) for v in gain_grid(dt, scenario.controller.terminal.gain)):
        betas, s_N = [], []
        for a in agents:
            rb = a.spec.robot
            d = float(a.true_tube.d_p[-1])
            key = (k, a.model, d, float(a.true_tube.d_theta[-1]), a.rho, rb.offset, rb.omega_max, a.c_adm,
                   tuple(a.m), rb.a_max, rb.alpha_max)  # fmt: skip
            if key not in cache:
                lo = smallest_radius(a, k, dt)
                cap = a.c_adm / k - d
                bt = min(SIZING_FACTOR * lo, (lo + cap) / 2.0)
                ok = np.isfinite(lo) and lo < cap and agent_rate(scenario, a, k, bt).miss() <= 0
                if ok:
                    e = compatibility(comp, compatibility_min(a, k, bt, dt))
                    cache[key] = (bt, float(announced_margins(a, e)[-1]))
                else:
                    cache[key] = None
            got = cache[key]
            if got is None:
                break
            betas.append(got[0])
            s_N.append(got[1])
        else:
            sz = Sizing(
                k_f=k,
                beta=tuple(betas),
                s_N=tuple(s_N),
                m_N=tuple(float(a.m[-1]) for a in agents),
                rho=tuple(float(a.rho) for a in agents),
                r_p_N=tuple(float(a.r_p_N) for a in agents),
                fraction=ROOM_FRACTION,
                given=False,
                ids=tuple(a.spec.id for a in agents),
            )
            short = [n.short for n in _needs(sc, sz, failing_only=True)]
            score = (len(short), float(sum(short)))  # fewest things to move, then the least moving
            if best is None or score < best[0]:
                best = (score, sz)
    return None if best is None else best[1]


def room_needs(scenario: Scenario, method: str, derived: list[Derived]) -> tuple[list[RoomNeed], Sizing | None]:
    """The limits of condition 5 that fail (distance now below the distance needed), largest shortfall first,
    and the sizing they were computed with (``None``: no terminal gain admits a radius; nothing to list)."""
    sc = scene(scenario, neighbour_graph(scenario))
    if scenario.controller.terminal.radius is not None:
        sz: Sizing | None = _given_sizing(scenario, method, derived)
    else:
        sz = _auto_sizing(scenario, method, sc)
    if sz is None:
        return [], None
    bad = _needs(sc, sz, failing_only=True)
    bad.sort(key=lambda n: -n.short)
    return bad, sz


def needs_text(needs: list[RoomNeed], agent: str | None = None, shown: int = SHOWN) -> str:
    """The limits concerning ``agent`` (all when None), at most ``shown`` of them, and how many more."""
    mine = [n for n in needs if agent is None or n.agent == agent]
    text = "; ".join(n.text() for n in mine[:shown])
    if len(mine) > shown:
        text += f"; and {len(mine) - shown} more"
    return text


def radius_advice(scenario: Scenario, method: str, x: Derived) -> str:
    """What gives agent ``x`` a terminal radius conditions 2 and 3 accept when what sized it (``radius_from``:
    the acceleration limits, ``terminal.radius`` or condition 3) leaves too little: the number to give, sized
    like :func:`room_needs` for SIZING_FACTOR times the smallest radius condition 2 admits at its gain.
    ``""`` when there is nothing to size (a room limit: :func:`room_needs` says what to move)."""
    p = x.params
    i = next(k for k, ag in enumerate(scenario.agents) if ag.id == p.id)
    a = agent_tubes(scenario, method)[i]
    dt, k = float(scenario.dt), float(p.k_f)
    lo = smallest_radius(a, k, dt)
    if not np.isfinite(lo):
        return ""
    bt = SIZING_FACTOR * lo
    sized = (
        f"sized for beta = {bt:.4g} m at k_f = {k:.4g} 1/s, {SIZING_FACTOR:g} x the smallest radius condition 2 admits"
    )
    if x.radius_from == "terminal.radius":
        return f"give terminal.radius >= r_p(N) + beta = {up(x.r_p_N + bt):.4g} m ({sized}), or leave it auto"
    if x.radius_from == "acceleration limits":
        r = agent_rate(scenario, a, k, bt)
        need = (r.chain + r.dev) / dt
        asks = [
            f"{name} >= {up(float(need[c]), 1e-3):.4g} {unit}"
            for c, (name, unit) in enumerate((("a_max", "m/s^2"), ("alpha_max", "rad/s^2")))
            if np.isfinite(r.delta[c]) and r.chain[c] + r.dev[c] > r.delta[c]
        ]
        gain = "" if scenario.controller.terminal.gain is None else ", or leave controller.terminal.gain auto"
        return f"raise the acceleration limits: {', '.join(asks)} ({sized}){gain}" if asks else ""
    if x.radius_from == "admissibility":
        need = up(k * (bt + x.d))
        rb = a.spec.robot
        asks = ([f"v_max >= {need:.4g} m/s"] if rb.v_max < need else []) + (
            [f"omega_max >= {up(need / rb.offset):.4g} rad/s"] if rb.offset * rb.omega_max < need else []
        )
        return (
            f"the terminal controller needs min(v_max, ell omega_max) >= k_f (beta + d) = {need:.4g} m/s "
            f"({sized}): raise {' and '.join(asks)}"
            + ("" if scenario.controller.terminal.gain is None else ", or leave controller.terminal.gain auto")
        )
    return ""


def advise(
    conditions: list, scenario: Scenario, method: str, x: Derived, needs: tuple[list[RoomNeed], Sizing | None] | None,
    cid: str,
) -> None:  # fmt: skip
    """Add what to change to agent ``x``'s failing line ``cid`` (the condition that explains its failures: for an
    empty terminal set the one that sized its radius, else condition 2 when the radius is too small for it). A
    radius sized by the room says what to move (condition 5's line does when the set is empty)."""
    if x.radius_from == "room":
        if x.params.terminal_empty or needs is None:
            return
        text = needs_text([n for n in needs[0] if n.agent == x.params.id])
        advice = f"the room around the goal is too small for this radius. Move: {text}" if text else ""
    else:
        advice = radius_advice(scenario, method, x)
    if not advice:
        return
    for k in range(len(conditions) - 1, -1, -1):
        c = conditions[k]
        if c.agent == x.params.id and c.id == cid and not c.passed:
            conditions[k] = replace(c, detail=f"{c.detail}; {advice}")
            return


def rate_fix(x: Derived, dt: float, scenario: Scenario | None) -> str:
    """Condition 8's advice besides higher limits: a lower gain (strict mode); in the hold mode, whose automatic
    beta ~ c_adm / k_f grows as the gain falls (and whose radius, when given, is the direct fix), the range of
    terminal.radius conditions 2 and 8 admit at this gain (design.rate.rate_radius)."""
    p = x.params
    if p.strict or scenario is None:
        return "lower the terminal gain (controller.terminal.gain)"
    lim = [float(v) / dt if np.isfinite(v) else None for v in p.delta]
    w = scenario.disturbance
    b = rate_radius(a_max=lim[0], alpha_max=lim[1], dt=dt, k_f=p.k_f, ell=p.ell, omega_max=p.omega_max, d=x.d,
                    d_theta=x.d_theta, gamma_p=float(w.position), gamma_theta=float(w.heading))  # fmt: skip
    lo = up(x.r_p_N + SIZING_FACTOR * smallest_radius(agent_tubes(scenario, scenario.controller.method)[p.index],
                                                      p.k_f, dt))  # fmt: skip
    hi = math.floor((x.r_p_N + b) * 1e3) / 1e3
    if not (b > 0 and lo <= hi):
        return "lower the terminal gain (controller.terminal.gain); no terminal radius passes at this gain"
    radius = (
        f"give a smaller terminal radius, controller.terminal.radius in [{lo:.4g}, {hi:.4g}] m (conditions 2 and 8 "
        "at this gain; the smaller, the smaller the hold discs of 5h"
    )
    if scenario.controller.terminal.radius is not None:  # a given radius: a lower gain shortens kappa's chain too
        return radius + "), or lower the terminal gain (controller.terminal.gain)"
    return radius + "; in the hold mode the automatic beta grows as the gain falls, so a lower gain does not help)"


def hold_start_fix(
    p: AgentParams, slack: float, what: str, scenario: Scenario, params: list[AgentParams] | None = None
) -> str:
    """Condition 5h's advice besides moving the start: every hold distance grows with beta = alpha - r_p(N), the
    walls' and obstacles' one for one (R_obs and the hold box do not depend on the gain), a pair's by both radii,
    so a terminal.radius smaller by the shortfall clears the line when it is still above r_p(N) (a pair then
    keeps the shortfall as slack). Empty when the line passes or no radius can clear it. With ``params`` (the
    team), a start in a stretch narrower than two robots need to pass each other there (:func:`passing_width`)
    adds that the move alone may leave them unable to pass (a stall, not a collision)."""
    if slack >= 0 or p.terminal_empty:
        return ""
    r_p = float(p.tube.r_p[-1])
    given = scenario.controller.terminal.radius
    alpha = float(given) if given is not None else float(p.alpha)
    new = math.floor((alpha + slack) * 1e3) / 1e3
    narrow = _narrow_start(p, scenario, params)
    if new <= r_p:  # a radius smaller by the whole shortfall leaves no terminal set: only the move is certain
        return f"; move the start by {up(-slack, 1e-4):.4g} m{narrow}"
    return (
        f"; move the start by {up(-slack, 1e-4):.4g} m, or give a smaller terminal radius, "
        f"controller.terminal.radius <= {new:.4g} m (alpha = {alpha:.4g} m now; the hold discs grow with "
        f"beta = alpha - r_p(N)){narrow}"
    )


def passing_width(p: AgentParams, params: list[AgentParams], d_min: float) -> float:
    """How wide a corridor along a wall must be for agent p's hold point to pass another robot's: R_obs_p from
    the obstacle side, D_pq to the other hold point, alpha_p from the wall (the largest over the others q)."""
    D = max((hold_distance(p, q, d_min) for q in params if q.id != p.id), default=0.0)
    return obstacle_clearance(p, d_min) + D + float(p.alpha)


def _narrow_start(p: AgentParams, scenario: Scenario, params: list[AgentParams] | None) -> str:
    """The 5h advice's warning for a start in a stretch too narrow for passing (empty otherwise)."""
    if params is None or len(params) < 2 or not scenario.obstacles:
        return ""
    need = passing_width(p, params, float(scenario.controller.d_min))
    width = free_width(p.start[:2], [o.polytope for o in scenario.obstacles], scenario.workspace, need)
    if width >= need:
        return ""
    return (
        f". Note: this start lies in a stretch {width:.3g} m wide, and two robots' hold points pass each other "
        f"only where a corridor is about {need:.3g} m wide (R_obs + D_ij + alpha, along a wall): either change clears "
        "5h, but the robots may still be unable to pass each other there (a stall, not a collision); widen the "
        "stretch to that, or give the robots starts and goals whose routes do not meet in it"
    )


#: grid step of the hold-passage test (m), at most PASSAGE_CELLS cells along the workspace's longer side
PASSAGE_STEP, PASSAGE_CELLS = 0.05, 600


def hold_passage_notes(scenario: Scenario, params: list[AgentParams]) -> list[str]:
    """Hold mode: the agents whose hold point cannot reach its goal. A hold point keeps R_obs_i from every
    obstacle and stays in its hold box; each step it moves along a segment inside the supporting half-plane of
    every obstacle row (design.hold.obstacle_row), so its path is a continuous curve at that clearance. When no
    such curve joins the start to within beta_i of the goal, the robot cannot come to rest at the goal, whatever
    the routing does (a door or corridor narrower than 2 R_obs_i, say). Tested on a grid whose free cells are
    relaxed by half a cell diagonal, so a note means no path exists (a missing note proves nothing)."""
    from scipy import ndimage

    from .hold import hold_box, obstacle_clearance

    x0, x1, y0, y1 = (float(v) for v in scenario.workspace)
    h = max(PASSAGE_STEP, max(x1 - x0, y1 - y0) / PASSAGE_CELLS)
    xs, ys = np.arange(x0 + h / 2, x1, h), np.arange(y0 + h / 2, y1, h)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    P = np.column_stack([X.ravel(), Y.ravel()])
    slack, notes = h / math.sqrt(2.0), []
    d_min = float(scenario.controller.d_min)
    hold = [p for p in params if not (p.strict or p.terminal_empty)]
    if not hold:
        return []
    reach = max(obstacle_clearance(p, d_min) for p in hold) + h  # farther than this from O: never binding
    dist = np.full(len(P), np.inf)
    for o in scenario.obstacles:
        V = np.asarray(o.polytope.vertices, float)
        near = np.all((P >= V.min(axis=0) - reach) & (P <= V.max(axis=0) + reach), axis=1)
        dist[near] = np.minimum(dist[near], points_polygon_distances(P[near], V))
    labelled: dict[tuple[float, ...], np.ndarray] = {}
    shape = X.shape

    def cell(x: np.ndarray) -> tuple[int, int]:
        return (int(np.clip((x[0] - x0) // h, 0, shape[0] - 1)), int(np.clip((x[1] - y0) // h, 0, shape[1] - 1)))

    for p in hold:
        R, box = obstacle_clearance(p, d_min), hold_box(p, scenario.workspace)
        key = (round(R, 12), *(round(b, 12) for b in box))
        if key not in labelled:  # agents of one kind share the free set
            bx0, bx1, by0, by1 = box
            free = (dist >= R - slack) & (P[:, 0] >= bx0 - slack) & (P[:, 0] <= bx1 + slack)
            free &= (P[:, 1] >= by0 - slack) & (P[:, 1] <= by1 + slack)
            labelled[key] = ndimage.label(free.reshape(shape), structure=np.ones((3, 3)))[0]
        labels = labelled[key]
        s0 = labels[cell(np.asarray(p.start[:2], float))]
        if s0 == 0:
            continue  # the start itself is not clear: condition 5h says so
        g, r = np.asarray(p.goal, float), float(p.beta) + slack
        (i0, j0), (i1, j1) = cell(g - r), cell(g + r)
        win = np.s_[i0 : i1 + 1, j0 : j1 + 1]
        near = np.hypot(X[win] - g[0], Y[win] - g[1]) <= r
        if np.any(labels[win][near] == s0):
            continue
        R = float(R)
        notes.append(
            f"hold mode: {p.id}'s hold point cannot reach its goal: it keeps R_obs = {R:.4g} m from every obstacle "
            f"and r_p(N) + beta = {p.alpha:.4g} m from the walls, and no path at that clearance joins its start to "
            f"within beta = {p.beta:.4g} m of its goal (a gap between two obstacles needs >= {2 * R:.4g} m, between "
            f"an obstacle and a wall >= {R + p.alpha:.4g} m), so its plans cannot end there by steps the hold "
            "point moves along: with route rules (and a communication radius, if any, of at least the handshake's) "
            "such a gap is crossed in a passage "
            "step (`drmpc run` and `drmpc launch` alike) when the body fits through heading along the route "
            "(docs/formulation.md §9.2); otherwise widen the gap or move the goal (a smaller terminal.radius or a "
            "head point nearer the body's centre, smaller rho, shrinks R_obs as much as beta or rho falls)"
        )
    return notes
