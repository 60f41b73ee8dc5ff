"""Scenarios: the frozen spec, loading and validating YAML documents, placement checks, who talks to whom.

``spec`` holds the frozen dataclasses and constants, ``fields`` the field readers and the table machinery,
``sections`` one table per spec class, ``placement`` the placement checks, ``load`` the sources and the
built-ins (``builtin/*.yaml``), ``graph`` the neighbour lists,
``budget`` the solve budget of an agent-step.
"""

from __future__ import annotations

from .budget import SOLVE_BUDGET_FRACTION, solve_budget_seconds
from .graph import neighbour_graph
from .load import builtin_scenarios, load_scenario
from .sections import parse_failure
from .spec import (
    DRAWS,
    GOAL_TOLERANCE,
    INITIAL_PLANS,
    INTEGRATORS,
    METHODS,
    MODELS,
    ROUTES,
    SCHEDULES,
    TERMINAL_MODES,
    TUBES,
    AgentSpec,
    CapfSpec,
    CommunicationSpec,
    CompatibilitySpec,
    ControllerSpec,
    DisturbanceSpec,
    FaultSpec,
    NetworkSpec,
    ObstacleSpec,
    PlantSpec,
    RobotSpec,
    Scenario,
    SolverSpec,
    TerminalSpec,
    WeightsSpec,
    format_failure,
)

__all__ = [
    "DRAWS",
    "GOAL_TOLERANCE",
    "INITIAL_PLANS",
    "INTEGRATORS",
    "METHODS",
    "MODELS",
    "ROUTES",
    "SCHEDULES",
    "TERMINAL_MODES",
    "TUBES",
    "AgentSpec",
    "CapfSpec",
    "CommunicationSpec",
    "CompatibilitySpec",
    "ControllerSpec",
    "DisturbanceSpec",
    "FaultSpec",
    "NetworkSpec",
    "ObstacleSpec",
    "PlantSpec",
    "RobotSpec",
    "SOLVE_BUDGET_FRACTION",
    "Scenario",
    "SolverSpec",
    "TerminalSpec",
    "WeightsSpec",
    "builtin_scenarios",
    "format_failure",
    "load_scenario",
    "neighbour_graph",
    "parse_failure",
    "solve_budget_seconds",
]
