"""The roundabout rules of route guidance (docs/formulation.md §9.1), as methods of
:class:`drmpc.agents.route.Router`: the team roundabout taken at the start (:meth:`RoundaboutRules.team_hub`), a
hub found on the way (:meth:`RoundaboutRules.find_hub`), and the route around a ring
(:meth:`RoundaboutRules.hub_route`, whose ring must fit: :meth:`RoundaboutRules.ring_fits`). The geometry is
:mod:`drmpc.agents.meeting`'s. Nothing here enters a guarantee."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..design import AgentParams
from ..scenario import Scenario
from .meeting import HUB_GAPS, YIELD_PAD, crossing, find_hub, hub_radius, roundabout, team_roundabout
from .roadmap import Route, blocked, plan_route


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
        """The team roundabout (:func:`drmpc.agents.meeting.team_roundabout`): a member takes its ring at the start
        (the first gap whose ring fits, the same for every member; legs routed)."""
        if self.p.strict:  # the strict set: every goal within reach, the plans go round each other themselves
            return
        hub = team_roundabout(scenario, params)
        if hub is not None and self.index in hub[1]:
            x = np.asarray(self.p.start[:2], float)
            for gap in HUB_GAPS:
                radius = hub_radius(len(hub[1]), hub[2], gap)
                a = np.arange(36) * (2 * np.pi / 36)  # the whole ring: the same test for every member
                if self.ring_fits(hub[0] + radius * np.column_stack([np.cos(a), np.sin(a)])):
                    if self.hub_route(x, hub[0], radius):
                        self.hubs += 1
                        self._event("hub", f"team roundabout about {np.round(hub[0], 3).tolist()} r {radius:.2f} m")
                    return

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
