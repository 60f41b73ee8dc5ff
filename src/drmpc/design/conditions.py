"""The sufficient conditions of docs/formulation.md §8 and the report that states them.

:func:`derive_params` derives the numbers (:func:`~drmpc.design.scan.derive_numbers`) and evaluates on them
conditions 1–5 (one function per condition) plus the checks on the plant and the communication graph. In the
hold terminal mode condition 5 and 6a are replaced by condition 5h (the starts' hold discs keep the hold rows'
distances, docs/theory.md "Hold sets"); ``terminal.mode: auto`` takes the strict mode when every strict
condition passes, else the hold mode.
Condition 6 (initial feasibility) needs the initial plan and is added by
:func:`drmpc.design.initial_check.initial_feasibility`.
A condition that concerns the terminal set fails when that set is empty (alpha <= 0 or beta <= 0) and says
why; a slack within the check's tolerance is reported as such, never as a negative number on a PASS line.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import GuaranteeError
from ..scenario import AgentSpec, Scenario, neighbour_graph
from .comm import RADIUS_CONDITION, radius_check
from .hold import start_clearance
from .params import Derived, model_mismatch
from .room import RoomNeed, Sizing, advise, hold_passage_notes, hold_start_fix, needs_text, rate_fix, room_needs, up
from .scan import derive_numbers
from .terminal import AgentParams

#: the order of the conditions in :func:`format_report`
CONDITION_ORDER = ("0a", "0b", "1", "2", "3", "4", "5", "5h", "6a", "6", "7", "8")
#: the conditions ``terminal.mode: auto`` asks to pass before it takes the strict mode
STRICT_CONDITIONS = ("1", "2", "3", "4", "5", "6a", "8")
#: what each terminal mode promises when every condition passes (the report's last line)
PROMISES = {
    "strict": "Guarantees (recursive feasibility, constraint satisfaction at and between samples, ISS)",
    "hold": (
        "Guarantees of the hold mode (recursive feasibility, collision-free at and between samples; convergence "
        "to the goal / ISS is NOT certified in the hold mode: progress is measured, not proven)"
    ),
}


@dataclass
class Condition:
    """One line of the report: condition ``id`` for ``agent`` (None: the whole team), its outcome, the numbers."""

    id: str
    name: str
    passed: bool
    detail: str
    agent: str | None = None
    values: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "name": self.name,
            "agent": self.agent,
            "pass": bool(self.passed),
            "detail": self.detail,
            "values": {k: float(v) for k, v in self.values.items()},
        }


@dataclass
class Report:
    """The §8 report: every condition evaluated, and notes that qualify it."""

    conditions: list[Condition] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    mode: str = "strict"  # the terminal mode the numbers are for

    @property
    def all_pass(self) -> bool:
        return all(c.passed for c in self.conditions)

    def failed(self) -> list[Condition]:
        return [c for c in self.conditions if not c.passed]

    def add(self, *args: Any, **kwargs: Any) -> None:
        self.conditions.append(Condition(*args, **kwargs))

    def as_dict(self) -> dict[str, Any]:
        return {
            "all_pass": self.all_pass,
            "guarantees": "hold" if self.all_pass else "do not hold",
            "mode": self.mode,
            "iss": bool(self.all_pass and self.mode == "strict"),
            "conditions": [c.as_dict() for c in self.conditions],
            "notes": list(self.notes),
        }


# --- the conditions ---------------------------------------------------------------------------------------


def terminal_set_empty(x: Derived) -> str | None:
    """Why agent ``x``'s terminal set is empty (alpha <= 0 or beta <= 0), or ``None`` when it is not."""
    p = x.params
    if not p.terminal_empty:
        return None
    rN = x.r_p_N
    if x.radius_from == "terminal.radius":
        why = f"terminal.radius = {p.alpha:.4g} m is not wider than the tube at the horizon, r_p(N) = {rN:.4g} m"
    elif x.radius_from == "acceleration limits":
        why = "the acceleration limits leave the terminal controller no radius (condition 8's line says what to raise)"
    elif x.radius_from == "room":
        why = (
            f"{x.room.tightest} leaves no room around the goal (condition 5 admits beta <= {x.room.value:.4g} m; "
            "its line says what to move and by how much)"
        )
    else:
        why = (
            "the terminal controller has no admissible radius: condition 3 admits beta <= "
            f"min(v_max, ell omega_max) / k_f - d = {x.c_adm:.4g} / {x.k_min:.4g} - {x.d:.4g} = "
            f"{x.admissible_beta:.4g} m"
        )
    if p.alpha <= 0:
        return (
            f"terminal set is empty: alpha = r_p(N) + beta = {rN:.4g} + ({p.beta:.4g}) = {p.alpha:.4g} <= 0 "
            f"because {why}"
        )
    return (
        f"tightened terminal set is empty: beta = alpha - r_p(N) = {p.alpha:.4g} - {rN:.4g} = {p.beta:.4g} <= 0 "
        f"because {why}"
    )


