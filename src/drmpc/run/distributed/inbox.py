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

from ...agents.passage import solo_radius
from ...design import AgentParams
from ...exchange import AssumedPlan, CodecError, PlanCheck, cover, decode_plan, reach_per_step
from ...scenario import Scenario
from .limits import PlanLimits

#: an event sink: ``event(step, kind, detail, **extra)``
EventSink = Callable[..., None]

#: a sender whose plans fail the receiver's checks this many times in a row is treated as lost
MAX_BAD_PLANS = 3
#: at most this many plans of the next step are held per neighbour until that step (the newest ones)
MAX_HELD = 4
#: how many steps along its newest plan a silent or lost neighbour's robot may still have moved before it stopped
#: (the step its process was in, and one whose plan was lost on the way: docs/theory.md, "A peer that hangs")
HOLD_ALONG = 2
#: the reasons that count towards ``max_bad_plans``: a well-formed plan of the sender that is implausible
CONTENT_REASONS = frozenset({"margins", "workspace", "dynamics", "incompatible", "hold", "passage"})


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
    solo: float = float("inf")  # the solo radius of its passage steps about the receiver (agents/passage.py)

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
        self.own: dict[int, AssumedPlan] = {}  # this agent's own announced plans of the last steps (its commitments)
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
                    solo=solo_radius(params[index], p, scenario.dt, scenario.horizon, scenario.controller.d_min),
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
        if prev is None:
            return None
        failed = nb.limits.hold_moved(plan, prev) or nb.limits.compatible(plan, prev)
        if failed is not None and nb.limits.jumped(plan, prev):  # left its announcement: a passage step?
            return self.unannounced_jump(nb, plan, prev)
        return failed

    def unannounced_jump(self, nb: Neighbour, plan: AssumedPlan, prev: AssumedPlan) -> tuple[str, str] | None:
        """``("passage", detail)`` when ``nb`` took the passage step of ``plan`` (after its request ``prev`` of the
        step before) although this agent, within its solo radius then, had not committed to it (its own plan of
        that step did not): the requester may not jump then (docs/formulation.md §9.2). Judged only when prev is
        the plan of the step before and this agent's own plan of that step is known; else ``None``."""
        s = int(plan.step) - 1
        own = self.own.get(s)
        if int(prev.step) != s or own is None or nb.id in own.commit:
            return None
        gap = float(np.linalg.norm(own.states[0, :2] - prev.states[0, :2]))
        if gap >= nb.solo:
            return None
        return "passage", (
            f"a passage step at step {s} without this agent's commitment: it was {gap:.4g} m away, within the "
            f"solo radius {nb.solo:.4g} m, and had not committed"
        )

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
        self.own[int(t)] = own
        for old_step in [k for k in self.own if k < t - 2]:
            del self.own[old_step]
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
