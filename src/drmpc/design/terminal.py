"""Terminal ingredients and the sufficient condition (docs/formulation.md §7–§8).

:func:`derive_params` turns a scenario into the numbers every agent's controller needs (tube, margins,
compatibility bound, terminal gain and radius, terminal weight), choosing ``auto`` values, and evaluates the
§8 conditions 1–5 (plus the checks on the plant and the communication graph). Condition 6 (initial
feasibility) needs the initial plan and is added by :func:`initial_feasibility`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import ModuleType
from typing import Any

import numpy as np

from ..core import Polytope, euler_mismatch_bound, point_polygon_distance, polygon_distance, speed_bound
from ..errors import GuaranteeError
from ..scenario import AgentSpec, Scenario, neighbour_graph
from .tube import Tube, body_margins, compatibility_body_bound, grown_radii, grown_radius, neighbour_margins, tube_radii

#: auto terminal gain: the smallest with dt * k_f >= KF_MIN_DT (at least a 25 % contraction per step) that
#: passes condition 2; the auto radius is then the largest condition 3 admits for it (and the room allows)
KF_MIN_DT = 0.25
#: auto terminal radius uses this fraction of the geometric room of condition 5 (the rest is slack)
ROOM_FRACTION = 0.95


def kappa(lib: ModuleType, xi: Any, goal: Any, k_f: Any, ell: Any) -> Any:
    """Terminal controller kappa(xi) = B(theta)^-1 (-k_f (p - p_r)) (feedback linearisation of the head point)."""
    c, s = lib.cos(xi[2]), lib.sin(xi[2])
    ex, ey = xi[0] - goal[0], xi[1] - goal[1]
    v = -k_f * (c * ex + s * ey)
    w = -k_f * (-s * ex + c * ey) / ell
    if lib is np:
        return np.array([v, w], dtype=float)
    return lib.vertcat(v, w)


def kappa_np(xi: np.ndarray, goal: np.ndarray, k_f: float, ell: float) -> np.ndarray:
    return kappa(np, np.asarray(xi, float), np.asarray(goal, float), k_f, ell)


@dataclass(frozen=True)
class AgentParams:
    """Every number agent i's controller uses, derived once from the scenario."""

    id: str
    index: int
    body: Polytope
    ell: float
    v_max: float
    omega_max: float
    rho: float
    s_bar: float
    tube: Tube
    m: np.ndarray  # body margins m(k), k = 0..N (zero for the nominal method)
    eps_p: float
    eps_theta: float
    e: float  # eps_p + rho eps_theta
    s: np.ndarray  # announced margins s(k) = m(k) + k e
    k_f: float
    alpha: float
    beta: float  # alpha - r_p(N): radius of the tightened terminal constraint
    strict: bool  # terminal constraint imposed
    q: float
    r_v: float
    r_w: float
    p_f: float
    goal: np.ndarray
    start: np.ndarray

    @property
    def N(self) -> int:
        return self.tube.N

    def as_dict(self) -> dict[str, Any]:
        return {
            "alpha": self.alpha,
            "beta": self.beta,
            "k_f": self.k_f,
            "eps_p": self.eps_p,
            "eps_theta": self.eps_theta,
            "e": self.e,
            "rho": self.rho,
            "s_bar": self.s_bar,
            "P": self.p_f,
            "terminal": "strict" if self.strict else "relaxed",
            "r_p": [float(x) for x in self.tube.r_p],
            "r_theta": [float(x) for x in self.tube.r_theta],
            "m": [float(x) for x in self.m],
            "s": [float(x) for x in self.s],
        }


@dataclass
class Condition:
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
    conditions: list[Condition] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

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
            "conditions": [c.as_dict() for c in self.conditions],
            "notes": list(self.notes),
        }


# ---------------------------------------------------------------------------------------------------------


def _workspace_room(goal: np.ndarray, ws: tuple[float, float, float, float]) -> float:
    x0, x1, y0, y1 = ws
    return float(min(goal[0] - x0, x1 - goal[0], goal[1] - y0, y1 - goal[1]))


