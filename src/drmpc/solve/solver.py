"""Compiled solvers, warm starts and solve results.

A failed solve is a status, not an exception (docs/architecture.md, convention 3): :class:`SolveResult` says whether
the returned point is usable (``ok``), why not, and how long it took. A point is only ``ok`` when the solver
reports success (:data:`SUCCESS_STATUSES`; ``Search_Direction_Becomes_Too_Small`` is not one) *and* an
independent evaluation of the constraints at the returned point is within ``feas_tol`` of the bounds, and the
scaled rows (compatibility, terminal; :class:`~drmpc.solve.problem.ScaledRows`) are within
:data:`SCALED_TOL` of their radii in METRES (or radians): IPOPT's tolerances act on the scaled row, the
guarantees on the radius.

A solve can be given a wall-clock **budget** (``controller.solve_budget``, docs/formulation.md §9): IPOPT is then
run with ``max_wall_time`` set to it (a second ``nlpsol`` of the same problem, built once per budget value, so
the unbudgeted one the initial plan uses is unchanged), and a solve that took longer than the budget by the
caller's clock is not ``ok`` either, whatever IPOPT says (``over_budget``): its input would not have been ready
in time. The caller applies its fallback, or the returned iterate if it passes the exact check:

A solve that ends without success but with a finite iterate (the budget, ``max_iter``, a search direction that
became too small, ...) is ``stopped_early``: not ``ok``, but its ``w`` is the last iterate, which the caller
may apply as a *suboptimal* step after checking every row in exact geometry and comparing :meth:`cost` with the
candidate's (docs/theory.md §14; :mod:`drmpc.agents.check`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ..core import check_stop
from ..scenario import SolverSpec
from .problem import ScaledRows

#: nlpsol options that belong to CasADi itself (anything else in ``solver.options`` is an IPOPT option)
CASADI_OPTIONS = {
    "print_time",
    "expand",
    "jit",
    "compiler",
    "jit_options",
    "jit_temp_suffix",
    "jit_cleanup",
    "record_time",
    "bound_consistency",
    "calc_lam_x",
    "calc_lam_p",
    "calc_f",
    "calc_g",
    "error_on_fail",
    "verbose",
    "detect_simple_bounds",
    "common_options",
    "specific_options",
    "warn_initial_bounds",
    "iteration_callback",
}

#: IPOPT return statuses that count as a solution (a search direction that became too small is not one: IPOPT
#: gave up, whatever the point's violation)
SUCCESS_STATUSES = {"Solve_Succeeded", "Solved_To_Acceptable_Level"}

#: how far a returned point may exceed a scaled row's radius, in metres (radians for headings); the slot
#: culling (drmpc.agents.slots) adds this to the compatibility radius
SCALED_TOL = 1e-9

#: IPOPT return statuses of a solve stopped by its time limit
TIME_LIMIT_STATUSES = {"Maximum_WallTime_Exceeded", "Maximum_CpuTime_Exceeded"}


@dataclass
class SolveResult:
    ok: bool
    status: str
    w: np.ndarray
    lam_g: np.ndarray
    lam_x: np.ndarray
    cost: float
    iterations: int
    time_ms: float
    max_violation: float
    worst_constraint: str = ""
    extra: dict[str, Any] = field(default_factory=dict)
    over_budget: bool = False  # stopped by, or finished after, the solve budget (then never ok)
    stopped_early: bool = False  # not ok, but a finite iterate came back (a candidate for suboptimal acceptance)


def solver_options(spec: SolverSpec, *, warm: bool) -> dict[str, Any]:
    """CasADi ``nlpsol`` options for ``spec`` (user ``options`` override ours)."""
    user = spec.options_dict()
    if spec.name == "ipopt":
        opts: dict[str, Any] = {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.tol": spec.tol,
            "ipopt.acceptable_tol": max(spec.tol * 100, 1e-5),
            "ipopt.constr_viol_tol": min(spec.tol, 1e-7),
            "ipopt.acceptable_constr_viol_tol": 1e-6,
            "ipopt.max_iter": spec.max_iter,
            "ipopt.mu_strategy": "adaptive",
            "ipopt.linear_solver": "mumps",
            "ipopt.honor_original_bounds": "yes",
        }
        if warm:
            opts.update(
                {
                    "ipopt.warm_start_init_point": "yes",
                    "ipopt.warm_start_bound_push": 1e-6,
                    "ipopt.warm_start_bound_frac": 1e-6,
                    "ipopt.warm_start_slack_bound_push": 1e-6,
                    "ipopt.warm_start_slack_bound_frac": 1e-6,
                    "ipopt.warm_start_mult_bound_push": 1e-6,
                }
            )
        for k, v in user.items():
            opts[k if "." in k or k in CASADI_OPTIONS else f"ipopt.{k}"] = v
        return opts
    opts = {"print_time": False}
    opts.update(user)
    return opts


class CompiledSolver:
    """An ``nlpsol`` built once for one symbolic problem, plus a constraint evaluator for the check."""

    def __init__(
        self,
        nlp: dict[str, Any],
        spec: SolverSpec,
        *,
        labels: list[str] | None = None,
        warm: bool | None = None,
        name: str = "local",
        feas_tol: float = 1e-6,
    ) -> None:
        t0 = time.perf_counter()
        self.spec = spec
        self.warm = spec.warm_start if warm is None else warm
        self.labels = labels or []
        self.feas_tol = feas_tol
        opts = solver_options(spec, warm=self.warm)
        self.solver = ca.nlpsol(name, spec.name, nlp, opts)
        self.g_fun = ca.Function("g_eval", [nlp["x"], nlp["p"]], [nlp["g"]])
        self.f_fun = ca.Function("f_eval", [nlp["x"], nlp["p"]], [nlp["f"]])
        self._nlp, self._name, self._opts = nlp, name, opts
        self._budgeted: dict[float, Any] = {}
        self.build_s = time.perf_counter() - t0

    def cost(self, w: np.ndarray, p: np.ndarray) -> float:
        """The problem's objective at the point ``w`` with parameters ``p`` (the same function IPOPT minimises)."""
        return float(self.f_fun(np.asarray(w, float), np.asarray(p, float)))

    def prepare(self, budget: float | None) -> None:
        """Build now what a solve with this ``budget`` will call (its ``nlpsol``), so that the first closed-loop
        solve does not pay for it (a real-time run warms its solvers up before the start)."""
        self._with_budget(budget)

    def _with_budget(self, budget: float | None) -> Any:
        """The ``nlpsol`` to call: the plain one, or (IPOPT) one built once per budget with ``max_wall_time``."""
        if budget is None or self.spec.name != "ipopt":
            return self.solver
        if budget not in self._budgeted:
            t0 = time.perf_counter()
            opts = {**self._opts, "ipopt.max_wall_time": float(budget)}
            self._budgeted[budget] = ca.nlpsol(f"{self._name}_budget", self.spec.name, self._nlp, opts)
            self.build_s += time.perf_counter() - t0
        return self._budgeted[budget]

    def solve(
        self,
        *,
        x0: np.ndarray,
        p: np.ndarray,
        lbx: np.ndarray,
        ubx: np.ndarray,
        lbg: np.ndarray,
        ubg: np.ndarray,
        lam_g0: np.ndarray | None = None,
        lam_x0: np.ndarray | None = None,
        scaled: ScaledRows | None = None,
        budget: float | None = None,
    ) -> SolveResult:
        """Solve from ``x0``; ``scaled`` rows are checked in metres (:data:`SCALED_TOL`), the rest against
        ``feas_tol`` in their own units. ``budget`` [s]: stop IPOPT at that wall time, and count a solve that
        took longer as failed (``over_budget``)."""
        check_stop()  # an interrupt requested while earlier solves ran stops here, not inside IPOPT
        args: dict[str, Any] = dict(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        if self.warm and lam_g0 is not None:
            args["lam_g0"] = lam_g0
        if self.warm and lam_x0 is not None:
            args["lam_x0"] = lam_x0
        solver = self._with_budget(budget)
        t0 = time.perf_counter()
        try:
            sol = solver(**args)
            err = ""
        except RuntimeError as exc:  # CasADi raises on NaN evaluations etc.
            sol, err = None, str(exc).splitlines()[0] if str(exc) else "solver error"
        ms = (time.perf_counter() - t0) * 1e3
        stats = solver.stats()
        status = str(stats.get("return_status", "unknown")) if sol is not None else f"error: {err}"
        iters = int(stats.get("iter_count", 0) or 0)
        over = budget is not None and (status in TIME_LIMIT_STATUSES or ms > budget * 1e3)
        if over:
            status = f"solve_budget: {ms:.3g} ms against a budget of {budget * 1e3:.3g} ms ({status})"
        if sol is None:
            n = len(x0)
            return SolveResult(
                False,
                status,
                np.asarray(x0, float),
                np.zeros(len(lbg)),
                np.zeros(n),
                np.inf,
                iters,
                ms,
                np.inf,
                over_budget=over,
            )
        w = np.asarray(sol["x"], float).ravel()
        gval = np.asarray(self.g_fun(w, p), float).ravel()
        viol_g = np.maximum(lbg - gval, gval - ubg)
        # the scaled rows in metres (radians): their excess against SCALED_TOL, the other rows against feas_tol
        tol_g = np.full(viol_g.shape, self.feas_tol)
        if scaled is not None and scaled.rows.size:
            viol_g[scaled.rows] = scaled.excess(gval)
            tol_g[scaled.rows] = SCALED_TOL
        viol_x = np.maximum(lbx - w, w - ubx)
        vx = float(np.max(viol_x)) if viol_x.size else 0.0
        rel = viol_g / tol_g
        worst = ""
        if viol_g.size and self.labels:
            worst = self.labels[int(np.argmax(rel))]
        maxv = max(float(np.max(viol_g)) if viol_g.size else 0.0, vx, 0.0)
        within = (not viol_g.size or float(np.max(rel)) <= 1.0) and vx <= self.feas_tol
        finite = bool(np.all(np.isfinite(w)))
        success = status in SUCCESS_STATUSES if self.spec.name == "ipopt" else bool(stats.get("success", False))
        ok = success and finite and within and not over
        if success and not ok:
            if viol_g.size and float(np.max(rel)) * self.feas_tol >= vx:
                r = int(np.argmax(rel))
                what = f"max violation {viol_g[r]:.2e} at {worst or 'bounds'}"
                if tol_g[r] == SCALED_TOL:
                    what += f" (beyond its radius; at most {SCALED_TOL:g} m accepted)"
            else:
                what = f"max violation {vx:.2e} at bounds"
            status = f"{status} (rejected: {what})"
        return SolveResult(
            ok=ok,
            status=status,
            w=w,
            lam_g=np.asarray(sol["lam_g"], float).ravel(),
            lam_x=np.asarray(sol["lam_x"], float).ravel(),
            cost=float(sol["f"]),
            iterations=iters,
            time_ms=ms,
            max_violation=maxv,
            worst_constraint=worst,
            over_budget=over,
            stopped_early=not ok and finite,
        )
