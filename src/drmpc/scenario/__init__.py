"""Scenarios: the frozen spec, loading and validating YAML documents, placement checks, who talks to whom, the built-ins."""

from __future__ import annotations

from .graph import neighbour_graph
from .load import (
    DRAWS,
    GOAL_TOLERANCE,
    INITIAL_PLANS,
    INTEGRATORS,
    METHODS,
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
    builtin_scenarios,
    format_failure,
    load_scenario,
    parse_failure,
)

__all__ = ["AgentSpec", "CapfSpec", "CommunicationSpec", "CompatibilitySpec", "ControllerSpec", "DRAWS", "DisturbanceSpec", "FaultSpec", "GOAL_TOLERANCE", "INITIAL_PLANS", "INTEGRATORS", "METHODS", "NetworkSpec", "ObstacleSpec", "PlantSpec", "RobotSpec", "Scenario", "SolverSpec", "TERMINAL_MODES", "TUBES", "TerminalSpec", "WeightsSpec", "builtin_scenarios", "format_failure", "load_scenario", "neighbour_graph", "parse_failure"]
