"""The recorder of a distributed run: serves the initial plan, gathers every agent's records, writes the log.

The :class:`Recorder` computes the joint initial plan once (:func:`~drmpc.run.prepare_initial`, so every
agent starts from bit-identical numbers, also across machines) and serves it to the agents (``initial/<id>``)
only once the whole team is up (the start barrier): an agent still missing ``network.first_deadline`` seconds
after the first one came up aborts the run before anybody moves (:attr:`Recorder.aborted`). It gathers the
agents' RECORD messages and turns them into the same :class:`~drmpc.log.RunLog` as ``drmpc run``
(:meth:`RunLog.from_records`), with the network's statistics in ``meta["network"]``.

Nothing is trusted as sent: a record is kept only when its shapes, step (0..T-1, the header's) and sender (the
key's) are right, and the first valid record of an (agent, step) is never replaced; anything else is dropped
with a reason, counted and reported as an event, never fatal. With ``out_dir`` the run folder's
``trajectory.csv`` and ``progress.json`` are rewritten atomically after every completed step, so a killed
recorder leaves every step up to the last complete one. Agents also keep their own records
(:func:`append_record`); :func:`rebuild_log` makes the run's log from those files when the recorder is gone.
"""

from __future__ import annotations

import json
import os
import queue
import struct
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ...core import describe, write_text_atomic
from ...exchange import RECORD, CodecError, PlanBus, decode_header, decode_tree
from ...log import RunLog
from ...scenario import Scenario
from .initial import Prepared, initial_message, plan_around_parked
from .refusals import ACL_LOG, count_refusals

#: the statuses an agent may report for a step
STATUSES = ("ok", "fallback", "kept", "stopped")
#: keep at most this many dropped-record events in the log (all are counted)
MAX_DROP_EVENTS = 200
_LEN = struct.Struct(">I")


# ------------------------------------------------------------------------------------- agents' own logs
def record_log_path(log_dir: str | os.PathLike[str], agent_id: str) -> Path:
    """Where agent ``agent_id`` keeps its own records: ``<log_dir>/<id>.records``."""
    return Path(log_dir) / f"{agent_id}.records"


def append_record(fh: Any, payload: bytes) -> None:
    """Append one encoded RECORD message to an agent's record file (length-prefixed) and flush it to disk."""
    fh.write(_LEN.pack(len(payload)) + payload)
    fh.flush()
    os.fsync(fh.fileno())


def read_records(path: str | os.PathLike[str]) -> Iterator[bytes]:
    """The messages of a record file, in order; a truncated last one (the agent was killed while writing) is
    left out."""
    data = Path(path).read_bytes()
    pos = 0
    while pos + _LEN.size <= len(data):
        (n,) = _LEN.unpack_from(data, pos)
        if pos + _LEN.size + n > len(data):
            return
        yield data[pos + _LEN.size : pos + _LEN.size + n]
        pos += _LEN.size + n


# ------------------------------------------------------------------------------------------ validation
def _array(tree: dict[str, Any], key: str, shape: tuple[int, ...]) -> str | None:
    a = tree.get(key)
    if not isinstance(a, np.ndarray) or a.shape != shape or a.dtype.kind != "f":
        got = a.shape if isinstance(a, np.ndarray) else type(a).__name__
        return f"{key}: expected a float array of shape {shape}, found {got}"
    if not np.all(np.isfinite(a)):
        return f"{key}: non-finite values"
    return None


