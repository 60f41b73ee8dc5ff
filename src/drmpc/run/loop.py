"""Closed loop (docs/formulation.md §9): plant, disturbances, and all agents solving simultaneously every step.

:func:`run` drives any team controller (:mod:`drmpc.run.team`, picked by name in :mod:`drmpc.run.methods`)
through the shared plant, records every agent's step and returns the :class:`~drmpc.log.RunLog`
(:meth:`RunLog.from_records`, the same builder the distributed recorder uses). Ctrl-C ends it early, cleanly.
"""

from __future__ import annotations

import platform
import signal
import threading
import time
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from ..agents import AgentStep
from ..design import require_guarantees
from ..log import RunLog
from ..plant import Plant
from ..scenario import Scenario
from .faults import failure_steps
from .methods import prepare
from .team import DistributedTeam, TeamController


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
    A = scenario.n_agents
    T = int(steps if steps is not None else scenario.steps)
    require_guarantees(scenario, method, ctrl.report, force=force)
    failures = failure_steps(scenario, T, failures)
    if isinstance(ctrl, DistributedTeam):
        ctrl.plan_initial()
        if failures:
            ctrl.inject_failures(failures)
        require_guarantees(scenario, method, ctrl.report, force=force, field="controller.initial_plan")
    plant = Plant(scenario)
    records: list[dict[int, dict[str, Any]]] = [{} for _ in range(A)]
    events: list[dict[str, Any]] = []
    x = np.array([a.start_array for a in scenario.agents], dtype=float).reshape(A, 3)
    done = 0
    interrupted = False
    t_loop = time.perf_counter()
    stop = _StopFlag()
    try:
        stop.install()
        ctrl.start()
        for t in range(T):
            res = ctrl.step(t, x)
            if stop.raised:  # the signal arrived inside a solver, which swallowed it: discard this step
                raise KeyboardInterrupt
            u = np.zeros((A, 2))
            for i, r in enumerate(res):
                u[i] = r.u
                if r.status != "ok":
                    events.append({"step": t, "agent": r.agent_id, "kind": r.status, "detail": r.detail})
            x_next, w = plant.step_all(x, u)
            for i, r in enumerate(res):
                records[i][t] = {
                    "u": u[i],
                    "w": w[i],
                    "x_next": x_next[i],
                    "X": r.X,
                    "solve_ms": r.solve_ms,
                    "iterations": r.iterations,
                    "status": r.status,
                    "slots": int(r.slots),
                }
            x = np.array(x_next, dtype=float)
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
    return RunLog.from_records(
        scenario,
        method,
        records,
        done,
        events=events,
        report=ctrl.report,
        params=ctrl.params,
        initial_plan=getattr(ctrl, "init", None),
        meta_head={
            "casadi": ca.__version__,
            "numpy": np.__version__,
            "python": platform.python_version(),
            "machine": platform.machine(),
            "workers": workers,
            "build_s": getattr(ctrl, "build_s", 0.0),
            "loop_s": loop_s,
            "wall_s": time.perf_counter() - t_start,
        },
        # avoidance slots in each agent's problem at each step (obstacles and neighbours that could matter)
        meta_tail={"slots": [[records[i][t]["slots"] for t in range(done)] for i in range(A)]},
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
