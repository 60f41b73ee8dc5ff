"""Shared fixtures, and the grouping that lets the suite run on several workers (pytest-xdist, ``-n``).

Tests whose outcome depends on wall-clock time (distributed launches paced by a period, solve budgets,
signals sent at moments, Zenoh sessions) or that start processes of their own run one after another in their
group (``launch``: processes talking over Zenoh; ``paced``: in-process runs paced by a period or a budget), so
no two of a kind compete for the cores; every other test is deterministic in CPU time and is spread over the
workers."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from builders import make_scenario  # noqa: E402
from drmpc.scenario import Scenario


@pytest.fixture
def scenario() -> Scenario:
    return make_scenario()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


# files (relative to tests/) whose tests are paced by the wall clock or spawn processes, in two xdist groups:
# "launch" (processes talking over Zenoh) and "paced" (in-process runs paced by a period, budgets, signals,
# worker pools); each group runs its tests one after another on one worker
LAUNCH = (
    "ros/",
    "run/test_fault_matrix.py",
    "run/test_distributed.py",
    "run/test_secure_default.py",
    "run/test_recorder.py",
)
PACED = (
    "run/test_runtime_memory.py",
    "run/test_brake.py",
    "run/test_budget_fallback.py",
    "run/test_receiver_checks.py",
    "run/test_controller.py",
    "solve/test_solver_budget.py",
    "report/test_timing.py",
    "cli/test_interrupts.py",
    "cli/test_cli.py",
    "cli/test_flags.py",
    "cli/test_readme_example.py",
    "studies/test_montecarlo.py",
    "studies/test_suite.py",
)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    root = config.rootpath / "tests"
    for item in items:
        try:
            rel = item.path.relative_to(root).as_posix()
        except ValueError:
            continue
        for group, files in (("launch", LAUNCH), ("paced", PACED)):
            if rel.startswith(files):
                item.add_marker(pytest.mark.xdist_group(group))
