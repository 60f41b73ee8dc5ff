"""The solve budget of an agent-step (``controller.solve_budget``, docs/formulation.md §9): reading and resolving it.

``auto`` (the default) is :data:`SOLVE_BUDGET_FRACTION` of the sample time, ``none`` switches the budget off,
a number is seconds. A budget above the sample time is refused: the input of a step must be ready within the
step. The check runs when the document is read (the sample time is read before the controller) and again
when a controller resolves the budget (:func:`solve_budget_seconds`), so a scenario built in Python is refused
before any solve too.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from ..errors import ScenarioError
from .fields import fail, found

#: the default budget, as a fraction of the sample time dt: the rest of the step is left for the exchange; at 0.5
#: the default stopped solves of the built-ins on a loaded 2-core machine (swap, grid16), at 0.8 none
#: (docs/formulation.md §9, "Solve budget")
SOLVE_BUDGET_FRACTION = 0.8

#: the sample time of a document that gives none (Scenario.dt's default; tests/scenario pins the two together)
DEFAULT_DT = 0.6

#: where the budget lives in a scenario document
BUDGET_FIELD = "controller.solve_budget"

_WHAT = f"'auto' ({SOLVE_BUDGET_FRACTION:g} dt), 'none' or seconds > 0 and at most dt"


def _too_large(path: str, budget: float, dt: float) -> str:
    return (
        f"a solve budget of {budget:g} s is above the sample time dt = {dt:g} s: the input of a step must be ready "
        f"within the step; use at most {dt:g} s, 'auto' ({SOLVE_BUDGET_FRACTION:g} dt = "
        f"{SOLVE_BUDGET_FRACTION * dt:g} s) or 'none'"
    )


def read_solve_budget(value: object, path: str, context: Mapping[str, Any]) -> float | str | None:
    """``auto`` -> ``"auto"``, ``none`` -> ``None``, a number -> seconds (checked against the ``dt`` read so far)."""
    if isinstance(value, str):
        if value == "auto":
            return "auto"
        if value == "none":
            return None
        fail(path, f"expected {_WHAT}, found {found(value)}")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)):
        fail(path, f"expected {_WHAT}, found {found(value)}")
    budget = float(value)
    if budget <= 0.0:
        fail(path, f"expected {_WHAT}, found {found(value)}; a budget must be positive (or 'none')")
    dt = context.get("dt", DEFAULT_DT)
    if isinstance(dt, (int, float)) and budget > float(dt):
        fail(path, _too_large(path, budget, float(dt)))
    return budget


def solve_budget_seconds(scenario: Any) -> float | None:
    """The budget of one agent's solve in seconds (``None``: no budget); a budget above dt raises
    :class:`ScenarioError` naming ``controller.solve_budget``."""
    value = getattr(scenario.controller, "solve_budget", "auto")
    dt = float(scenario.dt)
    if value is None:
        return None
    if value == "auto":
        return SOLVE_BUDGET_FRACTION * dt
    budget = float(value)
    if not budget > 0.0:
        raise ScenarioError(BUDGET_FIELD, f"expected {_WHAT}, found {budget!r}")
    if budget > dt:
        raise ScenarioError(BUDGET_FIELD, _too_large(BUDGET_FIELD, budget, dt))
    return budget


def budget_doc(value: float | str | None) -> float | str:
    """The document form of a budget (the inverse of :func:`read_solve_budget`)."""
    if value is None:
        return "none"
    if value == "auto":
        return "auto"
    return float(value)
