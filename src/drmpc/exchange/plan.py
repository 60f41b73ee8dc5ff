"""AssumedPlan: the message agents exchange every step (docs/formulation.md §4).

A plan is plain data: the sender's id, the step it is for, its assumed states xi_hat(k|t) for k = 0..N, the
announced margins s(k) and its body polygon (robot frame). Disc growth (THEORY10 §3-§4): the announced set of
stage k is the UN-GROWN body at the announced pose plus a disc, Q_j(k|t) = E_j(xi_hat(k|t)) + B(s(k)); the
receiver keeps the body polygon {y : G R(theta_hat)^T (y - p_hat) <= g} (:meth:`AssumedPlan.halfspaces`)
and puts s(k) on the right-hand side of its distance rows.

The plan also carries the sender's HOLD POINT h_hat (the hold point of its applied plan: the centre of its
terminal set; the goal in the strict mode), from which the receiver writes its hold rows (docs/formulation.md
§6). ``hold_spread`` is the receiver's own knowledge, never sent: 0 when ``hold`` is the sender's announced hold
point for this step, else the radius of the disc about ``hold`` that announced point is known to lie in (a
late plan shifted by n steps: n Delta_j; a lost sender: its reachable disc).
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
    hold: np.ndarray | None = None  # (2,) the announced hold point h_hat (None: the last announced head point)
    hold_spread: float = 0.0  # receiver side: how far the sender's announced hold point may be from ``hold``

    @property
    def N(self) -> int:
        return int(self.states.shape[0]) - 1

    @property
    def hold_point(self) -> np.ndarray:
        """The announced hold point (a plan built without one holds at its last announced head point)."""
        return np.asarray(self.states[-1, :2] if self.hold is None else self.hold, float)

    def halfspaces(self, n_faces: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The UN-GROWN body at the announced poses for k = 1..N: ``A (N, F, 2)``, ``b (N, F)`` (the margins
        s(k) are not in b: they belong on the right-hand side of the distance rows)."""
        return neighbour_halfspaces(self.body.A, self.body.b, self.states[1:], np.zeros(self.N), n_faces)

    def shifted(self, steps: int, e: object = None, reach: float = 0.0, hold_step: float = 0.0) -> AssumedPlan:
        """The announced sets the receiver must assume ``steps`` = n steps later when no newer plan arrived.

        THEORY10 §4: every step the sender's new plan is compatible with its assumed one stage-wise (its body at
        stage k within e(k) of it), its next assumed trajectory is that plan shifted one step, and the announced
        margins satisfy s(k + 1) = s(k) + e(k + 1). So the set it would announce at t+n for stage k,
        Q_j(k|t+n) = E(xi_hat_j(k|t+n)) + B(s_j(k)), lies inside E(xi_hat_j(k+n|t)) + B(s_j(k+n)): the states and
        the margins both shift by n. Past the announced horizon (k + n > N) the state is the last one,
        xi_hat_j(N|t), and the margin grows by ``reach + s(N) - s(N-1)`` for every step beyond it: the sender's
        terminal controller moves on from there, ``reach`` (see :func:`reach_per_step`) bounds how far any point
        of its body moves in one nominal step, and s(N) - s(N-1) = e(N) its deviation from the announced one.

        These sets nest from one step to the next (the set for t+n+1, stage k lies inside the set for t+n,
        stage k+1), and the sender's true set is inside them whether its next plan arrives or not.
        ``steps <= 0`` returns the plan itself. ``e`` is not used any more (the margins carry it); it stays in
        the signature for the call sites that still pass it. The hold point stays, its spread grows by
        ``hold_step`` (Delta_j, how far the sender's hold point moves per step) for every missed step.
        """
        n = int(steps)
        if n <= 0:
            return self
        N = self.N
        k = np.arange(N + 1)
        idx = np.minimum(k + n, N)
        beyond = np.maximum(k + n - N, 0).astype(float)
        s = np.asarray(self.margins, float)
        grow = float(reach) + (float(s[N] - s[N - 1]) if N >= 1 else 0.0)
        margins = s[idx] + beyond * grow
        spread = float(self.hold_spread) + n * float(hold_step)
        return AssumedPlan(
            self.agent_id, self.step + n, self.states[idx].copy(), margins, self.body, self.hold_point.copy(), spread
        )

    def reachable(
        self, step: int, reach: float, m1: float, stop_steps: int | None = None, w: float | None = None
    ) -> AssumedPlan:
        """The sender as an obstacle at ``step`` when it is lost (its process gone) since this plan.

        Its true pose at this plan's step is within ``m1`` (its margin m(1): one step's disturbance on the
        body plus its inter-sample margin) of the announced xi_hat(0); from there every step moves any point
        of its body by at most ``reach`` (its own motion under an input in U) plus ``w`` (the disturbance on
        the body, gamma_p + rho gamma_theta; default ``m1``). At time ``step + k``, n = step + k - this plan's
        step steps later, it is therefore inside the body at xi_hat(0) plus the disc of radius
        m1 + min(n, stop_steps) reach + n w (disc growth: the margins are disc radii, the body is not grown).
        The motion term stops growing at ``stop_steps`` when the robot is known to stop by then (its base's
        command timeout; ``None``: never); the disturbance keeps acting on a stopped robot, so its term does not.
        Its hold point is xi_hat(0)'s head point with the spread margins(N) + reach + w (every point it can reach
        by the next step's last stage, about that head point, lies within rho_j of that disc).
        """
        N = self.N
        n = (int(step) - int(self.step)) + np.arange(N + 1, dtype=float)
        n = np.maximum(n, 0.0)
        moving = n if stop_steps is None else np.minimum(n, float(stop_steps))
        w = float(m1) if w is None else float(w)
        margins = float(m1) + moving * float(reach) + n * w
        states = np.repeat(self.states[:1], N + 1, axis=0)
        spread = float(margins[-1]) + float(reach) + w
        return AssumedPlan(
            self.agent_id, int(step), states, margins, self.body, states[0, :2].copy(), max(spread, 1e-12)
        )


def reach_per_step(dt: float, s_bar: float, rho: float, omega_max: float) -> float:
    """How far any point of a body moves in one step under an input in U: dt (s_bar + rho w_max).

    The head point moves by at most dt s_bar (Euler: dt |B(theta) u|; exact: the arc length of a path whose speed
    is |(v, ell omega)| <= s_bar); a body point at distance <= rho from it turns about it
    by dt |omega| <= dt w_max, moving at most rho dt w_max more. (The forward speed bound v_max alone is not
    enough: the head point also moves sideways by l omega, and the body's far corners by rho omega.)
    """
    return float(dt) * (float(s_bar) + float(rho) * float(omega_max))
