"""Run: the closed loop (team controllers, the registry of methods, faults, baselines) and the distributed
runtime (node, inbox, recorder, launcher)."""

from __future__ import annotations

from .baselines.capf import CapfTeam, repulsion_speed
from .baselines.centralized import CentralizedTeam
from .distributed import (
    MAX_EVENTS_PER_KIND,
    AgentNode,
    Inbox,
    Neighbour,
    Prepared,
    Recorder,
    free_ports,
    initial_message,
    launch,
    own_start,
    prepare_initial,
)
from .faults import Faults, bad_messages, failure_steps, fault_rng, parse_steps
from .loop import run
from .methods import CONTROLLERS, ControllerFactory, prepare
from .team import DistributedTeam, TeamController

__all__ = [
    "AgentNode",
    "CONTROLLERS",
    "CapfTeam",
    "CentralizedTeam",
    "ControllerFactory",
    "DistributedTeam",
    "Faults",
    "Inbox",
    "MAX_EVENTS_PER_KIND",
    "Neighbour",
    "Prepared",
    "Recorder",
    "TeamController",
    "bad_messages",
    "failure_steps",
    "fault_rng",
    "free_ports",
    "initial_message",
    "launch",
    "own_start",
    "parse_steps",
    "prepare",
    "prepare_initial",
    "repulsion_speed",
    "run",
]
