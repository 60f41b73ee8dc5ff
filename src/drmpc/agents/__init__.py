"""Agents: one robot's controller (the agent, its slots and warm starts) and the initial plan with its guesses."""

from __future__ import annotations

from .agent import SLOT_SIZES, Agent, AgentStep, Key, SolverPool, warm_from_tree, warm_to_tree
from .guess import candidate_guesses, dual_guess, ranked_guesses, track_path, visibility_path
from .initial import ORDERS, PAIR_MARGIN, ROUNDS, TRIES, InitialPlan, JointProblem, initial_plan, plan_and_report

__all__ = ["Agent", "AgentStep", "InitialPlan", "JointProblem", "Key", "ORDERS", "PAIR_MARGIN", "ROUNDS", "SLOT_SIZES", "SolverPool", "TRIES", "candidate_guesses", "dual_guess", "initial_plan", "plan_and_report", "ranked_guesses", "track_path", "visibility_path", "warm_from_tree", "warm_to_tree"]