def derive_params(scenario: Scenario, method: str | None = None) -> tuple[list[AgentParams], Report]:
    """Controller parameters of every agent and the §8 report (conditions 1–5 and the plant checks).

    ``method``: ``robust`` (tube and margins) or ``nominal`` (every margin zero, same controller otherwise).
    """
    method = method or scenario.controller.method
    ctrl = scenario.controller
    dt, N = float(scenario.dt), int(scenario.horizon)
    gp, gt = float(scenario.disturbance.position), float(scenario.disturbance.heading)
    robust = method != "nominal"
    report = Report()
    d_min = float(ctrl.d_min)
    strict = ctrl.terminal.mode == "strict"
    wts = ctrl.weights
    q, r_v, r_w = float(wts.Q), float(wts.R[0]), float(wts.R[1])
    obstacles = [o.polytope for o in scenario.obstacles]

    # --- plant vs W ------------------------------------------------------------------------------------
    plant = scenario.plant
    for ag in scenario.agents:
        rb = ag.robot
        mismatch = euler_mismatch_bound(rb.v_max, rb.omega_max, rb.offset, dt) if plant.integrator == "rk4" else 0.0
        need_p = plant.scale * gp + mismatch
        ok = plant.scale <= 1.0 + 1e-12 and need_p <= gp + 1e-12
        report.add(
            "0a",
            "plant disturbance inside W",
            ok,
            f"plant draws scale {plant.scale:g} x W with {plant.integrator} integration (model mismatch "
            f"<= {mismatch:.4g} m/step): needs {need_p:.4g} <= gamma_p = {gp:.4g}"
            + ("" if plant.scale <= 1 else f" and scale {plant.scale:g} <= 1"),
            ag.id,
            {"needed_position": need_p, "gamma_p": gp, "mismatch": mismatch, "scale": plant.scale},
        )

    tube_kind = ctrl.tube if robust else "none"
    base: list[dict[str, Any]] = []
    for i, ag in enumerate(scenario.agents):
        rb = ag.robot
        sb = speed_bound(rb.v_max, rb.omega_max, rb.offset)
        true_tube = tube_radii(N, gp, gt, dt, sb, ctrl.tube if ctrl.tube != "none" else "componentwise")
        tube = tube_radii(N, gp, gt, dt, sb, tube_kind)
        body = ag.body
        rho = body.radius()
        base.append(
            dict(
                ag=ag,
                i=i,
                body=body,
                rho=rho,
                s_bar=sb,
                tube=tube,
                true_tube=true_tube,
                m=body_margins(tube, rho),
                c_adm=min(rb.v_max, rb.offset * rb.omega_max),
            )
        )
    if not robust:
        report.add(
            "0b",
            "tube covers the disturbance",
            gp == 0 and gt == 0,
            "nominal method: every robustness margin is zero, so the tube does not cover W "
            f"(gamma_p = {gp:g}, gamma_theta = {gt:g})",
        )

    # --- fixed point for (eps, k_f, beta) ---------------------------------------------------------------
    comp = ctrl.compatibility
    term = ctrl.terminal
    neighbours = neighbour_graph(scenario)

    def candidate_dev(b: dict[str, Any]) -> tuple[float, float]:
        # deviation of the shifted candidate at step N-1 (uses the true disturbance tube, also for nominal)
        tt: Tube = b["true_tube"]
        return float(tt.d_p[N - 1]), float(tt.d_theta[N - 1])

    state: list[dict[str, float]] = []
    for b in base:
        d, dth = candidate_dev(b)
        kf0 = term.gain if term.gain is not None else 1.0 / dt
        state.append(dict(d=d, dth=dth, k_f=kf0, beta=0.0, eps_p=0.0, eps_t=0.0))

    def eps_bound(b: dict[str, Any], st: dict[str, float]) -> tuple[float, float]:
        d, dth, kf, beta = st["d"], st["dth"], st["k_f"], max(st["beta"], 0.0)
        ell = b["ag"].robot.offset
        return d, dth + dt * (kf / ell) * (d + dth * (beta + d))

    def set_eps(b: dict[str, Any], st: dict[str, float]) -> None:
        if comp.auto:
            lp, lt = eps_bound(b, st)
            st["eps_p"], st["eps_t"] = comp.factor * lp, comp.factor * lt
        else:
            st["eps_p"], st["eps_t"] = float(comp.position), float(comp.heading)

    def room(i: int) -> float:
        """Largest beta_i that keeps condition 5 (given the current eps of everybody)."""
        b, st = base[i], state[i]
        rN = float(b["tube"].r_p[N])
        R_m = grown_radius(b["body"], float(b["m"][N]))
        lim = _workspace_room(b["ag"].goal_array, scenario.workspace) - rN
        for O in obstacles:
            lim = min(lim, point_polygon_distance(b["ag"].goal_array, O) - R_m - d_min)
        for j in neighbours[i]:
            bj, sj = base[j], state[j]
            e_i = compatibility_body_bound(st["eps_p"], st["eps_t"], b["rho"])
            e_j = compatibility_body_bound(sj["eps_p"], sj["eps_t"], bj["rho"])
            s_jN = float(bj["m"][N] + N * e_j)
            s_iN = float(b["m"][N] + N * e_i)
            need = max(
                R_m + grown_radius(bj["body"], s_jN),
                grown_radius(bj["body"], float(bj["m"][N])) + grown_radius(b["body"], s_iN),
            )
            gap = float(np.linalg.norm(b["ag"].goal_array - bj["ag"].goal_array))
            lim = min(lim, (gap - need - d_min) / 2.0)
        return lim

    for _ in range(30):
        for b, st in zip(base, state, strict=True):
            set_eps(b, st)
        changed = 0.0
        for i, (b, st) in enumerate(zip(base, state, strict=True)):
            rN = float(b["tube"].r_p[N])
            if term.radius is not None:
                beta = float(term.radius) - rN
            else:
                kmin = term.gain if term.gain is not None else KF_MIN_DT / dt
                beta = min(ROOM_FRACTION * room(i), b["c_adm"] / kmin - st["d"])
            if term.gain is not None:
                kf = float(term.gain)
            else:
                # the smallest gain that keeps the terminal set invariant (condition 2) and contracts by at
                # least KF_MIN_DT per step: a smaller gain means a smaller heading compatibility bound
                # (condition 1), hence smaller announced margins; condition 3 caps it from above
                k2 = st["d"] / (dt * (beta + st["d"])) if beta > 0 else 1.0 / dt
                kf = min(max(KF_MIN_DT / dt, k2), 1.0 / dt)
            changed = max(changed, abs(beta - st["beta"]), abs(kf - st["k_f"]))
            st["beta"], st["k_f"] = beta, kf
        if changed < 1e-12:
            break
    for b, st in zip(base, state, strict=True):
        set_eps(b, st)

    # --- assemble the parameters and check the conditions ----------------------------------------------
    params: list[AgentParams] = []
    for i, (b, st) in enumerate(zip(base, state, strict=True)):
        ag: AgentSpec = b["ag"]
        rb = ag.robot
        tube: Tube = b["tube"]
        rN = float(tube.r_p[N])
        kf, beta = st["k_f"], st["beta"]
        e = compatibility_body_bound(st["eps_p"], st["eps_t"], b["rho"])
        s = neighbour_margins(b["m"], e)
        a = dt * kf
        pf_need = (q + kf**2 * max(r_v, r_w / rb.offset**2)) / max(1.0 - (1.0 - a) ** 2, 1e-300)
        p_f = float(wts.P) if wts.P is not None else pf_need * (1.0 + 1e-9)
        params.append(
            AgentParams(
                id=ag.id,
                index=i,
                body=b["body"],
                ell=rb.offset,
                v_max=rb.v_max,
                omega_max=rb.omega_max,
                rho=b["rho"],
                s_bar=b["s_bar"],
                tube=tube,
                m=b["m"],
                eps_p=st["eps_p"],
                eps_theta=st["eps_t"],
                e=e,
                s=s,
                k_f=kf,
                alpha=beta + rN,
                beta=beta,
                strict=strict,
                q=q,
                r_v=r_v,
                r_w=r_w,
                p_f=p_f,
                goal=ag.goal_array,
                start=ag.start_array,
            )
        )
        d, dth = st["d"], st["dth"]
        lp, lt = eps_bound(b, st)
        report.add(
            "1",
            "compatibility bound covers the shifted candidate",
            st["eps_p"] >= lp - 1e-15 and st["eps_t"] >= lt - 1e-15,
            f"eps_p = {st['eps_p']:.4g} >= d = {lp:.4g}; eps_theta = {st['eps_t']:.4g} >= "
            f"gamma_theta + dt (k_f/ell)(d + gamma_theta (beta + d)) = {lt:.4g}",
            ag.id,
            {"eps_p": st["eps_p"], "eps_p_min": lp, "eps_theta": st["eps_t"], "eps_theta_min": lt},
        )
        ok2 = beta > 0 and 0 < a < 2 and abs(1 - a) * (beta + d) <= beta * (1 + 1e-12)
        report.add(
            "2",
            "terminal set invariant under kappa despite the disturbance",
            ok2,
            f"beta = alpha - r_p(N) = {st['beta'] + rN:.4g} - {rN:.4g} = {beta:.4g} > 0; dt k_f = {a:.4g} in (0, 2); "
            f"|1 - dt k_f| (beta + d) = {abs(1 - a) * (beta + d):.4g} <= beta = {beta:.4g}",
            ag.id,
            {"alpha": beta + rN, "beta": beta, "dt_kf": a, "d": d},
        )
        lhs3 = kf * (beta + d)
        report.add(
            "3",
            "terminal controller admissible",
            lhs3 <= b["c_adm"] * (1 + 1e-9),
            f"k_f (beta + d) = {lhs3:.4g} <= min(v_max, ell omega_max) = {b['c_adm']:.4g}",
            ag.id,
            {"lhs": lhs3, "bound": b["c_adm"]},
        )
        report.add(
            "4",
            "terminal cost decreases along kappa",
            p_f * (1 - (1 - a) ** 2) >= (q + kf**2 * max(r_v, r_w / rb.offset**2)) * (1 - 1e-12),
            f"P (1 - (1 - dt k_f)^2) = {p_f * (1 - (1 - a) ** 2):.4g} >= q + k_f^2 max(r_v, r_w/ell^2) = "
            f"{q + kf**2 * max(r_v, r_w / rb.offset**2):.4g} (P = {p_f:.4g})",
            ag.id,
            {"P": p_f, "P_min": pf_need},
        )
        lim = room(i)
        report.add(
            "5",
            "terminal regions free of obstacles, the workspace boundary and each other",
            beta <= lim + 1e-12,
            f"beta = {beta:.4g} <= room left by obstacles, workspace and the other agents' terminal regions "
            f"= {lim:.4g}",
            ag.id,
            {"beta": beta, "room": lim},
        )
        if strict:
            trip = float(np.linalg.norm(ag.goal_array - ag.start_array[:2]))
            reach = N * dt * b["s_bar"]
            report.add(
                "6a",
                "terminal set within the horizon's reach from the start (necessary for 6)",
                trip - beta <= reach,
                f"start-goal distance {trip:.4g} m - beta {beta:.4g} m <= N dt s_bar = {reach:.4g} m "
                "(the farthest the head point can move in one horizon)",
                ag.id,
                {"distance": trip, "beta": beta, "reach": reach},
            )
        else:
            report.notes.append(f"{ag.id}: relaxed terminal mode (no terminal constraint): guarantees do not hold")
    if not strict:
        report.add("T", "strict terminal constraint", False, "terminal.mode = relaxed: terminal cost only")

    # --- communication covers every pair that can meet ---------------------------------------------------
    if scenario.communication.mode != "complete":
        for i in range(len(params)):
            for j in range(i + 1, len(params)):
                if j in neighbours[i]:
                    continue
                report.add(
                    "7",
                    "communication graph links every pair of agents",
                    False,
                    f"{params[i].id} and {params[j].id} are not neighbours; nothing keeps them apart",
                )
        if scenario.communication.mode == "radius":
            report.notes.append(
                "communication radius: neighbours are the agents whose announced sets can come within "
                f"{scenario.communication.radius:g} m during the horizon; the guarantee needs the radius to "
                "exceed the distance any pair can close within one horizon"
            )
    return params, report


