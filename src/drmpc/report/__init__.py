"""Report: metrics, safety and guarantee checks, figures, and the one writer of a run folder."""

from __future__ import annotations

from .files import save_run, summary_document
from .guarantees import (
    BREAK_ORDER,
    COST_ATOL,
    COST_RTOL,
    OUTCOMES,
    TAIL_FRACTION,
    THEORY,
    check_run,
    cost_series,
    longest_run,
    recover_inputs,
)
from .metrics import (
    EXACT_BELOW,
    agent_index,
    body_vertices,
    centre_distances,
    clearance,
    cost_per_agent,
    d_min,
    input_index,
    input_violation,
    obstacle_distances,
    obstacle_index,
    pairwise_distances,
    rho,
    stage_costs,
    state_violation,
    summarize,
    terminal_radii,
    total_cost,
    vertex_distances,
)

__all__ = ["BREAK_ORDER", "COST_ATOL", "COST_RTOL", "EXACT_BELOW", "OUTCOMES", "TAIL_FRACTION", "THEORY", "agent_index", "body_vertices", "centre_distances", "check_run", "clearance", "cost_per_agent", "cost_series", "d_min", "input_index", "input_violation", "longest_run", "obstacle_distances", "obstacle_index", "pairwise_distances", "recover_inputs", "rho", "save_run", "stage_costs", "state_violation", "summarize", "summary_document", "terminal_radii", "total_cost", "vertex_distances"]
