"""The distributed runtime: one :class:`AgentNode` per robot, a :class:`Recorder`, any :class:`~drmpc.exchange.PlanBus`.

Same agents, other bus and clock (docs/architecture.md): an :class:`AgentNode` wraps the very
:class:`~drmpc.agents.agent.Agent` the simulator drives, owns its robot's plant (its own disturbance stream
:func:`~drmpc.run.team.agent_rng`, so a run is reproducible) and, every step t:

1. publishes its assumed plan xi_hat(.|t) with its announced margins (a PLAN message);
2. waits for its neighbours' plans of step t, at most ``network.deadline`` seconds (``first_deadline`` for
   step 0); a neighbour whose plan is late or lost is replaced by its newest plan, shifted and grown
   (:meth:`AssumedPlan.shifted`, docs/formulation.md §4), and one whose process is gone (its liveliness token
   disappeared) by the set it can reach from its last known state (:meth:`AssumedPlan.reachable`);
3. solves (``Agent.step``), applies the input to its plant, and publishes a RECORD (state, input, solve
   statistics, new events, counters) for the recorder.

Every received message is decoded and validated (:mod:`drmpc.exchange.codec`); a bad one is dropped and counted,
never trusted and never fatal. The :class:`Recorder` computes the joint initial plan once (so every agent
starts from bit-identical numbers, also across machines), serves it to the agents (``initial/<id>``) once all
are up (a start barrier), gathers the records and writes the same run folder as ``drmpc run``.

With no faults every agent computes exactly what the simulator computes for it, so ``drmpc launch``
reproduces ``drmpc run`` (same seed) to the last bit.
"""

from __future__ import annotations

import os
import queue
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..agents import Agent, SolverPool
from ..core import describe
from ..design import AgentParams, Report, derive_params, require_guarantees
from ..errors import RuntimeFailure, ScenarioError
from ..exchange import (
    INITIAL,
    RECORD,
    AssumedPlan,
    CodecError,
    PlanBus,
    PlanCheck,
    check_run_id,
    decode_plan,
    decode_tree,
    encode_plan,
    encode_tree,
    initial_topic,
    plan_topic,
    reach_per_step,
    record_topic,
)
from ..log import RunLog
from ..plant import Plant
from ..scenario import Scenario

#: keep at most this many events of one kind per agent in the log (all are counted)
MAX_EVENTS_PER_KIND = 200


@dataclass
class Faults:
    """Fault injection for tests and drills (``drmpc agent --delay-steps/--crash-at/--inject-bad``).

    ``delay_steps``: the plans of these steps are published ``delay_s`` seconds late (default: twice the
    deadline), past the neighbours' deadline. ``crash_at``: the process kills itself (SIGKILL, no clean-up)
    right after publishing its plan of that step. ``inject_bad``: at that step the agent also publishes one
    malformed message of each kind under its own key. ``fail_steps``: its solver fails at these steps.
    """

    delay_steps: frozenset[int] = frozenset()
    delay_s: float | None = None
    crash_at: int | None = None
    inject_bad: int | None = None
    fail_steps: frozenset[int] = frozenset()


def parse_steps(text: str) -> frozenset[int]:
    """``"3-5"``, ``"2,7"`` or ``"3-5,9"`` -> the set of steps."""
    out: set[int] = set()
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            continue
        a, _, b = part.partition("-")
        try:
            lo, hi = int(a), int(b) if b else int(a)
        except ValueError:
            raise ScenarioError("--delay-steps", f"expected steps like 3-5 or 2,7, found {text!r}") from None
        if lo < 0 or hi < lo:
            raise ScenarioError("--delay-steps", f"expected an increasing range of steps >= 0, found {part!r}")
        out.update(range(lo, hi + 1))
    return frozenset(out)


# ---------------------------------------------------------------------------------------------------------
# the initial plan: computed once, served to every agent


@dataclass
class Prepared:
    params: list[AgentParams]
    report: Report
    init: Any  # drmpc.agents.initial.InitialPlan
    method: str
    build_s: float


