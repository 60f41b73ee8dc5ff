"""Agents: one robot's controller (the agent, its slots and warm starts) and the initial plan with its guesses."""

from __future__ import annotations

from .agent import Agent, AgentStep, SolverPool
from .guess import candidate_guesses, dual_guess, ranked_guesses, track_path, visibility_path
from .initial import ORDERS, PAIR_MARGIN, ROUNDS, TRIES, InitialPlan, JointProblem, initial_plan, plan_and_report
from .slots import SLOT_SIZES, Key, SlotPlanner, SlotTable, assign, slot_count, slot_geometry, slot_sizes
from .warm import SlotMemory, WarmStart, warm_from_tree, warm_to_tree

__all__ = [
    "Agent",
    "AgentStep",
    "InitialPlan",
    "JointProblem",
    "Key",
    "ORDERS",
    "PAIR_MARGIN",
    "ROUNDS",
    "SLOT_SIZES",
    "SlotMemory",
    "SlotPlanner",
    "SlotTable",
    "SolverPool",
    "TRIES",
    "WarmStart",
    "assign",
    "candidate_guesses",
    "dual_guess",
    "initial_plan",
    "plan_and_report",
    "ranked_guesses",
    "slot_count",
    "slot_geometry",
    "slot_sizes",
    "track_path",
    "visibility_path",
    "warm_from_tree",
    "warm_to_tree",
]
