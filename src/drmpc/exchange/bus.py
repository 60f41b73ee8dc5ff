"""Plan buses: how agents exchange their assumed trajectories (docs/architecture.md: the distributed runtime swaps
only the bus and the clock).

A :class:`PlanBus` carries opaque byte messages (encoded by :mod:`drmpc.exchange.codec`) under *topics* relative
to a run, ``agent/<id>/plan``, ``agent/<id>/record``, ``initial/<id>``, plus liveliness (which agents are up).
Implementations: :class:`drmpc.exchange.memory.MemoryBus` (in-process, for tests and single-process use) and
:class:`drmpc.exchange.zenoh.ZenohBus` (one process per robot, the ``zenoh`` extra).

Key layout on a Zenoh network (``<run>`` is the run id, ``<id>`` an agent id)::

    drmpc/<run>/agent/<id>/plan      PLAN message, every step (the assumed trajectory and margins)
    drmpc/<run>/agent/<id>/record    RECORD message, every step (state, input, solve stats, counters, events)
    drmpc/<run>/alive/<id>           liveliness token of a running agent (and of the recorder, id "recorder")
    drmpc/<run>/initial/<id>         queryable of the recorder: the INITIAL message of agent <id>
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Protocol

_RUN = re.compile(r"[A-Za-z0-9_.-]{1,64}")


class PlanBus(Protocol):
    """What the runtime needs from a transport. Callbacks may run on the bus's own threads."""

    def publish(self, topic: str, payload: bytes) -> None: ...

    def subscribe(self, pattern: str, callback: Callable[[str, bytes], None]) -> None:
        """``callback(topic, payload)`` for every message whose topic matches ``pattern`` (``*``: one chunk)."""
        ...

    def declare_alive(self, name: str) -> None:
        """Announce ``name`` (an agent id or ``recorder``) as alive until :meth:`close` (or the process dies)."""
        ...

    def watch_alive(self, callback: Callable[[str, bool], None]) -> None:
        """``callback(name, alive)`` for every name already alive and every later change."""
        ...

    def serve(self, pattern: str, handler: Callable[[str], bytes | None]) -> None:
        """Answer requests for topics matching ``pattern`` with ``handler(topic)`` (``None``: no answer)."""
        ...

    def request(self, topic: str, timeout: float) -> bytes | None:
        """The answer to a request for ``topic``, or ``None`` when none came within ``timeout`` seconds."""
        ...

    def close(self) -> None: ...


def check_run_id(run_id: str) -> str:
    if not isinstance(run_id, str) or not _RUN.fullmatch(run_id):
        raise ValueError(f"run id {run_id!r}: use 1-64 letters, digits, '_', '.' or '-' (it becomes a Zenoh key chunk)")
    return run_id


def plan_topic(agent_id: str) -> str:
    return f"agent/{agent_id}/plan"


def record_topic(agent_id: str) -> str:
    return f"agent/{agent_id}/record"


def initial_topic(agent_id: str) -> str:
    return f"initial/{agent_id}"


def match(pattern: str, topic: str) -> bool:
    """Zenoh-style key matching of ``topic`` against ``pattern`` (``*``: one chunk, ``**``: any chunks)."""
    p, t = pattern.split("/"), topic.split("/")

    def rec(i: int, j: int) -> bool:
        if i == len(p):
            return j == len(t)
        if p[i] == "**":
            return any(rec(i + 1, k) for k in range(j, len(t) + 1))
        if j == len(t):
            return False
        return (p[i] == "*" or p[i] == t[j]) and rec(i + 1, j + 1)

    return rec(0, 0)