def prepare_initial(scenario: Scenario, method: str | None = None, *, force: bool = False) -> Prepared:
    """Parameters, the §8 report and the joint initial plan, exactly as :func:`drmpc.run.team.run` computes them
    (raises :class:`GuaranteeError` when a condition fails and the run is not forced)."""
    from .team import DistributedTeam

    method = method or scenario.controller.method
    team = DistributedTeam(scenario, method)
    require_guarantees(scenario, method, team.report, force=force)
    init = team.plan_initial()
    require_guarantees(scenario, method, team.report, force=force, field="controller.initial_plan")
    return Prepared(team.params, team.report, init, method, team.build_s)


def _warm_of(init: Any, i: int) -> dict[str, Any]:
    """Agent i's warm-start data of the initial plan, as plain arrays (the arguments of Agent.initialise)."""
    from ..agents import warm_to_tree

    return warm_to_tree(init.warm[i])


def initial_message(scenario: Scenario, prepared: Prepared, i: int, start_time: float, missing: list[str]) -> bytes:
    """The INITIAL message of agent i: every agent's t = 0 plan (its neighbours' first announced sets), its
    own inputs and warm start, and the wall-clock start time (for ``network.period``)."""
    init = prepared.init
    tree = {
        "X": init.X,
        "U": init.U[i],
        "warm": _warm_of(init, i),
        "start_time": float(start_time),
        "missing": list(missing),
        "method": prepared.method,
        "status": str(init.status),
    }
    return encode_tree(INITIAL, scenario.fingerprint(), "recorder", 0, tree)


# ---------------------------------------------------------------------------------------------------------
# one agent


@dataclass
class _Neighbour:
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


