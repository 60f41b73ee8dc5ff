"""Route guidance: the reference point the cost tracks, along a route to the goal (docs/formulation.md §9.1).

:class:`Router` gives an agent, every step, its reference p_ref(t) (:meth:`Router.reference`):

* **route**: a shortest path for the head point around the obstacles grown by rho_i + m_i(N) + d_min (or
  the smaller radii of :func:`~drmpc.agents.roadmap.route_levels` when that leaves none) inside the
  workspace (:mod:`drmpc.agents.roadmap`);
* **carrot**: the route's point at arc length sigma_c(t) = max(sigma_c(t-1), the end of the part of
  [sigma_p, sigma_p + L] in sight), sigma_p the robot's projection on the route (in sight: the segment from
  the head point misses the obstacles grown by rho_i + d_min), L = ``LOOKAHEAD`` x N delta s_bar (the
  horizon's reach); the goal itself once the rest of the route is within L. The projection and the carrot
  never move back along a route;
* **re-planning**: from the robot's head point, when it is more than ``OFF_ROUTE`` x the growth radius off
  the route, or when a neighbour that is not moving (its announced plan stays within ``STILL`` x L) has sat
  on the route ahead for ``BLOCK_SECONDS``: that neighbour then counts as a disc obstacle;
* **right-hand rule** (symmetric encounters): when a neighbour that is not moving away is ahead of the
  robot, within ``BIAS_RANGE`` pair clearances along the direction to the carrot and within one pair
  clearance of that line, the reference turns right about the head point, by the angle that would put the
  neighbour one clearance to the left of the line, at most ``BIAS_MAX`` (half and a quarter of it, or at
  half the distance, when that point is not free). Everyone keeps right, so two robots meeting head on pass
  left side to left side and a circle of them turns like a roundabout;
* **progress monitor**: the route distance to go (the rest of the route plus the distance to it) must drop
  by ``PROGRESS`` x s_bar x the window over every window of ``STALL_SECONDS`` while the robot is farther than
  its goal zone (max(beta, ``GOAL_ZONE``)) from the goal; when it does not (a stall), the reference becomes a
  side waypoint for one window: one clearance to the right of the direction to the carrot, turned by a seeded
  angle within +-``JITTER`` (seed: the scenario seed and the agent's index), or other sides in 45 degree
  steps, then at half the distance, when that one is not free; then the route is planned again from where
  the robot is. A stalled robot with neighbours ahead (within ``BIAS_RANGE`` clearances) that all come later
  in the scenario's agent list keeps its way instead (they yield);
* **the plan's end leads**: with ``lead`` (the plan's last head point, hold mode) the route, the carrot's
  sight, the side waypoints and the rules below work from it (the robot follows it a horizon later);
* **priority with yielding**: when the next metres of this route and of the route of a neighbour earlier in
  the agent list (as seen from here, from its plan's end) come within D_ij, the reference is a yield point
  off that route (:func:`drmpc.agents.meeting.yield_point`) until the neighbour has passed; the right-hand
  rule acts only on earlier neighbours;
* **roundabouts**: when three or more routes cross at one place (:func:`drmpc.agents.meeting.find_hub`),
  the route goes counter-clockwise around it on the ring where all their hold points fit with a gap
  (the ring turns as one; carrot lookahead ``HUB_LOOKAHEAD`` there; a stall there keeps the ring); in the
  hold mode the team roundabout of the routes from every start is taken at the start
  (:meth:`drmpc.agents.hubs.RoundaboutRules.team_hub`). docs/formulation.md §9.1 has the numbers.

Nothing here enters a guarantee: the local problem's rows and the terminal ingredient keep the robots safe
and the problems feasible whatever reference the cost tracks. Progress is measured, not proven.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core import Polytope
from ..design import AgentParams, hold_box, hold_distance, obstacle_clearance
from ..exchange import AssumedPlan
from ..scenario import Scenario
from .hubs import RoundaboutRules, team_ring
from .meeting import (
    free_hold_point,
    meets,
    yield_point,
)
from .progress import ProgressMonitor
from .roadmap import Route, blocked, grown_set, plan_route, route_levels
from .schedule import ScheduleClock, TeamSchedule, team_schedule

#: lookahead L as a fraction of the horizon's reach N delta s_bar
LOOKAHEAD = 1.0
#: a robot farther than this many growth radii from its route plans a new one
OFF_ROUTE = 2.0
#: a neighbour is "not moving" when its announced head points stay within this fraction of L of its first one
STILL = 0.1
#: seconds a still neighbour must sit on the route ahead before the route is planned around it
BLOCK_SECONDS = 2.0
#: the right-hand rule acts on a neighbour within this many pair clearances ahead, turns by at most BIAS_MAX
#: degrees, and ignores a neighbour moving away along the robot's direction faster than AWAY x s_bar
BIAS_RANGE = 2.0
BIAS_MAX = 30.0
AWAY = 0.25
#: the progress monitor's window (seconds; at least ``STALL_MIN_STEPS`` steps)
STALL_SECONDS = 3.0
STALL_MIN_STEPS = 5
#: the least progress per window, as a fraction of s_bar x the window's duration
PROGRESS = 0.05
#: the smallest goal zone (m) inside which the monitor is quiet
GOAL_ZONE = 0.3
#: the side waypoint's seeded turn, +- degrees
JITTER = 30.0
#: the carrot's line-of-sight test samples the route this many times over L
SIGHT_SAMPLES = 48
#: a yield ends when the neighbour's plan end is YIELD_PASS x D_ij past the point of its route nearest the
#: yield point, or after YIELD_SECONDS (the geometry of meetings: :mod:`drmpc.agents.meeting`)
YIELD_PASS = 0.25
#: the carrot's lookahead (m) while on a roundabout's ring
HUB_LOOKAHEAD = 1.0
YIELD_SECONDS = 20.0


@dataclass(frozen=True)
class RouteSettings:
    """The numbers of one agent's router (derived by :func:`route_settings`)."""

    lookahead: float  # L (m)
    levels: tuple[float, ...]  # growth radii of the route, in order
    sight: float  # growth radius of the line-of-sight tests: rho + d_min
    clearance: float  # own pair clearance 2 rho + m(N) + s(N) + d_min (side waypoint distance)
    block_steps: int
    window: int  # stall window (steps)
    min_progress: float  # m per window
    goal_zone: float
    still: float  # m


