"""RunLog: everything a closed-loop run produced, in time-major float64 arrays.

Array conventions (ARCHITECTURE, convention 5): ``A`` agents, ``T`` completed steps, horizon ``N``.

* ``states``      ``(A, T+1, 3)``  measured head point x, y and heading theta at every sampling instant
* ``inputs``      ``(A, T, 2)``    input (v, omega) applied from step t to t+1
* ``disturbance`` ``(A, T, 3)``    the w(t) the plant added (zero-order-hold mismatch not included)
* ``plans``       ``(A, T, N+1, 3)`` nominal predicted states xi_bar*(.|t) of the plan applied at t
* ``solve_ms``    ``(A, T)``       wall time of the agent's solve at step t [ms]
* ``iterations``  ``(A, T)``       solver iterations at step t (int)
* ``status``      ``(A, T)``       ``"ok"`` or ``"fallback"`` (the agent applied its shifted plan)
* ``events``      list of dicts    ``{"step", "agent", "kind", "detail"}``: fallbacks, warnings, interrupts

``report`` is the §8 sufficient-condition report as a plain dict (see :mod:`drmpc.terminal`);
``params`` holds the derived controller parameters per agent (alpha, k_f, eps, margins ...).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .scenario import Scenario

__all__ = ["RunLog"]


@dataclass
class RunLog:
    scenario: Scenario
    method: str
    states: np.ndarray
    inputs: np.ndarray
    disturbance: np.ndarray
    plans: np.ndarray
    solve_ms: np.ndarray
    iterations: np.ndarray
    status: np.ndarray
    events: list[dict[str, Any]] = field(default_factory=list)
    report: dict[str, Any] = field(default_factory=dict)
    params: dict[str, Any] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)
    interrupted: bool = False

    @property
    def agent_ids(self) -> tuple[str, ...]:
        return self.scenario.agent_ids

    @property
    def n_steps(self) -> int:
        """Number of completed closed-loop steps T."""
        return int(self.inputs.shape[1])

    @property
    def dt(self) -> float:
        return float(self.scenario.dt)

    @property
    def times(self) -> np.ndarray:
        return np.arange(self.n_steps + 1) * self.dt

    @property
    def fallbacks(self) -> int:
        return int(np.sum(self.status == "fallback"))
