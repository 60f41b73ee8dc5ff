"""The solvers one process shares (:class:`SolverPool`, keyed by problem shape) and the record of one agent's step
(:class:`AgentStep`)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..scenario import SolverSpec
from ..solve import CompiledSolver, LocalProblem, ProblemShape


class SolverPool:
    """Problems and compiled solvers of one process, keyed by shape: agents of equal shape share them.

    Only for use within one thread: a CasADi function must not be called from two threads at once.
    """

    def __init__(self, spec: SolverSpec) -> None:
        self.spec = spec
        self._problems: dict[ProblemShape, LocalProblem] = {}
        self._solvers: dict[ProblemShape, CompiledSolver] = {}
        self.build_s = 0.0
        self._problem_s = 0.0

    def problem(self, shape: ProblemShape) -> LocalProblem:
        if shape not in self._problems:
            t0 = time.perf_counter()
            self._problems[shape] = LocalProblem(shape)
            self._problem_s += time.perf_counter() - t0
        return self._problems[shape]

    @property
    def built_s(self) -> float:
        """Everything built so far, in seconds: the symbolic problems, their solvers and the solvers' budgeted
        variants (what a step that meets a new shape pays once)."""
        return self._problem_s + sum(s.build_s for s in self._solvers.values())

    def get(self, shape: ProblemShape) -> tuple[LocalProblem, CompiledSolver]:
        prob = self.problem(shape)
        if shape not in self._solvers:
            sol = CompiledSolver(prob.nlp(), self.spec, labels=prob.g_labels, name=f"agent_s{shape.slots}")
            self.build_s += sol.build_s
            self._solvers[shape] = sol
        return prob, self._solvers[shape]

    @property
    def n_solvers(self) -> int:
        return len(self._solvers)


@dataclass
class AgentStep:
    """What one agent did at one step."""

    agent_id: str
    step: int
    u: np.ndarray
    X: np.ndarray  # (N+1, 3) nominal plan applied
    U: np.ndarray  # (N, 2)
    status: str  # "ok" | "fallback" | "kept" (a neighbour's passage step, formulation §9.2)
    solve_ms: float
    iterations: int
    detail: str = ""
    cost: float = float("nan")
    slots: int = 0
    extra: dict[str, Any] = field(default_factory=dict)
    hold: np.ndarray | None = None  # the plan's hold point h (the goal in the strict mode)
