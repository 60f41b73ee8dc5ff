"""The fast set-up (culling, warm starts) reaches the same verdicts and goals as the reference set-up
(every obstacle and neighbour in every problem, IPOPT cold-started from the shifted plan)."""

from dataclasses import replace

import numpy as np
import pytest

from drmpc.report import metrics
from drmpc.run import DistributedTeam, run
from drmpc.scenario import load_scenario


@pytest.mark.parametrize("name", ["paper", "crossing", "swap"])
def test_fast_and_reference_agree(name):
    sc = load_scenario(name)
    # no solve budget: the reference set-up (cold start, no culling) is slower by design, and this test is about
    # what the solves return, not how fast (a wall-clock budget would stop its slow solves on a loaded machine)
    sc = replace(sc, steps=25, controller=replace(sc.controller, solve_budget=None))
    fast = run(sc)
    ref_sc = replace(sc, controller=replace(sc.controller, solver=replace(sc.controller.solver, warm_start=False)))
    ref = run(ref_sc, controller=DistributedTeam(ref_sc, cull=False))
    a, b = metrics.summarize(fast), metrics.summarize(ref)
    assert a["verdict"] == b["verdict"] == "safe"
    assert a["within_terminal_radius"] == b["within_terminal_radius"]
    assert all(a["within_terminal_radius"].values())
    assert fast.fallbacks == ref.fallbacks == 0
    # the same optimisation problems solved to IPOPT's tolerance (1e-6 on the KKT conditions) from different
    # starting points: the closed loops agree to well below a millimetre / milliradian after 25 steps
    # (measured: up to 2e-4 on swap, 1e-6 on paper)
    assert np.max(np.abs(fast.states - ref.states)) < 1e-3
    # and the fast set-up does less work
    assert np.mean(fast.meta["slots"]) < np.mean(ref.meta["slots"])
