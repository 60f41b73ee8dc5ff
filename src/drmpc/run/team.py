"""Team controllers: the shape every method's controller has, and the distributed robust (or nominal) MPC.

Every controller — the distributed robust MPC, its nominal variant and the baselines — is a *team
controller* with the same two verbs: ``start()`` once and ``step(t, states) -> list[AgentStep]`` every
sampling instant (:class:`TeamController`). The closed loop (:mod:`drmpc.run.loop`) shares the plant and the
log, so every method drops into the same metrics and figures; :mod:`drmpc.run.methods` names them.

The distributed controller is synchronous: at step t every agent announces its assumed trajectory
xi_hat(.|t), receives its neighbours', solves, and applies the first input. With ``communication: {radius:
r}`` an agent uses only the plans of the agents within r this step (:meth:`DistributedTeam.neighbour_plans`).
With ``workers > 1`` the agents' solves run in that many processes, each owning the solvers of its agents;
every agent computes exactly what it would compute in one process, so the trajectories are identical.
"""

from __future__ import annotations

import multiprocessing as mp
import time
from typing import Any, Protocol

import numpy as np

from ..agents import Agent, AgentStep, InitialPlan, SolverPool, plan_and_report
from ..design import AgentParams, Report, coupled, derive_params
from ..exchange import AssumedPlan
from ..scenario import Scenario


class TeamController(Protocol):
    method: str
    params: list[AgentParams]
    report: Report

    def start(self) -> None: ...

    def step(self, t: int, states: np.ndarray) -> list[AgentStep]: ...

    def close(self) -> None: ...


# ---------------------------------------------------------------------------------------------------------
# the distributed controller


def timed_step(agent: Agent, t: int, state: np.ndarray, plans: dict[str, AssumedPlan]) -> AgentStep:
    """``agent.step`` with its whole compute time (reference, problem set-up, solve, checks, shift) in
    ``extra["compute_ms"]``: what a robot's computer spends per step, of which the solve is one part. A solver
    built during the step for a problem shape met for the first time (a one-off the distributed runtime pays
    before the start, :meth:`drmpc.agents.Agent.warm_up`) is left out of it and put in ``extra["build_ms"]``."""
    b0, t0 = agent.pool.built_s, time.perf_counter()
    res = agent.step(t, state, plans)
    build = (agent.pool.built_s - b0) * 1e3
    res.extra["compute_ms"] = (time.perf_counter() - t0) * 1e3 - build
    if build > 0.0:
        res.extra["build_ms"] = build
    return res


def _worker_main(
    conn: Any, scenario: Scenario, method: str, indices: list[int], init: dict[str, Any], cull: bool = True
) -> None:
    """A worker process: owns the agents ``indices`` and their solvers; answers step requests."""
    try:
        params, _ = derive_params(scenario, method)
        pool = SolverPool(scenario.controller.solver)
        agents = {i: Agent(scenario, params, i, pool, cull=cull) for i in indices}
        for i, ag in agents.items():
            ag.initialise(init["X"][i], init["U"][i], **init["warm"][i])
        conn.send(("ready", pool.build_s))
        while True:
            msg = conn.recv()
            if msg[0] == "stop":
                break
            if msg[0] == "fail":
                for i, steps in msg[1].items():
                    if i in agents:
                        agents[i].force_failure(steps)
                continue
            _, t, states, plans = msg  # plans: agent index -> the plans it uses this step
            out = [timed_step(agents[i], t, states[i], plans[i]) for i in indices]
            conn.send(("ok", out))
    except (EOFError, KeyboardInterrupt):  # parent went away or Ctrl-C: leave quietly
        pass
    except Exception as exc:  # pragma: no cover - reported to the parent
        try:
            conn.send(("error", f"{type(exc).__name__}: {exc}"))
        except Exception:
            pass


