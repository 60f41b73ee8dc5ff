"""Injected solver failures: the scenario's ``faults`` and their seeded streams."""

from __future__ import annotations

import zlib

import numpy as np

from ..scenario import Scenario

#: tag of the injected-failure streams (kept apart from the disturbance streams)
_FAULT_STREAM = 0xFA17


def fault_rng(scenario: Scenario, agent_id: str) -> np.random.Generator:
    """The injected-failure stream of one agent (``faults.probability``): scenario seed and agent id only."""
    return np.random.default_rng([int(scenario.seed), zlib.crc32(agent_id.encode()), _FAULT_STREAM])


def failure_steps(scenario: Scenario, steps: int, extra: dict[str, set[int]] | None = None) -> dict[str, set[int]]:
    """Steps (< ``steps``) at which each agent's solve is forced to fail: the scenario's ``faults.fail``
    ranges, one Bernoulli(``faults.probability``) draw per step from :func:`fault_rng`, and ``extra``."""
    out: dict[str, set[int]] = {}
    for aid, lo, hi in scenario.faults.fail:
        out.setdefault(aid, set()).update(range(lo, min(hi, steps - 1) + 1))
    p = float(scenario.faults.probability)
    if p > 0.0:
        for a in scenario.agents:
            hits = np.flatnonzero(fault_rng(scenario, a.id).random(steps) < p)
            out.setdefault(a.id, set()).update(int(k) for k in hits)
    for aid, st in (extra or {}).items():
        out.setdefault(aid, set()).update(int(k) for k in st if k < steps)
    return {aid: st for aid, st in out.items() if st}
