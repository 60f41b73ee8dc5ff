"""The passage step's parts of an agent's step (docs/formulation.md §9.2, docs/theory.md §15): who solves alone
and who keeps its candidate (:func:`role`), the request an agent announces (:func:`request`), the reference
that makes way for a neighbour's request (:func:`make_way`), the solo solve (:func:`solo_step`) and the kept
candidate (:func:`keep_step`). Functions of an :class:`~drmpc.agents.Agent` (``ag``); the geometry and the
grants are in :mod:`drmpc.agents.passage`.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ..design import hold_rows
from ..exchange import AssumedPlan
from .guess import track_path
from .meeting import yield_point
from .passage import (
    PASS_COOLDOWN,
    PASS_NEAR,
    PASS_PAD,
    PASS_REACH,
    PASS_WAIT,
    WAY_PAD,
    find_passage,
    grants,
    passage_box,
    solo_extra,
    solo_radius,
)

if TYPE_CHECKING:
    from .agent import Agent
    from .pool import AgentStep
    from .slots import SlotTable


def role(ag: Agent, t: int, plans: dict[str, AssumedPlan]) -> tuple[str, np.ndarray | None, str]:
    """This step's part in the passage handshake (formulation §9.2): ("keep", None, id) when this agent's own
    announced plan commits it to a requester that may jump now (its plan of step t is missing or still
    carries the request), or it kept for a requester at the step before and that one's plan of step t is
    missing (it may have jumped then; for at most N steps in a row: by then a jump plan is in its hold tail,
    and the requester's set is the one it can reach, uncapped); ("solo", q, id) when its own announced plan
    carries a request that is granted and every other agent is committed to it or too far to matter
    (:func:`all_committed`); else ("solve", None, "")."""
    own = plans.get(ag.id)
    ag._granted = False
    if own is None:
        return "solve", None, ""
    kept, ag._kept_for = ag._kept_for, None
    again = kept is not None and ag._kept_steps < ag.N  # kept again for at most a horizon of silence
    ranged = ag.scenario.communication.mode == "radius"  # a plan left out is out of range, not silent
    for c in (*own.commit, *((kept,) if again else ())):
        pc = plans.get(c)
        silent = not ranged if pc is None else (pc.step != t or pc.hold_spread > 0)
        if silent or (pc is not None and pc.passage is not None and c in own.commit):
            ag._kept_steps = ag._kept_steps + 1 if c == kept else 1
            ag._kept_for = c  # kept for c: kept again while c stays silent (it may have jumped meanwhile)
            return "keep", None, c
    if own.passage is None or not ag.passages:
        return "solve", None, ""
    dt, N, d_min = float(ag.scenario.dt), ag.N, float(ag.scenario.controller.d_min)
    granted = grants(plans, ag.all, t, dt, N, d_min)
    ag._granted = ag.index in granted  # granted, waiting for the commitments unless all are in
    if ag._granted and all_committed(ag, t, plans):
        return "solo", granted[ag.index], ag.id
    return "solve", None, ""


def all_committed(ag: Agent, t: int, plans: dict[str, AssumedPlan]) -> bool:
    """Every neighbour's plan of step t commits it to this agent, or it is farther than the solo radius (a
    neighbour whose plan of step t is missing: by its margin m(0) more, since it may update with an older
    view of this agent). With a communication radius an agent left out is out of range, which is beyond
    every solo radius (:func:`drmpc.agents.passage.passages_in_range`); else a neighbour without a plan blocks."""
    dt, N, d_min = float(ag.scenario.dt), ag.N, float(ag.scenario.controller.d_min)
    xi = plans[ag.id].states[0, :2]
    ranged = ag.scenario.communication.mode == "radius"
    for j in ag.neighbours:
        pj = plans.get(ag.all[j].id)
        if pj is None:
            if ranged:
                continue
            return False
        fresh = pj.step == t and pj.hold_spread == 0
        if fresh and ag.id in pj.commit:
            continue
        gap = float(np.linalg.norm(xi - pj.states[0, :2])) - (0.0 if fresh else float(pj.margins[0]))
        if gap < solo_radius(ag.all[j], ag.p, dt, N, d_min):
            return False
    return True


def commitments(ag: Agent, t: int, plans: dict[str, AssumedPlan]) -> tuple[str, ...]:
    """The requesters this agent commits to for step t + 1 (announced with its next plan): those whose request of
    step t is granted and that are within the solo radius plus one step's motion of both."""
    if not any(pl.passage is not None for pl in plans.values()):
        return ()
    dt, N, d_min = float(ag.scenario.dt), ag.N, float(ag.scenario.controller.d_min)
    own = plans.get(ag.id)
    xi = ag.Xhat[0, :2] if own is None else own.states[0, :2]
    out = []
    for j in grants(plans, ag.all, t, dt, N, d_min):
        if j == ag.index or j not in ag.neighbours:
            continue
        pj = ag.all[j]
        moved = dt * (float(pj.s_bar) + float(ag.p.s_bar))  # both move one step before the requester decides
        if float(np.linalg.norm(xi - plans[pj.id].states[0, :2])) < solo_radius(pj, ag.p, dt, N, d_min) + moved:
            out.append(pj.id)
    return tuple(out)


