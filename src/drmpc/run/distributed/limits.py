"""What a receiver can check of a neighbour's plan from the scenario alone (:class:`PlanLimits`): the margins,
the workspace's reach, one step's motion, compatibility with the sender's previous announcement (a stop
included, :func:`hold_stage`), how far its hold point moves, and whether a plan that left its announcement is
a passage step's (docs/formulation.md §4.2, §4.4, §6, §9.2). Used by :mod:`drmpc.run.distributed.inbox`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...agents.passage import passage_box
from ...core import stagewise
from ...design import AgentParams, hold_step
from ...exchange import AssumedPlan
from ...scenario import Scenario

#: relative tolerance of the margin check (margins >= s_j(k) (1 - MARGIN_RTOL))
MARGIN_RTOL = 1e-9
#: slack of the compatibility check: on the squared position row (the solver accepts a violation of 1e-6 there,
#: IPOPT relaxes the bound by 1e-8: ten times both) and on the heading row
COMPAT_SLACK_SQ = 1e-5
COMPAT_SLACK = 1e-5
#: slack of the stage-to-stage check, relative and absolute (the solver's input bounds are relaxed by IPOPT
#: by 1e-8, and the optimum often lies on them)
STEP_RTOL = 1e-6
STEP_SLACK = 1e-6
#: slack of the hold-point checks, metres (the solver's bounds and rows are accepted within 1e-6)
HOLD_SLACK = 1e-5


@dataclass(frozen=True)
class PlanLimits:
    """What a receiver knows of a sender's plans from the scenario alone (every agent derives the same).

    ``s``: its announced margins s_j(k); ``eps_p``, ``eps_theta``: its compatibility bounds per stage (index k:
    the bound of the compatibility row at stage k); ``bound``: the reach bound N dt s_bar_j that the states may
    lie outside the workspace ``box`` (xmin, xmax, ymin, ymax) and the margins above s_j; ``step_p``,
    ``step_theta``: how far its head point and heading move in one step (dt s_bar_j, dt omega_max_j);
    ``theta_max``: the largest plausible |heading|; ``gamma_p``, ``gamma_theta``: one step's disturbance.
    """

    s: np.ndarray
    eps_p: np.ndarray
    eps_theta: np.ndarray
    bound: float
    box: tuple[float, float, float, float]
    step_p: float
    step_theta: float
    theta_max: float
    hold_step: float = 0.0  # Delta_j: how far its hold point moves in one step
    hold_mode: bool = False  # its plans carry a hold point the receiver uses (and checks)
    gamma_p: float = 0.0  # one step's disturbance on the head point (a stop plan's held state vs the plan before)
    gamma_theta: float = 0.0  # and on the heading
    passage_box: float = 0.0  # how far a passage step's hold point lies from the requested q: sqrt 2 passage_box(p)

    @classmethod
    def of(cls, scenario: Scenario, p: AgentParams, steps: int | None = None) -> PlanLimits:
        """The limits of agent ``p``'s plans in ``scenario`` (``steps``: the run's length, default the scenario's)."""
        N, dt = int(scenario.horizon), float(scenario.dt)
        T = int(scenario.steps if steps is None else steps)
        theta0 = abs(float(scenario.agents[p.index].start_array[2]))
        per_step = dt * float(p.omega_max) + float(scenario.disturbance.heading)
        return cls(
            s=np.asarray(p.s, float).copy(),
            eps_p=stagewise(p.eps_p, N),
            eps_theta=stagewise(p.eps_theta, N),
            bound=N * dt * float(p.s_bar),
            box=tuple(float(v) for v in scenario.workspace),  # type: ignore[arg-type]
            step_p=dt * float(p.s_bar),
            step_theta=dt * float(p.omega_max),
            theta_max=theta0 + 2 * np.pi + (T + N + 1) * per_step,
            hold_step=hold_step(p),
            hold_mode=p.mode == "hold",
            gamma_p=float(scenario.disturbance.position),
            gamma_theta=float(scenario.disturbance.heading),
            passage_box=float(np.sqrt(2.0)) * passage_box(p),
        )

    def check(self, plan: AssumedPlan) -> tuple[str, str] | None:
        """``(reason, detail)`` when ``plan`` fails a check that needs no earlier plan, else ``None``."""
        s, m = self.s, plan.margins
        low = m < s * (1.0 - MARGIN_RTOL)
        if np.any(low):
            k = int(np.argmax(low))
            return "margins", f"margin s({k}) = {m[k]:.6g} below the scenario's {s[k]:.6g}"
        high = m > s + self.bound
        if np.any(high):
            k = int(np.argmax(high))
            return "margins", f"margin s({k}) = {m[k]:.6g} above the scenario's {s[k]:.6g} + {self.bound:.4g} m"
        X = plan.states
        x0, x1, y0, y1 = self.box
        b = self.bound + STEP_SLACK
        out = (X[:, 0] < x0 - b) | (X[:, 0] > x1 + b) | (X[:, 1] < y0 - b) | (X[:, 1] > y1 + b)
        out |= np.abs(X[:, 2]) > self.theta_max
        if np.any(out):
            k = int(np.argmax(out))
            return "workspace", (
                f"state ({X[k, 0]:.6g}, {X[k, 1]:.6g}, {X[k, 2]:.6g}) of stage {k} is out of the workspace's reach "
                f"(the workspace grown by {self.bound:.4g} m, |theta| <= {self.theta_max:.4g})"
            )
        hp = plan.hold_point
        if self.hold_mode and (hp[0] < x0 - b or hp[0] > x1 + b or hp[1] < y0 - b or hp[1] > y1 + b):
            return "hold", f"hold point ({hp[0]:.6g}, {hp[1]:.6g}) is out of the workspace's reach"
        dp = np.hypot(*np.diff(X[:, :2], axis=0).T)
        dth = np.abs(np.diff(X[:, 2]))
        far = (dp > self.step_p * (1 + STEP_RTOL) + STEP_SLACK) | (dth > self.step_theta * (1 + STEP_RTOL) + STEP_SLACK)
        if np.any(far):
            k = int(np.argmax(far))
            return "dynamics", (
                f"stage {k} to {k + 1} moves {dp[k]:.4g} m and {dth[k]:.4g} rad; one step moves at most "
                f"{self.step_p:.4g} m and {self.step_theta:.4g} rad"
            )
        return None

    def hold_moved(self, plan: AssumedPlan, prev: AssumedPlan) -> tuple[str, str] | None:
        """``("hold", detail)`` when ``plan``'s hold point (step t) is further than (t - t0) Delta_j + HOLD_SLACK
        from the hold point of ``prev`` (step t0 < t), else ``None``."""
        n = int(plan.step) - int(prev.step)
        if n <= 0 or not self.hold_mode:
            return None
        moved = float(np.linalg.norm(plan.hold_point - prev.hold_point))
        allowed = n * self.hold_step + HOLD_SLACK
        if moved <= allowed:
            return None
        return "hold", (
            f"hold point moved {moved:.6g} m since its plan of step {prev.step}; in {n} step(s) it moves at most "
            f"{n} x Delta = {allowed:.6g} m"
        )

    def jumped(self, plan: AssumedPlan, prev: AssumedPlan) -> bool:
        """``plan`` (step t) is a passage step's (docs/formulation.md §9.2) after ``prev`` (step t0 < t): prev
        carried a request q and plan's hold point lies in the passage box about q, moved on by at most
        (t - t0 - 1) Delta_j. Such a plan is exempt from the compatibility and hold-point checks (it left its
        announced sets while every agent near it kept its candidate)."""
        if prev.passage is None or not self.hold_mode:
            return False
        n = int(plan.step) - int(prev.step)
        allowed = self.passage_box + max(n - 1, 0) * self.hold_step + HOLD_SLACK
        return n >= 1 and float(np.linalg.norm(plan.hold_point - np.asarray(prev.passage, float))) <= allowed

    def compatible(self, plan: AssumedPlan, prev: AssumedPlan) -> tuple[str, str] | None:
        """``("incompatible", detail)`` when ``plan`` (step t) is not within the compatibility bound of ``prev``
        (step t0 < t) shifted by n = t - t0 steps, else ``None``.

        Each plan's stage k is the previous plan's solution at stage k+1, within eps(k+1) of the previous
        announcement (docs/formulation.md §4.2); over n steps the bounds add up: for k = 1..N-n,
        ||p_t(k) - p_t0(k+n)|| <= sum_{i=1..n} eps_p(k+i) and the same for the heading (wrapped to (-pi, pi]).
        Stage 0 (the measured state) is not compared.

        A **stop** (a braking plan, docs/formulation.md §4.4): when stages q..N-1 (at least two) hold one state
        h, stages 1..q are compared as above, and h must be within the bound of prev's stage j = q + n or
        j = q + n - 1 plus one step's disturbance (a robot that stops where its plan had it, or one step short
        of it, at its measured state); for a stop already under way (q = 0) any stage j = 0..n (it may have
        begun at any step since prev)."""
        n = int(plan.step) - int(prev.step)
        N = plan.N
        if n <= 0 or n >= N:
            return None
        q = hold_stage(plan.states)
        cp = np.concatenate([[0.0], np.cumsum(self.eps_p[1:])])  # cp[j] = sum_{i=1..j} eps_p(i)
        ct = np.concatenate([[0.0], np.cumsum(self.eps_theta[1:])])
        k = np.arange(1, min(N - n, q if q is not None else N) + 1)
        bp, bt = cp[k + n] - cp[k], ct[k + n] - ct[k]
        new, old = plan.states[k], prev.states[k + n]
        dp2 = np.sum((new[:, :2] - old[:, :2]) ** 2, axis=1)
        dth = np.abs((new[:, 2] - old[:, 2] + np.pi) % (2 * np.pi) - np.pi)
        with np.errstate(invalid="ignore"):
            bad = (dp2 > bp**2 + n * COMPAT_SLACK_SQ) | (dth > bt + n * COMPAT_SLACK)
        if np.any(bad):
            i = int(np.argmax(bad))
            return "incompatible", (
                f"stage {int(k[i])} is {np.sqrt(dp2[i]):.4g} m and {dth[i]:.4g} rad from stage {int(k[i]) + n} of "
                f"its plan of step {prev.step}; the compatibility bound over {n} step(s) is {bp[i]:.4g} m, "
                f"{bt[i]:.4g} rad"
            )
        if q is None:
            return None
        h = plan.states[q]
        # a stop under way (q = 0) may have begun at any time since prev: any of prev's stages 0..n
        for j in range(min(n, N), -1, -1) if q == 0 else (min(q + n, N), min(q + n - 1, N)):
            lo = max(j - n, 0)
            bpj = cp[j] - cp[lo] + self.gamma_p
            btj = ct[j] - ct[lo] + self.gamma_theta
            dpj = float(np.hypot(*(h[:2] - prev.states[j, :2])))
            dtj = abs((float(h[2] - prev.states[j, 2]) + np.pi) % (2 * np.pi) - np.pi)
            if dpj**2 <= bpj**2 + n * COMPAT_SLACK_SQ and dtj <= btj + n * COMPAT_SLACK:
                return None
        return "incompatible", (
            f"a stop at stage {q}: the held state is {dpj:.4g} m from stage {j} of its plan of step {prev.step} and "
            "not closer to the others it may stop at; a stop must be within the compatibility bound plus one "
            "step's disturbance of where that plan had it"
        )


def hold_stage(states: np.ndarray) -> int | None:
    """The first stage q of a stop: stages q..N-1 (at least two; the last stage may differ, it is the terminal
    controller's step appended by the shift) hold exactly one state; ``None`` if there is no such tail."""
    X = np.asarray(states)
    N = X.shape[0] - 1
    if N < 2 or not np.array_equal(X[N - 2], X[N - 1]):
        return None
    q = N - 2
    while q > 0 and np.array_equal(X[q - 1], X[N - 1]):
        q -= 1
    return q
