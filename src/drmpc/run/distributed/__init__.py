"""The distributed runtime: one :class:`AgentNode` per robot, a :class:`Recorder`, any :class:`~drmpc.exchange.PlanBus`.

``initial`` computes the joint initial plan once and serves it, ``inbox`` keeps an agent's neighbours' plans as
they arrive (fresh, shifted, reachable), ``node`` runs one agent, ``recorder`` gathers the records into the run's
log, ``launch`` starts one process per agent on this machine (and runs the drills). The recorder also rebuilds a run
from the agents' own record files (:func:`rebuild_log`). The faults it injects are in :mod:`drmpc.run.faults`.
"""

from __future__ import annotations

from .inbox import Inbox, Neighbour
from .initial import Prepared, initial_log_path, initial_message, own_start, prepare_initial, prepared_from_logs
from .launch import free_ports, launch
from .node import MAX_EVENTS_PER_KIND, AgentNode
from .recorder import (
    MAX_DROP_EVENTS,
    STATUSES,
    Recorder,
    append_record,
    check_record,
    read_records,
    rebuild_log,
    record_log_path,
)

__all__ = [
    "AgentNode",
    "Inbox",
    "MAX_DROP_EVENTS",
    "MAX_EVENTS_PER_KIND",
    "Neighbour",
    "Prepared",
    "Recorder",
    "STATUSES",
    "append_record",
    "check_record",
    "free_ports",
    "initial_log_path",
    "initial_message",
    "launch",
    "own_start",
    "prepare_initial",
    "prepared_from_logs",
    "read_records",
    "rebuild_log",
    "record_log_path",
]
