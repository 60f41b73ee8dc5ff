"""AssumedPlan: the message agents exchange every step (docs/formulation.md §4).

A plan is plain data: the sender's id, the step it is for, its assumed states xi_hat(k|t) for k = 0..N, the
announced margins s(k) and its body polygon (robot frame). The receiver builds the announced sets
Q_j(k|t) = {y : G R(theta_hat)^T (y - p_hat) <= g + s(k)} from it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core import Polytope
from ..design import neighbour_halfspaces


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

    def shifted(self, steps: int, e: float, reach: float = 0.0) -> AssumedPlan:
        """The announced sets the receiver must assume ``steps`` = n steps later when no newer plan arrived.

        docs/formulation.md §4: every step the sender's new plan is compatible with its assumed one (a body within e of
        it), and its next assumed trajectory is that plan shifted one step. So its assumed trajectory at t+n is
        within n e of the one announced at t, shifted by n, and the set it would announce at t+n for stage k,
        Q_j(k|t+n) = E(xi_hat_j(k|t+n)) + s_j(k), lies inside E(xi_hat_j(k+n|t)) + (s_j(k) + n e): the states
        shift by n, the margin of stage k stays s_j(k) and grows by n e. Past the announced horizon (k + n > N)
        the state is the last one, xi_hat_j(N|t), and the margin grows by ``reach`` for every step beyond it:
        the sender's terminal controller moves on from there, and ``reach`` (see :func:`reach_per_step`)
        bounds how far any point of its body moves in one nominal step.

        These sets nest from one step to the next (the set for t+n+1, stage k lies inside the set for t+n,
        stage k+1) because the announced margins satisfy s(k) + e <= s(k+1); and the sender's true set is
        inside them whether its next plan arrives or not. ``steps <= 0`` returns the plan itself.
        """
        n = int(steps)
        if n <= 0:
            return self
        N = self.N
        k = np.arange(N + 1)
        idx = np.minimum(k + n, N)
        beyond = np.maximum(k + n - N, 0).astype(float)
        margins = np.asarray(self.margins, float) + n * float(e) + beyond * float(reach)
        return AssumedPlan(self.agent_id, self.step + n, self.states[idx].copy(), margins, self.body)

    def reachable(self, step: int, reach: float, m1: float, stop_steps: int | None = None) -> AssumedPlan:
        """The sender as an obstacle at ``step`` when it is lost (its process gone) since this plan.

        Its true pose at this plan's step is within m1 (one step's disturbance on the body, m(1)) of the
        announced xi_hat(0); from there every step moves any point of its body by at most ``reach + m1``. At
        time ``step + k`` it is therefore inside the body at xi_hat(0) grown by m1 + n (reach + m1), n = step + k
        - this plan's step, with n capped at ``stop_steps`` when the robot is known to stop by then (its base's
        command timeout); ``None``: never capped.
        """
        N = self.N
        n = (int(step) - int(self.step)) + np.arange(N + 1, dtype=float)
        n = np.maximum(n, 0.0)
        if stop_steps is not None:
            n = np.minimum(n, float(stop_steps))
        margins = float(m1) + n * (float(reach) + float(m1))
        states = np.repeat(self.states[:1], N + 1, axis=0)
        return AssumedPlan(self.agent_id, int(step), states, margins, self.body)


def reach_per_step(dt: float, s_bar: float, rho: float, omega_max: float) -> float:
    """How far any point of a body moves in one nominal (Euler) step under an input in U: dt (s_bar + rho w_max).

    The head point moves by dt |B(theta) u| <= dt s_bar; a body point at distance <= rho from it turns about it
    by dt |omega| <= dt w_max, moving at most rho dt w_max more. (The forward speed bound v_max alone is not
    enough: the head point also moves sideways by l omega, and the body's far corners by rho omega.)
    """
    return float(dt) * (float(s_bar) + float(rho) * float(omega_max))
