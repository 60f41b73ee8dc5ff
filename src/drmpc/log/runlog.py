"""RunLog: everything a closed-loop run produced, in time-major float64 arrays.

Array conventions (docs/architecture.md, convention 5): ``A`` agents, ``T`` completed steps, horizon ``N``.

* ``states``      ``(A, T+1, 3)``  measured head point x, y and heading theta at every sampling instant
* ``inputs``      ``(A, T, 2)``    input (v, omega) applied from step t to t+1
* ``disturbance`` ``(A, T, 3)``    the w(t) the plant added (zero-order-hold mismatch not included)
* ``plans``       ``(A, T, N+1, 3)`` nominal predicted states xi_bar*(.|t) of the plan applied at t
* ``solve_ms``    ``(A, T)``       wall time of the agent's solve at step t [ms]
* ``compute_ms``  ``(A, T)``       the agent's whole compute at step t (reference, set-up, solve, checks) [ms];
  NaN where not measured (baselines, the distributed runtime, logs read back from files)
* ``iterations``  ``(A, T)``       solver iterations at step t (int)
* ``status``      ``(A, T)``       ``"ok"`` or ``"fallback"`` (the agent applied its shifted plan)
* ``events``      list of dicts    ``{"step", "agent", "kind", "detail"}``: fallbacks, warnings, interrupts

``report`` is the §8 sufficient-condition report as a plain dict (see :mod:`drmpc.design.terminal`);
``params`` holds the derived controller parameters per agent (alpha, k_f, eps, margins ...).

Both closed loops (the simulator's :func:`drmpc.run.run` and the distributed recorder) build their log with
:meth:`RunLog.from_records` from per-agent, per-step records, so the arrays, the parameters and the provenance
in ``meta`` are assembled in one place.

Files (:meth:`RunLog.save`): ``scenario.yaml``, ``trajectory.csv`` (one row per agent per sampling instant,
floats written with ``repr`` so they read back bit-exactly, see :func:`read_trajectory_csv`),
``summary.json`` (report, params, metrics, events, meta) and the figures. Every file is written atomically.
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..design import AgentParams, Report
from ..scenario import Scenario
from .meta import package_version, safe_fingerprint

#: header of ``trajectory.csv``
TRAJECTORY_COLUMNS: tuple[str, ...] = (
    "step",
    "time",
    "agent",
    "x",
    "y",
    "theta",
    "v",
    "omega",
    "solve_ms",
    "iterations",
    "status",
)


def _fmt(x: object) -> str:
    """A float in the shortest text that reads back to the same double."""
    return repr(float(x))  # type: ignore[arg-type]


def _fmt_int(x: object) -> str:
    xf = float(x)  # type: ignore[arg-type]
    return str(int(xf)) if math.isfinite(xf) else ""


def read_trajectory_csv(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Parse a ``trajectory.csv`` written by :meth:`RunLog.save` back into arrays.

    Returns ``agent_ids`` (tuple), ``steps`` ``(T+1,)``, ``times`` ``(T+1,)``, ``states`` ``(A, T+1, 3)``,
    ``inputs`` ``(A, T, 2)``, ``solve_ms`` ``(A, T)``, ``iterations`` ``(A, T)`` (int, -1 where empty) and
    ``status`` ``(A, T)`` (str). Raises ValueError naming the line when the file is not in that layout.
    """
    path = Path(path)
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    if not rows or tuple(rows[0]) != TRAJECTORY_COLUMNS:
        found = ",".join(rows[0]) if rows else "an empty file"
        raise ValueError(f"{path}: expected the header {','.join(TRAJECTORY_COLUMNS)}, found {found}")
    body = rows[1:]
    if not body:
        raise ValueError(f"{path}: no data rows")
    for n, r in enumerate(body, start=2):
        if len(r) != len(TRAJECTORY_COLUMNS):
            raise ValueError(f"{path}:{n}: expected {len(TRAJECTORY_COLUMNS)} fields, found {len(r)}")
    ids: list[str] = []
    for r in body:
        if r[0] != body[0][0]:
            break
        ids.append(r[2])
    A = len(ids)
    if len(body) % A:
        raise ValueError(f"{path}: {len(body)} rows is not a whole number of steps of {A} agents")
    T1 = len(body) // A
    for n, r in enumerate(body):
        step, agent = n // A, ids[n % A]
        if int(r[0]) != step or r[2] != agent:
            raise ValueError(
                f"{path}:{n + 2}: expected step {step} agent {agent!r}, found step {r[0]} agent {r[2]!r} "
                "(rows must be ordered by step then agent)"
            )
    grid = np.array(body, dtype=object).reshape(T1, A, len(TRAJECTORY_COLUMNS))
    col = {c: k for k, c in enumerate(TRAJECTORY_COLUMNS)}

    def floats(name: str, last: bool) -> np.ndarray:
        g = grid[:, :, col[name]] if last else grid[:-1, :, col[name]]
        return np.array([[float(x) for x in row] for row in g], dtype=float).reshape(g.shape).T

    states = np.stack([floats(c, True) for c in ("x", "y", "theta")], axis=-1)
    inputs = np.stack([floats(c, False) for c in ("v", "omega")], axis=-1).reshape(A, T1 - 1, 2)
    it = grid[:-1, :, col["iterations"]]
    iterations = np.array([[int(x) if x != "" else -1 for x in row] for row in it], dtype=np.int64)
    status = np.array(grid[:-1, :, col["status"]].T.tolist(), dtype=str).reshape(A, T1 - 1)
    return {
        "agent_ids": tuple(ids),
        "steps": np.arange(T1),
        "times": np.array([float(x) for x in grid[:, 0, col["time"]]], dtype=float),
        "states": states,
        "inputs": inputs,
        "solve_ms": floats("solve_ms", False).reshape(A, T1 - 1),
        "iterations": iterations.reshape(T1 - 1, A).T.copy(),
        "status": status,
    }


