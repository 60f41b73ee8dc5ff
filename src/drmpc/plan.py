"""AssumedPlan: the message agents exchange every step (FORMULATION §4).

A plan is plain data: the sender's id, the step it is for, its assumed states xi_hat(k|t) for k = 0..N, the
announced margins s(k) and its body polygon (robot frame). The receiver builds the announced sets
Q_j(k|t) = {y : G R(theta_hat)^T (y - p_hat) <= g + s(k)} from it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import Polytope
from .robust import neighbour_halfspaces

__all__ = ["AssumedPlan"]


@dataclass(frozen=True, eq=False)
class AssumedPlan:
    agent_id: str
    step: int
    states: np.ndarray  # (N+1, 3) assumed states xi_hat(k|t), k = 0..N
    margins: np.ndarray  # (N+1,) announced margins s(k)
    body: Polytope  # robot-frame body (origin at the head point)

    @property
    def N(self) -> int:
        return int(self.states.shape[0]) - 1

    def halfspaces(self, n_faces: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Announced sets for k = 1..N: ``A (N, F, 2)``, ``b (N, F)``."""
        return neighbour_halfspaces(self.body.A, self.body.b, self.states[1:], self.margins[1:], n_faces)

    def shifted(self, steps: int, e: float, kappa_tail: np.ndarray | None = None) -> AssumedPlan:
        """The plan as the receiver must assume it ``steps`` steps later when no newer one arrived.

        States shift by ``steps`` (the last one repeated, or ``kappa_tail`` rows appended) and every margin
        grows by ``steps * e`` (the compatibility bound per missed step), which keeps containing the sender.
        """
        if steps <= 0:
            return self
        X = self.states
        tail = np.repeat(X[-1:], steps, axis=0) if kappa_tail is None else kappa_tail[:steps]
        Xs = np.vstack([X[steps:], tail])[: len(X)]
        s = np.concatenate([self.margins[steps:], np.full(steps, self.margins[-1])])[: len(X)] + steps * e
        return AssumedPlan(self.agent_id, self.step + steps, Xs, s, self.body)
