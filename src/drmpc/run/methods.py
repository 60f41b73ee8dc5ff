"""The one registry of control methods: method name -> the factory of its team controller.

``controller.method`` in a scenario (:data:`drmpc.scenario.METHODS`, the schema's list) names an entry here;
:func:`prepare` looks it up. Adding a method means one entry in :data:`CONTROLLERS` (and its name in the schema).
"""

from __future__ import annotations

from collections.abc import Callable

from ..errors import ScenarioError
from ..scenario import Scenario
from .baselines.capf import CapfTeam
from .baselines.cbf import CbfSettings, CbfTeam
from .baselines.centralized import CentralizedTeam
from .baselines.common import substeps_for
from .baselines.orca import OrcaSettings, OrcaTeam
from .team import DistributedTeam, TeamController

#: ``factory(scenario, method, workers)``: a team controller, not started yet
ControllerFactory = Callable[[Scenario, str, int], TeamController]


def _distributed(scenario: Scenario, method: str, workers: int) -> TeamController:
    return DistributedTeam(scenario, method, workers=workers)


def _capf(scenario: Scenario, method: str, workers: int) -> TeamController:
    return CapfTeam(scenario)


def _centralized(scenario: Scenario, method: str, workers: int) -> TeamController:
    return CentralizedTeam(scenario)


def _orca(scenario: Scenario, method: str, workers: int) -> TeamController:
    return OrcaTeam(scenario)


def _cbf(scenario: Scenario, method: str, workers: int) -> TeamController:
    return CbfTeam(scenario)


#: every method, in the schema's order (:data:`drmpc.scenario.METHODS`)
CONTROLLERS: dict[str, ControllerFactory] = {
    "robust": _distributed,
    "nominal": _distributed,
    "capf": _capf,
    "centralized": _centralized,
    "orca": _orca,
    "cbf": _cbf,
}

#: the control period [s] of the methods with their own rate (the others run at the scenario's dt)
PERIODS: dict[str, float] = {"orca": OrcaSettings().period, "cbf": CbfSettings().period}


def substeps_of(scenario: Scenario, method: str | None = None) -> int:
    """Control steps of ``method`` (default: the scenario's) per sampling period of the scenario: 1 for the
    MPCs and CAPF, ``dt / period`` rounded for the peers (:func:`~drmpc.run.baselines.common.substeps_for`)."""
    method = method or scenario.controller.method
    period = PERIODS.get(method)
    return 1 if period is None else substeps_for(scenario.dt, period)


def prepare(scenario: Scenario, method: str | None = None, *, workers: int = 1) -> TeamController:
    """The team controller for ``method`` (default: the scenario's)."""
    method = method or scenario.controller.method
    factory = CONTROLLERS.get(method)
    if factory is None:
        raise ScenarioError("controller.method", f"unknown method {method!r}")
    ctrl = factory(scenario, method, workers)
    # a goal no route can reach (enclosed by obstacles) is refused before any solve, for every method
    params = getattr(ctrl, "params", None)
    if params:
        from ..agents import route_issues

        for issue in route_issues(scenario, list(params)):
            if issue.kind == "enclosed":
                raise ScenarioError(issue.field, issue.message)
    return ctrl