def announce(ag: Agent, t: int, plans: dict[str, AssumedPlan], role: str, out: AgentStep) -> None:
    """After the step: the request (or intent) and the commitments this agent announces with its next plan,
    also in ``out.extra`` (the simulator's worker processes report them to the main process)."""
    if ag.passages:
        # granted but not every commitment in (a request not granted waits for the others to make way instead)
        ag._pass_wait = ag._pass_wait + 1 if ag._granted and role != "solo" else 0
        ag.passage = request(ag, plans)
        if ag.passage is not None:
            out.extra["passage"] = [ag.passage[0].tolist(), ag.passage[1]]
    ag.commit = commitments(ag, t, plans)
    if ag.commit:
        out.extra["commit"] = list(ag.commit)


def request(ag: Agent, plans: dict[str, AssumedPlan]) -> tuple[np.ndarray, bool] | None:
    """(q, free) for the narrow stretch ahead (agents/passage.py), or None: route rules only (no team schedule),
    the announced hold point at the stretch's entry, q within the horizon's reach of the robot along the route.
    ``free``: no neighbour's announced body lies on the way from the robot to q (else the solve is doomed); the
    agent asks for the step (``AssumedPlan.passage``) only then, and otherwise announces q as an intent
    (``AssumedPlan.passage_intent``) so that the neighbours near q make way. For PASS_COOLDOWN steps after a
    passage solve that failed, or after a request granted PASS_WAIT steps without every commitment, only the
    intent goes out."""
    cool = ag._pass_cool > 0
    if cool:
        ag._pass_cool -= 1
    elif ag._pass_wait >= PASS_WAIT:  # granted that long without every commitment: let the others move a while
        ag._pass_wait, ag._pass_cool, cool = 0, PASS_COOLDOWN, True
    R = ag.router
    if R is None or R.clock is not None or R.route is None:
        return None
    route = R.route
    s_h, _ = route.project(ag.h)
    box = ag.hold_box()
    found = find_passage(route, ag.obstacles, ag.R_obs, box, s_h)
    if found is None or float(np.linalg.norm(ag.h - found.entry)) > ag.p.beta + PASS_NEAR:
        return None
    s_x, _ = route.project(ag.Xhat[0, :2])
    reach = PASS_REACH * ag.N * float(ag.scenario.dt) * float(ag.p.s_bar)
    arrived = max(float(ag.hold_step), float(np.sqrt(2.0)) * passage_box(ag.p))
    if found.s_q - s_x > reach or float(np.linalg.norm(found.q - ag.h)) <= arrived:
        return None  # out of reach, or already in q's passage box (jumped), or no farther than a step moves it
    way = route.points_at(np.linspace(max(0.0, min(s_x, found.s_entry)), found.s_q, 24))
    for j in ag.neighbours:
        plan = plans.get(ag.all[j].id)
        if plan is None:
            continue
        room = ag.p.rho + ag.all[j].rho + float(ag.scenario.controller.d_min)  # bodies on the way
        gaps = np.linalg.norm(way[:, None, :] - np.asarray(plan.states, float)[None, :, :2], axis=2)
        if float(np.min(gaps)) < room:
            return found.q, False
    return found.q, not cool  # cooling down: the intent only (the others keep making way, nobody keeps still)