def route_settings(scenario: Scenario, p: AgentParams) -> RouteSettings:
    """The router's numbers for agent p (see the module docstring)."""
    dt, N, d_min = scenario.dt, scenario.horizon, scenario.controller.d_min
    L = LOOKAHEAD * N * dt * p.s_bar
    levels = route_levels(p, d_min)
    window = max(STALL_MIN_STEPS, int(np.ceil(STALL_SECONDS / dt - 1e-9)))
    return RouteSettings(
        lookahead=float(L),
        levels=levels,
        sight=float(p.rho + d_min),
        clearance=float(2 * p.rho + p.m[-1] + p.s[-1] + d_min),
        block_steps=max(2, int(np.ceil(BLOCK_SECONDS / dt - 1e-9))),
        window=window,
        min_progress=float(PROGRESS * p.s_bar * window * dt),
        goal_zone=float(max(p.beta if p.beta > 0 else 0.0, GOAL_ZONE)),
        still=float(STILL * L),
    )


def routing_on(scenario: Scenario, p: AgentParams) -> bool:
    """``controller.route``: ``on``, ``off``, or ``auto`` = on when the goal is beyond the horizon's reach
    N delta s_bar, or, without the strict terminal set (``p.strict`` false), when the straight segment from
    start to goal meets an obstacle. With the strict set the goal is within reach (condition 6a) and the
    horizon's plan already goes around the obstacles, so auto leaves the goal as the reference there."""
    mode = scenario.controller.route
    if mode in ("on", "off"):
        return mode == "on"
    start, goal = np.asarray(p.start[:2], float), np.asarray(p.goal, float)
    if float(np.linalg.norm(goal - start)) > scenario.horizon * scenario.dt * p.s_bar:
        return True
    return not p.strict and bool(blocked(start, goal, [o.polytope for o in scenario.obstacles])[0])


