"""Closed loop (docs/formulation.md §9): plant, disturbances, and all agents solving simultaneously every step.

:func:`run` drives any team controller (:mod:`drmpc.run.team`, picked by name in :mod:`drmpc.run.methods`)
through the shared plant, records every agent's step and returns the :class:`~drmpc.log.RunLog`
(:meth:`RunLog.from_records`, the same builder the distributed recorder uses). Ctrl-C ends it early, cleanly.

The plant is the scenario's own (:class:`~drmpc.plant.Plant`) unless another is passed: any object with
``step_all(states, inputs) -> (next states, disturbances)``, or a factory ``plant(scenario)`` of one (such as
:class:`~drmpc.plant.IrsimPlant`). What a plant reports about itself -- ir-sim's own collision flags and
the inputs it clipped -- goes into ``meta["plant"]`` (:func:`plant_meta`).
"""

from __future__ import annotations

import platform
import signal
import threading
import time
import zlib
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from ..agents import AgentStep
from ..core import clear_stop, request_stop
from ..design import require_guarantees
from ..log import RunLog
from ..plant import IrsimPlant, Plant
from ..scenario import Scenario
from .baselines.common import at_rate
from .faults import failure_steps
from .methods import prepare, substeps_of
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
    plant: Any = None,
) -> RunLog:
    """Run the closed loop and return its :class:`RunLog`.

    Raises :class:`GuaranteeError` before any closed-loop step when a §8 condition fails for the robust
    method, unless ``force`` (or ``controller.require_guarantees: false``). Ctrl-C (KeyboardInterrupt) ends
    the loop early and returns the steps completed so far with ``interrupted = True``.

    ``failures`` (agent id -> steps) forces those solves to fail, on top of the scenario's ``faults``
    (:func:`failure_steps`); the agents then apply their fallback (docs/formulation.md §9) and the events say
    ``"injected failure"``.

    ``steps`` (default: the scenario's) counts sampling periods of the scenario. A method with its own
    control rate (``orca``, ``cbf``: :data:`~drmpc.run.methods.PERIODS`, or a ``controller`` with a
    ``substeps`` attribute k) runs k steps of ``dt / k`` per period, on a plant that draws from W once per
    period and adds ``w / k`` at each step (``Plant(draw_every=k)``); its log is at its own rate
    (:func:`~drmpc.run.baselines.common.at_rate`) and a controller's ``meta()`` goes into
    ``meta["controller"]``.

    ``plant``: ``None`` or ``"default"`` (the scenario's own :class:`~drmpc.plant.Plant`), ``"irsim"``
    (:class:`~drmpc.plant.IrsimPlant`; :class:`~drmpc.errors.MissingExtra` without the extra), an object with
    ``step_all``, or a callable that builds one from the scenario (called once, before the first step).
    """
    t_start = time.perf_counter()
    # a method with its own control rate (orca, cbf) runs k steps of dt / k per sampling period of the
    # scenario, on a plant that spreads each period's draw from W over them (Plant(draw_every=k))
    k = int(getattr(controller, "substeps", 1)) if controller is not None else substeps_of(scenario, method)
    base, scenario = scenario, at_rate(scenario, k)
    plant = _make_plant(plant, scenario, k)  # first: a missing extra fails before anything is compiled
    A = scenario.n_agents
    T = int(steps if steps is not None else base.steps) * k
    records: list[dict[int, dict[str, Any]]] = [{} for _ in range(A)]
    events: list[dict[str, Any]] = []
    x = np.array([a.start_array for a in scenario.agents], dtype=float).reshape(A, 3)
    done = 0
    interrupted = False
    stop = _StopFlag()
    stop.install()  # from here on a Ctrl-C stops the next solve, the initial plan's too
    ctrl = None
    try:
        ctrl = controller or prepare(base, method, workers=workers)
        method = ctrl.method
        require_guarantees(scenario, method, ctrl.report, force=force)
        failures = failure_steps(scenario, T, failures)
        if isinstance(ctrl, DistributedTeam):
            ctrl.plan_initial()
            if stop.raised:
                raise KeyboardInterrupt
            if failures:
                ctrl.inject_failures(failures)
            require_guarantees(scenario, method, ctrl.report, force=force, field="controller.initial_plan")
    except BaseException:
        stop.restore()
        if ctrl is not None:
            ctrl.close()
        raise
    t_loop = time.perf_counter()
    try:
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
                for ev in (r.extra or {}).get("events", ()):  # e.g. fallback_infeasible
                    events.append({"step": t, "agent": r.agent_id, **ev})
            x_next, w = plant.step_all(x, u)
            for i, r in enumerate(res):
                records[i][t] = {
                    "u": u[i],
                    "w": w[i],
                    "x_next": x_next[i],
                    "X": r.X,
                    "solve_ms": r.solve_ms,
                    "compute_ms": float((r.extra or {}).get("compute_ms", np.nan)),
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
        meta_tail={
            "slots": [[records[i][t]["slots"] for t in range(done)] for i in range(A)],
            "plant": _plant_meta(plant, scenario, done),
            **({"controller": ctrl.meta()} if hasattr(ctrl, "meta") else {}),
            **_communication_meta(ctrl, scenario),
        },
        interrupted=interrupted,
    )


