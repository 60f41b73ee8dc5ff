"""Run: the closed loop (team controller, faults, methods, baselines) and the distributed node, recorder and launcher."""

from __future__ import annotations

from .baselines.capf import CapfTeam, repulsion_speed
from .baselines.centralized import CentralizedTeam
from .distributed import (
    MAX_EVENTS_PER_KIND,
    AgentNode,
    Faults,
    Prepared,
    Recorder,
    bad_messages,
    free_ports,
    initial_message,
    launch,
    parse_steps,
    prepare_initial,
)
from .faults import failure_steps, fault_rng
from .team import DistributedTeam, TeamController, prepare, run

__all__ = ["AgentNode", "CapfTeam", "CentralizedTeam", "DistributedTeam", "Faults", "MAX_EVENTS_PER_KIND", "Prepared", "Recorder", "TeamController", "bad_messages", "failure_steps", "fault_rng", "free_ports", "initial_message", "launch", "parse_steps", "prepare", "prepare_initial", "repulsion_speed", "run"]