def _on_terminal_set(x: Derived, cid: str, name: str, passed: bool, detail: str, values: dict[str, float]) -> Condition:
    """A condition about the terminal set: FAIL with the reason when the set is empty."""
    empty = terminal_set_empty(x)
    if empty is not None:
        return Condition(cid, name, False, empty, x.params.id, values)
    return Condition(cid, name, passed, detail, x.params.id, values)


def plant_condition(scenario: Scenario, agent: AgentSpec) -> Condition:
    """0a: the plant's disturbance (scaled draw plus integrator mismatch) stays inside W."""
    plant = scenario.plant
    gp = float(scenario.disturbance.position)
    mismatch = model_mismatch(scenario, agent)
    need_p = plant.scale * gp + mismatch
    return Condition(
        "0a",
        "plant disturbance inside W",
        plant.scale <= 1.0 + 1e-12 and need_p <= gp + 1e-12,
        f"plant draws scale {plant.scale:g} x W with {plant.integrator} integration, {scenario.controller.model} "
        f"prediction model (model mismatch <= {mismatch:.4g} m/step): needs {need_p:.4g} <= gamma_p = {gp:.4g}"
        + ("" if plant.scale <= 1 else f" and scale {plant.scale:g} <= 1"),
        agent.id,
        {"needed_position": need_p, "gamma_p": gp, "mismatch": mismatch, "scale": plant.scale},
    )


def tube_condition(scenario: Scenario) -> Condition:
    """0b (nominal method): zero margins cover the disturbance only when there is none."""
    gp, gt = float(scenario.disturbance.position), float(scenario.disturbance.heading)
    return Condition(
        "0b",
        "tube covers the disturbance",
        gp == 0 and gt == 0,
        "nominal method: every robustness margin is zero, so the tube does not cover W "
        f"(gamma_p = {gp:g}, gamma_theta = {gt:g})",
    )