def uses_schedule(scenario: Scenario, params: list[AgentParams]) -> TeamSchedule | None:
    """``controller.schedule``: the team schedule every agent of the team follows (:mod:`drmpc.agents.schedule`),
    or None. ``auto``: when every agent is in the hold mode, routing is not ``off``, some agent routes
    (:func:`routing_on`), the team roundabout's ring (:func:`drmpc.agents.hubs.team_ring`: one that fits every
    member) does not take every agent (then the ring is the convention) and the search finds a schedule;
    ``on``: the same without the roundabout test; ``off``: never."""
    mode = scenario.controller.schedule
    if mode == "off" or scenario.controller.route == "off" or len(params) < 2:
        return None
    if any(q.strict for q in params) or not any(routing_on(scenario, q) for q in params):
        return None
    if mode == "auto":
        ring = team_ring(scenario, params)
        if ring is not None and len(ring[2]) == len(params):  # every agent crosses at one place: the ring
            return None
    return team_schedule(scenario, params)


@dataclass
class _Neighbour:
    id: str
    position: np.ndarray
    radius: float  # rho_j + s_j(1): its body and next announced margin about its head point
    still: bool
    velocity: np.ndarray  # of its announced head point over the first step


@dataclass
class _Yield:
    """A yield in progress: to neighbour ``jid``, at ``point`` (None: wait where the plan ends, ``anchor``)."""

    jid: str
    point: np.ndarray | None
    anchor: np.ndarray  # the point whose nearest point on j's route j must pass
    until: int  # last step of the yield