class AgentNode:
    """Agent ``agent_id`` of ``scenario`` on a bus. Build, then :meth:`run`."""

    def __init__(
        self,
        scenario: Scenario,
        agent_id: str,
        bus: PlanBus,
        *,
        method: str | None = None,
        steps: int | None = None,
        faults: Faults | None = None,
        log: Callable[[str], None] | None = None,
    ) -> None:
        ids = list(scenario.agent_ids)
        if agent_id not in ids:
            raise ScenarioError("--id", f"{agent_id!r} is not an agent of {scenario.name!r}; its agents are {ids}")
        self.scenario = scenario
        self.id = agent_id
        self.index = ids.index(agent_id)
        self.bus = bus
        self.method = method or scenario.controller.method
        self.steps = int(steps if steps is not None else scenario.steps)
        self.faults = faults or Faults()
        self.log = log or (lambda msg: None)
        self.fingerprint = scenario.fingerprint()
        t0 = time.perf_counter()
        self.params, self.report = derive_params(scenario, self.method)
        self.pool = SolverPool(scenario.controller.solver)
        self.agent = Agent(scenario, self.params, self.index, self.pool)
        self.build_s = time.perf_counter() - t0
        if self.faults.fail_steps:
            self.agent.force_failure(set(self.faults.fail_steps))
        self.plant = Plant(scenario)
        self.check = PlanCheck(self.fingerprint, scenario.horizon, {p.id: p.body for p in self.params}, self.steps)
        dist = scenario.disturbance
        self.nb: dict[str, _Neighbour] = {}
        for j in self.agent.neighbours:
            p = self.params[j]
            self.nb[p.id] = _Neighbour(
                p.id,
                j,
                float(p.e),
                reach_per_step(scenario.dt, p.s_bar, p.rho, p.omega_max),
                float(dist.position + p.rho * dist.heading),
            )
        self.inbox: queue.Queue[tuple[str, Any, Any, float]] = queue.Queue()
        self.events: list[dict[str, Any]] = []
        self._new_events: list[dict[str, Any]] = []
        self._kind_count: dict[str, int] = {}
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
        self.start_time: float | None = None
        self._timers: list[threading.Timer] = []
        self.step_ms: list[float] = []
        self.wait_ms: list[float] = []
        self.plan_bytes = 0

    # ---------------------------------------------------------------------------------------- inbox
    def _on_plan(self, topic: str, payload: bytes) -> None:
        self.inbox.put(("plan", topic, payload, time.time()))

    def _on_alive(self, name: str, alive: bool) -> None:
        self.inbox.put(("alive", name, alive, time.time()))

    def event(self, step: int, kind: str, detail: str, **extra: Any) -> None:
        n = self._kind_count.get(kind, 0) + 1
        self._kind_count[kind] = n
        if n > MAX_EVENTS_PER_KIND:
            return
        ev = {"step": int(step), "agent": self.id, "kind": kind, "detail": detail, **extra}
        self.events.append(ev)
        self._new_events.append(ev)

    def _bad(self, step: int, reason: str, detail: str, topic: str) -> None:
        self.counters["bad_messages"] += 1
        by = self.counters["bad_by_reason"]
        by[reason] = by.get(reason, 0) + 1
        self.event(step, "bad_message", detail, reason=reason, topic=topic)

    def _handle(self, item: tuple[str, Any, Any, float], t: int) -> None:
        kind, a, b, _ = item
        if kind == "alive":
            name, alive = a, b
            nb = self.nb.get(name)
            if nb is None:
                return
            if alive:
                if nb.lost_at is None:
                    nb.alive = True
            elif nb.alive and nb.lost_at is None:
                self._lose(nb, t, "neighbour_lost", "its liveliness token disappeared (process gone)")
            return
        topic, payload = a, b
        parts = topic.split("/")
        key_sender = parts[1] if len(parts) == 3 and parts[0] == "agent" and parts[2] == "plan" else None
        if key_sender is None:
            self._bad(t, "topic", f"unexpected topic {topic!r}", topic)
            return
        if key_sender == self.id:
            return  # our own plan, echoed back by the bus
        try:
            plan, _ = decode_plan(payload, self.check, key_sender)
        except CodecError as exc:
            self._bad(t, exc.reason, str(exc), topic)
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

    def _lose(self, nb: _Neighbour, t: int, kind: str, why: str) -> None:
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

    def _drain(self, t: int, until: float) -> None:
        """Handle messages until every neighbour that is not lost has its plan of step t, or ``until``."""
        while True:
            waiting = [nb for nb in self.nb.values() if nb.lost_at is None and t not in nb.plans]
            if not waiting:
                # still handle whatever is already queued (liveliness changes, bad messages)
                while True:
                    try:
                        self._handle(self.inbox.get_nowait(), t)
                    except queue.Empty:
                        return
            remaining = until - time.time()
            if remaining <= 0:
                return
            try:
                item = self.inbox.get(timeout=remaining)
            except queue.Empty:
                return
            self._handle(item, t)

    # ---------------------------------------------------------------------------------------- start
    def initialise(self, tree: dict[str, Any]) -> None:
        """Start from an INITIAL message's content (see :func:`initial_message`)."""
        N, A = self.scenario.horizon, self.scenario.n_agents
        X = np.asarray(tree["X"], float)
        U = np.asarray(tree["U"], float)
        if X.shape != (A, N + 1, 3) or U.shape != (N, 2):
            raise RuntimeFailure(f"initial plan of shape {X.shape}/{U.shape}, expected {(A, N + 1, 3)}/{(N, 2)}")
        from ..agents import warm_from_tree

        self.agent.initialise(X[self.index], U, **warm_from_tree(dict(tree.get("warm") or {})))
        # every agent's first announced plan is its part of the initial plan, known to all
        for nb in self.nb.values():
            p = self.params[nb.index]
            nb.seed = AssumedPlan(nb.id, 0, X[nb.index].copy(), p.s.copy(), p.body)
        self.start_time = float(tree.get("start_time", time.time()))
        if self.id in tree.get("missing", []):
            raise RuntimeFailure(f"{self.id} joined after the run had started without it")
        for name in tree.get("missing", []):
            nb = self.nb.get(name)
            if nb is not None:
                self._lose(nb, 0, "neighbour_missing", "it was not up when the run started")

    def fetch_initial(self, timeout: float) -> dict[str, Any]:
        """Ask the recorder for this agent's INITIAL message until it answers (the start barrier)."""
        t_end = time.time() + timeout
        last = "no answer"
        while time.time() < t_end:
            data = self.bus.request(initial_topic(self.id), timeout=min(1.0, max(t_end - time.time(), 0.05)))
            if data is not None:
                try:
                    tree, h = decode_tree(data, self.fingerprint, INITIAL)
                    return tree
                except CodecError as exc:
                    last = str(exc)
                    self._bad(0, exc.reason, f"initial plan: {exc}", initial_topic(self.id))
            time.sleep(0.1)
        raise RuntimeFailure(
            f"{self.id}: no initial plan from the recorder within {timeout:g} s ({last}); is 'drmpc record' (or "
            "'drmpc launch') running with the same scenario and run id, and can this agent reach it?"
        )

    def compute_initial(self) -> dict[str, Any]:
        """The initial plan computed here (``--initial local``): deterministic on one machine."""
        prepared = prepare_initial(self.scenario, self.method, force=True)
        init = prepared.init
        return {"X": init.X, "U": init.U[self.index], "warm": _warm_of(init, self.index), "start_time": time.time()}

    # ---------------------------------------------------------------------------------------- faults
    def _publish_plan(self, t: int, payload: bytes) -> None:
        if t in self.faults.delay_steps:
            delay = self.faults.delay_s if self.faults.delay_s is not None else 2.0 * self.scenario.network.deadline
            timer = threading.Timer(delay, self.bus.publish, args=(plan_topic(self.id), payload))
            timer.daemon = True
            timer.start()
            self._timers.append(timer)
            self.event(t, "delayed_plan", f"fault injection: plan of step {t} published {delay:g} s late")
        else:
            self.bus.publish(plan_topic(self.id), payload)
        if self.faults.inject_bad == t:
            self._inject_bad(t, payload)
        if self.faults.crash_at == t:
            self.log(f"{self.id}: fault injection: crashing at step {t}")
            sys.stdout.flush()
            os.kill(os.getpid(), signal.SIGKILL)

    def _inject_bad(self, t: int, good: bytes) -> None:
        """One malformed message of each kind under this agent's own plan key (the receivers must drop them)."""
        bad = bad_messages(self.agent.assumed_plan(t), self.fingerprint, t)
        for payload in bad.values():
            self.bus.publish(plan_topic(self.id), payload)
        self.event(t, "injected_bad", f"fault injection: published {len(bad)} malformed plans: {', '.join(bad)}")

    # ---------------------------------------------------------------------------------------- loop
    def assumed_neighbours(self, t: int) -> dict[str, AssumedPlan]:
        """The neighbours' announced sets for step t: fresh, shifted (late) or reachable (lost)."""
        out: dict[str, AssumedPlan] = {self.id: self.agent.assumed_plan(t)}
        stop = self.scenario.network.stop_steps
        for nb in self.nb.values():
            if nb.lost_at is not None:
                base = nb.last or nb.newest(t)
                if base is not None:
                    out[nb.id] = base.reachable(t, nb.reach, nb.m1, stop)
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

    def run(self) -> dict[str, Any]:
        """Run every step; returns the final record's content."""
        sc, net = self.scenario, self.scenario.network
        x = np.asarray(sc.agents[self.index].start_array, float)
        assert self.start_time is not None, "initialise() first"
        for t in range(self.steps):
            t_begin = time.time()
            if net.period is not None:
                t_sched = self.start_time + t * net.period
                if t_sched > t_begin:
                    time.sleep(t_sched - t_begin)
                elif t > 0 and t_begin - t_sched > net.period:
                    self.event(t, "overrun", f"step {t} started {t_begin - t_sched:.3f} s behind schedule")
                t_begin = max(t_begin, t_sched)
            plan = self.agent.assumed_plan(t)
            payload = encode_plan(plan, self.fingerprint)
            self.plan_bytes = len(payload)
            self._publish_plan(t, payload)
            deadline = net.first_deadline if t == 0 else net.deadline
            t_wait = time.time()
            self._drain(t, t_begin + deadline if net.period is not None else t_wait + deadline)
            if t == 0:
                for nb in self.nb.values():
                    if nb.alive is None and nb.lost_at is None and not nb.plans:
                        self._lose(nb, 0, "neighbour_missing", "never seen by the end of the first deadline")
            wait_ms = (time.time() - t_wait) * 1e3
            plans = self.assumed_neighbours(t)
            res = self.agent.step(t, x, plans)
            x_next, w = self.plant.step(self.index, x, res.u)
            if res.status != "ok":
                self.event(t, res.status, res.detail)
            step_ms = (time.time() - t_begin) * 1e3
            self.step_ms.append(step_ms)
            self.wait_ms.append(wait_ms)
            record = {
                "step": t,
                "x": x,
                "u": res.u,
                "w": w,
                "x_next": x_next,
                "X": res.X,
                "status": res.status,
                "detail": res.detail,
                "solve_ms": float(res.solve_ms),
                "iterations": int(res.iterations),
                "cost": float(res.cost),
                "wait_ms": wait_ms,
                "step_ms": step_ms,
                "plan_bytes": self.plan_bytes,
                "events": self._new_events,
                "counters": self.counters,
                "done": False,
            }
            self._new_events = []
            self.bus.publish(record_topic(self.id), encode_tree(RECORD, self.fingerprint, self.id, t, record))
            late = [k for k, p in plans.items() if p.step != t]
            self.log(
                f"{self.id}: step {t} {res.status} solve {res.solve_ms:.1f} ms, waited {wait_ms:.1f} ms"
                + (f", not fresh: {late}" if late else "")
            )
            x = x_next
        final = {
            "step": self.steps,
            "x": x,
            "done": True,
            "events": self._new_events,
            "counters": self.counters,
            "build_s": self.build_s,
            "step_ms": np.asarray(self.step_ms, float),
            "wait_ms": np.asarray(self.wait_ms, float),
            "plan_bytes": self.plan_bytes,
        }
        self._new_events = []
        self.bus.publish(record_topic(self.id), encode_tree(RECORD, self.fingerprint, self.id, self.steps, final))
        return final

    def start(self, initial: dict[str, Any] | None = None, *, local: bool = False) -> None:
        """Subscribe, announce liveliness, get the initial plan (given, computed here, or from the recorder)."""
        self.bus.subscribe("agent/*/plan", self._on_plan)
        self.bus.watch_alive(self._on_alive)
        self.bus.declare_alive(self.id)
        if initial is None:
            initial = self.compute_initial() if local else self.fetch_initial(3 * self.scenario.network.first_deadline)
        self.initialise(initial)

    def close(self) -> None:
        for tm in self._timers:
            tm.join(timeout=5.0)
        time.sleep(0.2)  # let the final record leave before the liveliness token goes
        self.bus.close()