def compatibility_condition(x: Derived) -> Condition:
    """1: the stage-wise compatibility radii cover the shifted candidate's deviation at every stage k = 1..N."""
    p = x.params
    N = p.N
    ep, et = np.asarray(p.eps_p, float), np.asarray(p.eps_theta, float)
    lp, lt = x.eps_p_min, x.eps_theta_min
    with np.errstate(invalid="ignore"):
        slack_p, slack_t = ep[1:] - lp[1:], et[1:] - lt[1:]
    ok = bool(np.all(slack_p >= -1e-15) and np.all(slack_t >= -1e-15))
    kp, kt = int(np.argmin(slack_p)) + 1, int(np.argmin(slack_t)) + 1
    stages = (
        f"eps_p(k) >= d_p(k), eps_theta(k) >= d_theta(k) for k < N (tightest: eps_p({kp}) = {ep[kp]:.4g} >= "
        f"{lp[kp]:.4g}, eps_theta({kt}) = {et[kt]:.4g} >= {lt[kt]:.4g})"
        if N > 1
        else "N = 1: the terminal stage only"
    )
    pos = "rho_kappa d + dt k_f (beta + d) dt dw / 2" if p.model == "exact" else "|1 - dt k_f| d"
    return _on_terminal_set(
        x,
        "1",
        "compatibility bound covers the shifted candidate",
        ok,
        f"{stages}; at k = N: eps_p = {ep[N]:.4g} >= {pos} = {lp[N]:.4g}, eps_theta = {et[N]:.4g} >= "
        f"gamma_theta + dt dw = {lt[N]:.4g} with dw = (k_f/ell)(d + gamma_theta (beta + d))",
        {
            "eps_p": float(ep[N]),
            "eps_p_min": float(lp[N]),
            "eps_theta": float(et[N]),
            "eps_theta_min": float(lt[N]),
            "slack_p": float(np.min(slack_p)),
            "slack_theta": float(np.min(slack_t)),
        },
    )


def invariance_condition(x: Derived, dt: float) -> Condition:
    """2: the tightened terminal set is invariant under kappa despite the candidate's deviation."""
    p = x.params
    beta, d, rN, a, rk = p.beta, x.d, x.r_p_N, dt * p.k_f, x.rho_kappa
    what = "rho_kappa(beta + d)" if p.model == "exact" else "|1 - dt k_f|"
    return _on_terminal_set(
        x,
        "2",
        "terminal set invariant under kappa despite the disturbance",
        beta > 0 and 0 < a < 2 and rk * (beta + d) <= beta * (1 + 1e-12),
        f"beta = alpha - r_p(N) = {p.alpha:.4g} - {rN:.4g} = {beta:.4g} > 0; dt k_f = {a:.4g} in (0, 2); "
        f"{what} (beta + d) = {rk:.4g} x {beta + d:.4g} = {rk * (beta + d):.4g} <= beta = {beta:.4g}",
        {"alpha": p.alpha, "beta": beta, "dt_kf": a, "d": d, "rho_kappa": rk},
    )


def admissibility_condition(x: Derived) -> Condition:
    """3: kappa stays inside the input set on the terminal set."""
    p = x.params
    lhs = p.k_f * (p.beta + x.d)
    return _on_terminal_set(
        x,
        "3",
        "terminal controller admissible",
        lhs <= x.c_adm * (1 + 1e-9),
        f"k_f (beta + d) = {lhs:.4g} <= min(v_max, ell omega_max) = {x.c_adm:.4g}",
        {"lhs": lhs, "bound": x.c_adm},
    )


def decrease_condition(x: Derived, dt: float) -> Condition:
    """4: the terminal cost decreases along kappa by at least the stage cost."""
    p = x.params
    rk = x.rho_kappa
    lhs = p.p_f * (1 - rk**2)
    what = "rho_kappa(beta + d)" if p.model == "exact" else "|1 - dt k_f|"
    return _on_terminal_set(
        x,
        "4",
        "terminal cost decreases along kappa",
        lhs >= x.stage_bound * (1 - 1e-12),
        f"P (1 - rho^2) = {lhs:.4g} >= q + k_f^2 max(r_v, r_w/ell^2) = {x.stage_bound:.4g} (P = {p.p_f:.4g}, "
        f"rho = {what} = {rk:.4g}, dt k_f = {dt * p.k_f:.4g})",
        {"P": p.p_f, "P_min": x.p_min},
    )