def initial_feasibility(
    scenario: Scenario,
    params: list[AgentParams],
    states: np.ndarray,
    inputs: np.ndarray,
    report: Report,
    tol: float = 1e-6,
) -> None:
    """Condition 6, checked with exact polygon distances (independent of the optimiser).

    ``states (A, N+1, 3)`` and ``inputs (A, N, 2)`` form the t = 0 plan. Every pair must be separated by
    d_min with margins m_i(k) + s_j(k); every body grown by m_i(k) must keep d_min from the obstacles; the
    head points must stay in the tightened workspace, the inputs in U, the last state in the terminal set.
    """
    N = scenario.horizon
    d_min = scenario.controller.d_min
    obstacles = [(o.id, o.polytope) for o in scenario.obstacles]
    nb = neighbour_graph(scenario)
    x0, x1, y0, y1 = scenario.workspace
    grown: dict[tuple[int, float], Polytope] = {}

    def body(i: int, margin: float) -> Polytope:
        key = (i, round(float(margin), 15))
        if key not in grown:
            grown[key] = params[i].body.grow(margin) if margin > 0 else params[i].body
        return grown[key]

    R_m = [grown_radii(q.body, q.m) for q in params]
    R_s = [grown_radii(q.body, q.s) for q in params]
    for i, p in enumerate(params):
        # lower bounds of every slack from bounding discs; exact distances only where they can set the minimum
        cands: list[tuple[float, str, int, int]] = []
        for k in range(1, N + 1):
            for o, (_, O) in enumerate(obstacles):
                lb = float(np.max(O.A @ states[i, k, :2] - O.b)) - R_m[i][k] - d_min
                cands.append((lb, "o", o, k))
            for j in nb[i]:
                lb = float(np.linalg.norm(states[i, k, :2] - states[j, k, :2])) - R_m[i][k] - R_s[j][k] - d_min
                cands.append((lb, "a", j, k))
        cands.sort(key=lambda c: c[0])
        worst, where = np.inf, ""
        for lb, kind, idx, k in cands:
            if lb >= worst:
                break
            Di = body(i, p.m[k]).transform(states[i, k, :2], states[i, k, 2])
            if kind == "o":
                dist = polygon_distance(Di, obstacles[idx][1]) - d_min
                name = f"obstacle {obstacles[idx][0]} at k={k}"
            else:
                Qj = body(idx, params[idx].s[k]).transform(states[idx, k, :2], states[idx, k, 2])
                dist = polygon_distance(Di, Qj) - d_min
                name = f"agent {params[idx].id} at k={k}"
            if dist < worst:
                worst, where = dist, name
        if not cands:
            worst, where = np.inf, "nothing to avoid"
        r = p.tube.r_p
        ws = min(
            np.min(states[i, :, 0] - (x0 + r)),
            np.min((x1 - r) - states[i, :, 0]),
            np.min(states[i, :, 1] - (y0 + r)),
            np.min((y1 - r) - states[i, :, 1]),
        )
        uv = max(np.max(np.abs(inputs[i, :, 0])) - p.v_max, np.max(np.abs(inputs[i, :, 1])) - p.omega_max)
        term = float(np.linalg.norm(states[i, N, :2] - p.goal)) - p.beta if p.strict else -np.inf
        ok = worst >= -tol and ws >= -tol and uv <= tol and term <= tol
        report.add(
            "6",
            "initial plan feasible for every agent",
            ok,
            f"separation slack {worst:.4g} m (tightest: {where}); workspace slack {ws:.4g}; input excess "
            f"{uv:.3g}; terminal excess {term:.3g}"
            if p.strict
            else f"separation slack {worst:.4g} m (tightest: {where}); workspace slack {ws:.4g}; input excess {uv:.3g}",
            p.id,
            {"separation_slack": worst, "workspace_slack": ws, "input_excess": uv},
        )