def make_way(ag: Agent, plans: dict[str, AssumedPlan]) -> np.ndarray | None:
    """A reference away from a neighbour's passage point q (its intent or request; agents/passage.py, "making
    way"): when this agent's announced hold point is within D_ij + PASS_PAD + WAY_PAD of q and that neighbour
    comes earlier in the agent list (or this agent is parked at its own goal), the free hold point nearest to it (the
    yield rings) that keeps D_ij + PASS_PAD + 2 WAY_PAD from q and D from the other announced hold points;
    None otherwise (the route's reference stands)."""
    R = ag.router
    if R is None:
        return None
    for j in ag.neighbours:
        plan = plans.get(ag.all[j].id)
        if plan is None or plan.passage_intent is None:
            continue
        q = np.asarray(plan.passage_intent, float)
        need = ag.D[j] + PASS_PAD + WAY_PAD
        if float(np.linalg.norm(ag.h - q)) >= need:
            continue
        done = float(np.linalg.norm(ag.h - ag.p.goal)) <= ag.p.beta + WAY_PAD  # parked at its own goal
        if j > ag.index and not done:
            continue
        others = [(q, need + WAY_PAD)]
        for k in ag.neighbours:
            pk = plans.get(ag.all[k].id)
            if k != j and pk is not None:
                others.append((pk.hold_point, ag.D[k]))
        away = ag.h - q
        heading = away / max(float(np.linalg.norm(away)), 1e-9)
        point = yield_point(ag.h, heading, [], others, R.free_hold, R.sight_polys(ag.h))
        if point is not None:
            return point
    return None


def keep_step(ag: Agent, t: int, measured: np.ndarray, plans: dict[str, AssumedPlan], who: str) -> AgentStep:
    """A neighbour crosses a passage: apply the candidate (status ``kept``), checked in exact geometry."""
    measured = ag.unwrap(measured)
    ag.ref = ag.route_reference(t, measured, plans)
    X, U, h, table, chk = _checked_candidate(ag, measured, plans)
    extra: dict[str, Any] = {"fallback_check": chk.as_dict()}
    extra["events"] = [{"kind": "passage_yield", "detail": f"kept its candidate while {who} crosses a passage"}]
    detail = f"passage of {who}" if chk.ok else f"passage of {who}; fallback_infeasible: {chk.describe()}"
    return ag._finish(t, X, U, h, "kept", table, extra, detail=detail)