def check_record(tree: dict[str, Any], step: int, steps: int, horizon: int) -> str | None:
    """Why a decoded record of header step ``step`` cannot be used (``None``: it can)."""
    if not isinstance(tree, dict):
        return "not a tree of values"
    events = tree.get("events", [])
    if not isinstance(events, list) or not all(
        isinstance(e, dict)
        and isinstance(e.get("kind"), str)
        and isinstance(e.get("step"), int)
        and not isinstance(e.get("step"), bool)
        for e in events
    ):
        return "events: expected a list of events (a kind and a step each)"
    counters = tree.get("counters", {})
    if not isinstance(counters, dict) or not isinstance(counters.get("bad_messages", 0), int):
        return "counters: expected a mapping with an integer bad_messages"
    plan_bytes = tree.get("plan_bytes", 0)
    if isinstance(plan_bytes, bool) or not isinstance(plan_bytes, int):
        return "plan_bytes: expected an integer"
    try:  # what goes into summary.json must be plain, finite JSON
        json.dumps([events, counters], allow_nan=False)
    except (TypeError, ValueError) as exc:
        return f"events/counters are not plain finite JSON ({exc})"
    if tree.get("step") != step:
        return f"step {tree.get('step')!r} in a message of step {step}"
    tm = tree.get("time")  # wall-clock time of the state (seconds after the start); older agents send none
    if tm is not None and (isinstance(tm, bool) or not isinstance(tm, (int, float)) or not np.isfinite(tm)):
        return f"time: expected a finite number of seconds, found {tm!r}"
    if tree.get("done"):
        if step != steps:
            return f"final record of step {step}, expected {steps}"
        return _array(tree, "x", (3,))
    if not 0 <= step < steps:
        return f"step {step} outside 0..{steps - 1}"
    for key, shape in (("x", (3,)), ("u", (2,)), ("w", (3,)), ("x_next", (3,)), ("X", (horizon + 1, 3))):
        why = _array(tree, key, shape)
        if why is not None:
            return why
    if tree.get("status") not in STATUSES:
        return f"status {tree.get('status')!r} not one of {STATUSES}"
    for key in ("solve_ms", "iterations", "cost", "wait_ms", "step_ms"):
        v = tree.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            return f"{key}: expected a number, found {type(v).__name__}"
    return None


