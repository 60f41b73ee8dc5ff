"""What the peer controllers (ORCA, the CBF filter) share: their control rate, the head-point velocity they
execute through the unicycle with saturation, and the record of what saturation clipped.

A peer runs at its own control period ``h = dt / k`` (k a whole number, so every k of its steps make one
sampling period of the scenario, the period of the disturbance set W): :func:`at_rate` is the scenario at
that rate (``dt / k``, ``k * steps`` steps), what the closed loop records and the verdict checks, and
:class:`~drmpc.plant.Plant` with ``draw_every = k`` spreads each period's draw from W evenly over its k
steps (docs/formulation.md §10).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from ...agents import AgentStep
from ...core import head_velocity_to_input
from ...scenario import Scenario


def substeps_for(dt: float, period: float) -> int:
    """The whole number k of control steps per sampling period ``dt`` whose length ``dt / k`` is closest to
    the wanted control ``period`` (at least 1)."""
    if not (np.isfinite(period) and period > 0):
        raise ValueError(f"the control period must be a positive number of seconds, got {period!r}")
    return max(1, int(round(float(dt) / float(period))))


def at_rate(scenario: Scenario, k: int) -> Scenario:
    """The scenario at ``k`` control steps per sampling period: ``dt / k`` and ``k * steps`` (k = 1: itself).

    This is the scenario a peer's log (and its run folder's ``scenario.yaml``) holds. It does not say that
    W is a per-period bound: run that file again and the plant draws from W at every control step. A peer is
    re-run from the original scenario with ``--method``."""
    if int(k) != k or k < 1:
        raise ValueError(f"the number of control steps per sampling period must be a positive integer, got {k!r}")
    if k == 1:
        return scenario
    dt = float(f"{float(scenario.dt) / int(k):.12g}")  # 0.05, not 0.049999999999999996, in scenario.yaml
    return replace(scenario, dt=dt, steps=int(scenario.steps) * int(k))


def saturate(u: np.ndarray, v_max: float, omega_max: float) -> np.ndarray:
    """``u = (v, omega)`` clipped componentwise to ``|v| <= v_max``, ``|omega| <= omega_max`` (what a motor
    driver does with a command outside its limits)."""
    return np.array([np.clip(u[0], -v_max, v_max), np.clip(u[1], -omega_max, omega_max)], float)


def bound_violation(u: np.ndarray, v_max: float, omega_max: float) -> float:
    """``max(0, |v| - v_max, |omega| - omega_max)``, the input-bound violation of a command."""
    return float(max(0.0, abs(float(u[0])) - v_max, abs(float(u[1])) - omega_max))


class Saturation:
    """The head-point velocity a peer asks for, executed by the unicycle: ``u = sat(B(theta)^-1 pdot)``;
    records how far the commands went outside U before clipping."""

    def __init__(self, scenario: Scenario) -> None:
        self.ells = [float(a.robot.offset) for a in scenario.agents]
        self.limits = [(float(a.robot.v_max), float(a.robot.omega_max)) for a in scenario.agents]
        self.max_violation = 0.0
        self.clipped = 0
        self.commands = 0

    def input(self, i: int, theta: float, pdot: np.ndarray) -> tuple[np.ndarray, float]:
        """Agent i's applied input for head-point velocity ``pdot`` at heading ``theta``, and the command's
        bound violation before clipping."""
        raw = head_velocity_to_input(float(theta), np.asarray(pdot, float), self.ells[i])
        v_max, omega_max = self.limits[i]
        violation = bound_violation(raw, v_max, omega_max)
        self.commands += 1
        if violation > 0.0:
            self.clipped += 1
            self.max_violation = max(self.max_violation, violation)
        return saturate(raw, v_max, omega_max), violation

    def meta(self) -> dict[str, Any]:
        """What ``meta["controller"]`` of the run says about the commands before clipping."""
        return {
            "max_input_violation_before_clipping": float(self.max_violation),
            "clipped_commands": int(self.clipped),
            "commands": int(self.commands),
        }


def head_velocity(theta: float, u: np.ndarray, ell: float) -> np.ndarray:
    """``B(theta) u``: the head-point velocity of input ``u`` at heading ``theta``."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([c * u[0] - ell * s * u[1], s * u[0] + ell * c * u[1]], float)


def planless_step(
    agent_id: str, t: int, state: np.ndarray, u: np.ndarray, N: int, *, ms: float, **fields: Any
) -> AgentStep:
    """The step record of a controller with no plan (a peer): the state at stage 0 and the input at stage 0,
    NaN elsewhere; ``fields`` are the other AgentStep fields (status, detail, extra)."""
    X = np.full((N + 1, 3), np.nan)
    X[0] = state
    U = np.full((N, 2), np.nan)
    U[0] = u
    return AgentStep(agent_id=agent_id, step=t, u=u, X=X, U=U, solve_ms=ms, iterations=0, **fields)