def clearance_condition(x: Derived, needs: tuple[list[RoomNeed], Sizing | None] | None = None) -> Condition:
    """5: the terminal region keeps clear of obstacles, the workspace boundary and the other terminal regions.
    ``needs`` (:func:`~drmpc.design.room.room_needs`): what to move and by how much, named on a FAIL line."""
    p = x.params
    beta, room = p.beta, x.room.value
    values = {"beta": beta, "room": room}
    name = "terminal regions free of obstacles, the workspace boundary and each other"
    passed = beta <= room + 1e-12
    empty = terminal_set_empty(x)
    if passed and empty is None:
        return Condition("5", name, True, f"beta = {beta:.4g} <= room left by obstacles, workspace and the other "
                         f"agents' terminal regions = {room:.4g}", p.id, values)  # fmt: skip
    if empty is not None and x.radius_from != "room":
        return Condition("5", name, False, empty, p.id, values)
    listed, sizing = needs if needs is not None else ([], None)
    mine = [n for n in listed if n.agent == p.id]
    values["limits_short"] = float(len(mine))
    if empty is not None:
        head = f"terminal set is empty (alpha = {p.alpha:.4g} m): no room around the goal"
    else:
        head = f"beta = {beta:.4g} > room = {room:.4g} left by obstacles, workspace and the other terminal regions"
    if not mine:  # no terminal gain admits a radius (conditions 2-3 then say why): the room alone
        return Condition("5", name, False, f"{head}; the tightest is {x.room.tightest}", p.id, values)
    detail = f"{head}. Move: {needs_text(mine)} ({sizing.describe() if sizing is not None else ''})"
    i = next((k for k, n in enumerate(sizing.ids) if n == p.id), None) if sizing is not None else None
    if empty is None and sizing is not None and sizing.given and i is not None and room >= sizing.floor[i]:
        lo, hi = up(x.r_p_N + sizing.floor[i]), np.floor((x.r_p_N + room) * 1e3) / 1e3
        detail += f"; or give a smaller terminal.radius, alpha in [{lo:.4g}, {hi:.4g}] m (conditions 2 and 5)"
    return Condition("5", name, False, detail, p.id, values)


def rate_condition(x: Derived, dt: float, scenario: Scenario | None = None) -> Condition | None:
    """8 (acceleration limits given): two successive kappa inputs, and kappa at the candidate's state against
    kappa at the plan's, fit the limits: chain + L dev <= Delta component-wise (design.rate)."""
    r = x.rate
    if r is None or not r.limited:
        return None
    ok = r.miss() <= 1e-12
    parts = []
    for c, (name, unit) in enumerate((("v", "m/s"), ("omega", "rad/s"))):
        if np.isfinite(r.delta[c]):
            parts.append(
                f"{name}: chain {r.chain[c]:.4g} + L dev {r.dev[c]:.4g} = {r.chain[c] + r.dev[c]:.4g} <= "
                f"Delta = {r.delta[c]:.4g} {unit}"
            )
    detail = "; ".join(parts) + f" (on ||e|| <= beta + d = {r.r:.4g} m)"
    if not ok:
        need = (r.chain + r.dev) / dt
        short = np.isfinite(r.delta) & (r.chain + r.dev > r.delta * (1 + 1e-12))  # only the limits that miss
        what = [f"a_max >= {up(need[0]):.4g} m/s^2" if short[0] else "", ""]
        what[1] = f"alpha_max >= {up(need[1]):.4g} rad/s^2" if short[1] else ""
        detail += (
            "; the terminal controller cannot follow these limits: raise them ("
            + ", ".join(w for w in what if w)
            + ") or "
            + rate_fix(x, dt, scenario)
        )
    return _on_terminal_set(
        x,
        "8",
        "inputs within the acceleration limits",
        ok,
        detail,
        {
            "delta_v": float(r.delta[0]),
            "delta_omega": float(r.delta[1]),
            "need_v": float(r.chain[0] + r.dev[0]),
            "need_omega": float(r.chain[1] + r.dev[1]),
        },
    )


