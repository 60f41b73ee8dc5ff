"""Agents: one robot's controller (the agent, its slots and warm starts) and the initial plan with its guesses."""

from __future__ import annotations

from .agent import Agent
from .guess import candidate_guesses, dual_guess, ranked_guesses, track_path, visibility_path
from .hubs import RING_CORNERS, team_ring
from .initial import ORDERS, PAIR_MARGIN, ROUNDS, TRIES, InitialPlan, JointProblem, initial_plan, plan_and_report
from .pool import AgentStep, SolverPool
from .roadmap import (
    MAX_TURN,
    Route,
    RouteIssue,
    blocked,
    disc_polygon,
    grow_inner,
    grow_outer,
    grown_set,
    necessary_radius,
    plan_route,
    route_issues,
    route_levels,
    shortest_path,
)
from .route import BIAS_MAX, ProgressMonitor, Router, RouteSettings, route_settings, routing_on, uses_schedule
from .schedule import ScheduleClock, TeamSchedule, plan_schedule, team_schedule
from .slots import SLOT_SIZES, Key, SlotPlanner, SlotTable, assign, slot_count, slot_geometry, slot_sizes
from .warm import SlotMemory, WarmStart, warm_from_tree, warm_to_tree

__all__ = [
    "BIAS_MAX",
    "Agent",
    "AgentStep",
    "InitialPlan",
    "JointProblem",
    "Key",
    "MAX_TURN",
    "ORDERS",
    "PAIR_MARGIN",
    "ProgressMonitor",
    "RING_CORNERS",
    "ROUNDS",
    "Route",
    "RouteIssue",
    "RouteSettings",
    "Router",
    "SLOT_SIZES",
    "ScheduleClock",
    "SlotMemory",
    "SlotPlanner",
    "SlotTable",
    "SolverPool",
    "TRIES",
    "TeamSchedule",
    "WarmStart",
    "assign",
    "blocked",
    "candidate_guesses",
    "disc_polygon",
    "dual_guess",
    "grow_inner",
    "grow_outer",
    "grown_set",
    "initial_plan",
    "necessary_radius",
    "plan_and_report",
    "plan_route",
    "plan_schedule",
    "ranked_guesses",
    "route_issues",
    "route_levels",
    "route_settings",
    "routing_on",
    "shortest_path",
    "slot_count",
    "slot_geometry",
    "slot_sizes",
    "team_ring",
    "team_schedule",
    "track_path",
    "uses_schedule",
    "visibility_path",
    "warm_from_tree",
    "warm_to_tree",
]