@dataclass
class RunLog:
    scenario: Scenario
    method: str
    states: np.ndarray
    inputs: np.ndarray
    disturbance: np.ndarray
    plans: np.ndarray
    solve_ms: np.ndarray
    iterations: np.ndarray
    status: np.ndarray
    events: list[dict[str, Any]] = field(default_factory=list)
    report: dict[str, Any] = field(default_factory=dict)
    params: dict[str, Any] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)
    interrupted: bool = False
    compute_ms: np.ndarray | None = None

    @classmethod
    def from_records(
        cls,
        scenario: Scenario,
        method: str,
        records: Sequence[Mapping[int, Mapping[str, Any]]],
        steps: int,
        *,
        events: list[dict[str, Any]],
        report: Report,
        params: Sequence[AgentParams],
        initial_plan: Any = None,
        meta_head: Mapping[str, Any] | None = None,
        meta_tail: Mapping[str, Any] | None = None,
        interrupted: bool = False,
    ) -> RunLog:
        """The log of ``steps`` closed-loop steps from ``records[i][t]``: what agent i did at step t.

        A record holds ``u`` (applied input), ``w`` (the plant's disturbance), ``x_next`` (the state at t + 1;
        replaced by the next record's measured ``x`` when that has one, e.g. odometry with ``--ros``),
        ``X`` (the plan applied), ``solve_ms``, ``iterations`` and ``status``; other keys are ignored. A step
        without a record holds the robot where it was last known (status ``"lost"``, zero input, no plan).
        ``initial_plan`` (an :class:`~drmpc.agents.InitialPlan` or ``None``) and the scenario fingerprint go
        into ``meta`` between ``meta_head`` and ``meta_tail``, after the package version.
        """
        sc = scenario
        A, N, T = sc.n_agents, sc.horizon, int(steps)
        states = np.zeros((A, T + 1, 3))
        inputs = np.zeros((A, T, 2))
        dist = np.zeros((A, T, 3))
        plans = np.full((A, T, N + 1, 3), np.nan)
        solve_ms = np.zeros((A, T))
        compute_ms = np.full((A, T), np.nan)
        iters = np.zeros((A, T), dtype=int)
        status = np.full((A, T), "lost", dtype=object)
        for i in range(A):
            states[i, 0] = sc.agents[i].start_array
            recs = records[i]
            for t in range(T):
                r = recs.get(t)
                if r is None:
                    states[i, t + 1] = states[i, t]  # no record: the robot is held where it was last known
                    continue
                if "x" in r:  # what was measured: the plant's x_next of t - 1, or the robot's odometry (--ros)
                    states[i, t] = r["x"]
                inputs[i, t] = r["u"]
                dist[i, t] = r["w"]
                states[i, t + 1] = r["x_next"]
                plans[i, t] = r["X"]
                solve_ms[i, t] = r["solve_ms"]
                compute_ms[i, t] = float(r.get("compute_ms", np.nan))
                iters[i, t] = r["iterations"]
                status[i, t] = r["status"]
        init = initial_plan
        meta = {
            "drmpc_version": package_version(),
            **(meta_head or {}),
            "initial_plan": None
            if init is None
            else {
                "method": init.method,
                "status": init.status,
                "time_s": init.time_s,
                "iterations": init.iterations,
            },
            "fingerprint": safe_fingerprint(sc),
            **(meta_tail or {}),
        }
        return cls(
            scenario=sc,
            method=method,
            states=states,
            inputs=inputs,
            disturbance=dist,
            plans=plans,
            solve_ms=solve_ms,
            iterations=iters,
            status=status,
            events=events,
            report=report.as_dict(),
            params={"d_min": sc.controller.d_min, "agents": {p.id: p.as_dict() for p in params}},
            meta=meta,
            interrupted=interrupted,
            compute_ms=compute_ms,
        )

    @property
    def agent_ids(self) -> tuple[str, ...]:
        return self.scenario.agent_ids

    @property
    def n_steps(self) -> int:
        """Number of completed closed-loop steps T."""
        return int(self.inputs.shape[1])

    @property
    def dt(self) -> float:
        return float(self.scenario.dt)

    @property
    def times(self) -> np.ndarray:
        return np.arange(self.n_steps + 1) * self.dt

    @property
    def fallbacks(self) -> int:
        return int(np.sum(self.status == "fallback"))

    # ------------------------------------------------------------------------------------------------
    # files

    def trajectory_csv(self) -> str:
        """The ``trajectory.csv`` text: one row per agent per instant, ordered by step then agent.

        The input, solve time, iterations and status columns are empty on the last instant (step T), which
        has a state but no input.
        """
        X = np.asarray(self.states, float)
        U = np.asarray(self.inputs, float)
        ms = np.asarray(self.solve_ms, float)
        its = np.asarray(self.iterations)
        st = np.asarray(self.status)
        ids = self.agent_ids
        A, T1 = X.shape[0], X.shape[1]
        T = U.shape[1]
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(TRAJECTORY_COLUMNS)
        for t in range(T1):
            time = _fmt(t * self.dt)
            for i in range(A):
                row = [str(t), time, ids[i], _fmt(X[i, t, 0]), _fmt(X[i, t, 1]), _fmt(X[i, t, 2])]
                if t < T:
                    row += [
                        _fmt(U[i, t, 0]),
                        _fmt(U[i, t, 1]),
                        _fmt(ms[i, t]),
                        _fmt_int(its[i, t]),
                        str(st[i, t]),
                    ]
                else:
                    row += ["", "", "", "", ""]
                w.writerow(row)
        return buf.getvalue()

    @classmethod
    def load_trajectory(cls, path: str | os.PathLike[str]) -> dict[str, Any]:
        """Arrays of a ``trajectory.csv`` (see :func:`read_trajectory_csv`)."""
        return read_trajectory_csv(path)
