"""Design: from a scenario to the numbers every agent uses and the promises they carry (tube and margins, terminal ingredients, the §8 conditions, the ISS region)."""

from __future__ import annotations

from .iss import ISSRegion, iss_region, iss_regions
from .terminal import (
    KF_MIN_DT,
    ROOM_FRACTION,
    AgentParams,
    Condition,
    Report,
    derive_params,
    format_report,
    guarantees_required,
    initial_feasibility,
    kappa,
    kappa_np,
    plan_cost,
    require_guarantees,
)
from .tube import (
    Tube,
    body_margins,
    compatibility_body_bound,
    grown_radii,
    grown_radius,
    neighbour_halfspaces,
    neighbour_margins,
    tube_radii,
)

__all__ = ["AgentParams", "Condition", "ISSRegion", "KF_MIN_DT", "ROOM_FRACTION", "Report", "Tube", "body_margins", "compatibility_body_bound", "derive_params", "format_report", "grown_radii", "grown_radius", "guarantees_required", "initial_feasibility", "iss_region", "iss_regions", "kappa", "kappa_np", "neighbour_halfspaces", "neighbour_margins", "plan_cost", "require_guarantees", "tube_radii"]
