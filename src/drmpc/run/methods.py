"""The one registry of control methods: method name -> the factory of its team controller.

``controller.method`` in a scenario (:data:`drmpc.scenario.METHODS`, the schema's list) names an entry here;
:func:`prepare` looks it up. Adding a method means one entry in :data:`CONTROLLERS` (and its name in the schema).
"""

from __future__ import annotations

from collections.abc import Callable

from ..errors import ScenarioError
from ..scenario import Scenario
from .baselines.capf import CapfTeam
from .baselines.centralized import CentralizedTeam
from .team import DistributedTeam, TeamController

#: ``factory(scenario, method, workers)``: a team controller, not started yet
ControllerFactory = Callable[[Scenario, str, int], TeamController]


def _distributed(scenario: Scenario, method: str, workers: int) -> TeamController:
    return DistributedTeam(scenario, method, workers=workers)


def _capf(scenario: Scenario, method: str, workers: int) -> TeamController:
    return CapfTeam(scenario)


def _centralized(scenario: Scenario, method: str, workers: int) -> TeamController:
    return CentralizedTeam(scenario)


#: every method, in the schema's order (:data:`drmpc.scenario.METHODS`)
CONTROLLERS: dict[str, ControllerFactory] = {
    "robust": _distributed,
    "nominal": _distributed,
    "capf": _capf,
    "centralized": _centralized,
}


def prepare(scenario: Scenario, method: str | None = None, *, workers: int = 1) -> TeamController:
    """The team controller for ``method`` (default: the scenario's)."""
    method = method or scenario.controller.method
    factory = CONTROLLERS.get(method)
    if factory is None:
        raise ScenarioError("controller.method", f"unknown method {method!r}")
    return factory(scenario, method, workers)