def reach_condition(x: Derived, scenario: Scenario) -> Condition:
    """6a (strict terminal mode): the terminal set is within one horizon's reach of the start."""
    p = x.params
    trip = float(np.linalg.norm(p.goal - p.start[:2]))
    step = float(scenario.dt) * p.s_bar
    reach = scenario.horizon * step
    ok = trip - p.beta <= reach
    detail = (
        f"start-goal distance {trip:.4g} m - beta {p.beta:.4g} m <= N dt s_bar = {reach:.4g} m "
        "(the farthest the head point can move in one horizon)"
    )
    if not ok:
        # s_bar bounds the head point's speed; a straight drive covers only v_max per second
        n_need = int(np.ceil((trip - p.beta) / (float(scenario.dt) * p.v_max) - 1e-9)) + 1
        detail += (
            f"; to reach the goal in one horizon: horizon >= {n_need} (straight at v_max; the margins grow with "
            "N, so check again, and a way around obstacles is longer), or terminal.mode auto, which takes the "
            "hold mode and a route when the strict mode fails (collision-free, no ISS certificate)"
        )
    return _on_terminal_set(
        x,
        "6a",
        "terminal set within the horizon's reach from the start (necessary for 6)",
        ok,
        detail,
        {"distance": trip, "beta": p.beta, "reach": reach},
    )


def hold_start_condition(scenario: Scenario, params: list[AgentParams]) -> list[Condition]:
    """5h (hold mode): the starts' hold discs keep the hold rows' distances (pairs D_ij, obstacles R_obs_i, the
    walls' hold box), so that every agent holding where it starts is a feasible t = 0 plan."""
    heads = np.array([p.start[:2] for p in params])
    obstacles = [(o.polytope, o.id) for o in scenario.obstacles]
    rows = start_clearance(
        params, heads, obstacles, scenario.workspace, neighbour_graph(scenario), scenario.controller.d_min
    )
    out = []
    for (aid, slack, what), p in zip(rows, params, strict=True):
        out.append(
            Condition(
                "5h",
                "hold disc at the start clear of the other hold discs, obstacles and walls",
                slack >= -1e-9 and not p.terminal_empty,
                (
                    # a slack in [-tol, 0) passes: it reads as within the tolerance, never negative on a PASS line
                    f"{'slack within the tolerance 1e-09 m' if -1e-9 <= slack < 0 else f'slack {slack:.4g} m'} "
                    f"(tightest: {what}){hold_start_fix(p, slack, what, scenario, params)}"
                    if not p.terminal_empty
                    else f"hold disc empty (beta = {p.beta:.4g} <= 0, see conditions 2-4)"
                ),
                aid,
                {"slack": slack},
            )
        )
    return out


def communication_conditions(scenario: Scenario, params: list[AgentParams]) -> list[Condition]:
    """7: every pair of agents is linked (nothing else keeps two agents apart)."""
    if scenario.communication.mode == "complete":
        return []
    if scenario.communication.mode == "radius":  # drmpc.design.comm: the radius must cover an uncoupled pair
        c = radius_check(scenario, params)
        return [Condition("7", RADIUS_CONDITION, c.passed, c.detail, values=c.values)]
    neighbours = neighbour_graph(scenario)
    return [
        Condition(
            "7",
            "communication graph links every pair of agents",
            False,
            f"{params[i].id} and {params[j].id} are not neighbours; nothing keeps them apart",
        )
        for i in range(len(params))
        for j in range(i + 1, len(params))
        if j not in neighbours[i]
    ]


def _small(x: Derived, dt: float) -> bool:
    """Whether agent ``x``'s (non-empty) radius is too small for condition 2."""
    return not invariance_condition(x, dt).passed