class DistributedTeam:
    """Robust (or nominal) distributed MPC for the whole team (the simulator's view of Algorithm 1)."""

    def __init__(
        self,
        scenario: Scenario,
        method: str | None = None,
        *,
        workers: int = 1,
        params: tuple[list[AgentParams], Report] | None = None,
        cull: bool = True,
    ) -> None:
        self.scenario = scenario
        self.method = method or scenario.controller.method
        self.params, self.report = params or derive_params(scenario, self.method)
        self.workers = max(1, int(workers))
        self.pool = SolverPool(scenario.controller.solver)
        t0 = time.perf_counter()
        self.cull = cull
        self.agents = [Agent(scenario, self.params, i, self.pool, cull=cull) for i in range(scenario.n_agents)]
        self.build_s = time.perf_counter() - t0
        self.init: InitialPlan | None = None
        self._procs: list[Any] = []
        self._conns: list[Any] = []
        self._assign: list[list[int]] = []
        self._failures: dict[int, set[int]] = {}
        #: radius mode: the number of coupled pairs at every step handled so far (empty otherwise)
        self.coupled_pairs: list[int] = []

    def plan_initial(self) -> InitialPlan:
        self.init = plan_and_report(self.agents, self.scenario, self.report)
        return self.init

    def inject_failures(self, failures: dict[str, set[int]]) -> None:
        """Force the named agents' solves to fail at the given steps."""
        idx = {a.id: i for i, a in enumerate(self.agents)}
        for aid, steps in failures.items():
            self._failures[idx[aid]] = set(steps)
            self.agents[idx[aid]].force_failure(set(steps))

    def start(self) -> None:
        init = self.init or self.plan_initial()
        for i, ag in enumerate(self.agents):
            ag.initialise(init.X[i], init.U[i], **init.warm[i])
        if self.workers > 1:
            ctx = mp.get_context("spawn")
            k = min(self.workers, len(self.agents))
            self._assign = [list(range(w, len(self.agents), k)) for w in range(k)]
            payload = {"X": init.X, "U": init.U, "warm": init.warm}
            for idx in self._assign:
                a, b = ctx.Pipe()
                p = ctx.Process(
                    target=_worker_main, args=(b, self.scenario, self.method, idx, payload, self.cull), daemon=True
                )
                p.start()
                self._procs.append(p)
                self._conns.append(a)
            for c in self._conns:
                msg = c.recv()
                if msg[0] != "ready":
                    raise RuntimeError(f"worker failed to start: {msg[1]}")
            if self._failures:
                for c in self._conns:
                    c.send(("fail", self._failures))

    def announced(self, t: int) -> dict[str, AssumedPlan]:
        return {a.id: a.assumed_plan(t) for a in self.agents}

    def neighbour_plans(self, plans: dict[str, AssumedPlan]) -> list[dict[str, AssumedPlan]]:
        """Per agent, the plans it uses this step: every plan (complete or edges graph: the static neighbour
        lists decide), or with ``communication: {radius: r}`` its own and those of the agents it is coupled
        to, the pairs whose announced positions p_hat(0|t) are within r (:func:`drmpc.design.coupled`)."""
        comm = self.scenario.communication
        if comm.mode != "radius":
            return [plans] * len(self.agents)
        ids = [a.id for a in self.agents]
        C = coupled(np.array([plans[k].states[0, :2] for k in ids]), float(comm.radius))
        self.coupled_pairs.append(int(np.triu(C, 1).sum()))
        return [{k: plans[k] for j, k in enumerate(ids) if j == i or C[i, j]} for i in range(len(ids))]

    def step(self, t: int, states: np.ndarray) -> list[AgentStep]:
        per = self.neighbour_plans(self.announced(t))
        if not self._conns:
            return [timed_step(ag, t, states[i], per[i]) for i, ag in enumerate(self.agents)]
        for c, idx in zip(self._conns, self._assign, strict=True):
            c.send(("step", t, {i: states[i] for i in idx}, {i: per[i] for i in idx}))
        out: list[AgentStep | None] = [None] * len(self.agents)
        for c, idx in zip(self._conns, self._assign, strict=True):
            kind, res = c.recv()
            if kind != "ok":
                raise RuntimeError(f"worker error: {res}")
            for i, r in zip(idx, res, strict=True):
                out[i] = r
        # keep the main process's copies of the assumed trajectories in step with the workers
        for i, r in enumerate(out):
            assert r is not None
            self.agents[i].shift(r.X, r.U, r.hold)
            got = r.extra.get("passage")
            self.agents[i].passage = None if got is None else (np.asarray(got[0], float), bool(got[1]))
            self.agents[i].commit = tuple(r.extra.get("commit", ()))
        return out  # type: ignore[return-value]

    def close(self) -> None:
        for c in self._conns:
            try:
                c.send(("stop",))
            except (BrokenPipeError, OSError):
                pass
        for p in self._procs:
            p.join(timeout=5)
            if p.is_alive():
                p.terminate()
        self._procs, self._conns = [], []