def bad_messages(plan: AssumedPlan, fingerprint: str, t: int) -> dict[str, bytes]:
    """Malformed variants of a good plan message, one per check a receiver makes (for fault injection/tests)."""
    good = encode_plan(plan, fingerprint)
    other = "0123456789abcdef" if fingerprint != "0123456789abcdef" else "fedcba9876543210"
    nan_states = plan.states.copy()
    nan_states[3, 0] = np.nan
    out = {
        "garbage": b"\x00not a drmpc message\xff" * 3,
        "truncated": good[: len(good) // 2],
        "magic": b"XXXX" + good[4:],
        "version": good[:4] + bytes([99]) + good[5:],
        "fingerprint": encode_plan(plan, other),
        "nonfinite": encode_plan(replace(plan, states=nan_states), fingerprint),
        "shape": encode_plan(replace(plan, states=plan.states[:-1], margins=plan.margins[:-1]), fingerprint),
        "step": encode_plan(replace(plan, step=10**6), fingerprint),
        "sender": encode_plan(replace(plan, agent_id=plan.agent_id + "x"), fingerprint),
        "body": encode_plan(replace(plan, body=plan.body.grow(0.05)), fingerprint),
    }
    return out


# ---------------------------------------------------------------------------------------------------------
# the recorder


class Recorder:
    """Serves the initial plan, gathers every agent's records and turns them into a :class:`RunLog`."""

    def __init__(
        self,
        scenario: Scenario,
        bus: PlanBus,
        prepared: Prepared,
        *,
        steps: int | None = None,
        run_id: str = "",
        log: Callable[[str], None] | None = None,
    ) -> None:
        self.scenario = scenario
        self.bus = bus
        self.prepared = prepared
        self.steps = int(steps if steps is not None else scenario.steps)
        self.run_id = run_id
        self.log = log or (lambda msg: None)
        self.fingerprint = scenario.fingerprint()
        self.ids = list(scenario.agent_ids)
        self.records: dict[str, dict[int, dict[str, Any]]] = {a: {} for a in self.ids}
        self.final: dict[str, dict[str, Any]] = {}
        self.alive: dict[str, bool] = {}
        self.lost: dict[str, float] = {}
        self.bad: dict[str, int] = {}
        self.plan_sizes: list[int] = []
        self.latency_ms: list[float] = []
        self.record_sizes: list[int] = []
        self.inbox: queue.Queue[tuple[str, Any, Any, float]] = queue.Queue()
        self.released: float | None = None
        self.missing: list[str] = []
        self.start_time = 0.0
        self._lock = threading.Lock()
        self.t_ready = time.time()

    def start(self) -> None:
        self.bus.subscribe("agent/*/record", lambda topic, p: self.inbox.put(("record", topic, p, time.time())))
        self.bus.subscribe("agent/*/plan", lambda topic, p: self.inbox.put(("plan", topic, p, time.time())))
        self.bus.watch_alive(lambda name, alive: self.inbox.put(("alive", name, alive, time.time())))
        self.bus.serve("initial/*", self._serve_initial)
        self.bus.declare_alive("recorder")
        self.t_ready = time.time()

    def _serve_initial(self, topic: str) -> bytes | None:
        aid = topic.rsplit("/", 1)[-1]
        if aid not in self.ids:
            return None
        with self._lock:
            if self.released is None:
                up = [a for a in self.ids if self.alive.get(a)]
                waited = time.time() - self.t_ready
                if len(up) < len(self.ids) and waited < self.scenario.network.first_deadline:
                    return None  # the start barrier: wait until every agent is up
                self.released = time.time()
                self.missing = [a for a in self.ids if not self.alive.get(a)]
                period = self.scenario.network.period
                self.start_time = self.released + (min(1.0, 5 * period) if period is not None else 0.0)
                if self.missing:
                    self.log(f"recorder: starting without {self.missing} (not up after {waited:.1f} s)")
            i = self.ids.index(aid)
            return initial_message(self.scenario, self.prepared, i, self.start_time, self.missing)

    def _handle(self, item: tuple[str, Any, Any, float]) -> None:
        kind, a, b, t_recv = item
        if kind == "alive":
            name, alive = a, b
            if name not in self.ids:
                return
            with self._lock:
                was = self.alive.get(name)
                self.alive[name] = bool(alive)
            if was and not alive and name not in self.final:
                self.lost[name] = t_recv
            return
        topic, payload = a, b
        if kind == "plan":
            self.plan_sizes.append(len(payload))
            try:
                from ..exchange import decode_header

                h = decode_header(payload)
                self.latency_ms.append((t_recv - h.send_time) * 1e3)
            except CodecError:
                pass
            return
        parts = topic.split("/")
        sender = parts[1] if len(parts) == 3 else ""
        try:
            tree, h = decode_tree(payload, self.fingerprint, RECORD)
            if h.sender != sender or sender not in self.ids:
                raise CodecError("sender", f"record of {h.sender!r} under the key of {sender!r}")
        except CodecError as exc:
            self.bad[exc.reason] = self.bad.get(exc.reason, 0) + 1
            return
        self.record_sizes.append(len(payload))
        if tree.get("done"):
            self.final[sender] = tree
        else:
            self.records[sender][int(h.step)] = tree

    def finished(self) -> bool:
        return all(a in self.final or a in self.lost or a in self.missing for a in self.ids)

    @property
    def lost_agents(self) -> set[str]:
        """Agents whose liveliness went before their final record came (a finished agent also leaves)."""
        return {a for a in self.lost if a not in self.final} | set(self.missing)

    def collect(self, timeout: float) -> None:
        """Handle messages until every agent is done or lost (or ``timeout`` seconds)."""
        t_end = time.time() + timeout
        while time.time() < t_end:
            try:
                self._handle(self.inbox.get(timeout=0.1))
            except queue.Empty:
                pass
            if self.finished():
                # anything still on its way (a finished agent's final record may trail its liveliness)
                t_grace = time.time() + (1.0 if self.lost_agents else 0.2)
                while time.time() < t_grace:
                    try:
                        self._handle(self.inbox.get(timeout=0.05))
                    except queue.Empty:
                        pass
                return
        self.log(f"recorder: timed out after {timeout:g} s; writing what arrived")

    def runlog(self, meta_extra: dict[str, Any] | None = None) -> RunLog:
        sc = self.scenario
        A, N, T = sc.n_agents, sc.horizon, self.steps
        pre = self.prepared
        states = np.zeros((A, T + 1, 3))
        inputs = np.zeros((A, T, 2))
        dist = np.zeros((A, T, 3))
        plans = np.full((A, T, N + 1, 3), np.nan)
        solve_ms = np.zeros((A, T))
        iters = np.zeros((A, T), dtype=int)
        status = np.full((A, T), "lost", dtype=object)
        events: list[dict[str, Any]] = []
        done_steps = []
        net: dict[str, Any] = {"agents": {}}
        lost = self.lost_agents
        for i, aid in enumerate(self.ids):
            states[i, 0] = sc.agents[i].start_array
            recs = self.records[aid]
            last = -1
            for t in range(T):
                r = recs.get(t)
                if r is None:
                    states[i, t + 1] = states[i, t]  # no record: the robot is held where it was last known
                    continue
                last = t
                inputs[i, t] = r["u"]
                dist[i, t] = r["w"]
                states[i, t + 1] = r["x_next"]
                plans[i, t] = r["X"]
                solve_ms[i, t] = r["solve_ms"]
                iters[i, t] = r["iterations"]
                status[i, t] = r["status"]
                events.extend(r.get("events", []))
            fin = self.final.get(aid)
            if fin is not None:
                events.extend(fin.get("events", []))
                done_steps.append(T)
            counters = (fin or recs.get(last) or {}).get("counters", {})
            step_ms = np.asarray([recs[t]["step_ms"] for t in sorted(recs)], float)
            wait_ms = np.asarray([recs[t]["wait_ms"] for t in sorted(recs)], float)
            net["agents"][aid] = {
                "completed_steps": last + 1,
                "lost": aid in lost,
                "counters": counters,
                "step_ms": describe(step_ms),
                "wait_ms": describe(wait_ms),
                "plan_bytes": (fin or recs.get(last) or {}).get("plan_bytes"),
            }
            if aid in lost:
                events.append(
                    {
                        "step": last + 1,
                        "agent": aid,
                        "kind": "agent_lost" if aid in self.lost else "agent_missing",
                        "detail": f"{aid} stopped after {last + 1} steps; held at its last recorded state",
                    }
                )
        events.sort(key=lambda e: (e.get("step", 0), str(e.get("agent"))))
        net["recorder"] = {
            "bad_records": self.bad,
            "plan_bytes": describe(np.asarray(self.plan_sizes, float)),
            "record_bytes": describe(np.asarray(self.record_sizes, float)),
            "plan_latency_ms": describe(np.asarray(self.latency_ms, float)),
        }
        counts: dict[str, int] = {}
        for ev in events:
            counts[ev["kind"]] = counts.get(ev["kind"], 0) + 1
        net["event_counts"] = counts
        net["bad_messages"] = sum(int(a["counters"].get("bad_messages", 0)) for a in net["agents"].values())
        net["lost_agents"] = sorted(lost)
        from ..log import package_version, safe_fingerprint

        init = pre.init
        meta = {
            "drmpc_version": package_version(),
            "runtime": "distributed",
            "run_id": self.run_id,
            "initial_plan": {
                "method": init.method,
                "status": init.status,
                "time_s": init.time_s,
                "iterations": init.iterations,
            },
            "fingerprint": safe_fingerprint(sc),
            "network": net,
            **(meta_extra or {}),
        }
        return RunLog(
            scenario=sc,
            method=pre.method,
            states=states,
            inputs=inputs,
            disturbance=dist,
            plans=plans,
            solve_ms=solve_ms,
            iterations=iters,
            status=status,
            events=events,
            report=pre.report.as_dict(),
            params={"d_min": sc.controller.d_min, "agents": {p.id: p.as_dict() for p in pre.params}},
            meta=meta,
            interrupted=len(done_steps) + len(lost) < A,
        )


# ---------------------------------------------------------------------------------------------------------
# launching one process per agent on this machine


def free_ports(n: int) -> list[int]:
    """``n`` distinct TCP ports free on 127.0.0.1 right now."""
    socks, ports = [], []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.bind(("127.0.0.1", 0))
            socks.append(s)
            ports.append(s.getsockname()[1])
    finally:
        for s in socks:
            s.close()
    return ports


def _terminate(procs: list[subprocess.Popen[Any]], grace: float = 3.0) -> None:
    for p in procs:
        if p.poll() is None:
            try:
                p.terminate()
            except OSError:
                pass
    t_end = time.time() + grace
    for p in procs:
        try:
            p.wait(timeout=max(t_end - time.time(), 0.05))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=5)