def evaluate(scenario: Scenario, method: str, derived: list[Derived]) -> Report:
    """The §8 report on the derived numbers: conditions 0a, 0b, 1–5, 6a, T and 7, and the notes."""
    dt = float(scenario.dt)
    report = Report()
    report.conditions.extend(plant_condition(scenario, ag) for ag in scenario.agents)
    if method == "nominal":
        report.conditions.append(tube_condition(scenario))
    mode = derived[0].params.mode if derived else "strict"
    report.mode = mode
    strict = mode == "strict"
    needs = None
    if strict and any(
        x.params.beta > x.room.value + 1e-12 or (x.radius_from == "room" and (x.params.terminal_empty or _small(x, dt)))
        for x in derived
    ):
        needs = room_needs(scenario, method, derived)
    for x in derived:
        report.conditions.extend(
            [
                compatibility_condition(x),
                invariance_condition(x, dt),
                admissibility_condition(x),
                decrease_condition(x, dt),
            ]
        )
        rate = rate_condition(x, dt, scenario)
        if rate is not None:
            report.conditions.append(rate)
        if strict:
            report.conditions.extend([clearance_condition(x, needs), reach_condition(x, scenario)])
        empty, small = x.params.terminal_empty, _small(x, dt)
        if empty or small:  # the line that explains the failures says what to change
            cid = EMPTY_CAUSE.get(x.radius_from, "3") if empty else "2"
            advise(report.conditions, scenario, method, x, needs, cid)
    if not strict:
        report.conditions.extend(hold_start_condition(scenario, [x.params for x in derived]))
        report.notes.append(
            "hold terminal mode: every plan ends within beta of its own hold point; collision freedom and recursive "
            "feasibility are certified, convergence to the goal is not (progress is measured)"
        )
        report.notes.extend(hold_passage_notes(scenario, [x.params for x in derived]))
    report.conditions.extend(communication_conditions(scenario, [x.params for x in derived]))
    notes = {x.scan_note for x in derived if x.scan_note}
    report.notes.extend(sorted(notes))
    if not scenario.controller.intersample:
        report.notes.append(
            "controller.intersample = false: the margins hold at the sampling instants only, not between them"
        )
    return report


def derive_params(scenario: Scenario, method: str | None = None) -> tuple[list[AgentParams], Report]:
    """Controller parameters of every agent and the §8 report (conditions 1–5 and the plant checks).

    ``method``: ``robust`` (tube and margins) or ``nominal`` (every margin zero, same controller otherwise).
    """
    method = method or scenario.controller.method
    derived, report = derive_resolved(scenario, method)
    return [x.params for x in derived], report


def _beyond_reach(scenario: Scenario) -> str | None:
    """The first agent whose goal fails condition 6a for every terminal gain the scan could pick (trip - beta >
    N dt s_bar with beta <= c_adm / k_f for the smallest gain, or alpha given), so auto skips the strict scan."""
    from ..core import speed_bound
    from .params import gain_grid

    term = scenario.controller.terminal
    k_lo = float(gain_grid(float(scenario.dt), term.gain)[0])
    for ag in scenario.agents:
        rb = ag.robot
        beta_hi = float(term.radius) if term.radius is not None else min(rb.v_max, rb.offset * rb.omega_max) / k_lo
        trip = float(np.linalg.norm(ag.goal_array - ag.start_array[:2]))
        reach = scenario.horizon * float(scenario.dt) * speed_bound(rb.v_max, rb.omega_max, rb.offset)
        if trip - beta_hi > reach * (1 + 1e-9):
            return ag.id
    return None


#: the condition that says why a terminal set is empty, by what set its radius (Derived.radius_from)
EMPTY_CAUSE = {"room": "5", "acceleration limits": "8", "admissibility": "3", "terminal.radius": "2"}


def _cause(failed: list[Condition], derived: list[Derived]) -> Condition:
    """The failing line that explains the others: for an agent whose terminal set is empty, the condition that
    sized its radius (an empty set fails every line); else the first failing line."""
    empty = {x.params.id: EMPTY_CAUSE.get(x.radius_from, "3") for x in derived if x.params.terminal_empty}
    for c in failed:
        if c.agent in empty and c.id == empty[c.agent]:
            return c
    return failed[0]