def format_report(report: dict[str, Any] | Report) -> str:
    """Human-readable §8 report: one line per condition (and agent), PASS/FAIL with its numbers."""
    rep = report.as_dict() if isinstance(report, Report) else report
    lines = ["Sufficient conditions (docs/formulation.md §8):"]
    # conditions whose outcome and numbers are the same for several agents are printed once
    groups: dict[tuple[str, str, bool, str], list[str]] = {}
    for c in rep["conditions"]:
        groups.setdefault((c["id"], c["name"], bool(c["pass"]), c["detail"]), []).append(c.get("agent") or "")
    order = {cid: k for k, cid in enumerate(["0a", "0b", "1", "2", "3", "4", "5", "6a", "6", "7", "T"])}
    for (cid, name, ok, detail), who in sorted(groups.items(), key=lambda kv: order.get(kv[0][0], 99)):
        names = [w for w in who if w]
        tag = f" [{', '.join(names)}]" if names else ""
        lines.append(f"  {'PASS' if ok else 'FAIL'}  {cid:>2}. {name}{tag}: {detail}")
    for n in rep.get("notes", []):
        lines.append(f"  note: {n}")
    lines.append(
        "Guarantees (recursive feasibility, constraint satisfaction, ISS) "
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


def plan_cost(p: AgentParams, X: np.ndarray, U: np.ndarray, goal: np.ndarray | None = None) -> float:
    """Agent ``p``'s MPC objective of a plan (docs/formulation.md §6): sum_k q ||p_k - p_r||^2 + r_v v_k^2 +
    r_w w_k^2 over k = 0..N-1, plus p_f ||p_N - p_r||^2; ``goal`` defaults to the agent's goal p_r."""
    e = np.asarray(X, float)[:, :2] - np.asarray(p.goal if goal is None else goal, float)
    U = np.asarray(U, float)
    stage = p.q * np.sum(e[:-1] ** 2) + p.r_v * np.sum(U[:, 0] ** 2) + p.r_w * np.sum(U[:, 1] ** 2)
    return float(stage + p.p_f * np.sum(e[-1] ** 2))
