"""Who talks to whom: the static neighbour lists of a scenario's communication graph."""

from __future__ import annotations

from .spec import Scenario


def neighbour_graph(scenario: Scenario) -> list[list[int]]:
    """Static neighbour lists (indices). ``radius`` mode lists every agent that may ever come within range."""
    n = scenario.n_agents
    comm = scenario.communication
    if comm.mode == "complete" or comm.mode == "radius":
        return [[j for j in range(n) if j != i] for i in range(n)]
    idx = {a.id: k for k, a in enumerate(scenario.agents)}
    nb: list[set[int]] = [set() for _ in range(n)]
    for a, b in comm.edges:
        nb[idx[a]].add(idx[b])
        nb[idx[b]].add(idx[a])
    return [sorted(s) for s in nb]
