"""Closed loop (docs/formulation.md §9): plant, disturbances, and all agents solving simultaneously every step.

Every controller — the distributed robust MPC, its nominal variant and the baselines — is a *team
controller* with the same two verbs: ``start()`` once and ``step(t, states) -> list[AgentStep]`` every
sampling instant. The plant and the log are shared, so every method drops into the same metrics and figures.

The distributed controller is synchronous: at step t every agent announces its assumed trajectory
xi_hat(.|t), receives its neighbours', solves, and applies the first input. With ``workers > 1`` the agents'
solves run in that many processes, each owning the solvers of its agents; every agent computes exactly what
it would compute in one process, so the trajectories are identical.
"""

from __future__ import annotations

import multiprocessing as mp
import platform
import signal
import threading
import time
from collections.abc import Callable
from typing import Any, Protocol

import casadi as ca
import numpy as np

from ..agents import Agent, AgentStep, InitialPlan, SolverPool, plan_and_report
from ..design import AgentParams, Report, derive_params, require_guarantees
from ..errors import ScenarioError
from ..exchange import AssumedPlan
from ..log import RunLog, package_version, safe_fingerprint
from ..plant import Plant
from ..scenario import Scenario
from .faults import failure_steps


class TeamController(Protocol):
    method: str
    params: list[AgentParams]
    report: Report

    def start(self) -> None: ...

    def step(self, t: int, states: np.ndarray) -> list[AgentStep]: ...

    def close(self) -> None: ...


# ---------------------------------------------------------------------------------------------------------
# the distributed controller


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
            _, t, states, plans = msg
            out = [agents[i].step(t, states[i], plans) for i in indices]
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

    def step(self, t: int, states: np.ndarray) -> list[AgentStep]:
        plans = self.announced(t)
        if not self._conns:
            return [ag.step(t, states[i], plans) for i, ag in enumerate(self.agents)]
        for c, idx in zip(self._conns, self._assign, strict=True):
            c.send(("step", t, {i: states[i] for i in idx}, plans))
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
            self.agents[i].shift(r.X, r.U)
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


def prepare(scenario: Scenario, method: str | None = None, *, workers: int = 1) -> TeamController:
    """The team controller for ``method`` (default: the scenario's)."""
    method = method or scenario.controller.method
    if method in ("robust", "nominal"):
        return DistributedTeam(scenario, method, workers=workers)
    if method == "capf":
        from ..run import CapfTeam

        return CapfTeam(scenario)
    if method == "centralized":
        from ..run import CentralizedTeam

        return CentralizedTeam(scenario)
    raise ScenarioError("controller.method", f"unknown method {method!r}")


