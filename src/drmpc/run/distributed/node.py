"""One robot of the distributed runtime: an :class:`AgentNode` on any :class:`~drmpc.exchange.PlanBus`.

Same agents, other bus and clock (docs/architecture.md): an :class:`AgentNode` wraps the very
:class:`~drmpc.agents.Agent` the simulator drives, owns its robot's plant (its own disturbance stream, so a run
is reproducible) and, every step t:

1. publishes its assumed plan xi_hat(.|t) with its announced margins (a PLAN message);
2. waits for its neighbours' plans of step t, at most ``network.deadline`` seconds (``first_deadline`` for
   step 0); its :class:`~drmpc.run.distributed.inbox.Inbox` replaces a late or lost plan by the neighbour's
   newest plan, shifted and grown, and a neighbour whose process is gone by the set it can reach;
3. solves (``Agent.step``), applies the input to its plant, and publishes a RECORD (state, input, solve
   statistics, new events, counters) for the recorder.

With no faults every agent computes exactly what the simulator computes for it, so ``drmpc launch``
reproduces ``drmpc run`` (same seed) to the last bit. Fault injection: :class:`~drmpc.run.faults.Faults`.

Wall-clock honesty: an agent that finds itself more than one ``network.period`` behind schedule (in lockstep:
every live neighbour has already announced a plan two or more steps ahead of it - a plan that passes the receiver's
checks against the newest one held of it, so a forged header alone does not count), or that loses every neighbour
(two or more) in the same step, stops its robot and leaves the team: from then on it applies
zero input (its plant keeps the disturbance) and closes its bus connection, so its liveliness token goes and its
neighbours treat it as lost (the set it can reach from its newest plan, braking); it still records every step
(status ``"stopped"``) in its own record file. Re-joining is not automatic: a stopped agent stays stopped for
the rest of the run and says so (an ``agent_stopped`` event); a re-join is a new run. Every record goes to the
agent's own record file (``log_dir``, :func:`~drmpc.run.distributed.recorder.append_record`), from which the
launcher completes the recorded log and ``drmpc record --rebuild`` makes the run folder when the recorder is
gone.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from ...agents import Agent, SolverPool, warm_from_tree
from ...design import derive_params, in_range
from ...errors import RuntimeFailure, ScenarioError
from ...exchange import (
    INITIAL,
    RECORD,
    AssumedPlan,
    CodecError,
    PlanBus,
    PlanCheck,
    decode_header,
    decode_plan,
    decode_tree,
    encode_plan,
    encode_tree,
    initial_topic,
    plan_topic,
    record_topic,
)
from ...plant import Plant
from ...scenario import Scenario
from ..faults import Faults, bad_messages, forged_plans
from .brake import BRAKE_TOL, choose_brake, plan_worst
from .inbox import Inbox
from .initial import own_start, prepare_initial, save_initial
from .recorder import append_record, record_log_path

#: keep at most this many events of one kind per agent in the log (all are counted)
MAX_EVENTS_PER_KIND = 200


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
        log_dir: str | os.PathLike[str] | None = None,
        bad_record: int | None = None,
        ros: Any | None = None,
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
        self.events: list[dict[str, Any]] = []
        self._new_events: list[dict[str, Any]] = []
        self._kind_count: dict[str, int] = {}
        self.inbox = Inbox.for_agent(scenario, self.params, self.index, self.agent.neighbours, self.check, self.event)
        self.counters: dict[str, Any] = self.inbox.counters
        self.start_time: float | None = None
        self._timers: list[threading.Timer] = []
        self.step_ms: list[float] = []
        self.wait_ms: list[float] = []
        self.plan_bytes = 0
        self.bad_record = bad_record
        self.stopped: str | None = None  # why the robot was stopped (wall-clock honesty), None while it runs
        self.parked = False  # network.start: partial - this robot does not start (it never gets a command)
        self.team_step: dict[str, int] = {}  # the newest step each neighbour announced a plan for (headers)
        self._rec_file = None
        self.log_dir = log_dir
        self._initial_payload: bytes | None = None  # the INITIAL message as it came (kept next to the records)
        self._forged: set[bytes] = set()  # the forgery drill's messages this agent published (--forge-as)
        if log_dir is not None:
            path = record_log_path(log_dir, agent_id)
            path.parent.mkdir(parents=True, exist_ok=True)
            self._rec_file = open(path, "wb")  # noqa: SIM115 - closed in close()
        #: the ROS 2 side (a :class:`drmpc.ros.RosBridge`, ``--ros``): measured state, goals, publishing
        self.ros = ros
        if ros is not None:
            ros.bind(self)

    # ---------------------------------------------------------------------------------------- events
    def event(self, step: int, kind: str, detail: str, **extra: Any) -> None:
        n = self._kind_count.get(kind, 0) + 1
        self._kind_count[kind] = n
        if n > MAX_EVENTS_PER_KIND:
            return
        ev = {"step": int(step), "agent": self.id, "kind": kind, "detail": detail, **extra}
        self.events.append(ev)
        self._new_events.append(ev)

    # ---------------------------------------------------------------------------------------- start
    def initialise(self, tree: dict[str, Any]) -> None:
        """Start from an INITIAL message's content (see :func:`initial_message`)."""
        N, A = self.scenario.horizon, self.scenario.n_agents
        if tree.get("abort"):
            raise RuntimeFailure(
                f"{self.id}: the run does not start: {', '.join(tree['abort'])} not up by the end of the start "
                "barrier (network.first_deadline); nobody moves"
            )
        X = np.asarray(tree["X"], float)
        U = np.asarray(tree["U"], float)
        if X.shape != (A, N + 1, 3) or U.shape != (N, 2):
            raise RuntimeFailure(f"initial plan of shape {X.shape}/{U.shape}, expected {(A, N + 1, 3)}/{(N, 2)}")
        self.agent.initialise(X[self.index], U, **warm_from_tree(dict(tree.get("warm") or {})))
        self.initial_states = X  # every agent's t = 0 plan (the forgery drill replays a victim's)
        # every agent's first announced plan is its part of the initial plan, known to all
        self.start_time = float(tree.get("start_time", time.time()))
        self.inbox.seed(X, self.params, at=self.start_time)
        if self.id in tree.get("missing", []):
            raise RuntimeFailure(f"{self.id} joined after the run had started without it")
        parked = dict(tree.get("parked") or {})
        for name in tree.get("missing", []):
            parked.setdefault(str(name), "it was not up when the run started (network.start: partial)")
        for name, why in parked.items():  # network.start: partial - never started: parked at its start
            if name in self.inbox.nb:
                start = np.asarray(self.scenario.agents[self.inbox.nb[name].index].start_array, float)
                self.inbox.park(name, start, str(why))
        if self.id in parked:  # up, but its goal is blocked by a parked robot (or no plan around them): parked too
            self.parked = True
            self.stopped = f"parked at its start: {parked[self.id]}"
            self.event(
                0,
                "agent_parked",
                f"{parked[self.id]}: the robot does not start (it gets no command and stays at its start pose, "
                "where every neighbour avoids it parked); its goal is not reached",
            )

    def fetch_initial(self, timeout: float) -> dict[str, Any]:
        """Ask the recorder for this agent's INITIAL message until it answers (the start barrier)."""
        t_end = time.time() + timeout
        last = "no answer"
        while time.time() < t_end:
            data = self.bus.request(initial_topic(self.id), timeout=min(1.0, max(t_end - time.time(), 0.05)))
            if data is not None:
                try:
                    tree, h = decode_tree(data, self.fingerprint, INITIAL)
                    self._initial_payload = bytes(data)
                    return tree
                except CodecError as exc:
                    last = str(exc)
                    self.inbox.bad(0, exc.reason, f"initial plan: {exc}", initial_topic(self.id))
            time.sleep(0.1)
        raise RuntimeFailure(
            f"{self.id}: no initial plan from the recorder within {timeout:g} s ({last}); is 'drmpc record' (or "
            "'drmpc launch') running with the same scenario and run id, and can this agent reach it?"
        )

    def compute_initial(self) -> dict[str, Any]:
        """The initial plan computed here (``--initial local``): deterministic on one machine."""
        prepared = prepare_initial(self.scenario, self.method, force=True)
        return {**own_start(prepared, self.index), "start_time": time.time()}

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
        for victim, at in self.faults.forge:
            if at == t:
                self._forge(t, victim)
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

    def _forge(self, t: int, victim: str) -> None:
        """Drill: with this agent's own session (and certificate), publish ``victim``'s part of the initial plan
        as its plans of steps t.. under ``victim``'s key (:func:`~drmpc.run.faults.forged_plans`)."""
        ids = list(self.scenario.agent_ids)
        j = ids.index(victim)
        payloads = forged_plans(self.scenario, self.params[j], self.initial_states[j], t, self.steps)
        self._forged.update(payloads)  # the liar does not read its own lies (they come back on its own session)
        for fake in payloads:
            self.bus.publish(plan_topic(victim), fake)
        why = f"drill: {self.id} published {len(payloads)} plans under {victim}'s key with its own credentials"
        self.event(t, "drill_forge", f"{why} (steps {t}+)", victim=victim)

    # ---------------------------------------------------------------------------------------- loop
    def assumed_neighbours(self, t: int) -> dict[str, AssumedPlan]:
        """The neighbours' announced sets for step t: fresh, shifted (late) or reachable (lost).

        With ``communication: {radius: r}`` a neighbour whose plan of step t (or, at t = 0, its initial plan)
        starts farther than r from this agent's own announced position is left out, the simulator's rule
        (:func:`drmpc.design.coupled`); a late neighbour's shifted plan and a lost one's reachable set are
        kept whatever the distance (docs/formulation.md §4.5)."""
        own = self.agent.assumed_plan(t)
        plans = self.inbox.assumed(t, own)
        comm = self.scenario.communication
        if comm.mode != "radius":
            return plans
        out: dict[str, AssumedPlan] = {}
        for k, plan in plans.items():
            nb = self.inbox.nb.get(k)
            fresh = nb is not None and nb.lost_at is None and (t in nb.plans or t == 0)
            if fresh and not in_range(own.states[0], plan.states[0], float(comm.radius)):
                continue
            out[k] = plan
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
                elif t > 0 and t_begin - t_sched > net.period and self.stopped is None:
                    behind = t_begin - t_sched
                    self.event(t, "overrun", f"step {t} started {behind:.3f} s behind schedule")
                    self.stop_robot(t, f"step {t} started {behind:.3f} s behind schedule (period {net.period:g} s)")
                t_begin = max(t_begin, t_sched)
            elif net.period is None and t > 0 and self.stopped is None:
                live = [k for k, nb in self.inbox.nb.items() if nb.lost_at is None]
                ahead = {k: self.team_step.get(k, -1) for k in live}
                if live and all(s >= t + 2 for s in ahead.values()):  # one lying sender alone cannot stop us
                    who = ", ".join(f"{k} at step {s}" for k, s in sorted(ahead.items()))
                    self.event(t, "overrun", f"step {t} started more than one step behind the team ({who})")
                    self.stop_robot(t, f"step {t} started more than one step behind the team ({who})")
            if self.stopped is not None:
                x = self._stopped_step(t, t_begin, x)
                continue
            plan = self.agent.assumed_plan(t)
            payload = encode_plan(plan, self.fingerprint)
            self.plan_bytes = len(payload)
            self._publish_plan(t, payload)
            deadline = net.first_deadline if t == 0 else net.deadline
            t_wait = time.time()
            self.inbox.drain(t, t_begin + deadline if net.period is not None else t_wait + deadline)
            if t == 0:
                self.inbox.lose_unseen()
            wait_ms = (time.time() - t_wait) * 1e3
            nbs = list(self.inbox.nb.values())
            if len(nbs) >= 2 and all(nb.lost_at == t for nb in nbs):
                self.stop_robot(t, f"lost all {len(nbs)} neighbours at once")
                x = self._stopped_step(t, t_begin, x, wait_ms)
                continue
            plans = self.assumed_neighbours(t)
            if self.ros is not None:  # odometry as the measured state; a goal from ROS, slid in safely
                x = self.ros.measure(t, x)
                self.ros.steer(t, x, plans)
            t_step = time.time()
            res = self.agent.step(t, x, plans)
            t_brake = time.time()
            res = self.brake_if_needed(t, res, plans)
            brake_ms = (time.time() - t_brake) * 1e3
            x_next, w = self.plant.step(self.index, x, res.u)
            if self.ros is not None:
                self.ros.publish_step(t, x, res.u, res.X)
            if res.status != "ok":
                self.event(t, res.status, res.detail)
            for ev in (res.extra or {}).get("events", ()):  # e.g. fallback_infeasible
                self.event(t, ev["kind"], ev.get("detail", ""))
            step_ms = (time.time() - t_begin) * 1e3
            self.step_ms.append(step_ms)
            self.wait_ms.append(wait_ms)
            record = {
                "step": t,
                "time": t_begin - self.start_time,  # wall-clock time of x, seconds after the start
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
            if self.bad_record == t:
                self._publish_bad_record(t, record)
            self._publish_record(t, record)
            late = [k for k, p in plans.items() if p.step != t]
            self.log(
                f"{self.id}: step {t} {res.status} solve {res.solve_ms:.1f} ms "
                + f"(agent step {(t_brake - t_step) * 1e3:.0f} ms"
                + (f", brake {brake_ms:.0f} ms" if brake_ms >= 1.0 else "")
                + f"), waited {wait_ms:.1f} ms"
                + (f", not fresh: {late}" if late else "")
            )
            x = x_next
        t_last = self.start_time + (self.steps - 1) * (net.period or 0.0)
        final = {
            "step": self.steps,
            "time": max(time.time(), t_last + (net.period or 0.0)) - self.start_time,  # when x(T) holds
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
        self._publish_record(self.steps, final)
        return final

    def brake_if_needed(self, t: int, res: Any, plans: dict[str, AssumedPlan]) -> Any:
        """A fallback whose candidate breaks an avoidance row in exact geometry is replaced by a braking plan
        (:func:`~drmpc.run.distributed.brake.choose_brake`): the agent announces it and applies its first input."""
        chk = (res.extra or {}).get("fallback_check")
        if res.status != "fallback" or chk is None or chk.get("ok", True):
            return res
        worst = plan_worst(self.agent, res.X, plans)
        if worst[1] <= BRAKE_TOL:
            return res  # the broken row is not an avoidance row: the candidate keeps clear of everything
        b = choose_brake(self.agent, res.X, res.U, plans, self.inbox.stops)
        self.agent.shift(b.X, b.U)  # the braking plan is what the agent applies and announces next
        kind = "brake" if b.ok else "brake_infeasible"
        self.event(t, kind, f"the shifted plan enters {worst[0]} by {worst[1]:.3g} m; {b.describe()}", m=b.m)
        return replace(res, u=np.array(b.U[0], float), X=b.X, U=b.U, detail=f"{res.detail}; {b.describe()}")

    # ---------------------------------------------------------------------------------------- records
    def _publish_record(self, t: int, record: dict[str, Any]) -> None:
        """Publish a RECORD for the recorder and append it to this agent's own record file."""
        payload = encode_tree(RECORD, self.fingerprint, self.id, t, record)
        if self._rec_file is not None:
            append_record(self._rec_file, payload)
        if self.stopped is None or self.parked:
            self.bus.publish(record_topic(self.id), payload)

    def _publish_bad_record(self, t: int, record: dict[str, Any]) -> None:
        """Drill: one well-formed record of the wrong shape under this agent's own key (the recorder drops it)."""
        bad = {**record, "X": np.zeros((2, 2)), "events": [], "x_next": np.zeros(5)}
        self.bus.publish(record_topic(self.id), encode_tree(RECORD, self.fingerprint, self.id, t, bad))
        self.event(t, "injected_bad_record", f"fault injection: published a record of step {t} with wrong shapes")

    # ---------------------------------------------------------------------------------------- stopping
    def stop_robot(self, t: int, why: str) -> None:
        """Wall-clock honesty: stop the robot for the rest of the run (zero input) and leave the team."""
        self.log(f"{self.id}: stopping the robot at step {t}: {why}")
        self.event(
            t,
            "agent_stopped",
            f"{why}: the robot stops (zero input) and stays stopped for the rest of the run; it leaves the team "
            "(no more plans, its liveliness goes: its neighbours treat it as lost); re-joining takes a new run",
        )
        if self._rec_file is not None:  # the recorder gets this event from the agent's own records
            self._rec_file.flush()
        self.stopped = why
        self.bus.close()

    def _stopped_step(self, t: int, t_begin: float, x: np.ndarray, wait_ms: float = 0.0) -> np.ndarray:
        """One step of a stopped robot: zero input, the plant's disturbance, a record with status ``stopped``."""
        u = np.zeros(2)
        if self.parked:  # never commanded: it stands at its start pose (docs/formulation.md §4.4)
            x_next, w = np.array(x, float), np.zeros(3)
        else:
            x_next, w = self.plant.step(self.index, x, u)
        if self.ros is not None:
            self.ros.publish_step(t, x, u, np.repeat(np.asarray(x, float)[None, :], self.scenario.horizon + 1, axis=0))
        step_ms = (time.time() - t_begin) * 1e3
        self.step_ms.append(step_ms)
        self.wait_ms.append(wait_ms)
        record = {
            "step": t,
            "time": t_begin - float(self.start_time or t_begin),
            "x": x,
            "u": u,
            "w": w,
            "x_next": x_next,
            "X": np.repeat(np.asarray(x, float)[None, :], self.scenario.horizon + 1, axis=0),
            "status": "stopped",
            "detail": self.stopped or "",
            "solve_ms": 0.0,
            "iterations": 0,
            "cost": 0.0,
            "wait_ms": wait_ms,
            "step_ms": step_ms,
            "plan_bytes": self.plan_bytes,
            "events": self._new_events,
            "counters": self.counters,
            "done": False,
        }
        self._new_events = []
        self._publish_record(t, record)
        self.log(f"{self.id}: step {t} stopped")
        return x_next

    def start(self, initial: dict[str, Any] | None = None, *, local: bool = False) -> None:
        """Subscribe, announce liveliness, get the initial plan (given, computed here, or from the recorder)."""
        self.agent.warm_up()  # every solver built before it declares itself up, not in the first real-time steps
        self.bus.subscribe("agent/*/plan", self._on_plan)
        self.bus.watch_alive(self.inbox.on_alive)
        self.bus.declare_alive(self.id)
        if initial is None:
            initial = self.compute_initial() if local else self.fetch_initial(3 * self.scenario.network.first_deadline)
        if self.log_dir is not None and not initial.get("abort"):  # for drmpc record --rebuild
            payload = self._initial_payload or encode_tree(INITIAL, self.fingerprint, self.id, 0, initial)
            save_initial(self.log_dir, self.id, payload)
        self.initialise(initial)

    def _on_plan(self, topic: str, payload: bytes) -> None:
        """Bus callback: note how far ahead the neighbour is (header only), then queue it for the inbox."""
        if self._forged and bytes(payload) in self._forged:
            return
        parts = topic.split("/")
        if len(parts) == 3 and parts[1] in self.inbox.nb:
            try:
                h = decode_header(payload)
            except CodecError:
                h = None
            if h is not None and h.sender == parts[1] and h.fingerprint == self.fingerprint and h.step < self.steps:
                if h.step > self.team_step.get(h.sender, -1) and self._plausible(h.sender, payload):
                    self.team_step[h.sender] = int(h.step)
        self.inbox.on_plan(topic, payload)

    def _plausible(self, sender: str, payload: bytes) -> bool:
        """Whether a plan counts as evidence that ``sender`` is ahead (the lockstep overrun rule): only one that
        passes the receiver's checks against the newest plan held of it (:meth:`Inbox.check_plan`: margins,
        workspace, dynamics, and the compatibility bound summed over the steps between), so that a forged header
        of a future step - anyone can send one without TLS - cannot make this agent stop its robot."""
        nb = self.inbox.nb.get(sender)
        if nb is None or nb.lost_at is not None:
            return False
        try:
            plan, _ = decode_plan(payload, self.check, sender)
            return self.inbox.check_plan(nb, plan) is None
        except Exception:  # noqa: BLE001 - a malformed message, or the inbox changing under this bus thread
            return False

    def close(self) -> None:
        for tm in self._timers:
            tm.join(timeout=5.0)
        time.sleep(0.2)  # let the final record leave before the liveliness token goes
        self.bus.close()
        if self.ros is not None:
            self.ros.close()
        if self._rec_file is not None:
            self._rec_file.close()
            self._rec_file = None
