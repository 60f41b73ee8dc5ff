"""The roundabout rules of route guidance (docs/formulation.md §9.1), as methods of
:class:`drmpc.agents.route.Router`: the team roundabout taken at the start (:meth:`RoundaboutRules.team_hub`), a
hub found on the way (:meth:`RoundaboutRules.find_hub`), and the route around a ring
(:meth:`RoundaboutRules.hub_route`, whose ring must fit: :meth:`RoundaboutRules.ring_fits`). The geometry is
:mod:`drmpc.agents.meeting`'s. Nothing here enters a guarantee."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..design import AgentParams, hold_box, obstacle_clearance
from ..scenario import Scenario
from .meeting import (
    HUB_GAPS,
    YIELD_PAD,
    crossing,
    find_hub,
    free_hold_point,
    hub_radius,
    roundabout,
    team_roundabout,
)
from .roadmap import Route, blocked, grown_set, plan_route

#: corners of the whole ring the team roundabout is tested on
RING_CORNERS = 36


def team_ring(scenario: Scenario, params: list[AgentParams]) -> tuple[np.ndarray, float, tuple[int, ...]] | None:
    """The team roundabout's ring (centre, radius, members) with the first gap of
    :data:`~drmpc.agents.meeting.HUB_GAPS` whose whole ring (``RING_CORNERS`` corners) fits every member: each
    corner may hold a hold point of every member (its hold box, R_obs from every obstacle) and every side is in
    sight (obstacles grown by rho + d_min); None when there is no team roundabout or no ring fits. The same test
    for every agent, so all agree."""
    hub = team_roundabout(scenario, params)
    if hub is None:
        return None
    d_min = float(scenario.controller.d_min)
    key = (  # the hub object is kept by team_roundabout's cache, so its id is never reused
        id(hub),
        tuple(
            (tuple(q.goal), float(q.rho), hold_box(q, scenario.workspace), obstacle_clearance(q, d_min)) for q in params
        ),
        d_min,
    )
    if key not in _TEAM_RINGS:
        _TEAM_RINGS[key] = _fit_ring(scenario, params, hub)
    return _TEAM_RINGS[key]


#: team rings by (team roundabout, goals and sizes, workspace): every agent of a process asks for the same one
_TEAM_RINGS: dict[tuple, tuple[np.ndarray, float, tuple[int, ...]] | None] = {}


def _fit_ring(
    scenario: Scenario, params: list[AgentParams], hub: tuple[np.ndarray, tuple[int, ...], float]
) -> tuple[np.ndarray, float, tuple[int, ...]] | None:
    centre, members, D_max = hub
    d_min = float(scenario.controller.d_min)
    obstacles = [o.polytope for o in scenario.obstacles]
    a = np.arange(RING_CORNERS) * (2 * np.pi / RING_CORNERS)
    for gap in HUB_GAPS:
        radius = hub_radius(len(members), D_max, gap)
        ring = centre + radius * np.column_stack([np.cos(a), np.sin(a)])
        fits = True
        for k in members:
            q = params[k]
            box, R = hold_box(q, scenario.workspace), obstacle_clearance(q, d_min)
            polys = grown_set(
                obstacles, float(q.rho) + d_min, (ring[0], np.asarray(q.goal, float)), scenario.workspace
            )[0]
            if not all(free_hold_point(c, box, obstacles, R) for c in ring) or bool(
                np.any(blocked(ring, np.roll(ring, -1, axis=0), polys))
            ):
                fits = False
                break
        if fits:
            return np.asarray(centre, float), float(radius), tuple(members)
    return None


class RoundaboutRules:
    """Mixed into :class:`drmpc.agents.route.Router` (which has every attribute used here)."""

    hub: tuple[np.ndarray, float, float] | None
    route: Route | None
    goal: np.ndarray
    p: Any
    cfg: Any

    def hub_route(
        self, x: np.ndarray, centre: np.ndarray, radius: float, parked: tuple[tuple[np.ndarray, float], ...] = ()
    ) -> bool:
        """Take the roundabout about ``centre`` (:func:`drmpc.agents.meeting.roundabout`) from x, when every
        corner of its ring may hold a hold point, keeps D + pad from every ``parked`` neighbour's plan end
        (point, D_ij: a still neighbour on the ring would stop it turning) and the ring is in sight; a leg to or
        from the ring that is not in sight is a roadmap route (none: not taken). True when taken."""
        pts = roundabout(x, self.goal, centre, radius)
        ring = pts[1:-1]
        if not self.ring_fits(ring, parked):
            return False
        polys = self.sight_polys(x)
        legs = []
        for a, b in ((x, ring[0]), (ring[-1], self.goal)):
            if not blocked(a, b, polys)[0]:
                legs.append(np.array([a, b]))
                continue
            leg = plan_route(a, b, self.obstacles, self.cfg.levels, self.workspace)
            if leg is None:
                return False
            legs.append(leg.points)
        pts = np.vstack([legs[0][:-1], ring, legs[1][1:]])
        route = Route(points=pts, inflation=self.cfg.levels[0], level=0)
        self.route = route
        self.s_proj = self.s_carrot = 0.0
        self.hub = (np.asarray(centre, float).copy(), float(radius), float(route.project(ring[-1])[0]))
        return True

    def ring_fits(self, ring: np.ndarray, parked: tuple[tuple[np.ndarray, float], ...] = ()) -> bool:
        """Every corner of the ring may hold a hold point and keeps D + pad from the parked plan ends; every
        side of the ring is in sight."""
        if not all(self.free_hold(q) for q in ring):
            return False
        if any(float(np.linalg.norm(q - c)) < D + YIELD_PAD for q in ring for c, D in parked):
            return False
        return not bool(np.any(blocked(ring[:-1], ring[1:], self.sight_polys(ring[0]))))

    def team_hub(self, params: list[AgentParams], scenario: Scenario) -> None:
        """The team roundabout (:func:`team_ring`): a member takes its ring at the start (the first gap whose
        whole ring fits every member, the same for all; legs routed)."""
        if self.p.strict:  # the strict set: every goal within reach, the plans go round each other themselves
            return
        ring = team_ring(scenario, params)
        if ring is not None and self.index in ring[2]:
            centre, radius, _ = ring
            if self.hub_route(np.asarray(self.p.start[:2], float), centre, radius):
                self.hubs += 1
                self._event("hub", f"team roundabout about {np.round(centre, 3).tolist()} r {radius:.2f} m")

    def find_hub(
        self, t: int, x: np.ndarray, s_lead: float, leads: dict[str, np.ndarray], still: frozenset[str] = frozenset()
    ) -> None:
        """The roundabout rule (module docstring): every ``window`` steps, the crossings of the neighbours'
        routes with this one's; a group of them within a hold distance of each other (3 agents or more) is a
        hub, driven around counter-clockwise on the ring where they all fit, clear of the plan ends of the
        ``still`` neighbours (ids)."""
        if self.hub is not None or self.yielding is not None or t - self.hub_checked < self.cfg.window:
            return
        self.hub_checked = t
        R = self.route
        assert R is not None
        points = {}
        for jid, lj in leads.items():
            if float(np.linalg.norm(lj - self.goal_of[jid])) <= self.cfg.goal_zone:
                continue
            got = self.other_route(jid, lj)
            if got is None:
                continue
            c = crossing(R, s_lead, got[0], got[1], self.D[jid])
            if c is not None:
                points[jid] = c
        if not points:
            return
        found = find_hub(points, max(self.D[j] for j in points))
        if found is None:
            return
        centre, group = found
        for gap in HUB_GAPS:
            radius = hub_radius(len(group) + 1, max(self.D[j] for j in group), gap)
            parked = tuple((leads[j], self.D[j]) for j in sorted(still) if j in leads)
            if self.hub_route(x, centre, radius, parked):
                break
        else:
            return
        self.hubs += 1
        self._event(
            "hub", f"roundabout about {np.round(centre, 3).tolist()} radius {radius:.2f} m with {', '.join(group)}"
        )