def launch(
    scenario: Scenario,
    *,
    method: str | None = None,
    steps: int | None = None,
    force: bool = False,
    run_id: str | None = None,
    agent_args: dict[str, list[str]] | None = None,
    configs: dict[str, str] | None = None,
    timeout: float | None = None,
    log: Callable[[str], None] | None = None,
    agent_log_dir: str | os.PathLike[str] | None = None,
) -> RunLog:
    """Run ``scenario`` as one ``drmpc agent`` process per robot plus this process as the recorder, over Zenoh
    on this machine (peers, explicit loopback endpoints, multicast scouting off); returns the recorded log
    (:func:`drmpc.report.save_run` writes its folder).

    ``agent_args``: extra command-line arguments per agent id (fault injection). ``configs``: Zenoh
    configuration files per name (agent ids and ``recorder``, e.g. from ``drmpc zenoh-config``), whose
    endpoints are then used as they are.
    """
    from ..exchange import ZenohBus, require_zenoh

    require_zenoh()
    log = log or (lambda msg: None)
    method = method or scenario.controller.method
    T = int(steps if steps is not None else scenario.steps)
    if T != scenario.steps:
        scenario = replace(scenario, steps=T)
    run_id = check_run_id(run_id or f"{scenario.name}-{uuid.uuid4().hex[:8]}")
    ids = list(scenario.agent_ids)
    work = Path(tempfile.mkdtemp(prefix="drmpc-launch-"))
    import yaml

    from ..core import plain

    scen_file = work / "scenario.yaml"
    scen_file.write_text(yaml.safe_dump(plain(scenario.to_dict(), finite=False), sort_keys=False), encoding="utf-8")
    if configs is None:
        ports = free_ports(len(ids) + 1)
        eps = {name: f"tcp/127.0.0.1:{port}" for name, port in zip(["recorder", *ids], ports, strict=True)}
    t0 = time.time()
    procs: list[subprocess.Popen[Any]] = []
    logs = Path(agent_log_dir) if agent_log_dir is not None else work
    logs.mkdir(parents=True, exist_ok=True)
    bus = None
    try:
        if configs is None:
            bus = ZenohBus(run_id, None, listen=[eps["recorder"]], connect=[eps[a] for a in ids])
        else:
            bus = ZenohBus(run_id, configs["recorder"])
        env = dict(os.environ)
        env.setdefault("PYTHONUNBUFFERED", "1")
        for aid in ids:
            cmd = [sys.executable, "-m", "drmpc", "agent", str(scen_file), "--id", aid, "--run", run_id]
            cmd += ["--method", method]
            if configs is None:
                others = [eps[n] for n in ["recorder", *ids] if n != aid]
                cmd += ["--listen", eps[aid], "--connect", *others]
            else:
                cmd += ["--zenoh", configs[aid]]
            cmd += (agent_args or {}).get(aid, [])
            fh = open(logs / f"{aid}.log", "w", encoding="utf-8")  # noqa: SIM115 - closed with the process
            procs.append(subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env))
            fh.close()
        prepared = prepare_initial(scenario, method, force=force)
        rec = Recorder(scenario, bus, prepared, steps=T, run_id=run_id, log=log)
        rec.start()
        net = scenario.network
        per_step = (net.period or 0.0) + net.deadline + 2.0
        limit = timeout if timeout is not None else 2 * net.first_deadline + 30.0 + T * per_step
        rec.collect(limit)
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pass
        runlog = rec.runlog(
            {
                "wall_s": time.time() - t0,
                "agent_exit_codes": {aid: p.poll() for aid, p in zip(ids, procs, strict=True)},
                "build_s": prepared.build_s,
            }
        )
    finally:
        _terminate(procs)
        if bus is not None:
            bus.close()
        codes = [p.returncode for p in procs]
        if agent_log_dir is not None or (codes and all(c == 0 for c in codes)):
            import shutil

            shutil.rmtree(work, ignore_errors=True)
        else:
            log(f"agent logs kept in {work}")
    return runlog
