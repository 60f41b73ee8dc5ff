"""Solve: the local problem (built once per shape) and its compiled solver."""

from __future__ import annotations

from .problem import (
    BASE_ROWS,
    INF,
    ROWS_PER_SLOT,
    SCALED_GUARD,
    Layout,
    LocalProblem,
    ProblemShape,
    ScaledRows,
    dual_avoidance,
)
from .solver import CASADI_OPTIONS, SCALED_TOL, SUCCESS_STATUSES, CompiledSolver, SolveResult, solver_options

__all__ = [
    "BASE_ROWS",
    "CASADI_OPTIONS",
    "CompiledSolver",
    "INF",
    "Layout",
    "LocalProblem",
    "ProblemShape",
    "ROWS_PER_SLOT",
    "SCALED_GUARD",
    "SCALED_TOL",
    "SUCCESS_STATUSES",
    "ScaledRows",
    "SolveResult",
    "dual_avoidance",
    "solver_options",
]
