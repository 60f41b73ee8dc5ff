"""A process-wide "stop requested" flag: set by the SIGINT/SIGTERM handler of a run, checked before every
solve, so that an interrupt during a long sequence of solves (the initial plan) stops it at the next solve
instead of being swallowed by the solver (CasADi catches a KeyboardInterrupt raised inside IPOPT)."""

from __future__ import annotations

import threading

_REQUESTED = threading.Event()


def request_stop() -> None:
    """Ask every solve from now on to stop (raise KeyboardInterrupt before it starts)."""
    _REQUESTED.set()


def clear_stop() -> None:
    _REQUESTED.clear()


def stop_requested() -> bool:
    return _REQUESTED.is_set()


def check_stop() -> None:
    """Raise KeyboardInterrupt if a stop was requested."""
    if _REQUESTED.is_set():
        raise KeyboardInterrupt("stop requested")
