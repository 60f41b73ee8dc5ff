"""A control-barrier-function safety filter in the style of the Robotarium's barrier certificates.

The peer a user would pick for real robots (docs/formulation.md §10). The head point of each unicycle is a
single integrator, ``pdot_i = B(theta_i) u_i = v_i`` (exact: B is invertible for ell > 0). At each of its
control steps (period ``h = dt / k``, :mod:`drmpc.run.baselines.common`) **one QP** for the whole team
(the Robotarium's certificates are centralised too) finds the head-point velocities closest to the nominal
ones,

    min_v  sum_i ||v_i - v_nom,i||^2
    s.t.   2 (p_i - p_j)^T (v_i - v_j)      >= -gamma h_ij^3,   h_ij = ||p_i - p_j||^2 - (rho_i + rho_j + d_min)^2
           2 (p_i - c_iO)^T v_i              >= -gamma h_iO^3,   h_iO = ||p_i - c_iO||^2 - (rho_i + d_min)^2
           +-(v_i)_x, +-(v_i)_y (the walls)  >= -gamma_w h_w^3,  h_w  = the head point's distance to the wall
           |(cos, sin) . v_i| <= v_max,  |(-sin, cos) . v_i| <= ell omega_max  (u_i = B^-1 v_i inside U)

with ``rho_i`` the body's radius about the head point (the disc encloses the body at every heading),
``c_iO`` the **exact** closest point of obstacle polygon O to the head point (the gradient of the squared
distance to a convex set), the class-K function ``gamma h^3`` of the Robotarium (``barrier_gain``) and the
nominal controller ``v_nom = k_p (g - p)`` capped at the robot's speed (the Robotarium's single-integrator
position controller). The input bounds are rows of the QP, so the filtered velocity is executable without
clipping (``u = B^-1 v`` is still saturated against round-off, and the commands before that are recorded).

``v = 0`` satisfies every row while every barrier is non-negative, so the QP is infeasible only once a
barrier is already negative (the disturbance, or the unicycle's turning within a zero-order-hold step, took
the robots inside). Then a relaxed QP (slack on the barrier rows, weight :attr:`CbfSettings.slack_weight`)
gives the least violating command; the step's status is ``fallback`` with the reason, and the count of
infeasible QPs is in ``meta["controller"]``. Both QPs are compiled once (CasADi ``conic``, DAQP; the
shapes do not change). Compute time: the whole QP, recorded for every agent (like the centralised MPC).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ...agents import AgentStep
from ...core import Polytope
from ...design import AgentParams, Report, derive_params
from ...scenario import Scenario
from .common import Saturation, at_rate, planless_step, substeps_for


@dataclass(frozen=True, kw_only=True)
class CbfSettings:
    """The filter's settings. ``period``: the control period wanted [s]; ``barrier_gain``: gamma of the
    pairwise and obstacle rows [1/(s m^4)] (the Robotarium's default 100); ``boundary_gain``: gamma_w of the
    wall rows [1/(s m^2)] (the Robotarium's boundary certificate uses 0.4 x its barrier gain);
    ``position_gain``: k_p [1/s] of the nominal controller (the Robotarium's 1); ``slack_weight``: weight of
    the squared slack of the relaxed QP; ``solver``: CasADi's conic plugin (DAQP, a dual active-set solver:
    exact, quiet, 0.2 ms on an 8-agent QP here; qpOASES prints a banner and took 0.7 ms).

    Tried on paper, crossing and swap (seeds 0-1): gains 10, 100 and 1000 (walls 0.4 x) all keep every
    body clear; none resolves paper's head-on diagonal pair in the 1.14 m gap between the obstacles (the
    minimum-norm filter removes exactly the component of the nominal velocity along the pair's axis: a
    deadlock, as known for CBF filters without a tie-breaking term); 100 is the Robotarium's default."""

    period: float = 0.05  # the Robotarium runs at 0.033 s
    barrier_gain: float = 100.0
    boundary_gain: float = 40.0
    position_gain: float = 1.0
    slack_weight: float = 1e6
    solver: str = "daqp"


def closest_point(p: np.ndarray, poly: Polytope) -> np.ndarray:
    """The point of the convex polygon ``poly`` closest to ``p`` (``p`` itself inside)."""
    p = np.asarray(p, float)
    if poly.contains(p):
        return p.copy()
    V = poly.vertices
    W = np.roll(V, -1, axis=0)
    e = W - V
    t = np.clip(np.einsum("ij,ij->i", p - V, e) / np.einsum("ij,ij->i", e, e), 0.0, 1.0)
    q = V + t[:, None] * e
    return q[int(np.argmin(np.linalg.norm(q - p, axis=1)))]


def barrier_rows(
    states: np.ndarray,
    radii: np.ndarray,
    obstacles: list[Polytope],
    workspace: tuple[float, float, float, float],
    d_min: float,
    gain: float,
    boundary_gain: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The barrier rows ``G v >= lb`` at ``states (A, 3)`` over ``v (2A,)``, and the barriers ``h``: pairs
    (i < j), then agent-obstacle (agent-major), then the four walls of each agent (x-, x+, y-, y+)."""
    P = np.asarray(states, float)[:, :2]
    A, M = len(P), len(obstacles)
    n = A * (A - 1) // 2 + A * M + 4 * A
    G = np.zeros((n, 2 * A))
    h = np.zeros(n)
    r = 0
    for i in range(A):
        for j in range(i + 1, A):
            d = P[i] - P[j]
            h[r] = d @ d - (radii[i] + radii[j] + d_min) ** 2
            G[r, 2 * i : 2 * i + 2] = 2.0 * d
            G[r, 2 * j : 2 * j + 2] = -2.0 * d
            r += 1
    for i in range(A):
        for O in obstacles:
            d = P[i] - closest_point(P[i], O)
            h[r] = d @ d - (radii[i] + d_min) ** 2
            G[r, 2 * i : 2 * i + 2] = 2.0 * d
            r += 1
    lb = -gain * h**3
    x0, x1, y0, y1 = (float(v) for v in workspace)
    for i in range(A):
        for k, (hw, axis, sign) in enumerate(
            ((P[i, 0] - x0, 0, 1.0), (x1 - P[i, 0], 0, -1.0), (P[i, 1] - y0, 1, 1.0), (y1 - P[i, 1], 1, -1.0))
        ):
            h[r + k] = hw
            G[r + k, 2 * i + axis] = sign
            lb[r + k] = -boundary_gain * hw**3
        r += 4
    return G, lb, h


class CbfTeam:
    """The CBF safety-filter team controller, at its own rate (:attr:`substeps` per sampling period)."""

    method = "cbf"

    def __init__(self, scenario: Scenario, settings: CbfSettings | None = None) -> None:
        self.settings = st = settings or CbfSettings()
        self.substeps = substeps_for(scenario.dt, st.period)
        self.base = scenario
        self.scenario = at_rate(scenario, self.substeps)
        robust_params, _ = derive_params(scenario, "robust")
        #: the robust controller's (terminal radii for the metrics and figures only)
        self.params: list[AgentParams] = robust_params
        self.d_min = float(scenario.controller.d_min)
        self.radii = np.array([a.body.radius() for a in scenario.agents], float)
        self.obstacles = [o.polytope for o in scenario.obstacles]
        self.goals = np.array([a.goal for a in scenario.agents], float).reshape(-1, 2)
        self.ells = np.array([a.robot.offset for a in scenario.agents], float)
        self.v_max = np.array([a.robot.v_max for a in scenario.agents], float)
        self.omega_max = np.array([a.robot.omega_max for a in scenario.agents], float)
        self.report = Report()
        self.report.add(
            "C",
            "baseline with guarantees",
            False,
            f"CBF filter (h = {self.scenario.dt:g} s, gamma = {st.barrier_gain:g}, walls {st.boundary_gain:g}, "
            f"discs {', '.join(f'{r:.3f}' for r in sorted(set(self.radii.tolist())))} m + d_min about the head "
            "points): the barrier condition is a continuous-time one, applied with a zero-order hold under "
            "disturbances, so no guarantee applies",
        )
        self.report.notes.append("cbf: terminal radii shown are the robust controller's, for comparison only")
        self.saturation = Saturation(scenario)
        A = scenario.n_agents
        self.n_barrier = A * (A - 1) // 2 + A * len(self.obstacles) + 4 * A
        self.n_vars = 2 * A
        self.hard: Any = None
        self.soft: Any = None
        self.infeasible = 0
        self.solves = 0
        self.build_s = 0.0

    # ------------------------------------------------------------------------------------------------
    # the QPs (built once)

    def _build(self) -> None:
        t0 = time.perf_counter()
        nv, nb, A = self.n_vars, self.n_barrier, self.base.n_agents
        opts: dict[str, Any] = {"error_on_fail": False}
        if self.settings.solver == "qpoases":
            opts["printLevel"] = "none"
        dense = ca.Sparsity.dense
        self.hard = ca.conic("cbf_hard", self.settings.solver, {"h": dense(nv, nv), "a": dense(nb + 2 * A, nv)}, opts)
        self.soft = ca.conic(
            "cbf_soft", self.settings.solver, {"h": dense(nv + nb, nv + nb), "a": dense(nb + 2 * A, nv + nb)}, opts
        )
        self.build_s = time.perf_counter() - t0

    def start(self) -> None:
        if self.hard is None:
            self._build()

    def close(self) -> None:
        return None

    def nominal(self, states: np.ndarray) -> np.ndarray:
        """``(A, 2)``: ``k_p (g - p)`` capped at each robot's v_max."""
        e = (self.goals - np.asarray(states, float)[:, :2]) * self.settings.position_gain
        n = np.linalg.norm(e, axis=1)
        scale = np.where(n > self.v_max, self.v_max / np.maximum(n, 1e-300), 1.0)
        return e * scale[:, None]

    def _input_rows(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        A = len(states)
        G = np.zeros((2 * A, 2 * A))
        ub = np.zeros(2 * A)
        for i in range(A):
            c, s = np.cos(states[i, 2]), np.sin(states[i, 2])
            G[2 * i, 2 * i : 2 * i + 2] = (c, s)
            G[2 * i + 1, 2 * i : 2 * i + 2] = (-s, c)
            ub[2 * i] = self.v_max[i]
            ub[2 * i + 1] = self.ells[i] * self.omega_max[i]
        return G, ub

    def filter(self, states: np.ndarray) -> tuple[np.ndarray, bool, dict[str, Any]]:
        """The filtered head-point velocities ``(A, 2)``, whether the hard QP was feasible, and its data."""
        self.start()
        states = np.asarray(states, float)
        st = self.settings
        A = len(states)
        vnom = self.nominal(states).reshape(-1)
        Gb, lb, hb = barrier_rows(
            states, self.radii, self.obstacles, self.base.workspace, self.d_min, st.barrier_gain, st.boundary_gain
        )
        Gu, ub = self._input_rows(states)
        nv, nb = self.n_vars, self.n_barrier
        big = np.inf
        a = np.vstack([Gb, Gu])
        lba = np.concatenate([lb, -ub])
        uba = np.concatenate([np.full(nb, big), ub])
        sol = self.hard(h=2.0 * np.eye(nv), g=-2.0 * vnom, a=a, lba=lba, uba=uba)
        ok = bool(self.hard.stats().get("success", False))
        v = np.asarray(sol["x"], float).reshape(-1)
        if ok:
            # the solver's own report is not the check: every row must hold at the solution
            ok = bool(np.all(Gb @ v >= lb - 1e-6) and np.all(np.abs(Gu @ v) <= ub + 1e-6))
        if not ok:
            H = np.zeros((nv + nb, nv + nb))
            H[:nv, :nv] = 2.0 * np.eye(nv)
            H[nv:, nv:] = 2.0 * st.slack_weight * np.eye(nb)
            g = np.concatenate([-2.0 * vnom, np.zeros(nb)])
            a2 = np.zeros((nb + 2 * A, nv + nb))
            a2[:nb, :nv] = Gb
            a2[:nb, nv:] = np.eye(nb)
            a2[nb:, :nv] = Gu
            lbx = np.concatenate([np.full(nv, -big), np.zeros(nb)])
            sol = self.soft(h=H, g=g, a=a2, lba=lba, uba=uba, lbx=lbx, ubx=np.full(nv + nb, big))
            v = np.asarray(sol["x"], float).reshape(-1)[:nv]
            if not bool(self.soft.stats().get("success", False)) or not np.all(np.isfinite(v)):
                v = np.zeros(nv)  # nothing better: stand still (inside U)
        return v.reshape(A, 2), ok, {"min_barrier": float(hb.min()) if hb.size else None}

    def step(self, t: int, states: np.ndarray) -> list[AgentStep]:
        self.start()
        states = np.asarray(states, float)
        t0 = time.perf_counter()
        v, ok, info = self.filter(states)
        out = [self.saturation.input(i, float(states[i, 2]), v[i]) for i in range(len(states))]
        ms = (time.perf_counter() - t0) * 1e3
        self.solves += 1
        if not ok:
            self.infeasible += 1
        N = self.scenario.horizon
        steps: list[AgentStep] = []
        for i, ag in enumerate(self.base.agents):
            u, violation = out[i]
            steps.append(
                planless_step(
                    ag.id,
                    t,
                    states[i],
                    u,
                    N,
                    ms=ms,
                    status="ok" if ok else "fallback",
                    detail="" if ok else "barrier QP infeasible (a barrier is already negative): relaxed QP applied",
                    extra={"violation_before_clipping": violation, **info},
                )
            )
        return steps

    def meta(self) -> dict[str, Any]:
        """``meta["controller"]`` of the run: the settings, the rate, the infeasible QPs, the clipping."""
        st = self.settings
        return {
            "name": "cbf",
            "period": float(self.scenario.dt),
            "substeps": int(self.substeps),
            "settings": {k: getattr(st, k) for k in st.__dataclass_fields__},
            "radii": [float(r) for r in self.radii],
            "qp_solves": int(self.solves),
            "qp_infeasible": int(self.infeasible),
            **self.saturation.meta(),
        }