def run(
    scenario: Scenario,
    *,
    method: str | None = None,
    workers: int = 1,
    force: bool = False,
    steps: int | None = None,
    progress: Callable[[int, int, list[AgentStep]], None] | None = None,
    failures: dict[str, set[int]] | None = None,
    controller: TeamController | None = None,
) -> RunLog:
    """Run the closed loop and return its :class:`RunLog`.

    Raises :class:`GuaranteeError` before any closed-loop step when a §8 condition fails for the robust
    method, unless ``force`` (or ``controller.require_guarantees: false``). Ctrl-C (KeyboardInterrupt) ends
    the loop early and returns the steps completed so far with ``interrupted = True``.

    ``failures`` (agent id -> steps) forces those solves to fail, on top of the scenario's ``faults``
    (:func:`failure_steps`); the agents then apply their fallback (docs/formulation.md §9) and the events say
    ``"injected failure"``.
    """
    t_start = time.perf_counter()
    ctrl = controller or prepare(scenario, method, workers=workers)
    method = ctrl.method
    A, N = scenario.n_agents, scenario.horizon
    T = int(steps if steps is not None else scenario.steps)
    require_guarantees(scenario, method, ctrl.report, force=force)
    failures = failure_steps(scenario, T, failures)
    if isinstance(ctrl, DistributedTeam):
        ctrl.plan_initial()
        if failures:
            ctrl.inject_failures(failures)
        require_guarantees(scenario, method, ctrl.report, force=force, field="controller.initial_plan")
    plant = Plant(scenario)
    states = np.zeros((A, T + 1, 3))
    inputs = np.zeros((A, T, 2))
    dist = np.zeros((A, T, 3))
    plans = np.full((A, T, N + 1, 3), np.nan)
    solve_ms = np.zeros((A, T))
    iters = np.zeros((A, T), dtype=int)
    slots = np.zeros((A, T), dtype=int)
    status = np.full((A, T), "", dtype=object)
    events: list[dict[str, Any]] = []
    states[:, 0] = [a.start_array for a in scenario.agents]
    done = 0
    interrupted = False
    t_loop = time.perf_counter()
    stop = _StopFlag()
    try:
        stop.install()
        ctrl.start()
        for t in range(T):
            res = ctrl.step(t, states[:, t])
            if stop.raised:  # the signal arrived inside a solver, which swallowed it: discard this step
                raise KeyboardInterrupt
            for i, r in enumerate(res):
                inputs[i, t] = r.u
                plans[i, t] = r.X
                solve_ms[i, t] = r.solve_ms
                iters[i, t] = r.iterations
                slots[i, t] = r.slots
                status[i, t] = r.status
                if r.status != "ok":
                    events.append({"step": t, "agent": r.agent_id, "kind": r.status, "detail": r.detail})
            states[:, t + 1], dist[:, t] = plant.step_all(states[:, t], inputs[:, t])
            done = t + 1
            if progress is not None:
                progress(done, T, res)
    except KeyboardInterrupt:
        interrupted = True
        events.append({"step": done, "agent": None, "kind": "interrupted", "detail": "KeyboardInterrupt"})
    except Exception as exc:
        # a signal that arrives inside CasADi's C code can surface as another exception (SystemError
        # "returned a result with an exception set"): it is still the interrupt, not a failure
        if not stop.raised:
            raise
        interrupted = True
        events.append({"step": done, "agent": None, "kind": "interrupted", "detail": type(exc).__name__})
    finally:
        stop.restore()
        ctrl.close()
    loop_s = time.perf_counter() - t_loop
    init = getattr(ctrl, "init", None)
    meta = {
        "drmpc_version": package_version(),
        "casadi": ca.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "workers": workers,
        "build_s": getattr(ctrl, "build_s", 0.0),
        "loop_s": loop_s,
        "wall_s": time.perf_counter() - t_start,
        "initial_plan": None
        if init is None
        else {
            "method": init.method,
            "status": init.status,
            "time_s": init.time_s,
            "iterations": init.iterations,
        },
        "fingerprint": safe_fingerprint(scenario),
        # avoidance slots in each agent's problem at each step (obstacles and neighbours that could matter)
        "slots": slots[:, :done].tolist(),
    }
    return RunLog(
        scenario=scenario,
        method=method,
        states=states[:, : done + 1].copy(),
        inputs=inputs[:, :done].copy(),
        disturbance=dist[:, :done].copy(),
        plans=plans[:, :done].copy(),
        solve_ms=solve_ms[:, :done].copy(),
        iterations=iters[:, :done].copy(),
        status=status[:, :done].copy(),
        events=events,
        report=ctrl.report.as_dict(),
        params={"d_min": scenario.controller.d_min, "agents": {p.id: p.as_dict() for p in ctrl.params}},
        meta=meta,
        interrupted=interrupted,
    )


class _StopFlag:
    """SIGINT/SIGTERM handler for the closed loop: remembers the signal and raises KeyboardInterrupt.

    CasADi catches a KeyboardInterrupt raised while a solver runs (it reports a warning and a failed solve),
    so the loop also checks the flag after every step. Handlers are only touched from the main thread, a
    signal the process ignores (a background job's SIGINT) stays ignored, and the old handlers come back.
    """

    def __init__(self) -> None:
        self.raised = False
        self._old: dict[int, Any] = {}

    def _handler(self, signum: int, frame: object) -> None:
        self.raised = True
        raise KeyboardInterrupt(f"signal {signum}")

    def install(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in (signal.SIGINT, signal.SIGTERM):
            old = signal.getsignal(sig)
            if old is signal.SIG_IGN:
                continue
            self._old[sig] = old
            signal.signal(sig, self._handler)

    def restore(self) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()


