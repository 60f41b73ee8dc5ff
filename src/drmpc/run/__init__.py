"""Run: the closed loop (team controllers, the registry of methods, faults, baselines) and the distributed
runtime (node, inbox, recorder, launcher)."""

from __future__ import annotations

from .baselines.capf import CapfTeam, repulsion_speed
from .baselines.cbf import CbfSettings, CbfTeam, barrier_rows
from .baselines.centralized import CentralizedTeam
from .baselines.common import at_rate, substeps_for
from .baselines.orca import OrcaSettings, OrcaTeam, import_pyrvo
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
from .faults import Faults, bad_messages, failure_steps, fault_rng, forged_plans, parse_steps
from .loop import disturbance_crc32, run
from .methods import CONTROLLERS, PERIODS, ControllerFactory, prepare, substeps_of
from .team import DistributedTeam, TeamController

__all__ = [
    "AgentNode",
    "CONTROLLERS",
    "CapfTeam",
    "CbfSettings",
    "CbfTeam",
    "CentralizedTeam",
    "ControllerFactory",
    "DistributedTeam",
    "Faults",
    "Inbox",
    "MAX_EVENTS_PER_KIND",
    "OrcaSettings",
    "OrcaTeam",
    "PERIODS",
    "Neighbour",
    "Prepared",
    "Recorder",
    "TeamController",
    "at_rate",
    "bad_messages",
    "barrier_rows",
    "disturbance_crc32",
    "failure_steps",
    "fault_rng",
    "forged_plans",
    "free_ports",
    "import_pyrvo",
    "initial_message",
    "launch",
    "own_start",
    "parse_steps",
    "prepare",
    "prepare_initial",
    "repulsion_speed",
    "run",
    "substeps_for",
    "substeps_of",
]
