"""One agent's view of its neighbours' plans as they arrive: fresh, shifted (late) or reachable (lost).

A plain object, no process, bus or clock of its own: the :class:`~drmpc.run.AgentNode` feeds it every received
message (:meth:`Inbox.on_plan` / :meth:`Inbox.on_alive` queue them from the bus's threads; :meth:`Inbox.drain`
handles them) and asks it, every step t, for the sets to avoid (:meth:`Inbox.assumed`):

* the neighbour's plan of step t when it came in time (fresh);
* otherwise its newest plan, shifted by the n steps it missed (stage k takes the margin s(k + n))
  (:meth:`AssumedPlan.shifted`, docs/formulation.md §4) - at step 0 its part of the initial plan, known to all;
* once it is lost (its liveliness token went, or it never came), the set it can reach from its last known plan
  (:meth:`AssumedPlan.reachable`).

Every plan is decoded and validated (:func:`~drmpc.exchange.decode_plan`), then checked against what the receiver
can know from the scenario (:class:`PlanLimits`, :meth:`Inbox.check_plan`): it must be for the receiver's current
step (one for the next step is held until then, one older is stale), announce at least the sender's scenario
margins s_j(k) (and not more than the reach bound above them), keep every state within the workspace grown by the
reach bound N dt s_bar_j, move no further between stages than one step's input allows, and stay within the sender's
compatibility bound of its previous announcement shifted by the steps between them; a hold-mode sender's hold point
must lie within the workspace's reach and within n Delta_j (+ HOLD_SLACK) of the previous announcement's, n steps
before (Delta_j = 2 beta_j + eps_p_j(N), how far a hold point moves in one step). A strict-mode sender's hold point
is its goal, which no receiver uses: it is not checked. A late neighbour's plan is shifted with its hold point's
spread grown by Delta_j per missed step, so the receiver's hold row against it holds whatever the neighbour did
(docs/formulation.md §6). A plan after one that requested a passage q may be that passage step's (its hold point
in the passage box about q): it is exempt from the compatibility and hold checks; a silent neighbour whose
newest plan requested may have jumped, so its stop set is not capped (docs/formulation.md §9.2).
A plan failing a check is dropped with its reason (counted in ``bad_by_reason``, a
``bad_message`` event); a sender whose plans fail these checks ``max_bad_plans`` times in a row is no longer
trusted and from then on treated as lost, without the ``stop_steps`` cap (its robot may still be moving). Of the
plans of one step that pass, the newest wins. A lost neighbour's later plans are ignored.
"""

from __future__ import annotations

import queue
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...agents.passage import PASS_BOX
from ...core import stagewise
from ...design import AgentParams, hold_step
from ...exchange import AssumedPlan, CodecError, PlanCheck, cover, decode_plan, reach_per_step
from ...scenario import Scenario

#: an event sink: ``event(step, kind, detail, **extra)``
EventSink = Callable[..., None]

#: a sender whose plans fail the receiver's checks this many times in a row is treated as lost
MAX_BAD_PLANS = 3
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
#: at most this many plans of the next step are held per neighbour until that step (the newest ones)
MAX_HELD = 4
#: how many steps along its newest plan a silent or lost neighbour's robot may still have moved before it stopped
#: (the step its process was in, and one whose plan was lost on the way: docs/theory.md, "A peer that hangs")
HOLD_ALONG = 2
#: the reasons that count towards ``max_bad_plans``: a well-formed plan of the sender that is implausible
CONTENT_REASONS = frozenset({"margins", "workspace", "dynamics", "incompatible", "hold"})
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
    passage_box: float = 0.0  # a passage step's hold point from the requested q: sqrt 2 (2 beta + PASS_BOX)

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
            passage_box=float(np.sqrt(2.0)) * (2.0 * float(p.beta) + PASS_BOX),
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