class Router(RoundaboutRules):
    """One agent's route, carrot, re-planning, right-hand rule and progress monitor."""

    def __init__(self, scenario: Scenario, params: list[AgentParams], index: int) -> None:
        self.p = p = params[index]
        self.id = p.id
        self.obstacles: list[Polytope] = [o.polytope for o in scenario.obstacles]
        self.workspace = scenario.workspace
        self.d_min = scenario.controller.d_min
        self.dt = scenario.dt
        self.cfg = route_settings(scenario, p)
        self.goal = np.asarray(p.goal, float)
        self.index = index
        self.rank = {q.id: k for k, q in enumerate(params)}
        self.rng = np.random.default_rng([int(scenario.seed), int(index), 0x5EED])
        self.monitor = ProgressMonitor(self.cfg.window, self.cfg.min_progress)
        self.events: list[dict[str, Any]] = []
        self.route: Route | None = None
        self.s_proj = 0.0
        self.s_carrot = 0.0
        self.blocked_for = 0
        self.side: tuple[np.ndarray, int] | None = None  # (waypoint, last step it is used)
        self.stalls = 0
        self.replans = 0
        self.last: dict[str, Any] = {}
        # yielding (priority): the others' goals, route radii and hold distances, their routes as seen from here
        self.R_obs = obstacle_clearance(p, self.d_min)
        self.box = hold_box(p, scenario.workspace)
        self.D = {q.id: hold_distance(p, q, self.d_min) for q in params if q.id != p.id}
        self.goal_of = {q.id: np.asarray(q.goal, float) for q in params}
        self.levels_of = {q.id: route_levels(q, self.d_min) for q in params}
        self.others: dict[str, list[Any]] = {}  # id -> [Route, arc length of its plan's end]
        self.yielding: _Yield | None = None
        self.yield_steps = max(1, int(np.ceil(YIELD_SECONDS / self.dt - 1e-9)))
        self.yields = 0
        self.passed: dict[str, int] = {}  # the step each neighbour passed this yielding agent
        #: the roundabout this agent drives around: (centre, radius, arc length where it leaves the ring)
        self.hub: tuple[np.ndarray, float, float] | None = None
        self.hub_checked = -(10**9)  # the step of the last hub search
        self.hubs = 0
        self.plan(np.asarray(p.start[:2], float), reason="start")
        #: the team schedule's clock (:mod:`drmpc.agents.schedule`); when set, it alone gives the reference
        self.clock: ScheduleClock | None = None
        schedule = uses_schedule(scenario, params)
        if schedule is not None:
            self.clock = ScheduleClock(schedule, index, [q.id for q in params], scenario.dt)
            self._event(
                "schedule",
                f"team schedule: order {', '.join(params[k].id for k in schedule.order)}, "
                f"makespan {schedule.makespan:.1f} s, own {schedule.step * (len(schedule.paths[index]) - 1):.1f} s",
            )
        else:
            self.team_hub(params, scenario)

    # ---------------------------------------------------------------------------------------------- route
    def plan(self, x: np.ndarray, reason: str, discs: tuple[tuple[np.ndarray, float], ...] = ()) -> bool:
        """Plan the route from x (around ``discs`` too); keep the old one when none exists. True if planned."""
        route = plan_route(x, self.goal, self.obstacles, self.cfg.levels, self.workspace, discs)
        if route is None:
            self._event("route_none", f"{reason}: no route from {np.round(x, 3).tolist()}")
            return False
        if self.route is not None:
            self.replans += 1
            self._event("route_replan", f"{reason}: {route.length:.2f} m at growth {route.inflation:.3f} m")
        self.route = route
        self.s_proj = self.s_carrot = 0.0
        self.hub = None
        return True

    def leave_schedule(self, why: str) -> None:
        """Stop following the team schedule (a new goal: the schedule was planned to the old one); the rules give
        the reference from now on. The others' clocks stop waiting for this agent once its plan end has been off
        its schedule for a while (:meth:`drmpc.agents.schedule.ScheduleClock.observe`)."""
        if self.clock is not None:
            self.clock = None
            self._event("schedule_left", why)

    def free_hold(self, q: np.ndarray) -> bool:
        """q may be a hold point of this agent (hold box, R_obs from every obstacle)."""
        return free_hold_point(q, self.box, self.obstacles, self.R_obs)

    def _event(self, kind: str, detail: str) -> None:
        self.events.append({"kind": kind, "detail": detail})

    def pop_events(self) -> list[dict[str, Any]]:
        """The events since the last call (``route_replan``, ``route_none``, ``stall``)."""
        out, self.events = self.events, []
        return out

    def neighbours(self, plans: dict[str, AssumedPlan]) -> list[_Neighbour]:
        out = []
        for jid, plan in plans.items():
            if jid == self.id:
                continue
            P = np.asarray(plan.states, float)[:, :2]
            spread = float(np.max(np.linalg.norm(P - P[0], axis=1)))
            s1 = float(plan.margins[min(1, len(plan.margins) - 1)])
            vel = (P[1] - P[0]) / self.dt if len(P) > 1 else np.zeros(2)
            out.append(_Neighbour(jid, P[0].copy(), float(plan.body.radius()) + s1, spread <= self.cfg.still, vel))
        return out

    def sight_polys(self, x: np.ndarray) -> list[Polytope]:
        """Obstacles grown by rho + d_min, the least clearance of the body's disc (one closer to x or the goal
        grown only up to it): a reference in sight never pulls the body's disc through an obstacle."""
        return grown_set(self.obstacles, self.cfg.sight, (x, self.goal), self.workspace)[0]

    # ------------------------------------------------------------------------------------------- carrot
    def carrot(self, x: np.ndarray, polys: list[Polytope]) -> np.ndarray:
        """Advance the carrot's arc length (never backwards) and return the carrot (the goal when the rest
        of the route is within L and in sight). On a roundabout's ring L is ``HUB_LOOKAHEAD``: a carrot far
        along the ring would pull the hold point inside it, onto its neighbours."""
        R = self.route
        L = self.cfg.lookahead
        if self.hub is not None and self.s_proj < self.hub[2]:
            L = min(L, HUB_LOOKAHEAD)
        assert R is not None
        target = min(R.length, self.s_proj + L)
        s = np.linspace(self.s_proj, target, SIGHT_SAMPLES + 1)
        seen = ~blocked(np.repeat(x[None, :], len(s), axis=0), R.points_at(s), polys)
        last = len(s) - 1 if seen.all() else max(int(np.argmin(seen)) - 1, 0)
        self.s_carrot = float(min(max(self.s_carrot, s[last]), target))
        if self.s_carrot >= R.length - 1e-9:
            return self.goal.copy()
        return R.at(self.s_carrot)

    def to_go(self, x: np.ndarray) -> float:
        assert self.route is not None
        return (
            self.route.length - self.s_proj + self.route.distance_to(x, self.s_proj, self.s_proj + self.cfg.lookahead)
        )

    # ---------------------------------------------------------------------------------------- the rules
    def bias(self, x: np.ndarray, ref: np.ndarray, nbrs: list[_Neighbour], polys: list[Polytope]) -> np.ndarray:
        """The right-hand rule: the direction to the reference turned right, away from the nearest neighbour
        ahead that is not moving away (module docstring)."""
        d = ref - x
        reach = float(np.linalg.norm(d))
        if reach < 1e-9:
            return ref
        t = d / reach
        n_left = np.array([-t[1], t[0]])
        best = None
        for nb in nbrs:
            C = self.p.rho + nb.radius + float(self.p.m[-1]) + self.d_min
            r = nb.position - x
            along, lat = float(r @ t), float(r @ n_left)
            away = float(nb.velocity @ t) > AWAY * self.p.s_bar
            if not away and 0.0 < along <= BIAS_RANGE * C and abs(lat) < C and (best is None or along < best[0]):
                best = (along, lat, C)
        if best is None:
            return ref
        along, lat, C = best
        # the angle that puts the neighbour one clearance to the left of the line, at most BIAS_MAX
        phi = min(float(np.arctan2(C, along)) + float(np.arctan2(lat, along)), np.deg2rad(BIAS_MAX))
        if phi <= 0.0:
            return ref
        for frac in (1.0, 0.5, 0.25):
            a = -frac * phi
            u = np.array([np.cos(a) * t[0] - np.sin(a) * t[1], np.sin(a) * t[0] + np.cos(a) * t[1]])
            for dist in (reach, reach / 2):
                point = x + dist * u
                if self._free(x, point, polys):
                    self.last["bias"] = float(np.rad2deg(frac * phi))
                    return point
        return ref

    def _free(self, x: np.ndarray, q: np.ndarray, polys: list[Polytope]) -> bool:
        x0, x1, y0, y1 = self.workspace
        inside = x0 <= q[0] <= x1 and y0 <= q[1] <= y1
        return bool(inside and not blocked(x, q, polys)[0] and not any(P.contains(q, -1e-9) for P in polys))

    def priority_ahead(self, x: np.ndarray, ref: np.ndarray, nbrs: list[_Neighbour]) -> bool:
        """True when a neighbour is within ``BIAS_RANGE`` clearances ahead (toward ``ref``) and every such one
        comes later in the scenario's agent list: then this robot keeps its way and they yield."""
        d = ref - x
        if float(np.linalg.norm(d)) < 1e-9:
            return False
        t = d / np.linalg.norm(d)
        ahead = []
        for nb in nbrs:
            C = self.p.rho + nb.radius + float(self.p.m[-1]) + self.d_min
            r = nb.position - x
            if 0.0 < float(r @ t) <= BIAS_RANGE * C and float(np.linalg.norm(r)) <= BIAS_RANGE * C:
                ahead.append(self.rank.get(nb.id, -1))
        return bool(ahead) and all(j > self.index for j in ahead)

    def side_waypoint(self, x: np.ndarray, ref: np.ndarray, polys: list[Polytope]) -> np.ndarray | None:
        """A free point one clearance away: to the right of the direction to ``ref`` turned by a seeded angle,
        else the other directions in 45 degree steps (right side first)."""
        d = ref - x
        heading = float(np.arctan2(d[1], d[0])) if float(np.linalg.norm(d)) > 1e-9 else 0.0
        jitter = np.deg2rad(float(self.rng.uniform(-JITTER, JITTER)))
        for reach in (self.cfg.clearance, self.cfg.clearance / 2):
            for turn in (0, 45, -45, 90, -90, 135, -135, 180):
                a = heading - np.pi / 2 + jitter + np.deg2rad(turn)
                q = x + reach * np.array([np.cos(a), np.sin(a)])
                if self._free(x, q, polys):
                    return q
        return None

    # ------------------------------------------------------------------------------------------ yielding
    def other_route(self, jid: str, lead: np.ndarray) -> tuple[Route, float] | None:
        """Neighbour ``jid``'s route as this agent sees it (planned with its radii from its plan's end ``lead``
        to its goal; planned again when the plan's end is more than ``OFF_ROUTE`` growth radii off it) and the
        arc length of ``lead`` on it (never backwards)."""
        entry = self.others.get(jid)
        if entry is not None:
            R, s0 = entry
            s, dist = R.project(lead, s0, s0 + 2 * self.cfg.lookahead)
            if dist <= OFF_ROUTE * R.inflation:
                entry[1] = max(s0, s)
                return R, entry[1]
        R = plan_route(lead, self.goal_of[jid], self.obstacles, self.levels_of[jid], self.workspace)
        if R is None:
            return None
        self.others[jid] = [R, 0.0]
        return R, 0.0

    def yield_reference(
        self, t: int, x: np.ndarray, lead: np.ndarray, s_lead: float, leads: dict[str, np.ndarray], polys: list
    ) -> np.ndarray | None:
        """Priority with yielding: the reference while this agent yields to a neighbour earlier in the agent
        list whose route it meets (the module docstring), else None. ``leads``: the neighbours' plan ends."""
        y = self.yielding
        if y is not None:
            got = self.other_route(y.jid, leads[y.jid]) if y.jid in leads else None
            done = got is None or t > y.until
            home = got is not None and float(np.linalg.norm(leads[y.jid] - self.goal_of[y.jid])) <= self.cfg.goal_zone
            if home and not done:  # it holds at its goal: no longer a route to keep off (a still neighbour)
                done = True
            if got is not None and not done:
                R_j, s_j = got
                s_star = R_j.project(y.anchor)[0]
                done = s_j >= min(s_star + YIELD_PASS * self.D[y.jid], R_j.length - 1e-9)
            if not done:
                q = y.point if y.point is not None else y.anchor
                self.last.update(mode="yield", ref=q.copy(), to=y.jid)
                self.monitor.reset()
                return q.copy()
            self.yielding = None
            self.passed[y.jid] = t
            why = "time out" if t > y.until else ("holds at its goal" if home else "passed")
            self._event("yield_end", f"{y.jid}: {why}" if why != "passed" else f"{y.jid} passed")
            self.plan(x, reason="after yielding")
            self.monitor.reset()
            return None
        R = self.route
        assert R is not None
        meet = []
        for jid, lj in sorted(leads.items(), key=lambda kv: self.rank.get(kv[0], 0)):
            if self.rank.get(jid, len(self.rank)) >= self.index:
                continue
            if t - self.passed.get(jid, -self.yield_steps) < self.yield_steps:
                continue  # it passed this agent a moment ago: do not yield to it again at once
            if float(np.linalg.norm(lj - self.goal_of[jid])) <= self.cfg.goal_zone:
                continue  # it holds at its goal: a still neighbour, the route goes around it
            got = self.other_route(jid, lj)
            if got is not None and meets(R, s_lead, got[0], got[1], self.D[jid]):
                meet.append((jid, got))
        if not meet:
            return None
        avoid = [(g[0], g[1], self.D[jid]) for jid, g in meet]
        others = [(c, self.D[jid]) for jid, c in leads.items() if jid not in {m[0] for m in meet}]
        ahead = R.at(min(s_lead + 0.5, R.length)) - R.at(s_lead)
        heading = ahead if float(np.linalg.norm(ahead)) > 1e-9 else self.goal - x
        q = yield_point(lead, heading, avoid, others, self.free_hold, polys, R)
        jid = meet[0][0]
        self.yielding = _Yield(jid, q, (q if q is not None else lead).copy(), t + self.yield_steps)
        self.yields += 1
        where = f"yield point {np.round(q, 3).tolist()}" if q is not None else "waits (no free yield point)"
        self._event("yield", f"to {jid}: {where}")
        ref = q if q is not None else lead
        self.last.update(mode="yield", ref=ref.copy(), to=jid)
        self.monitor.reset()
        return ref.copy()

    # ---------------------------------------------------------------------------------------- each step
    def reference(
        self, t: int, measured: np.ndarray, plans: dict[str, AssumedPlan], lead: np.ndarray | None = None
    ) -> np.ndarray:
        """The reference point p_ref(t) for the cost (the module docstring says how it is chosen). ``lead``: the
        head point the robot's own plan ends at; when given, the progress monitor watches it instead of the
        robot (in the hold mode the plan's end leads and the robot follows it a horizon later, so a robot that
        starts from rest is not stalled while its plan moves on)."""
        robot = np.asarray(measured, float)[:2]
        # the plan's end leads in the hold mode: the route, the carrot's sight and the rules work from it
        x = robot if lead is None else np.asarray(lead, float)[:2]
        self.last = {"t": int(t)}
        if self.clock is not None:
            leads = {jid: np.asarray(pl.states, float)[-1, :2] for jid, pl in plans.items() if jid != self.id}
            leads[self.id] = x
            ref = self.clock.reference(leads)
            self.last.update(mode="schedule", ref=ref.copy(), tau=self.clock.tau, team=self.clock.team_time())
            return ref
        if self.route is None and not self.plan(x, reason="retry"):
            self.last["mode"] = "goal"
            return self.goal.copy()
        polys = self.sight_polys(x)
        if self.side is not None:
            q, until = self.side
            if t <= until and float(np.linalg.norm(q - x)) > GOAL_ZONE:
                self.last.update(mode="side", ref=q.copy())
                return q.copy()
            self.side = None
            self.plan(x, reason="after side waypoint")
            self.monitor.reset()
        R = self.route
        assert R is not None
        s, dist = R.project(x, self.s_proj, self.s_proj + self.cfg.lookahead)
        if dist > OFF_ROUTE * R.inflation and self.hub is not None:
            c, r, _ = self.hub
            if not self.hub_route(x, c, r):
                self.plan(x, reason=f"off the roundabout by {dist:.2f} m")
            R = self.route
            assert R is not None
            s, dist = R.project(x)
        elif dist > OFF_ROUTE * R.inflation and self.plan(x, reason=f"off route by {dist:.2f} m"):
            R = self.route
            assert R is not None
            s, dist = R.project(x)
        self.s_proj = max(self.s_proj, s)
        nbrs = self.neighbours(plans)
        ahead_hi = self.s_proj + self.cfg.lookahead
        sitting = [
            nb
            for nb in nbrs
            if nb.still and R.distance_to(nb.position, self.s_proj, ahead_hi) < nb.radius + R.inflation
        ]
        self.blocked_for = self.blocked_for + 1 if sitting else 0
        if self.blocked_for >= self.cfg.block_steps and self.hub is None:
            self.blocked_for = 0
            self.plan(x, "blocked by a neighbour", tuple((nb.position, nb.radius) for nb in sitting))
            R = self.route
            assert R is not None
        ref = self.carrot(x, polys)
        self.last.update(s_proj=self.s_proj, s_carrot=self.s_carrot, carrot=ref.copy())
        head = x
        s_lead, d_lead = R.project(head, self.s_proj, self.s_proj + 2 * self.cfg.lookahead)
        leads = {
            jid: np.asarray(pl.states, float)[-1, :2] for jid, pl in plans.items() if jid != self.id and jid in self.D
        }
        self.find_hub(t, x, s_lead, leads, frozenset(nb.id for nb in nbrs if nb.still))
        if self.hub is not None and self.s_proj >= self.hub[2]:
            self.hub = None  # off the ring: the rest of the route leads to the goal
            self.hub_checked = t
        yielded = None if self.hub is not None else self.yield_reference(t, x, head, s_lead, leads, polys)
        if yielded is not None:
            return yielded
        if self.route is not R:  # the yield ended and the route was planned again from here
            R = self.route
            assert R is not None
            ref = self.carrot(x, polys)
            s_lead, d_lead = R.project(head, self.s_proj, self.s_proj + 2 * self.cfg.lookahead)
        if self.hub is None:  # on a roundabout the ring is the rotational convention
            ref = self.bias(x, ref, [nb for nb in nbrs if self.rank.get(nb.id, -1) < self.index], polys)
        if lead is None:
            self.monitor.record(self.to_go(x))
        else:
            self.monitor.record(R.length - s_lead + d_lead)
        far = min(float(np.linalg.norm(robot - self.goal)), float(np.linalg.norm(head - self.goal)))
        if far > self.cfg.goal_zone and self.monitor.stalled():
            self.stalls += 1
            progress = f"progress {self.monitor.progress:.3f} m in {self.cfg.window} steps; "
            self.monitor.reset()
            first = self.hub is not None or self.priority_ahead(x, ref, nbrs)
            if first:  # on a roundabout's ring the ring is the convention: a side step would break it
                why = "keeps the ring" if self.hub is not None else "keeps its way (priority over the neighbours ahead)"
                self._event("stall", progress + why)
                self.last.update(mode="route", ref=ref.copy())
                return ref
            q = self.side_waypoint(x, ref, polys)
            self._event(
                "stall", progress + (f"side waypoint {np.round(q, 3).tolist()}" if q is not None else "no free side")
            )
            if q is not None:
                self.side = (q, t + self.cfg.window - 1)
                self.last.update(mode="side", ref=q.copy())
                return q
        self.last.update(mode="route", ref=ref.copy())
        return ref
