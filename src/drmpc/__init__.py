"""drmpc: distributed robust model predictive control for teams of nonholonomic robots.

Quick start::

    import drmpc
    sc = drmpc.load_scenario("paper")
    log = drmpc.run(sc)
    drmpc.save_run(log, "runs/paper")
    fig = drmpc.plots.plot_trajectories(log)
"""

from __future__ import annotations

from . import design
from .core import geometry, model
from .errors import DrmpcError, GuaranteeError, ScenarioError, UsageError
from .log import RunLog
from .report import save_run
from .run import run
from .scenario import Scenario, builtin_scenarios, load_scenario

# the names of the first release: derive_params, kappa, tube_radii ... now live in drmpc.design
robust = terminal = design

__all__ = [
    "RunLog",
    "Scenario",
    "ScenarioError",
    "GuaranteeError",
    "DrmpcError",
    "UsageError",
    "builtin_scenarios",
    "load_scenario",
    "run",
    "save_run",
    "geometry",
    "model",
    "design",
    "robust",
    "terminal",
    "plots",
    "metrics",
]


def __getattr__(name: str) -> object:
    # plots and metrics import matplotlib lazily: `drmpc.plots` works without importing it up front
    if name in ("plots", "metrics"):
        import importlib

        return importlib.import_module(f".report.{name}", __name__)
    raise AttributeError(f"module 'drmpc' has no attribute {name!r}")