class Recorder:
    """Serves the initial plan, gathers every agent's records and turns them into a :class:`RunLog`.

    ``out_dir``: rewrite the run folder's ``trajectory.csv`` and ``progress.json`` after every completed
    step. ``on_record(agent, step)``: called for every record kept (the launcher's drills). ``kill_at``: a
    drill - the recorder stops handling anything once a record of this step arrives (as if killed).
    """

    def __init__(
        self,
        scenario: Scenario,
        bus: PlanBus | None,
        prepared: Prepared,
        *,
        steps: int | None = None,
        run_id: str = "",
        log: Callable[[str], None] | None = None,
        out_dir: str | os.PathLike[str] | None = None,
        on_record: Callable[[str, int], None] | None = None,
        kill_at: int | None = None,
    ) -> None:
        self.scenario = scenario
        self.bus = bus
        self.prepared = prepared
        self.steps = int(steps if steps is not None else scenario.steps)
        self.run_id = run_id
        self.log = log or (lambda msg: None)
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.on_record = on_record
        self.kill_at = kill_at
        self.fingerprint = scenario.fingerprint()
        self.ids = list(scenario.agent_ids)
        self.records: dict[str, dict[int, dict[str, Any]]] = {a: {} for a in self.ids}
        self.final: dict[str, dict[str, Any]] = {}
        self.alive: dict[str, bool] = {}
        self.lost: dict[str, float] = {}
        self.ever_lost: dict[str, int] = {}  # agent -> its completed steps when its liveliness went
        self.rejoined: list[dict[str, Any]] = []
        self.bad: dict[str, int] = {}
        self.drops: list[dict[str, Any]] = []
        self.notes: list[dict[str, Any]] = []  # events from outside (the launcher's drills)
        self.plan_sizes: list[int] = []
        self.latency_ms: list[float] = []
        self.record_sizes: list[int] = []
        self.inbox: queue.Queue[tuple[str, Any, Any, float]] = queue.Queue()
        self.released: float | None = None
        self.missing: list[str] = []
        self.aborted: list[str] = []
        self.dead = False
        self.stop = threading.Event()
        self.written = 0  # completed steps in the run folder
        self.start_time = 0.0
        self._lock = threading.Lock()
        self.t_ready = time.time()
        self.t_first: float | None = None  # when the first agent came up
        #: messages the agents' processes refused by the access rules (the launcher counts them from their logs)
        self.access_refused: dict[str, dict[str, Any]] | None = None

    def start(self) -> None:
        assert self.bus is not None, "a recorder without a bus only rebuilds"
        self.bus.subscribe("agent/*/record", lambda topic, p: self.inbox.put(("record", topic, p, time.time())))
        self.bus.subscribe("agent/*/plan", lambda topic, p: self.inbox.put(("plan", topic, p, time.time())))
        self.bus.watch_alive(lambda name, alive: self.inbox.put(("alive", name, alive, time.time())))
        self.bus.serve("initial/*", self._serve_initial)
        self.bus.declare_alive("recorder")
        self.t_ready = time.time()

    # ------------------------------------------------------------------------------------ start barrier
    def _barrier(self, replan: bool = False) -> None:
        """Release when every agent is up; when one is still missing ``first_deadline`` seconds after the first
        came up, abort (``network.start: all``) or, with ``partial`` and ``replan`` (the collecting thread, never
        a bus callback), re-plan the initial plan around the missing robots parked at their starts
        (:func:`~drmpc.run.distributed.initial.plan_around_parked`) and release the others (lock held)."""
        if self.released is not None or self.aborted:
            return
        missing = [a for a in self.ids if not self.alive.get(a)]
        if self.t_first is None:
            if len(missing) == len(self.ids):
                return  # the barrier's clock starts when the first agent is up
            self.t_first = time.time()
        waited = time.time() - self.t_first
        period = self.scenario.network.period
        if not missing:
            self.released = time.time()
            self.start_time = self.released + (min(1.0, 5 * period) if period is not None else 0.0)
        elif waited >= self.scenario.network.first_deadline and self.scenario.network.start == "partial":
            if not replan:
                return
            # network.start: partial - the missing robots are parked; the others' initial plan is made around them
            t_plan = time.perf_counter()
            self.prepared = plan_around_parked(self.scenario, self.prepared, missing)
            plan_s = time.perf_counter() - t_plan
            self.missing = missing
            self.released = time.time()
            self.start_time = self.released + (min(1.0, 5 * period) if period is not None else 0.0)
            blocked = {a: why for a, why in self.prepared.parked.items() if a not in missing}
            detail = (
                f"{', '.join(missing)} not up after {waited:.1f} s (network.start: partial): parked at their starts; "
                f"initial plan made around them in {plan_s:.2f} s ({self.prepared.init.status})"
            )
            self.notes.append({"step": 0, "agent": "recorder", "kind": "partial_start", "detail": detail})
            for a, why in blocked.items():
                ev = {"step": 0, "agent": a, "kind": "goal_blocked", "detail": f"{a} does not start: {why}"}
                self.notes.append(ev)
            self.log(f"recorder: {detail}" + "".join(f"; {a} does not start: {why}" for a, why in blocked.items()))
        elif waited >= self.scenario.network.first_deadline:
            self.aborted = missing
            self.log(f"recorder: {', '.join(missing)} not up after {waited:.1f} s; nobody starts")

    def _serve_initial(self, topic: str) -> bytes | None:
        aid = topic.rsplit("/", 1)[-1]
        if aid not in self.ids:
            return None
        with self._lock:
            self._barrier()
            if self.released is None and not self.aborted:
                return None  # the start barrier: wait until every agent is up
            i = self.ids.index(aid)
            return initial_message(self.scenario, self.prepared, i, self.start_time, self.missing, abort=self.aborted)

    # ------------------------------------------------------------------------------------ messages
    def _drop(self, sender: str, step: int | None, reason: str, detail: str) -> None:
        self.bad[reason] = self.bad.get(reason, 0) + 1
        if len(self.drops) < MAX_DROP_EVENTS:
            ev = {"step": int(step) if step is not None else -1, "agent": sender, "kind": "bad_record"}
            self.drops.append({**ev, "reason": reason, "detail": f"record dropped: {detail}"})

    def _handle(self, item: tuple[str, Any, Any, float]) -> None:
        kind, a, b, t_recv = item
        if kind == "alive":
            name, alive = a, b
            if name not in self.ids:
                return
            with self._lock:
                was = self.alive.get(name)
                self.alive[name] = bool(alive)
                self._barrier(replan=True)
            if was and not alive and name not in self.final:
                self.lost[name] = t_recv
                self.ever_lost[name] = self._done(name)
            elif alive and not was and name in self.lost:
                away = t_recv - self.lost.pop(name)
                detail = f"{name}'s liveliness came back after {away:.1f} s"
                self.rejoined.append(
                    {"step": self._done(name), "agent": name, "kind": "agent_rejoined", "detail": detail}
                )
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
        self.add(parts[1] if len(parts) == 3 else "", payload)

    def _done(self, aid: str) -> int:
        recs = self.records[aid]
        return max(recs) + 1 if recs else 0

    def add(self, sender: str, payload: bytes) -> bool:
        """Validate one RECORD message published under ``sender``'s key; keep it (True) or drop it with a reason."""
        try:
            tree, h = decode_tree(payload, self.fingerprint, RECORD)
        except CodecError as exc:
            self._drop(sender, None, exc.reason, str(exc))
            return False
        except Exception as exc:  # noqa: BLE001 - whatever a peer sends, the recorder goes on
            self._drop(sender, None, "decode", f"{type(exc).__name__}: {exc}")
            return False
        if sender not in self.ids or h.sender != sender:
            self._drop(sender, h.step, "sender", f"record of {h.sender!r} under the key of {sender!r}")
            return False
        try:
            why = check_record(tree, int(h.step), self.steps, self.scenario.horizon)
        except Exception as exc:  # noqa: BLE001
            why = f"{type(exc).__name__}: {exc}"
        if why is not None:
            self._drop(sender, h.step, "content", why)
            return False
        step = int(h.step)
        if (sender in self.final) if tree.get("done") else (step in self.records[sender]):
            self._drop(sender, step, "duplicate", f"a second record of {sender} for step {step}; the first is kept")
            return False
        self.record_sizes.append(len(payload))
        if tree.get("done"):
            self.final[sender] = tree
            return True
        self.records[sender][step] = tree
        if self.on_record is not None:
            self.on_record(sender, step)
        if self.kill_at is not None and step >= self.kill_at:
            self.dead = True
            self.log(f"recorder: drill: killed at step {step}")
        self._progress()
        return True

    def merge_logs(self, logs: str | os.PathLike[str]) -> int:
        """Complete the records from the agents' own record files in ``logs`` (a step the bus did not bring,
        e.g. of an agent that stopped and left the team): each is validated as if it came over the bus, and a
        step already held is not touched. Returns how many records were added."""
        added = 0
        self.kill_at = None  # the run is over: the kill drill is the live recorder's
        for aid in self.ids:
            path = record_log_path(logs, aid)
            if not path.is_file():
                continue
            for payload in read_records(path):
                try:
                    step = int(decode_header(payload).step)
                except CodecError:
                    step = -1
                if step in self.records[aid] or (step == self.steps and aid in self.final):
                    continue
                added += bool(self.add(aid, payload))
        return added

    # ------------------------------------------------------------------------------------ the run folder
    def completed(self) -> int:
        """Steps 0..k-1 that every agent has recorded (a lost agent is held from its last record on)."""
        lost = self.lost_agents
        k = self.written
        while k < self.steps and all(k in self.records[a] or a in lost for a in self.ids):
            k += 1
        return k

    def _progress(self) -> None:
        if self.out_dir is None:
            return
        k = self.completed()
        if k <= self.written:
            return
        self.write_partial(k)

    def write_partial(self, k: int) -> None:
        """Write ``trajectory.csv`` (steps 0..k-1) and ``progress.json`` into ``out_dir``, each atomically."""
        assert self.out_dir is not None
        self.out_dir.mkdir(parents=True, exist_ok=True)
        log = self.runlog(steps=k)
        write_text_atomic(self.out_dir / "trajectory.csv", log.trajectory_csv())
        doc = {
            "run_id": self.run_id,
            "completed_steps": k,
            "steps": self.steps,
            "events": log.events,
            "lost_agents": log.meta["network"]["lost_agents"],
            "bad_records": self.bad,
        }
        write_text_atomic(self.out_dir / "progress.json", json.dumps(doc, indent=1, default=str) + "\n")
        self.written = k

    def finished(self) -> bool:
        return bool(self.aborted) or all(a in self.final or a in self.lost or a in self.missing for a in self.ids)

    @property
    def lost_agents(self) -> set[str]:
        """Agents whose liveliness went before their final record came (a finished agent also leaves)."""
        return {a for a in self.lost if a not in self.final} | set(self.missing)

    def collect(self, timeout: float) -> None:
        """Handle messages until every agent is done or lost, the start is aborted, :attr:`stop` is set, the
        ``kill_at`` drill fires, or ``timeout`` seconds."""
        t_end = time.time() + timeout
        while time.time() < t_end and not self.stop.is_set() and not self.dead:
            try:
                self._handle(self.inbox.get(timeout=0.1))
            except queue.Empty:
                with self._lock:
                    self._barrier(replan=True)
            if self.finished():
                # anything still on its way (a finished agent's final record may trail its liveliness)
                t_grace = time.time() + (1.0 if self.lost_agents else 0.2)
                while time.time() < t_grace and not self.aborted:
                    try:
                        self._handle(self.inbox.get(timeout=0.05))
                    except queue.Empty:
                        pass
                return
        if not self.stop.is_set() and not self.dead:
            self.log(f"recorder: timed out after {timeout:g} s; writing what arrived")

    def runlog(self, meta_extra: dict[str, Any] | None = None, *, steps: int | None = None) -> RunLog:
        """The run's log (of its first ``steps`` steps) from the records that arrived; a step without a record
        holds the robot where it was."""
        sc = self.scenario
        A, T = sc.n_agents, self.steps if steps is None else int(steps)
        pre = self.prepared
        events: list[dict[str, Any]] = []
        done_steps = []
        net: dict[str, Any] = {"agents": {}}
        lost = self.lost_agents
        for aid in self.ids:
            recs = {t: r for t, r in self.records[aid].items() if t < T}
            last = -1
            for t in range(T):
                r = recs.get(t)
                if r is None:
                    continue
                last = t
                events.extend(r.get("events", []))
            fin = self.final.get(aid) if T == self.steps else None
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
            times = [recs[t].get("time") if t in recs else None for t in range(T)]
            times.append(fin.get("time") if fin is not None else None)
            net.setdefault("times", {})[aid] = [None if v is None else float(v) for v in times]
            if aid in lost:
                events.append(
                    {
                        "step": last + 1,
                        "agent": aid,
                        "kind": "agent_lost" if aid in self.lost else "agent_missing",
                        "detail": f"{aid} stopped after {last + 1} steps; held at its last recorded state",
                    }
                )
            elif aid in self.ever_lost:
                events.append(
                    {
                        "step": self.ever_lost[aid],
                        "agent": aid,
                        "kind": "agent_lost",
                        "detail": f"{aid}'s liveliness went after {self.ever_lost[aid]} recorded steps",
                    }
                )
        events.extend(self.drops)
        events.extend(self.notes)
        events.extend(self.rejoined)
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
        net["lost_agents"] = sorted(lost | set(self.ever_lost))
        net["rejoined_agents"] = sorted({e["agent"] for e in self.rejoined})
        if self.access_refused is not None:
            net["access_refused"] = self.access_refused
        return RunLog.from_records(
            sc,
            pre.method,
            [{t: r for t, r in self.records[aid].items() if t < T} for aid in self.ids],
            T,
            events=events,
            report=pre.report,
            params=pre.params,
            initial_plan=pre.init,
            meta_head={"runtime": "distributed", "run_id": self.run_id},
            meta_tail={"network": net, **(meta_extra or {})},
            interrupted=len(done_steps) + len(lost) < A,
        )


