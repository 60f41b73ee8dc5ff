"""drmpc: distributed robust model predictive control for teams of nonholonomic robots.

Quick start::

    import drmpc
    sc = drmpc.load_scenario("paper")
    log = drmpc.run(sc)
    log.save("runs/paper")
    fig = drmpc.plots.plot_trajectories(log)
"""

from __future__ import annotations

from . import geometry, model, robust, terminal
from .log import RunLog
from .scenario import Scenario, ScenarioError, builtin_scenarios, load_scenario
from .sim import GuaranteeError, run

__all__ = [
    "RunLog",
    "Scenario",
    "ScenarioError",
    "GuaranteeError",
    "builtin_scenarios",
    "load_scenario",
    "run",
    "geometry",
    "model",
    "robust",
    "terminal",
    "plots",
    "metrics",
]


def __getattr__(name: str) -> object:
    # plots and metrics import matplotlib lazily: `drmpc.plots` works without importing it up front
    if name in ("plots", "metrics"):
        import importlib

        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'drmpc' has no attribute {name!r}")
