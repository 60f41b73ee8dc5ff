"""Baselines of the paper's comparison (FORMULATION §10), each a team controller with the simulator's step shape.

* ``nominal``: the distributed MPC with every robustness margin zero (:class:`drmpc.sim.DistributedTeam`).
* ``capf``: consensus-based artificial potential field, :class:`~drmpc.baselines.capf.CapfTeam`.
* ``centralized``: one joint MPC over all agents, :class:`~drmpc.baselines.centralized.CentralizedTeam`.
"""

from __future__ import annotations

__all__ = ["CapfTeam", "CentralizedTeam"]


def __getattr__(name: str) -> object:  # lazy: importing drmpc.baselines must not build anything
    if name == "CapfTeam":
        from .capf import CapfTeam

        return CapfTeam
    if name == "CentralizedTeam":
        from .centralized import CentralizedTeam

        return CentralizedTeam
    raise AttributeError(name)
