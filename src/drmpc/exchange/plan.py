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
    #: a passage request (docs/formulation.md §9.2): the hold point q past a narrow stretch the sender asks to
    #: jump to; it jumps at a step only when every agent near it has committed to keep its candidate then
    passage: np.ndarray | None = None
    #: the same point while the sender's way through is blocked (no request yet): the others near it make way
    passage_intent: np.ndarray | None = None
    #: the requesters this sender commits to: at this plan's step it applies its candidate (no solve) while
    #: any of them may jump (docs/formulation.md §9.2, the handshake)
    commit: tuple[str, ...] = ()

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
        self,
        step: int,
        reach: float,
        m1: float,
        stop_steps: int | None = None,
        w: float | None = None,
        *,
        along: int = 0,
        elapsed: float | None = None,
    ) -> AssumedPlan:
        """The sender as an obstacle at ``step`` when it is lost or silent (no plan since this one).

        ``along = 0``: its true pose at this plan's step is within ``m1`` (its margin m(1): one step's
        disturbance on the body plus its inter-sample margin) of the announced xi_hat(0); from there every step
        moves any point of its body by at most ``reach`` (its own motion under an input in U) plus ``w`` (the
        disturbance on the body, gamma_p + rho gamma_theta; default ``m1``). At time ``step + k``, n = step + k -
        this plan's step steps later, it is therefore inside the body at xi_hat(0) plus the disc of radius
        m1 + min(n, stop_steps) reach + n w (disc growth: the margins are disc radii, the body is not grown).
        The motion term stops growing at ``stop_steps`` when the robot is known to stop by then (its base's
        command timeout; ``None``: never); the disturbance keeps acting on a stopped robot, so its term does not.
        Its hold point is xi_hat(0)'s head point with the spread margins(N) + reach + w (every point it can reach
        by the next step's last stage, about that head point, lies within rho_j of that disc).

        ``along = L >= 1`` (docs/theory.md, "A peer that hangs"): the robot moved as this plan announced for
        l <= L of its steps (assumption T: a robot is inside the set it announced for the next step; a process
        that resumes finishes at most the step it was in) and then received no command: its base stops it
        within ``stop_steps`` of the last one, which it received at this plan's step + l - 1, so after stage l
        it moves at most max(stop_steps - 1, 0) more steps. At time t0 + n (n >= l) it is inside
        E(xi_hat(l)) + B(s(l) + min(n - l, stop_steps - 1) reach + (n - l) w), with s(0) taken as ``m1``. The
        sets of l = 0..min(L, n) are covered by one disc per stage: centred at the stage c that needs the
        smallest radius, max over l of that radius plus the most any body point moves between the poses
        xi_hat(c) and xi_hat(l) (||dp|| + rho |dtheta|, rho the body's radius about its head point).

        ``elapsed``: the steps (possibly fractional: wall-clock seconds over dt) since this plan's step, at
        stage 0; the larger of it and ``step`` - this plan's step is used.
        """
        N = self.N
        n0 = max(float(int(step) - int(self.step)), 0.0 if elapsed is None else float(elapsed), 0.0)
        n = n0 + np.arange(N + 1, dtype=float)
        w = float(m1) if w is None else float(w)
        L = min(int(along), N)
        if L <= 0:
            moving = n if stop_steps is None else np.minimum(n, float(stop_steps))
            margins = float(m1) + moving * float(reach) + n * w
            states = np.repeat(self.states[:1], N + 1, axis=0)
            spread = float(margins[-1]) + float(reach) + w
            return AssumedPlan(
                self.agent_id, int(step), states, margins, self.body, states[0, :2].copy(), max(spread, 1e-12)
            )
        rho = float(self.body.radius())
        S1 = None if stop_steps is None else max(int(stop_steps) - 1, 0)
        base = np.asarray(self.margins, float)[: L + 1].copy()
        base[0] = float(m1)
        X = self.states[: L + 1]
        D = np.hypot(X[:, None, 0] - X[None, :, 0], X[:, None, 1] - X[None, :, 1])
        D = D + rho * np.abs(X[:, None, 2] - X[None, :, 2])  # D[c, l]: body displacement bound
        states = np.empty((N + 1, 3))
        margins = np.empty(N + 1)
        for k in range(N + 1):
            ls = np.arange(min(L, int(np.floor(n[k] + 1e-9))) + 1)
            after = n[k] - ls
            moving = after if S1 is None else np.minimum(after, float(S1))
            r = base[ls] + moving * float(reach) + after * w
            R = np.max(r[None, :] + D[:, ls], axis=1)  # one radius per centre c = 0..L
            c = int(np.argmin(R))
            states[k], margins[k] = X[c], R[c]
        # the hold rows see it as a disc about its last stage's head point: one step more of motion and disturbance
        spread = float(margins[-1]) + float(reach) + w
        return AssumedPlan(
            self.agent_id, int(step), states, margins, self.body, states[-1, :2].copy(), max(spread, 1e-12)
        )


def reach_per_step(dt: float, s_bar: float, rho: float, omega_max: float) -> float:
    """How far any point of a body moves in one step under an input in U: dt (s_bar + rho w_max).

    The head point moves by at most dt s_bar (Euler: dt |B(theta) u|; exact: the arc length of a path whose speed
    is |(v, ell omega)| <= s_bar); a body point at distance <= rho from it turns about it
    by dt |omega| <= dt w_max, moving at most rho dt w_max more. (The forward speed bound v_max alone is not
    enough: the head point also moves sideways by l omega, and the body's far corners by rho omega.)
    """
    return float(dt) * (float(s_bar) + float(rho) * float(omega_max))


def cover(a: AssumedPlan, b: AssumedPlan) -> AssumedPlan:
    """One announced set per stage that contains both ``a``'s and ``b``'s (the same sender, body and horizon).

    With D = ||p_a - p_b|| + rho |theta_a - theta_b| the most any body point moves between the two poses (rho:
    the body's radius about its head point), the pose c = a + lam (b - a) (position and heading) is within
    lam D of a and (1 - lam) D of b, so E(c) + B(r) contains E(a) + B(r_a) and E(b) + B(r_b) for
    r = max(r_a + lam D, r_b + (1 - lam) D); lam = clip((r_b - r_a + D) / (2 D), 0, 1) makes it smallest,
    (r_a + r_b + D) / 2 when the two terms can be balanced (docs/formulation.md §4.4)."""
    rho = float(a.body.radius())
    A, B = np.asarray(a.states, float), np.asarray(b.states, float)
    ra, rb = np.asarray(a.margins, float), np.asarray(b.margins, float)
    D = np.hypot(A[:, 0] - B[:, 0], A[:, 1] - B[:, 1]) + rho * np.abs(A[:, 2] - B[:, 2])
    with np.errstate(invalid="ignore", divide="ignore"):
        lam = np.where(D > 0, np.clip((rb - ra + D) / (2 * D), 0.0, 1.0), 0.0)
    states = A + lam[:, None] * (B - A)
    margins = np.maximum(ra + lam * D, rb + (1.0 - lam) * D)
    # the hold rows' disc: about a's hold point, wide enough for b's (hold mode, docs/formulation.md §4.4)
    ha, hb = a.hold_point, b.hold_point
    spread = max(float(a.hold_spread), float(np.linalg.norm(hb - ha)) + float(b.hold_spread))
    return AssumedPlan(a.agent_id, a.step, states, margins, a.body, ha.copy(), spread)
