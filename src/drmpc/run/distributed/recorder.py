"""The recorder of a distributed run: serves the initial plan, gathers every agent's records, writes the log.

The :class:`Recorder` computes the joint initial plan once (:func:`~drmpc.run.prepare_initial`, so every
agent starts from bit-identical numbers, also across machines), serves it to the agents (``initial/<id>``) once
all are up (a start barrier), gathers their RECORD messages and turns them into the same
:class:`~drmpc.log.RunLog` as ``drmpc run`` (:meth:`RunLog.from_records`), with the network's statistics in
``meta["network"]``. A malformed record is dropped and counted, never trusted and never fatal.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ...core import describe
from ...exchange import RECORD, CodecError, PlanBus, decode_header, decode_tree
from ...log import RunLog
from ...scenario import Scenario
from .initial import Prepared, initial_message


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
        """The run's log from the records that arrived; a step without a record holds the robot where it was."""
        sc = self.scenario
        A, T = sc.n_agents, self.steps
        pre = self.prepared
        events: list[dict[str, Any]] = []
        done_steps = []
        net: dict[str, Any] = {"agents": {}}
        lost = self.lost_agents
        for aid in self.ids:
            recs = self.records[aid]
            last = -1
            for t in range(T):
                r = recs.get(t)
                if r is None:
                    continue
                last = t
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
        return RunLog.from_records(
            sc,
            pre.method,
            [self.records[aid] for aid in self.ids],
            T,
            events=events,
            report=pre.report,
            params=pre.params,
            initial_plan=pre.init,
            meta_head={"runtime": "distributed", "run_id": self.run_id},
            meta_tail={"network": net, **(meta_extra or {})},
            interrupted=len(done_steps) + len(lost) < A,
        )