@dataclass
class Neighbour:
    """What an agent knows of one neighbour: its bounds (reach per step, m1 = its margin m(1), w = the
    disturbance on its body per step) and the plans it received."""

    id: str
    index: int
    reach: float
    m1: float
    w: float
    plans: dict[int, AssumedPlan] = field(default_factory=dict)  # received, by step
    seed: AssumedPlan | None = None  # its part of the initial plan: what it announces at step 0
    alive: bool | None = None
    lost_at: int | None = None  # step at which its loss was noticed
    last: AssumedPlan | None = None  # its newest plan when it was lost
    limits: PlanLimits | None = None  # what its plans must satisfy (None: only the codec's checks)
    held: list[tuple[str, bytes, float]] = field(default_factory=list)  # plans of the next step (and when they came)
    bad_in_row: int = 0  # its plans that failed the receiver's checks since its last good one
    capped: bool = True  # when lost: its robot is known to stop within stop_steps (False: it may still move)
    arrived: dict[int, float] = field(default_factory=dict)  # wall-clock time each kept plan came, by step
    seed_at: float | None = None  # wall-clock time of the start (its part of the initial plan is known from then)
    parked: bool = False  # never started (network.start: partial): at its start pose for the whole run

    def since(self, plan: AssumedPlan, now: float) -> float:
        """Wall-clock seconds since ``plan`` (one of its plans, or its seed) came; 0 if not known."""
        at = self.arrived.get(plan.step) if plan is not self.seed else self.seed_at
        return max(now - at, 0.0) if at is not None else 0.0

    def newest(self, at_most: int) -> AssumedPlan | None:
        steps = [s for s in self.plans if s <= at_most]
        return self.plans[max(steps)] if steps else self.seed

    def prune(self, t: int) -> None:
        """Keep its plan of step ``t`` and its newest plan before ``t`` (the one a new plan of t is checked against)."""
        before = [s for s in self.plans if s < t]
        keep = {t, max(before)} if before else {t}
        for s in [s for s in self.plans if s not in keep]:
            del self.plans[s]
            self.arrived.pop(s, None)


