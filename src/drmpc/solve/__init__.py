"""Solve: the local problem (built once per shape) and its compiled solver."""

from __future__ import annotations

from .problem import BASE_ROWS, INF, ROWS_PER_SLOT, Layout, LocalProblem, ProblemShape, dual_avoidance
from .solver import CASADI_OPTIONS, SUCCESS_STATUSES, CompiledSolver, SolveResult, solver_options

__all__ = [
    "BASE_ROWS",
    "CASADI_OPTIONS",
    "CompiledSolver",
    "INF",
    "Layout",
    "LocalProblem",
    "ProblemShape",
    "ROWS_PER_SLOT",
    "SUCCESS_STATUSES",
    "SolveResult",
    "dual_avoidance",
    "solver_options",
]