def _communication_meta(ctrl: Any, scenario: Scenario) -> dict[str, Any]:
    """Radius mode: ``meta["communication"]``, the radius and the number of coupled pairs at every step (the
    pairs whose announced positions were within it: :meth:`DistributedTeam.neighbour_plans`)."""
    pairs = getattr(ctrl, "coupled_pairs", None)
    if scenario.communication.mode != "radius" or not isinstance(pairs, list):
        return {}
    A = scenario.n_agents
    return {"communication": {"radius": scenario.communication.radius, "pairs": A * (A - 1) // 2, "coupled": pairs}}


def _make_plant(plant: Any, scenario: Scenario, draw_every: int = 1) -> Any:
    """The plant :func:`run` drives: the scenario's own, the object given, or what the factory builds
    (``draw_every``: control steps per disturbance period, :class:`~drmpc.plant.Plant`)."""
    if plant is None or plant == "default":
        return Plant(scenario, draw_every=draw_every)
    if plant == "irsim":
        return IrsimPlant(scenario, draw_every=draw_every)
    if isinstance(plant, str):
        raise ValueError(f"unknown plant {plant!r}; expected 'default' (the scenario's own) or 'irsim'")
    if hasattr(plant, "step_all") and not isinstance(plant, type):  # a class is a factory
        return plant
    if callable(plant):
        built = plant(scenario)
        if not hasattr(built, "step_all"):
            raise TypeError(f"the plant factory returned {type(built).__name__}, which has no step_all")
        return built
    raise TypeError(f"plant must have step_all or build such an object from the scenario, got {type(plant).__name__}")


def _plant_meta(plant: Any, scenario: Scenario, steps: int) -> dict[str, Any]:
    """What the run's ``meta["plant"]`` says about the plant: its name, and for a plant that flags collisions
    itself (ir-sim) those flags per step and agent (the ``steps`` steps recorded), the objects hit and the
    inputs it clipped."""
    source = plant if hasattr(plant, "draws") else getattr(plant, "reference", None)  # ir-sim draws with a Plant
    common: dict[str, Any] = {}
    if hasattr(source, "draws"):  # one draw from W per agent and disturbance period, the same for every method
        common = {"draw_every": int(source.draw_every), "disturbance_crc32": disturbance_crc32(source.draws)}
    if type(plant) is Plant:
        return {"name": "drmpc", "integrator": scenario.plant.integrator, **common}
    name = "irsim" if isinstance(plant, IrsimPlant) else getattr(plant, "name", type(plant).__name__)
    out: dict[str, Any] = {"name": name, **common}
    if hasattr(plant, "substeps"):
        out["substeps"] = int(plant.substeps)
    flags = getattr(plant, "collisions", None)
    if flags is not None:
        flags = np.asarray(flags, dtype=bool)[:steps]
        out["collisions"] = flags.tolist()  # (steps, agents)
        out["collision_robot_steps"] = int(flags.sum())
        objects = list(getattr(plant, "collision_objects", []))[:steps]
        out["collision_objects"] = [[list(names) for names in step] for step in objects]
    clipped = getattr(plant, "clipped", None)
    if clipped is not None:
        out["clipped"] = [
            {k: (np.asarray(v, float).tolist() if k in ("u", "applied") else v) for k, v in c.items()}
            for c in clipped
            if int(c.get("step", 0)) < steps
        ]
    return out


def disturbance_crc32(draws: Any) -> str:
    """CRC-32 (8 hex digits) of the draws from W, ``(agents, periods, 3)`` float64: equal for two runs iff
    they drew the same sequence (for one draw per step it is the CRC of the log's ``disturbance``)."""
    arr = np.ascontiguousarray(np.asarray(draws, dtype=np.float64))
    return f"{zlib.crc32(arr.tobytes()):08x}"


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
        request_stop()
        raise KeyboardInterrupt(f"signal {signum}")

    def install(self) -> None:
        clear_stop()
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in (signal.SIGINT, signal.SIGTERM):
            old = signal.getsignal(sig)
            if old is signal.SIG_IGN:
                continue
            self._old[sig] = old
            signal.signal(sig, self._handler)

    def restore(self) -> None:
        clear_stop()
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()