def derive_resolved(scenario: Scenario, method: str) -> tuple[list[Derived], Report]:
    """The derived numbers and report of the scenario's terminal mode; ``auto``: strict when every strict
    condition (:data:`STRICT_CONDITIONS`) passes, else hold (a note says which and why)."""
    mode = scenario.controller.terminal.mode
    if mode != "auto":
        derived = derive_numbers(scenario, method, mode)
        return derived, evaluate(scenario, method, derived)
    unreachable = _beyond_reach(scenario)
    if unreachable is not None:
        derived = derive_numbers(scenario, method, "hold")
        report = evaluate(scenario, method, derived)
        report.notes.append(
            f"terminal.mode = auto: the hold mode, since strict condition 6a fails for {unreachable} at any "
            "terminal gain (its goal is beyond one horizon's reach plus the largest admissible radius)"
        )
        return derived, report
    strict = derive_numbers(scenario, method, "strict")
    report = evaluate(scenario, method, strict)
    failed = [c for c in report.conditions if c.id in STRICT_CONDITIONS and not c.passed]
    if not failed:
        report.notes.append("terminal.mode = auto: every strict condition passes, so the strict mode (ISS too)")
        return strict, report
    derived = derive_numbers(scenario, method, "hold")
    first = _cause(failed, strict)
    report = evaluate(scenario, method, derived)
    report.notes.append(
        f"terminal.mode = auto: the hold mode, since strict condition {first.id} fails"
        + (f" for {first.agent}" if first.agent else "")
        + f" ({len(failed)} strict condition line(s) fail)"
        + (f"; for the strict mode (ISS): {first.detail}" if first.id == "5" else "")
    )
    return derived, report


# --- condition 6 ------------------------------------------------------------------------------------------


def format_report(report: dict[str, Any] | Report) -> str:
    """Human-readable §8 report: one line per condition (and agent), PASS/FAIL with its numbers."""
    rep = report.as_dict() if isinstance(report, Report) else report
    lines = ["Sufficient conditions (docs/formulation.md §8):"]
    # conditions whose outcome and numbers are the same for several agents are printed once
    groups: dict[tuple[str, str, bool, str], list[str]] = {}
    for c in rep["conditions"]:
        groups.setdefault((c["id"], c["name"], bool(c["pass"]), c["detail"]), []).append(c.get("agent") or "")
    order = {cid: k for k, cid in enumerate(CONDITION_ORDER)}
    for (cid, name, ok, detail), who in sorted(groups.items(), key=lambda kv: order.get(kv[0][0], 99)):
        names = [w for w in who if w]
        tag = f" [{', '.join(names)}]" if names else ""
        lines.append(f"  {'PASS' if ok else 'FAIL'}  {cid:>2}. {name}{tag}: {detail}")
    for n in rep.get("notes", []):
        lines.append(f"  note: {n}")
    lines.append(
        PROMISES.get(rep.get("mode", "strict"), PROMISES["strict"])
        + " "
        + ("HOLD." if rep["all_pass"] else "DO NOT HOLD for this scenario.")
    )
    return "\n".join(lines)


def guarantees_required(scenario: Scenario, method: str, force: bool = False) -> bool:
    """Whether a run must refuse to start when a §8 condition fails: the robust method, unless forced or
    ``controller.require_guarantees: false``."""
    return method == "robust" and bool(scenario.controller.require_guarantees) and not force


def require_guarantees(
    scenario: Scenario, method: str, report: Report, *, force: bool = False, field: str = "controller"
) -> None:
    """Raise :class:`~drmpc.errors.GuaranteeError` (with the report) when the guarantees are required and a
    condition fails. ``field`` is ``controller`` for the parameters, ``controller.initial_plan`` for the
    t = 0 plan (condition 6)."""
    if not guarantees_required(scenario, method, force) or report.all_pass:
        return
    if field == "controller.initial_plan":
        why = "the initial plan fails condition 6"
    else:
        why = (
            "the sufficient conditions of §8 do not hold, so the guarantees would not either; fix the failing "
            "conditions below or run anyway with --force (require_guarantees: false)"
        )
    raise GuaranteeError(field, why + "\n" + format_report(report))