def rebuild_log(
    scenario: Scenario,
    prepared: Prepared,
    logs: str | os.PathLike[str],
    *,
    steps: int | None = None,
    run_id: str = "",
    notes: list[dict[str, Any]] | None = None,
) -> RunLog:
    """The run's log from the agents' own record files in ``logs`` (``<id>.records``), when the recorder is
    gone: every record is validated as the recorder does; an agent whose file ends before its final record is
    lost from there on; an agent that the INITIAL messages name as missing (a partial start, ``prepared.missing``
    from :func:`~drmpc.run.distributed.initial.prepared_from_logs`) is missing, as the recorder had it.
    ``notes``: events from outside the agents (the launcher's drills and the recorder's own, from
    ``launcher_events.json``); ``None``: only the partial start's, said again from ``prepared``."""
    rec = Recorder(scenario, None, prepared, steps=steps, run_id=run_id)
    missing = list(prepared.missing)  # not up at a partial start (from the agents' INITIAL messages)
    if notes is None and missing:  # no launcher's events: the start's, as the recorder said them
        why = ", ".join(missing)
        notes = [{"step": 0, "agent": "recorder", "kind": "partial_start", "detail": f"{why} not up (start: partial)"}]
        notes += [
            {"step": 0, "agent": a, "kind": "goal_blocked", "detail": f"{a} does not start: {r}"}
            for a, r in prepared.parked.items()
            if a not in missing
        ]
    rec.notes.extend(notes or [])
    for aid in rec.ids:
        path = record_log_path(logs, aid)
        if path.is_file():
            for payload in read_records(path):
                rec.add(aid, payload)
        if aid in missing:
            rec.missing.append(aid)
        elif aid not in rec.final:
            rec.lost[aid] = 0.0
            if not rec.records[aid]:
                rec.missing.append(aid)
    if any(
        ACL_LOG.split("=")[0] in p.read_text(encoding="utf-8", errors="replace")
        for p in Path(logs).glob("*.log")
        if p.stem in rec.ids
    ):  # the agents logged Zenoh's access-control decisions: count the refused messages as the launcher does
        rec.access_refused = count_refusals(logs, rec.ids, run_id)
    return rec.runlog({"rebuilt_from": str(logs)})
