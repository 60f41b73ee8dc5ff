"""The joint initial plan of a distributed run: computed once (by the recorder), served to every agent.

Every agent starts from these bit-identical numbers, also across machines: the INITIAL message
(:func:`initial_message`) carries every agent's t = 0 plan, the receiver's own inputs and warm start, and the
wall-clock start time.

With ``network.start: partial`` a robot not up by the end of the start barrier is *parked*: a static obstacle,
its body at its start pose grown by its margin w_j (one step's disturbance on its body), for the whole run
(docs/formulation.md §4.4).
:func:`plan_around_parked` then re-plans the initial plan of the others around the parked robots before release
(their old plan is kept where it already keeps clear, with its warm start); an agent whose goal's terminal set
cannot keep clear of a parked robot, or that finds no plan around them, is parked too (it does not start) and
the reason is said.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ...agents import TRIES, InitialPlan, ranked_guesses, warm_to_tree
from ...core import write_with
from ...design import AgentParams, Condition, Report, derive_params, require_guarantees
from ...exchange import INITIAL, AssumedPlan, CodecError, decode_tree, encode_tree
from ...scenario import Scenario
from ..team import DistributedTeam


@dataclass
class Prepared:
    params: list[AgentParams]
    report: Report
    init: Any  # drmpc.agents.initial.InitialPlan
    method: str
    build_s: float
    agents: list[Any] | None = None  # the team's drmpc.agents.Agent objects (to re-plan a partial start)
    parked: dict[str, str] = field(default_factory=dict)  # agent id -> why it is parked (network.start: partial)
    missing: list[str] = field(default_factory=list)  # not up at the start (from the agents' logs, on a rebuild)


def prepare_initial(scenario: Scenario, method: str | None = None, *, force: bool = False) -> Prepared:
    """Parameters, the §8 report and the joint initial plan, exactly as :func:`drmpc.run.run` computes them
    (raises :class:`GuaranteeError` when a condition fails and the run is not forced)."""
    method = method or scenario.controller.method
    team = DistributedTeam(scenario, method)
    require_guarantees(scenario, method, team.report, force=force)
    init = team.plan_initial()
    require_guarantees(scenario, method, team.report, force=force, field="controller.initial_plan")
    return Prepared(team.params, team.report, init, method, team.build_s, agents=team.agents)


def partial_tree(prepared: Prepared) -> dict[str, Any]:
    """The parked agents of a partial start as an INITIAL message says them: ``{"parked": {id: reason}}``."""
    return {"parked": dict(prepared.parked)}


def parked_plan(scenario: Scenario, p: AgentParams) -> AssumedPlan:
    """A parked robot as every other agent avoids it (docs/formulation.md §4.4): its body at its start pose for
    every stage, with the constant margin :func:`parked_margin` (a robot that never gets a command does not move)."""
    start = np.asarray(scenario.agents[list(scenario.agent_ids).index(p.id)].start_array, float)
    N = scenario.horizon
    r = parked_margin(scenario, p)
    return AssumedPlan(p.id, 0, np.repeat(start[None, :], N + 1, axis=0), np.full(N + 1, r), p.body, start[:2], r)


def parked_margin(scenario: Scenario, p: AgentParams) -> float:
    """The margin of a parked robot's set: w_j = gamma_p + rho_j gamma_theta, one step's disturbance on its body
    (docs/formulation.md §4.4: a parked robot stands at its start pose to within that; it never moves, so none
    of the inter-sample or tube margins of a moving robot apply)."""
    dist = scenario.disturbance
    return float(dist.position + p.rho * dist.heading)


def goal_blocked(scenario: Scenario, params: list[AgentParams], i: int, j: int) -> str | None:
    """Why agent i's terminal set cannot keep clear of the parked robot j (None: it can, by a disc bound).

    At the end of a plan i's head point is within beta_i of its goal, so its body is inside the disc of radius
    beta_i + rho_i about the goal; j's body is inside the disc of radius rho_j about j's start head point. Row
    (i, j) at stage N needs a distance d_min + m_i(N) + w_j between the bodies, so the goal is clear when
    ||g_i - p_j|| >= beta_i + rho_i + rho_j + d_min + m_i(N) + w_j. Below that the goal may be
    unreachable: agent i is parked too (conservative)."""
    pi, pj = params[i], params[j]
    start_j = np.asarray(scenario.agents[j].start_array[:2], float)
    dist = float(np.linalg.norm(np.asarray(pi.goal, float) - start_j))
    need = pi.beta + pi.rho + pj.rho + scenario.controller.d_min + float(pi.m[-1]) + parked_margin(scenario, pj)
    if dist >= need:
        return None
    return (
        f"its goal is {dist:.3g} m from the start of {pj.id}, which is parked there; its terminal set needs "
        f"{need:.3g} m (beta + both bodies' radii + d_min + the margins)"
    )


def _block_goals(scenario: Scenario, params: list[AgentParams], parked: dict[str, str]) -> None:
    """Park every agent whose goal a parked robot blocks (:func:`goal_blocked`), until none is added."""
    ids = list(scenario.agent_ids)
    grew = True
    while grew:  # a parked agent may block another's goal in turn
        grew = False
        for i, aid in enumerate(ids):
            if aid in parked:
                continue
            for j in [ids.index(b) for b in parked]:
                why = goal_blocked(scenario, params, i, j)
                if why is not None:
                    parked[aid] = why
                    grew = True
                    break


def _plan_one(scenario: Scenario, prepared: Prepared, i: int, plans: dict[str, AssumedPlan]) -> tuple[Any, str]:
    """Agent i's t = 0 plan against ``plans`` (parked sets, earlier agents' plans), checked in exact geometry:
    ``((X, U, warm), "")`` with its joint plan and warm start when that passes, else the first passing solve from
    the joint plan or a ranked guess (warm start ``{}``); ``(None, why)`` when none passes."""
    ids = list(scenario.agent_ids)
    params, init = prepared.params, prepared.init
    assert prepared.agents is not None
    ag = prepared.agents[i]
    ag.initialise(init.X[i], init.U[i], **(init.warm[i] or {}))
    inp = ag.build_inputs(ag.p.start, plans, compat=False, guess=(init.X[i], init.U[i]))
    if ag.check_plan(init.X[i], init.U[i], plans, inp["table"], compat=False, rows=inp["hold_rows"]).ok:
        return (init.X[i], init.U[i], dict(init.warm[i])), ""
    N, d_min = scenario.horizon, float(scenario.controller.d_min)
    others = [(params[ids.index(b)], plans[b].states) for b in plans]
    obstacles = [o.polytope for o in scenario.obstacles]
    guesses = ranked_guesses(ag.p, others, obstacles, N, scenario.dt, scenario.workspace, d_min)
    why = ""
    for Xg, Ug in [(init.X[i], init.U[i]), *guesses[:TRIES]]:
        ag.initialise(Xg, Ug)
        inp = ag.build_inputs(ag.p.start, plans, compat=False, guess=(Xg, Ug))
        res = inp["solver"].solve(**inp["args"])
        if not res.ok:
            why = why or res.status
            continue
        Xi, Ui = inp["problem"].unpack(res.w)
        chk = ag.check_plan(Xi, Ui, plans, inp["table"], compat=False, rows=inp["hold_rows"])
        if chk.ok:
            return (Xi, Ui, {}), ""
        why = why or chk.describe()
    return None, why


def plan_around_parked(scenario: Scenario, prepared: Prepared, missing: list[str]) -> Prepared:
    """The initial plan of a partial start: ``missing`` robots parked at their starts (static obstacles with
    margin w_j, :func:`parked_plan`) and every other agent's plan checked, in priority order, against them and
    the earlier agents' plans in exact geometry (each agent's own rows, compatibility aside: the t = 0 problem).
    An agent whose joint plan passes keeps it and its warm start; otherwise it solves its own t = 0 problem
    around them (:func:`_plan_one`). When an agent finds no passing plan the pass is tried again with it first
    (each agent first at most once); when no order passes, the agent that failed first is parked. An agent whose
    goal is blocked (:func:`goal_blocked`) is parked too; after each parking everything is checked again.
    Returns the new :class:`Prepared` (``parked``: every parked agent with its reason)."""
    if prepared.agents is None:
        raise ValueError("plan_around_parked needs the team's agents (from prepare_initial)")
    ids = list(scenario.agent_ids)
    params, init = prepared.params, prepared.init
    N = scenario.horizon
    parked = {a: "it was not up when the run started (network.start: partial)" for a in missing}
    passes = 0
    while True:
        _block_goals(scenario, params, parked)
        order = [a for a in ids if a not in parked]
        first_failure: tuple[str, str] | None = None
        tried: set[str] = set()
        while True:
            passes += 1
            X, U = np.array(init.X, float), np.array(init.U, float)
            warm = [dict(w) for w in init.warm]
            plans = {a: parked_plan(scenario, params[ids.index(a)]) for a in parked}
            for a in parked:
                j = ids.index(a)
                X[j], U[j], warm[j] = plans[a].states, np.zeros((N, 2)), {}
            changed, failed = [], None
            for aid in order:
                i = ids.index(aid)
                got, why = _plan_one(scenario, prepared, i, plans)
                if got is None:
                    failed = (aid, f"no initial plan around the parked robots ({why})")
                    break
                X[i], U[i], warm[i] = got
                if got[2] == {} and init.warm[i] != {} or not np.array_equal(got[0], init.X[i]):
                    changed.append(aid)
                plans[aid] = AssumedPlan(aid, 0, X[i].copy(), params[i].s.copy(), params[i].body)
            if failed is None or failed[0] in tried:
                break
            first_failure = first_failure or failed
            tried.add(failed[0])
            order = [failed[0], *[a for a in order if a != failed[0]]]
        if failed is None:
            break
        parked[(first_failure or failed)[0]] = (first_failure or failed)[1]
    status = f"{init.status}; parked {sorted(parked)}, re-planned {changed or 'none'} ({passes} passes)"
    new = replace(init, X=X, U=U, warm=warm, method=f"{init.method}, around parked robots", status=status)
    return replace(prepared, init=new, parked=dict(parked))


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
        "plan_method": str(prepared.init.method),
        "time_s": float(prepared.init.time_s),
        "iterations": int(prepared.init.iterations),
        "report": prepared.report.as_dict(),  # with the initial plan's own conditions (for a rebuild)
        **partial_tree(prepared),
    }
    return encode_tree(INITIAL, scenario.fingerprint(), "recorder", 0, tree)


def initial_log_path(log_dir: str | os.PathLike[str], agent_id: str) -> Path:
    """Where agent ``agent_id`` keeps the INITIAL message it started from: ``<log_dir>/<id>.initial``."""
    return Path(log_dir) / f"{agent_id}.initial"


def save_initial(log_dir: str | os.PathLike[str], agent_id: str, payload: bytes) -> None:
    """Keep the INITIAL message an agent started from next to its records (written atomically)."""
    write_with(initial_log_path(log_dir, agent_id), lambda tmp: tmp.write_bytes(bytes(payload)))


def prepared_from_logs(scenario: Scenario, logs: str | os.PathLike[str], method: str | None = None) -> Prepared | None:
    """The initial plan a run started from, as its agents received it (their ``<id>.initial`` files, each checked
    against the scenario's fingerprint): every agent's t = 0 plan, each agent's own inputs, the plan's method,
    status, time and iterations, the parked robots of a partial start with their reasons and the missing ones
    (``Prepared.missing``); parameters and the §8 report from :func:`~drmpc.design.derive_params`. ``None`` when
    no agent left one (older logs, or a run that never started: :func:`prepare_initial` then)."""
    ids = list(scenario.agent_ids)
    trees: dict[str, dict[str, Any]] = {}
    for aid in ids:
        path = initial_log_path(logs, aid)
        if not path.is_file():
            continue
        try:
            tree, _ = decode_tree(path.read_bytes(), scenario.fingerprint(), INITIAL)
        except CodecError:
            continue
        if "X" in tree and not tree.get("abort"):
            trees[aid] = tree
    if not trees:
        return None
    first = next(iter(trees.values()))
    method = method or str(first.get("method") or scenario.controller.method)
    params, report = derive_params(scenario, method)
    if isinstance(first.get("report"), dict):  # the report as the recorder had it, initial plan's conditions too
        doc = first["report"]
        report = Report(
            conditions=[
                Condition(c["id"], c["name"], bool(c["pass"]), c["detail"], c.get("agent"), dict(c.get("values") or {}))
                for c in doc.get("conditions", [])
            ],
            notes=list(doc.get("notes", [])),
            mode=str(doc.get("mode", report.mode)),
        )
    X = np.asarray(first["X"], float)
    U = np.zeros((len(ids), scenario.horizon, 2))
    for aid, tree in trees.items():
        U[ids.index(aid)] = np.asarray(tree["U"], float)
    init = InitialPlan(
        X=X,
        U=U,
        warm=[{} for _ in ids],
        method=str(first.get("plan_method", method)),
        status=str(first.get("status", "")),
        time_s=float(first.get("time_s", 0.0)),
        iterations=int(first.get("iterations", 0)),
    )
    parked = {str(k): str(v) for k, v in dict(first.get("parked") or {}).items()}
    missing = [str(a) for a in first.get("missing", [])]
    return Prepared(params, report, init, method, 0.0, parked=parked, missing=missing)
