"""The joint initial plan of a distributed run: computed once (by the recorder), served to every agent.

Every agent starts from these bit-identical numbers, also across machines: the INITIAL message
(:func:`initial_message`) carries every agent's t = 0 plan, the receiver's own inputs and warm start, and the
wall-clock start time.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ...agents import warm_to_tree
from ...design import AgentParams, Report, require_guarantees
from ...exchange import INITIAL, encode_tree
from ...scenario import Scenario
from ..team import DistributedTeam


@dataclass
class Prepared:
    params: list[AgentParams]
    report: Report
    init: Any  # drmpc.agents.initial.InitialPlan
    method: str
    build_s: float


def prepare_initial(scenario: Scenario, method: str | None = None, *, force: bool = False) -> Prepared:
    """Parameters, the §8 report and the joint initial plan, exactly as :func:`drmpc.run.run` computes them
    (raises :class:`GuaranteeError` when a condition fails and the run is not forced)."""
    method = method or scenario.controller.method
    team = DistributedTeam(scenario, method)
    require_guarantees(scenario, method, team.report, force=force)
    init = team.plan_initial()
    require_guarantees(scenario, method, team.report, force=force, field="controller.initial_plan")
    return Prepared(team.params, team.report, init, method, team.build_s)


def own_start(prepared: Prepared, i: int) -> dict[str, Any]:
    """Agent i's part of the initial plan: every agent's t = 0 states ``X``, its own inputs ``U`` and its warm
    start as plain arrays (the arguments of ``Agent.initialise``)."""
    init = prepared.init
    return {"X": init.X, "U": init.U[i], "warm": warm_to_tree(init.warm[i])}


def initial_message(
    scenario: Scenario,
    prepared: Prepared,
    i: int,
    start_time: float,
    missing: list[str],
    abort: list[str] | None = None,
) -> bytes:
    """The INITIAL message of agent i: every agent's t = 0 plan (its neighbours' first announced sets), its
    own inputs and warm start, and the wall-clock start time (for ``network.period``). With ``abort`` (the
    agents still missing at the end of the start barrier) it only says that the run will not start."""
    if abort:
        tree = {"abort": list(abort), "missing": list(abort), "method": prepared.method}
        return encode_tree(INITIAL, scenario.fingerprint(), "recorder", 0, tree)
    tree = {
        **own_start(prepared, i),
        "start_time": float(start_time),
        "missing": list(missing),
        "method": prepared.method,
        "status": str(prepared.init.status),
    }
    return encode_tree(INITIAL, scenario.fingerprint(), "recorder", 0, tree)