class Inbox:
    """Agent ``me``'s neighbours' plans; ``event`` receives what happened (late plans, losses, bad messages)."""

    def __init__(
        self,
        me: str,
        neighbours: Iterable[Neighbour],
        check: PlanCheck,
        *,
        stop_steps: int | None = None,
        event: EventSink | None = None,
        max_bad_plans: int = MAX_BAD_PLANS,
        dt: float | None = None,
    ) -> None:
        if int(max_bad_plans) < 1:
            raise ValueError(f"max_bad_plans must be at least 1, got {max_bad_plans!r}")
        self.me = me
        self.max_bad_plans = int(max_bad_plans)
        self.nb: dict[str, Neighbour] = {n.id: n for n in neighbours}
        self.check = check
        self.stop_steps = stop_steps
        self.dt = dt  # the sampling time: converts the wall-clock time since a plan into steps (None: steps only)
        self.event: EventSink = event or (lambda *args, **kw: None)
        self.queue: queue.Queue[tuple[str, Any, Any, float]] = queue.Queue()
        self.stops: dict[str, AssumedPlan] = {}  # the stop sets of the silent and lost neighbours, last step
        self.counters: dict[str, Any] = {
            "plans_received": 0,
            "plans_on_time": 0,
            "late_plans": 0,
            "stale_plans": 0,
            "replaced_plans": 0,
            "ignored_from_lost": 0,
            "neighbours_lost": 0,
            "neighbours_untrusted": 0,
            "bad_messages": 0,
            "bad_by_reason": {},
        }

    @classmethod
    def for_agent(
        cls,
        scenario: Scenario,
        params: Sequence[AgentParams],
        index: int,
        neighbours: Iterable[int],
        check: PlanCheck,
        event: EventSink | None = None,
        *,
        max_bad_plans: int = MAX_BAD_PLANS,
    ) -> Inbox:
        """The inbox of agent ``index`` of ``scenario`` for the neighbours (indices) it must avoid; every
        neighbour's plans are checked against its :class:`PlanLimits` (from ``params``, which
        :func:`~drmpc.design.derive_params` gives for every agent)."""
        dist = scenario.disturbance
        nbs = []
        for j in neighbours:
            p = params[j]
            nbs.append(
                Neighbour(
                    p.id,
                    j,
                    reach_per_step(scenario.dt, p.s_bar, p.rho, p.omega_max),
                    float(p.m[1]),
                    float(dist.position + p.rho * dist.heading),
                    limits=PlanLimits.of(scenario, p, check.steps),
                )
            )
        stop = scenario.network.stop_steps
        return cls(
            params[index].id, nbs, check, stop_steps=stop, event=event, max_bad_plans=max_bad_plans, dt=scenario.dt
        )

    # ------------------------------------------------------------------------------------ arrivals
    def on_plan(self, topic: str, payload: bytes) -> None:
        """Bus callback (any thread): a message under a plan key."""
        self.queue.put(("plan", topic, payload, time.time()))

    def on_alive(self, name: str, alive: bool) -> None:
        """Bus callback (any thread): a liveliness token came or went."""
        self.queue.put(("alive", name, alive, time.time()))

    def bad(self, step: int, reason: str, detail: str, topic: str) -> None:
        """Count a message dropped for ``reason`` (a :class:`CodecError` reason, or a receiver check's: future,
        held_overflow, margins, workspace, dynamics, incompatible) and report it."""
        self.counters["bad_messages"] += 1
        by = self.counters["bad_by_reason"]
        by[reason] = by.get(reason, 0) + 1
        self.event(step, "bad_message", detail, reason=reason, topic=topic)

    def handle(self, item: tuple[str, Any, Any, float], t: int) -> None:
        """Handle one queued arrival during step ``t``."""
        kind, a, b, at = item
        if kind == "alive":
            self.handle_alive(a, b, t)
        else:
            self.handle_plan(a, b, t, at)

    def handle_alive(self, name: str, alive: bool, t: int) -> None:
        """A neighbour's liveliness token appeared (``alive``) or disappeared (its process is gone)."""
        nb = self.nb.get(name)
        if nb is None:
            return
        if alive:
            if nb.lost_at is None:
                nb.alive = True
        elif nb.alive and nb.lost_at is None:
            self.lose(nb.id, t, "neighbour_lost", "its liveliness token disappeared (process gone)")

    def handle_plan(self, topic: str, payload: bytes, t: int, at: float | None = None) -> None:
        """A message under ``topic`` (``agent/<id>/plan``) during step ``t``, that came at wall-clock time ``at``
        (default now): kept, held, or dropped and counted."""
        at = time.time() if at is None else float(at)
        parts = topic.split("/")
        key_sender = parts[1] if len(parts) == 3 and parts[0] == "agent" and parts[2] == "plan" else None
        if key_sender is None:
            self.bad(t, "topic", f"unexpected topic {topic!r}", topic)
            return
        if key_sender == self.me:
            return  # our own plan, echoed back by the bus
        try:
            plan, _ = decode_plan(payload, self.check, key_sender)
        except CodecError as exc:
            self.bad(t, exc.reason, str(exc), topic)
            return
        nb = self.nb.get(plan.agent_id)
        if nb is None:
            return  # an agent that is not our neighbour
        if nb.lost_at is not None:
            self.counters["ignored_from_lost"] += 1
            return
        if plan.step < t:
            self.counters["stale_plans"] += 1  # a plan of a step already past: too late to be used
            return
        if plan.step == t + 1:
            # an early plan of the next step (the sender is a step ahead): checked when we get there
            nb.held.append((topic, bytes(payload), at))
            if len(nb.held) > MAX_HELD:
                nb.held.pop(0)
                self.bad(t, "held_overflow", f"more than {MAX_HELD} plans of step {t + 1} from {nb.id}", topic)
            return
        if plan.step > t:
            self.bad(t, "future", f"a plan of {nb.id} for step {plan.step}, this agent is at step {t}", topic)
            return
        failed = self.check_plan(nb, plan)
        if failed is not None:
            reason, detail = failed
            self.bad(t, reason, f"{reason}: plan of {nb.id} for step {plan.step}: {detail}", topic)
            nb.bad_in_row += 1
            if nb.bad_in_row >= self.max_bad_plans:
                nb.capped = False
                self.counters["neighbours_untrusted"] += 1
                why = f"{nb.bad_in_row} plans in a row failed the receiver's checks (the last: {reason})"
                self.lose(nb.id, t, "neighbour_untrusted", why)
            return
        nb.bad_in_row = 0
        if plan.step in nb.plans:
            self.counters["replaced_plans"] += 1
        else:
            self.counters["plans_received"] += 1
        nb.plans[plan.step] = plan  # the newest valid plan of the step wins
        nb.arrived[plan.step] = at
        if nb.alive is None:
            nb.alive = True
        nb.prune(t)

    def check_plan(self, nb: Neighbour, plan: AssumedPlan) -> tuple[str, str] | None:
        """``(reason, detail)`` when the decoded ``plan`` of ``nb`` fails the receiver's checks, else ``None``:
        :meth:`PlanLimits.check`, then compatibility with its newest plan of an earlier step (or its initial plan)."""
        if nb.limits is None:
            return None
        failed = nb.limits.check(plan)
        if failed is not None:
            return failed
        prev = nb.newest(plan.step - 1)
        if prev is None or nb.limits.jumped(plan, prev):
            return None
        return nb.limits.hold_moved(plan, prev) or nb.limits.compatible(plan, prev)

    def release_held(self, t: int) -> None:
        """At the start of step ``t``: handle the plans of step t that came early, in the order they came."""
        for nb in self.nb.values():
            held, nb.held = nb.held, []
            for topic, payload, at in held:
                self.handle_plan(topic, payload, t, at)

    def drain(self, t: int, until: float) -> None:
        """Handle messages until every neighbour that is not lost has its plan of step t, or ``until``."""
        self.release_held(t)
        while True:
            waiting = [nb for nb in self.nb.values() if nb.lost_at is None and t not in nb.plans]
            if not waiting:
                # still handle whatever is already queued (liveliness changes, bad messages)
                while True:
                    try:
                        self.handle(self.queue.get_nowait(), t)
                    except queue.Empty:
                        return
            remaining = until - time.time()
            if remaining <= 0:
                return
            try:
                item = self.queue.get(timeout=remaining)
            except queue.Empty:
                return
            self.handle(item, t)

    # ------------------------------------------------------------------------------------ losses
    def seed(self, X: np.ndarray, params: Sequence[AgentParams], at: float | None = None) -> None:
        """Every neighbour's first announced plan: its part ``X[j]`` of the initial plan, known to all, with its
        hold point (the goal in the strict mode; where the plan ends, i.e. where it starts, in the hold mode),
        from the wall-clock time ``at`` (the run's start; default now)."""
        at = time.time() if at is None else float(at)
        for nb in self.nb.values():
            p = params[nb.index]
            hold = X[nb.index][-1, :2].copy() if p.mode == "hold" else np.asarray(p.goal, float).copy()
            nb.seed = AssumedPlan(nb.id, 0, X[nb.index].copy(), p.s.copy(), p.body, hold)
            nb.seed_at = at

    def lose(self, name: str, t: int, kind: str, why: str) -> None:
        """From step ``t`` on, neighbour ``name`` is an obstacle: the set it can reach from its newest plan."""
        nb = self.nb[name]
        nb.lost_at = t
        nb.alive = False
        nb.last = nb.newest(10**9)
        self.counters["neighbours_lost"] += 1
        last = nb.last.step if nb.last is not None else None
        self.event(
            t,
            kind,
            f"{nb.id}: {why}; from now on an obstacle: the set it can reach from its plan of step {last}",
            neighbour=nb.id,
            last_plan_step=last,
        )

    def park(self, name: str, start: np.ndarray, why: str) -> None:
        """Neighbour ``name`` never started (``network.start: partial``): from step 0 on a static obstacle parked at
        its start pose (its robot never gets a command, so it does not move), its body grown by the constant margin
        w_j, one step's disturbance on its body (:meth:`stop_set`; the initial plan was made around the same set,
        :func:`~drmpc.run.distributed.initial.plan_around_parked`)."""
        nb = self.nb[name]
        N = nb.seed.N if nb.seed is not None else self.check.horizon
        body = nb.seed.body if nb.seed is not None else self.check.bodies[name]
        s = nb.seed.margins.copy() if nb.seed is not None else np.zeros(N + 1)
        nb.seed = AssumedPlan(name, 0, np.repeat(np.asarray(start, float)[None, :], N + 1, axis=0), s, body)
        nb.parked = True
        self.lose(name, 0, "neighbour_missing", why)

    def lose_unseen(self) -> None:
        """At the end of the first deadline: neighbours never seen (no token, no plan) are missing."""
        for nb in self.nb.values():
            if nb.alive is None and nb.lost_at is None and not nb.plans:
                self.lose(nb.id, 0, "neighbour_missing", "never seen by the end of the first deadline")

    # ------------------------------------------------------------------------------------ what to avoid
    def stop_set(self, nb: Neighbour, base: AssumedPlan, t: int, now: float) -> AssumedPlan:
        """Where ``nb``'s robot can be from step ``t`` on if it stopped after its plan ``base`` (hung, dead or
        stopped): :meth:`AssumedPlan.reachable` along :data:`HOLD_ALONG` steps of that plan, its base stopping
        it within ``stop_steps``; untrusted (its robot may still be moving): from base's stage 0 with no cap.
        Grown by the wall-clock time since ``base`` came when that is more steps than t - base.step."""
        elapsed = nb.since(base, now) / self.dt if self.dt else None
        if nb.parked:  # never started: static at its start pose, margin w_j (docs/formulation.md §4.4)
            return base.reachable(t, 0.0, nb.w, 0, 0.0)
        if not nb.capped or base.passage is not None:  # untrusted, or it may have jumped a passage since base
            return base.reachable(t, nb.reach, nb.m1, None, nb.w, elapsed=elapsed)
        return base.reachable(t, nb.reach, nb.m1, self.stop_steps, nb.w, along=HOLD_ALONG, elapsed=elapsed)

    def assumed(self, t: int, own: AssumedPlan, now: float | None = None) -> dict[str, AssumedPlan]:
        """The announced sets for step t (at wall-clock time ``now``, default now): ``own`` and the neighbours'
        fresh ones; for a silent neighbour (no plan of step t) one set per stage holding both its newest plan
        shifted (it is running, its plan is late) and its stop set (its process hung or died:
        :meth:`stop_set`); for a lost one its stop set. The stop sets of this step stay in :attr:`stops` (by
        neighbour id) for a braking plan (:mod:`drmpc.run.distributed.brake`)."""
        now = time.time() if now is None else float(now)
        out: dict[str, AssumedPlan] = {self.me: own}
        self.stops = {}
        for nb in self.nb.values():
            if nb.lost_at is not None:
                base = nb.last or nb.newest(t)
                if base is not None:
                    out[nb.id] = self.stops[nb.id] = self.stop_set(nb, base, t, now)
                continue
            if t in nb.plans:
                self.counters["plans_on_time"] += 1
                out[nb.id] = nb.plans[t]
                continue
            old = nb.newest(t)
            if old is None:  # pragma: no cover - every neighbour is seeded with its initial plan
                continue
            if t == 0:  # its initial plan is what it announces at step 0, known to all: nothing is missing
                out[nb.id] = old
                why = f"no plan of {nb.id} for step 0 yet: using its initial plan"
                self.event(0, "late_plan", why, neighbour=nb.id, missed=0)
                continue
            n = t - old.step
            self.counters["late_plans"] += 1
            self.stops[nb.id] = self.stop_set(nb, old, t, now)
            shifted = old.shifted(n, reach=nb.reach, hold_step=nb.limits.hold_step if nb.limits else 0.0)
            out[nb.id] = cover(shifted, self.stops[nb.id])
            self.event(
                t,
                "late_plan",
                f"no plan of {nb.id} for step {t} by the deadline ({nb.since(old, now):.2f} s since its plan of "
                f"step {old.step}): avoiding both its plan of step {old.step} shifted by {n} (stage k takes the "
                f"margin s(k + {n})) and where its robot can be if it stopped after that plan",
                neighbour=nb.id,
                missed=n,
            )
        return out