def solo_step(ag: Agent, t: int, measured: np.ndarray, plans: dict[str, AssumedPlan], q: np.ndarray) -> AgentStep:
    """The passage step (formulation §9.2): solve without the compatibility constraint for a plan whose hold
    point lies within the box about q (spread rows against every neighbour's announced hold point,
    obstacle rows at q, the solo pair margins); applied only when solved and checked in exact geometry,
    else the candidate (a fallback) and no new request for PASS_COOLDOWN steps."""
    measured = ag.unwrap(measured)
    ag.route_reference(t, measured, plans)  # the router keeps its own time; the cost tracks q this step
    ag.ref = np.asarray(q, float).copy()
    half = passage_box(ag.p)
    x0, x1, y0, y1 = ag.hold_box()
    box = (max(x0, q[0] - half), min(x1, q[0] + half), max(y0, q[1] - half), min(y1, q[1] + half))
    pairs = []
    for j in ag.neighbours:
        plan = plans.get(ag.all[j].id)
        if plan is not None:
            pairs.append((plan.hold_point, ag.D[j], 1e-9, f"agent {ag.all[j].id}"))
    obstacles = [(O, f"obstacle {o.id}") for O, o in zip(ag.obstacles, ag.scenario.obstacles, strict=True)]
    rows = hold_rows(q, float(np.sqrt(2.0)) * half, pairs, obstacles, ag.R_obs)
    guess = passage_guess(ag, measured, q)
    inp = ag.build_inputs(measured, plans, compat=False, guess=guess, rows=rows, box=box, h0=q, solo=True)
    prob, table = inp["problem"], inp["table"]
    res = None if t in ag._force_fail else inp["solver"].solve(**inp["args"], budget=ag.budget)
    extra: dict[str, Any] = {}
    if res is not None and res.ok:
        X, U = prob.unpack(res.w)
        h = prob.split_h(res.w)
        chk = ag.check_plan(X, U, plans, table, compat=False, h=h, rows=rows)
        if chk.ok:
            ag.remember(prob, table, res)
            extra["events"] = [{"kind": "passage", "detail": f"jumped to ({q[0]:.3f}, {q[1]:.3f})"}]
            return ag._finish(t, X, U, h, "ok", table, extra, res)
        why = f"plan refused: {chk.describe()}"
    else:
        why = "injected failure" if res is None else res.status
    # nothing applied: the candidate, as after any failed solve (it is compatible, so everything holds)
    ag._pass_cool = PASS_COOLDOWN
    Xc, Uc, h, ctable, chk = _checked_candidate(ag, measured, plans)
    extra["fallback_check"] = chk.as_dict()
    extra["events"] = [{"kind": "passage_failed", "detail": why}]
    if not chk.ok:
        extra["events"].append({"kind": "fallback_infeasible", "detail": chk.describe()})
    return ag._finish(t, Xc, Uc, h, "fallback", ctable, extra, res, detail=f"passage failed: {why}")


def _checked_candidate(
    ag: Agent, measured: np.ndarray, plans: dict[str, AssumedPlan]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, SlotTable, Any]:
    """The candidate applied instead of a solve (kept, or a failed passage solve): (X, U) with the announced
    hold point, this step's slot table, and its exact check against this step's rows (warm start forgotten)."""
    X, U = ag.candidate(measured)
    h = ag.centre.copy()
    table = ag.assign(ag.relevance(plans))
    ag.warm.forget()
    chk = ag.check_plan(X, U, plans, table, h=h, rows=ag.hold_rows(plans) if ag.hold_mode else [])
    return X, U, h, table, chk


def passage_guess(ag: Agent, measured: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A starting point for the passage step: the prediction model tracking the route from the robot to q
    (arriving four steps before the horizon's end, so the plan can slow down)."""
    path = [measured[:2]]
    R = ag.router
    if R is not None and R.route is not None:
        route = R.route
        s_x, _ = route.project(measured[:2])
        s_q, _ = route.project(q)
        if s_q > s_x:
            path.extend(route.points_at(np.linspace(s_x, s_q, 12)))
    path.append(np.asarray(q, float))
    return track_path(replace(ag.p, start=np.asarray(measured, float)), np.array(path), ag.N,
                      float(ag.scenario.dt), arrive=max(1, ag.N - 4))  # fmt: skip


def solo_margins(ag: Agent, table: SlotTable) -> np.ndarray:
    """The passage step's extra pair margins ``(slots, N)`` (:func:`drmpc.agents.passage.solo_extra`; 0 for
    obstacles and for neighbours of this agent's kind)."""
    out = np.zeros((len(table), ag.N))
    cache: dict[int, np.ndarray] = {}
    for s, row in enumerate(table):
        for k0, key in enumerate(row):
            if key is None or key[0] != "a":
                continue
            j = key[1]
            if j not in cache:
                cache[j] = solo_extra(ag.p, ag.all[j])
            out[s, k0] = cache[j][k0]
    return out
