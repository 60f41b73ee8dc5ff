"""One agent's view of its neighbours' plans as they arrive: fresh, shifted (late) or reachable (lost).

A plain object, no process, bus or clock of its own: the :class:`~drmpc.run.AgentNode` feeds it every received
message (:meth:`Inbox.on_plan` / :meth:`Inbox.on_alive` queue them from the bus's threads; :meth:`Inbox.drain`
handles them) and asks it, every step t, for the sets to avoid (:meth:`Inbox.assumed`):

* the neighbour's plan of step t when it came in time (fresh);
* otherwise its newest plan, shifted by the n steps it missed and grown by n e
  (:meth:`AssumedPlan.shifted`, docs/formulation.md §4) - at step 0 its part of the initial plan, known to all;
* once it is lost (its liveliness token went, or it never came), the set it can reach from its last known plan
  (:meth:`AssumedPlan.reachable`).

Every plan is decoded and validated (:func:`~drmpc.exchange.decode_plan`): a bad one is dropped and counted, a
duplicate or one older than a plan already held is stale, a lost neighbour's later plans are ignored.
"""

from __future__ import annotations

import queue
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...design import AgentParams
from ...exchange import AssumedPlan, CodecError, PlanCheck, decode_plan, reach_per_step
from ...scenario import Scenario

#: an event sink: ``event(step, kind, detail, **extra)``
EventSink = Callable[..., None]


@dataclass
class Neighbour:
    """What an agent knows of one neighbour: its bounds (e, reach per step, m1) and the plans it received."""

    id: str
    index: int
    e: float
    reach: float
    m1: float
    plans: dict[int, AssumedPlan] = field(default_factory=dict)  # received, by step
    seed: AssumedPlan | None = None  # its part of the initial plan: what it announces at step 0
    alive: bool | None = None
    lost_at: int | None = None  # step at which its loss was noticed
    last: AssumedPlan | None = None  # its newest plan when it was lost

    def newest(self, at_most: int) -> AssumedPlan | None:
        steps = [s for s in self.plans if s <= at_most]
        return self.plans[max(steps)] if steps else self.seed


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
    ) -> None:
        self.me = me
        self.nb: dict[str, Neighbour] = {n.id: n for n in neighbours}
        self.check = check
        self.stop_steps = stop_steps
        self.event: EventSink = event or (lambda *args, **kw: None)
        self.queue: queue.Queue[tuple[str, Any, Any, float]] = queue.Queue()
        self.counters: dict[str, Any] = {
            "plans_received": 0,
            "plans_on_time": 0,
            "late_plans": 0,
            "stale_plans": 0,
            "ignored_from_lost": 0,
            "neighbours_lost": 0,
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
    ) -> Inbox:
        """The inbox of agent ``index`` of ``scenario`` for the neighbours (indices) it must avoid."""
        dist = scenario.disturbance
        nbs = []
        for j in neighbours:
            p = params[j]
            nbs.append(
                Neighbour(
                    p.id,
                    j,
                    float(p.e),
                    reach_per_step(scenario.dt, p.s_bar, p.rho, p.omega_max),
                    float(dist.position + p.rho * dist.heading),
                )
            )
        return cls(params[index].id, nbs, check, stop_steps=scenario.network.stop_steps, event=event)

    # ------------------------------------------------------------------------------------ arrivals
    def on_plan(self, topic: str, payload: bytes) -> None:
        """Bus callback (any thread): a message under a plan key."""
        self.queue.put(("plan", topic, payload, time.time()))

    def on_alive(self, name: str, alive: bool) -> None:
        """Bus callback (any thread): a liveliness token came or went."""
        self.queue.put(("alive", name, alive, time.time()))

    def bad(self, step: int, reason: str, detail: str, topic: str) -> None:
        """Count a message dropped for ``reason`` (a :class:`CodecError` reason) and report it."""
        self.counters["bad_messages"] += 1
        by = self.counters["bad_by_reason"]
        by[reason] = by.get(reason, 0) + 1
        self.event(step, "bad_message", detail, reason=reason, topic=topic)

    def handle(self, item: tuple[str, Any, Any, float], t: int) -> None:
        """Handle one queued arrival during step ``t``."""
        kind, a, b, _ = item
        if kind == "alive":
            self.handle_alive(a, b, t)
        else:
            self.handle_plan(a, b, t)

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

    def handle_plan(self, topic: str, payload: bytes, t: int) -> None:
        """A message under ``topic`` (``agent/<id>/plan``) during step ``t``: kept, or dropped and counted."""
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
        current = nb.newest(t)
        if plan.step in nb.plans or (nb.plans and current is not None and plan.step < current.step):
            self.counters["stale_plans"] += 1  # a duplicate, or older than a plan we already hold
            return
        self.counters["plans_received"] += 1
        nb.plans[plan.step] = plan
        if nb.alive is None:
            nb.alive = True
        keep = nb.newest(t)
        if keep is not None:  # only the newest plan up to now and the ones ahead matter
            for s in [s for s in nb.plans if s < keep.step]:
                del nb.plans[s]

    def drain(self, t: int, until: float) -> None:
        """Handle messages until every neighbour that is not lost has its plan of step t, or ``until``."""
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
    def seed(self, X: np.ndarray, params: Sequence[AgentParams]) -> None:
        """Every neighbour's first announced plan: its part ``X[j]`` of the initial plan, known to all."""
        for nb in self.nb.values():
            p = params[nb.index]
            nb.seed = AssumedPlan(nb.id, 0, X[nb.index].copy(), p.s.copy(), p.body)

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

    def lose_unseen(self) -> None:
        """At the end of the first deadline: neighbours never seen (no token, no plan) are missing."""
        for nb in self.nb.values():
            if nb.alive is None and nb.lost_at is None and not nb.plans:
                self.lose(nb.id, 0, "neighbour_missing", "never seen by the end of the first deadline")

    # ------------------------------------------------------------------------------------ what to avoid
    def assumed(self, t: int, own: AssumedPlan) -> dict[str, AssumedPlan]:
        """The announced sets for step t: ``own`` and the neighbours' fresh, shifted (late) or reachable (lost)."""
        out: dict[str, AssumedPlan] = {self.me: own}
        for nb in self.nb.values():
            if nb.lost_at is not None:
                base = nb.last or nb.newest(t)
                if base is not None:
                    out[nb.id] = base.reachable(t, nb.reach, nb.m1, self.stop_steps)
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
            out[nb.id] = old.shifted(n, nb.e, nb.reach)
            self.event(
                t,
                "late_plan",
                f"no plan of {nb.id} for step {t} by the deadline: using its plan of step {old.step} shifted by "
                f"{n} and grown by {n} e = {n * nb.e:.4g} m",
                neighbour=nb.id,
                missed=n,
            )
        return out
