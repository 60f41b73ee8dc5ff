"""The agent's local problem (docs/formulation.md §6, "Problem 2"), described symbolically once per shape.

Decision variables, stage-wise (so solvers that exploit OCP structure can see it)::

    w = [ x_0 | u_0, x_1, duals_1 | u_1, x_2, duals_2 | ... | u_{N-1}, x_N, duals_N | h ]

``h`` is the plan's HOLD POINT (docs/formulation.md §6): the terminal row is centred on it. In the hold mode
(``ProblemShape.free_hold``) it is 2 decision variables at the end of w, bounded by the walls' box and subject to
the hold rows. In the strict terminal mode h is the goal: then it is not a variable but the parameter ``hold``
(= p_r), and the problem is the strict problem exactly, number for number (fixing two variables by their bounds
gives the same optimum but not the same floating-point iterates).

``duals_k`` holds, for every *avoidance slot*, the multipliers ``lambda`` (one per face of the other
polytope) and ``mu`` (one per face of the own body). A slot is one convex polytope to keep ``d_min`` away
from at stage k: an obstacle or a neighbour's announced set. Every slot has its own polytope *per stage*
(parameters), so the agent decides each step which obstacles and neighbours can matter at which stage and
packs them into the smallest prebuilt slot count that fits; unused (slot, stage) pairs are switched off.

Constraints, stage-wise::

    g = [ x_0 - xi(t) | dyn_1, compat_1, avoid_1 | ... | dyn_N, compat_N, avoid_N | terminal | hold_1..hold_H | rate ]

with ``dyn_k`` the prediction model of the shape (``exact`` ZOH or ``euler``, :func:`drmpc.core.model_step`),
``avoid_k`` = for every slot: distance row, two equality rows, norm row (§5). ``rate`` (appended after the
terminal row, one block: :meth:`LocalProblem._rate_block`) = u(k) - u(k-1) for k = 0..N-1 (u(-1) = the
``u_prev`` parameter, the input applied at the previous step), two rows each, then the junction
kappa(x_N) - u(N-1) (two rows); their bounds are +-Delta and +-(Delta - L dev) (``inf``: off; design.rate).

Disc growth (THEORY10 §3): bodies and polytopes are never grown. The distance row is the dual distance
between the UN-GROWN own body and the slot's UN-GROWN polytope, and every margin sits on its lower bound:
``d_min + m_i(k)`` for an obstacle, ``d_min + m_i(k) + s_j(k)`` for a neighbour's announced set (the exact
distance of the disc-grown sets), given per slot and stage through :meth:`LocalProblem.bounds`.

The compatibility and terminal rows are SCALED, so IPOPT's relative bound relaxation and its constraint
tolerance act relative to the radius, not in absolute units::

    ||p_k - p_hat_k||^2 / eps_p(k)^2 <= 1,   (theta_k - theta_hat_k) / eps_theta(k) in [-1, 1],
    ||p_N - h||^2 / beta^2 <= 1

(the inverse radii are parameters; 0 with an infinite bound switches a row off). :meth:`LocalProblem.scaled`
says which rows these are and their radii, so the acceptance check can measure them in metres.

Everything that changes between steps or agents is a *parameter* (measured state, goal, assumed trajectory,
inverse compatibility and terminal radii, the slots' polytopes for every k, weights, body, offset, dt) or a
*bound* (input box, tightened workspace, the distance rows' lower bounds d_min + margins, and the slot
activity mask, which switches a slot's distance row off with ``lbg = -inf``). The symbolic problem therefore
depends only on its :class:`ProblemShape`, and one compiled solver serves every step and every agent of that
shape.

Hold rows (hold mode, docs/theory.md "Hold sets"): ``ProblemShape.holds`` = H linear rows ``a_r . h >= c_r``
after the terminal row, ``a`` and ``c`` parameters (``holdA (H, 2)``, ``holdc (H,)``); an unused row is inert
(a = 0, c = -1). The stage and terminal COSTS track a separate reference point ``ref`` (a parameter; the goal
unless a route supplies another), not ``h``.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..core import model_step, stagewise
from ..design import kappa

INF = np.inf
#: the scaled rows' bound is 1 - SCALED_GUARD, not 1: IPOPT relaxes bounds by bound_relax_factor (1e-8) and
#: accepts constraint violations up to acceptable_constr_viol_tol (1e-6), both in the row's (scaled) units; the
#: guard keeps what it returns inside the radius itself (at a cost of SCALED_GUARD / 2 of the radius)
SCALED_GUARD = 2e-6
#: constraint rows per slot and stage: distance, two dual equalities, dual norm
ROWS_PER_SLOT = 4
#: constraint rows per stage before the slots: dynamics (3), compatibility position and heading (2)
BASE_ROWS = 5
#: rate rows after the terminal row: two per input change u(k) - u(k-1), k = 0..N-1, then the junction (two)
RATE_ROWS_PER_STAGE = 2


def dual_avoidance(p: Any, theta: Any, G: Any, g_tilde: Any, A: Any, b: Any, lam: Any, mu: Any) -> tuple[Any, Any, Any]:
    """Smooth OBCA constraints between a body at pose (p, theta) and the polytope {A y <= b}.

    Returns ``(dist, eq, norm)``; the body keeps distance ``>= d_min`` from the polytope iff some
    ``lam, mu >= 0`` satisfy ``dist >= d_min``, ``eq == 0`` (2 rows) and ``norm <= 1``::

        dist = (A p - b)^T lam - g_tilde^T mu
        eq   = G^T mu + R(theta)^T A^T lam
        norm = ||A^T lam||^2
    """
    c, s = ca.cos(theta), ca.sin(theta)
    ATl = ca.mtimes(A.T, lam)
    dist = ca.dot(ca.mtimes(A, p) - b, lam) - ca.dot(g_tilde, mu)
    RT_ATl = ca.vertcat(c * ATl[0] + s * ATl[1], -s * ATl[0] + c * ATl[1])
    eq = ca.mtimes(G.T, mu) + RT_ATl
    return dist, eq, ca.sumsqr(ATl)


@dataclass(frozen=True)
class ProblemShape:
    """Everything the symbolic structure depends on: horizon, body faces, slot count, faces per slot and the
    prediction model (``exact`` | ``euler``, see :data:`drmpc.core.STEPS`)."""

    N: int
    body_faces: int
    slots: int
    faces: int
    model: str = "exact"
    holds: int = 0
    free_hold: bool = False

    @property
    def slot_vars(self) -> int:
        """Dual variables of one slot at one stage."""
        return self.faces + self.body_faces

    @property
    def n_dual(self) -> int:
        """Dual variables per stage."""
        return self.slots * self.slot_vars

    def fingerprint(self, extra: dict[str, Any] | None = None) -> str:
        doc = {"shape": asdict(self), "extra": extra or {}, "v": 4}
        return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _inverse(radius: np.ndarray) -> np.ndarray:
    """1 / radius where it is a positive finite number, else 0 (the row is off, or infeasible by its bound)."""
    r = np.asarray(radius, float)
    ok = np.isfinite(r) & (r > 0)
    return np.where(ok, 1.0 / np.where(ok, r, 1.0), 0.0)


@dataclass(frozen=True)
class ScaledRows:
    """Rows of g that are scaled by a radius: ``row / radius^2 <= 1`` (quadratic) or ``row / radius`` in
    [-1, 1] (linear). ``rows`` are indices into g, ``radius`` the radii (metres or radians)."""

    rows: np.ndarray
    radius: np.ndarray
    quadratic: np.ndarray

    def offset(self, by: int) -> ScaledRows:
        """The same rows in a problem stacked ``by`` rows further down."""
        return ScaledRows(self.rows + int(by), self.radius, self.quadratic)

    @staticmethod
    def stack(parts: list[ScaledRows]) -> ScaledRows:
        if not parts:
            return ScaledRows(np.zeros(0, int), np.zeros(0), np.zeros(0, bool))
        return ScaledRows(*(np.concatenate([getattr(p, f) for p in parts]) for f in ("rows", "radius", "quadratic")))

    def excess(self, g: np.ndarray) -> np.ndarray:
        """How far each row's point lies beyond the RADIUS (not the guarded bound), in the radius' units
        (metres / radians): sqrt(row) radius - radius (quadratic), |row| radius - radius (linear)."""
        v = np.asarray(g, float)[self.rows]
        quad = (np.sqrt(np.maximum(v, 0.0)) - 1.0) * self.radius
        lin = (np.abs(v) - 1.0) * self.radius
        return np.where(self.quadratic, quad, lin)


class Layout:
    """Named slices of a flat vector (parameters)."""

    def __init__(self) -> None:
        self.slices: dict[str, tuple[slice, tuple[int, ...]]] = {}
        self.size = 0

    def add(self, name: str, shape: tuple[int, ...]) -> None:
        n = int(np.prod(shape)) if shape else 1
        self.slices[name] = (slice(self.size, self.size + n), shape)
        self.size += n

    def get(self, vec: Any, name: str) -> Any:
        """The flat slice (row-major packing of the named array)."""
        return vec[self.slices[name][0]]

    def put(self, vec: np.ndarray, name: str, value: Any) -> None:
        sl, shape = self.slices[name]
        vec[sl] = np.asarray(value, float).reshape(-1)


class LocalProblem:
    """Symbolic Problem 2 for one shape; see the module docstring for the layout."""

    def __init__(self, shape: ProblemShape) -> None:
        self.shape = sh = shape
        N, nG, S, F = sh.N, sh.body_faces, sh.slots, sh.faces
        P = Layout()
        P.add("x0", (3,))
        P.add("ref", (2,))
        P.add("xhat", (N + 1, 3))
        P.add("ell", ())
        P.add("dt", ())
        P.add("weights", (4,))  # q, r_v, r_w, p_f
        P.add("G", (nG, 2))
        P.add("g", (nG,))
        P.add("inv_eps_p", (N + 1,))  # 1 / eps_p(k) (0: row off), index 0 unused
        P.add("inv_eps_theta", (N + 1,))
        P.add("inv_beta", ())
        P.add("slotA", (S, N, F, 2))
        P.add("slotb", (S, N, F))
        H = sh.holds
        P.add("holdA", (H, 2))
        P.add("holdc", (H,))
        P.add("hold", (2,))  # the hold point when it is not a variable (strict: the goal)
        P.add("hold_weight", ())  # w_h of the hold point's cost w_h ||h - ref||^2 (0 in the strict mode)
        P.add("u_prev", (2,))  # the input applied at the previous step (0 at t = 0: robots start at rest)
        P.add("rate", (5,))  # r_dv, r_dw, the terminal rate weights (0 in the relaxed mode), k_f
        self.params = P
        p = ca.SX.sym("p", P.size)
        self.p = p

        x0 = P.get(p, "x0")
        ref = P.get(p, "ref")
        xhat = ca.reshape(P.get(p, "xhat"), 3, N + 1)  # column k = xhat(k)
        ell, dt = P.get(p, "ell"), P.get(p, "dt")
        wts = P.get(p, "weights")
        G = ca.reshape(P.get(p, "G"), 2, nG).T
        gvec = P.get(p, "g")
        inv_ep = P.get(p, "inv_eps_p")
        inv_et = P.get(p, "inv_eps_theta")
        inv_beta = P.get(p, "inv_beta")
        slotA = P.get(p, "slotA")
        slotb = P.get(p, "slotb")
        holdA = ca.reshape(P.get(p, "holdA"), 2, H).T if H else None
        holdc = P.get(p, "holdc")

        def poly(s: int, k: int) -> tuple[Any, Any]:
            """(A, b) of slot s at stage k (1..N), from the row-major packed parameters."""
            a0 = (s * N + (k - 1)) * F * 2
            b0 = (s * N + (k - 1)) * F
            A = ca.reshape(slotA[a0 : a0 + 2 * F], 2, F).T
            return A, slotb[b0 : b0 + F]

        w_parts: list[ca.SX] = []
        X0 = ca.SX.sym("x_0", 3)
        w_parts.append(X0)
        Xs, Us, Ds = [X0], [], []
        for k in range(1, N + 1):
            Uk = ca.SX.sym(f"u_{k - 1}", 2)
            Xk = ca.SX.sym(f"x_{k}", 3)
            Dk = ca.SX.sym(f"d_{k}", sh.n_dual)
            w_parts += [Uk, Xk, Dk]
            Us.append(Uk)
            Xs.append(Xk)
            Ds.append(Dk)
        if sh.free_hold:
            hvar = ca.SX.sym("h", 2)
            w_parts.append(hvar)
        else:
            hvar = P.get(p, "hold")
        w = ca.vertcat(*w_parts)
        self.w = w
        self.n_w = int(w.numel())
        self.stage_w = 2 + 3 + sh.n_dual

        g_parts: list[ca.SX] = [X0 - x0]
        labels: list[str] = ["init.x", "init.y", "init.theta"]
        for k in range(1, N + 1):
            xk, xprev, uprev = Xs[k], Xs[k - 1], Us[k - 1]
            g_parts.append(xk - model_step(ca, sh.model, xprev, uprev, ell, dt))
            labels += [f"dynamics[k={k}].x", f"dynamics[k={k}].y", f"dynamics[k={k}].theta"]
            g_parts.append(ca.sumsqr(xk[:2] - xhat[:2, k]) * inv_ep[k] ** 2)
            g_parts.append((xk[2] - xhat[2, k]) * inv_et[k])
            labels += [f"compatibility[k={k}].position", f"compatibility[k={k}].heading"]
            for s in range(S):
                off = s * sh.slot_vars
                lam = Ds[k - 1][off : off + F]
                mu = Ds[k - 1][off + F : off + F + nG]
                A, b = poly(s, k)
                dist, eq, nrm = dual_avoidance(xk[:2], xk[2], G, gvec, A, b, lam, mu)
                g_parts += [dist, eq, nrm]
                labels += [
                    f"slot[{s}][k={k}].distance",
                    f"slot[{s}][k={k}].dual_eq_x",
                    f"slot[{s}][k={k}].dual_eq_y",
                    f"slot[{s}][k={k}].dual_norm",
                ]
        g_parts.append(ca.sumsqr(Xs[N][:2] - hvar) * inv_beta**2)
        labels.append("terminal")
        if H:
            g_parts.append(ca.mtimes(holdA, hvar) - holdc)
            labels += [f"hold[{r}]" for r in range(H)]
        # the rate block, after the hold rows: the junction's kappa is about the terminal centre h
        rate_rows, rate_labels, rate_cost = self._rate_block(Xs, Us, hvar, ell, P.get(p, "u_prev"), P.get(p, "rate"))
        g_parts += rate_rows
        labels += rate_labels
        self.g = ca.vertcat(*g_parts)
        self.g_labels = labels
        self.n_g = int(self.g.numel())
        self.stage_g = BASE_ROWS + ROWS_PER_SLOT * S

        q, rv, rw, pf = wts[0], wts[1], wts[2], wts[3]
        J = 0
        for k in range(N):
            J += q * ca.sumsqr(Xs[k][:2] - ref) + rv * Us[k][0] ** 2 + rw * Us[k][1] ** 2
        J += pf * ca.sumsqr(Xs[N][:2] - ref)
        # the hold point's own cost: it pulls h to the side of the terminal disc facing the reference, so the
        # next candidate's kappa step (towards h) moves on instead of back (constant when h is fixed: strict)
        if sh.free_hold:
            J += P.get(p, "hold_weight") * ca.sumsqr(hvar - ref)
        self.f = J + rate_cost

    # ---------------------------------------------------------------------------- input rates (§6, rate)
    def _rate_block(
        self, Xs: list[Any], Us: list[Any], centre: Any, ell: Any, u_prev: Any, rate: Any
    ) -> tuple[list[Any], list[str], Any]:
        """The input-rate rows, appended after the terminal row, and the rate cost (docs/formulation.md §6).

        Rows: u(k) - u(k-1), k = 0..N-1 (u(-1) = ``u_prev``), then the junction kappa(x_N, centre) - u(N-1),
        kappa the terminal controller about the terminal centre h (the goal in the strict mode). Cost: r_dv, r_dw on the
        changes within the plan (k = 1..N-1; the change from u_prev is only limited, so the cost does not
        depend on u_prev and the ISS argument keeps A2, docs/theory.md §13), and the terminal rate weights
        (rate[2], rate[3]) on the junction. Bounds: :meth:`bounds`."""
        N = self.shape.N
        rows: list[Any] = []
        labels: list[str] = []
        cost: Any = 0
        prev = u_prev
        for k in range(N):
            du = Us[k] - prev
            rows += [du[0], du[1]]
            labels += [f"rate[k={k}].v", f"rate[k={k}].omega"]
            if k > 0:  # the change from u_prev is limited, not costed: the cost stays a function of the plan
                cost += rate[0] * du[0] ** 2 + rate[1] * du[1] ** 2
            prev = Us[k]
        dj = kappa(ca, Xs[N], centre, rate[4], ell) - Us[N - 1]
        rows += [dj[0], dj[1]]
        labels += ["rate_junction.v", "rate_junction.omega"]
        cost += rate[2] * dj[0] ** 2 + rate[3] * dj[1] ** 2
        return rows, labels, cost

    # ----------------------------------------------------------------------------------- index helpers
    def x_slice(self, k: int) -> slice:
        """Indices of x_k in w."""
        if k == 0:
            return slice(0, 3)
        base = 3 + (k - 1) * self.stage_w + 2
        return slice(base, base + 3)

    def u_slice(self, k: int) -> slice:
        base = 3 + k * self.stage_w
        return slice(base, base + 2)

    @property
    def h_slice(self) -> slice:
        """Indices of the hold point h in w (the last two; empty when h is the parameter ``hold``)."""
        return slice(self.n_w - 2, self.n_w) if self.shape.free_hold else slice(self.n_w, self.n_w)

    @property
    def terminal_row(self) -> int:
        """Row of g holding the terminal constraint (the hold rows follow it)."""
        return 3 + self.shape.N * self.stage_g

    @property
    def hold_rows(self) -> slice:
        """Rows of g holding the H hold rows."""
        return slice(self.terminal_row + 1, self.terminal_row + 1 + self.shape.holds)

    @property
    def rate_row(self) -> int:
        """First row of the rate block (2N input changes, then the two junction rows), after the hold rows."""
        return self.terminal_row + 1 + self.shape.holds

    def split_h(self, w: np.ndarray) -> np.ndarray:
        """The hold point of a primal vector (a problem without the variable has none: ValueError)."""
        if not self.shape.free_hold:
            raise ValueError("this problem's hold point is the parameter 'hold', not a variable")
        return np.asarray(w, float)[self.h_slice].copy()

    def distance_row(self, slot: int, k: int) -> int:
        """Row of g holding the distance constraint of ``slot`` at stage ``k`` (1..N)."""
        return 3 + (k - 1) * self.stage_g + BASE_ROWS + ROWS_PER_SLOT * slot

    def unpack(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States ``(N+1, 3)`` and inputs ``(N, 2)`` of a primal vector."""
        X, U, _ = self.split_w(w)
        return X, U

    def split_w(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """States ``(N+1, 3)``, inputs ``(N, 2)``, duals ``(N, slots, slot_vars)``."""
        N, sh = self.shape.N, self.shape
        body = np.asarray(w[3 : 3 + N * self.stage_w], float).reshape(N, self.stage_w)
        X = np.vstack([np.asarray(w[0:3], float)[None], body[:, 2:5]])
        return X, body[:, 0:2].copy(), body[:, 5:].reshape(N, sh.slots, sh.slot_vars).copy()

    def join_w(self, X: np.ndarray, U: np.ndarray, D: np.ndarray, h: np.ndarray | None = None) -> np.ndarray:
        """The primal vector of states, inputs, duals and, when it is a variable, the hold point ``h`` (default
        0, for a multiplier vector); a problem whose h is a parameter ignores ``h``."""
        N = self.shape.N
        body = np.empty((N, self.stage_w))
        body[:, 0:2] = U
        body[:, 2:5] = X[1:]
        body[:, 5:] = np.asarray(D, float).reshape(N, -1)
        if not self.shape.free_hold:
            return np.concatenate([X[0], body.reshape(-1)])
        hv = np.zeros(2) if h is None else np.asarray(h, float).reshape(2)
        return np.concatenate([X[0], body.reshape(-1), hv])

    def split_lam_g(self, lg: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Constraint multipliers: init (3), per-stage base rows (N, 5), slot rows (N, slots, 4), and every row
        after the stages as one tail: terminal (1), the hold rows (H), the rate rows (2N + 2)."""
        N, S = self.shape.N, self.shape.slots
        body = np.asarray(lg[3 : 3 + N * self.stage_g], float).reshape(N, self.stage_g)
        return (
            np.asarray(lg[:3], float),
            body[:, :BASE_ROWS].copy(),
            body[:, BASE_ROWS:].reshape(N, S, ROWS_PER_SLOT).copy(),
            np.asarray(lg[self.terminal_row :], float),
        )

    def join_lam_g(self, l0: np.ndarray, base: np.ndarray, slots: np.ndarray, term: np.ndarray) -> np.ndarray:
        N = self.shape.N
        body = np.concatenate([base, slots.reshape(N, -1)], axis=1)
        return np.concatenate([l0, body.reshape(-1), term])

    # ----------------------------------------------------------------------------------------- bounds
    def bounds(
        self,
        *,
        v_max: float,
        omega_max: float,
        workspace: tuple[float, float, float, float],
        r_p: np.ndarray,
        eps_p: Any,
        eps_theta: Any,
        beta: float | None,
        d_min: float,
        active: np.ndarray,
        margins: np.ndarray | None = None,
        hold_box: tuple[float, float, float, float] | None = None,
        rate_limit: Any = (INF, INF),
        junction: Any = (INF, INF),
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(lbx, ubx, lbg, ubg). ``active (slots, N)`` switches each slot's distance row per stage.

        ``hold_box = (x_lo, x_hi, y_lo, y_hi)`` bounds the hold point h when it is a variable (the walls' box of
        docs/formulation.md §6); ``None`` leaves it free. The hold rows have the bounds [0, inf) (their right-hand
        sides are parameters).

        ``rate_limit`` = Delta (v, omega) bounds every input change |u(k) - u(k-1)|, ``junction`` the junction
        row |kappa(x_N) - u(N-1)| (``inf``: off).

        The distance row of (slot s, stage k) has the lower bound ``d_min + margins[s, k-1]`` (disc growth:
        m_i(k) for an obstacle, m_i(k) + s_j(k) for a neighbour; default 0). ``eps_p``, ``eps_theta``: a number or
        one per stage k = 0..N (index 0 unused); ``inf`` switches that stage's compatibility row off, and
        ``beta = None`` the terminal row. The scaled rows' radii themselves are parameters
        (:meth:`param_vector`), so these bounds are 1 - :data:`SCALED_GUARD` (or off).
        """
        sh = self.shape
        N, S = sh.N, sh.slots
        x0, x1, y0, y1 = workspace
        lbx = np.full(self.n_w, -INF)
        ubx = np.full(self.n_w, INF)
        body_lo = lbx[3 : 3 + N * self.stage_w].reshape(N, self.stage_w)
        body_hi = ubx[3 : 3 + N * self.stage_w].reshape(N, self.stage_w)
        body_lo[:, 0], body_hi[:, 0] = -v_max, v_max
        body_lo[:, 1], body_hi[:, 1] = -omega_max, omega_max
        r = np.asarray(r_p, float)[1:]
        body_lo[:, 2], body_hi[:, 2] = x0 + r, x1 - r
        body_lo[:, 3], body_hi[:, 3] = y0 + r, y1 - r
        body_lo[:, 5:] = 0.0
        lbg = np.zeros(self.n_g)
        ubg = np.zeros(self.n_g)
        lo = lbg[3 : 3 + N * self.stage_g].reshape(N, self.stage_g)
        hi = ubg[3 : 3 + N * self.stage_g].reshape(N, self.stage_g)
        ep = stagewise(eps_p, N)[1:]
        et = stagewise(eps_theta, N)[1:]
        one = 1.0 - SCALED_GUARD
        lo[:, 3] = -INF
        hi[:, 3] = np.where(np.isfinite(ep), one, INF)
        lo[:, 4] = np.where(np.isfinite(et), -one, -INF)
        hi[:, 4] = np.where(np.isfinite(et), one, INF)
        slo = lo[:, BASE_ROWS:].reshape(N, S, ROWS_PER_SLOT)
        shi = hi[:, BASE_ROWS:].reshape(N, S, ROWS_PER_SLOT)
        act = np.asarray(active, bool).T  # (N, S)
        marg = np.zeros((N, S)) if margins is None else np.asarray(margins, float).reshape(S, N).T
        slo[:, :, 0] = np.where(act, d_min + marg, -INF)
        shi[:, :, 0] = INF
        slo[:, :, 3] = -INF
        shi[:, :, 3] = 1.0
        T = self.terminal_row
        lbg[T] = -INF
        # beta <= 0 (no room for the tightened terminal set) makes the terminal row infeasible, not vacuous
        ubg[T] = (one if beta > 0 else -1.0) if beta is not None else INF
        lbg[self.hold_rows] = 0.0
        ubg[self.hold_rows] = INF
        if hold_box is not None and self.shape.free_hold:
            hx0, hx1, hy0, hy1 = (float(v) for v in hold_box)
            lbx[self.h_slice] = [hx0, hy0]
            ubx[self.h_slice] = [hx1, hy1]
        # the rate block (after the hold rows): +-Delta on every change, +-(Delta - L dev) on the junction
        lim = np.tile(np.asarray(rate_limit, float), N)
        lbg[self.rate_row : self.rate_row + 2 * N], ubg[self.rate_row : self.rate_row + 2 * N] = -lim, lim
        jb = np.asarray(junction, float)
        lbg[self.rate_row + 2 * N : self.rate_row + 2 * N + 2] = -jb
        ubg[self.rate_row + 2 * N : self.rate_row + 2 * N + 2] = jb
        return lbx, ubx, lbg, ubg

    def scaled(self, eps_p: Any, eps_theta: Any, beta: float | None, *, compat: bool = True) -> ScaledRows:
        """The scaled rows (compatibility per stage, terminal) and their radii, for the check in metres."""
        N = self.shape.N
        ep = stagewise(eps_p, N)[1:] if compat else np.full(N, INF)
        et = stagewise(eps_theta, N)[1:] if compat else np.full(N, INF)
        stage0 = 3 + np.arange(N) * self.stage_g
        rows = np.concatenate([stage0 + 3, stage0 + 4, [self.terminal_row]])
        radius = np.concatenate([ep, et, [beta if beta is not None and beta > 0 else INF]])
        quadratic = np.concatenate([np.ones(N, bool), np.zeros(N, bool), [True]])
        keep = np.isfinite(radius)
        return ScaledRows(rows[keep].astype(int), radius[keep], quadratic[keep])

    # ------------------------------------------------------------------------------------- parameters
    def param_vector(
        self,
        *,
        x0: np.ndarray,
        ref: np.ndarray | None = None,
        xhat: np.ndarray | None = None,
        ell: float,
        dt: float,
        weights: tuple[float, float, float, float],
        G: np.ndarray,
        g: np.ndarray,
        slot_A: np.ndarray,
        slot_b: np.ndarray,
        eps_p: Any = INF,
        eps_theta: Any = INF,
        beta: float | None = None,
        hold_A: np.ndarray | None = None,
        hold_c: np.ndarray | None = None,
        hold_weight: float = 0.0,
        hold: np.ndarray | None = None,
        goal: np.ndarray | None = None,
        u_prev: Any = (0.0, 0.0),
        rate: Any = (0.0, 0.0, 0.0, 0.0, 0.0),
    ) -> np.ndarray:
        """Flat parameter vector. ``slot_A (slots, N, F, 2)`` and ``slot_b (slots, N, F)`` are the slots'
        UN-GROWN polytopes for k = 1..N (inactive pairs: any finite values); ``g`` is the UN-GROWN body.
        ``eps_p``, ``eps_theta`` (a number or one per stage) and ``beta`` are the radii of the scaled rows
        (``inf`` / ``None``: off, with the matching :meth:`bounds`). ``u_prev``: the input applied at the
        previous step (zero: at rest); ``rate`` = (r_dv, r_dw, terminal r_dv, terminal r_dw, k_f). ``ref`` is the
        cost's reference point
        (default ``goal``); ``hold_A (H, 2)``, ``hold_c (H,)`` the hold rows ``hold_A h >= hold_c`` (default:
        every row inert, 0 h >= -1); ``hold_weight`` w_h of the cost w_h ||h - ref||^2 (hold mode); ``hold`` the
        hold point when it is not a variable (default ``goal``, else ``ref``: the strict mode's terminal centre)."""
        P = self.params
        N, H = self.shape.N, self.shape.holds
        if ref is None:
            ref = goal
        if ref is None or xhat is None:
            raise TypeError("param_vector needs ref (the cost's reference point) and xhat")
        v = np.zeros(P.size)
        P.put(v, "x0", x0)
        P.put(v, "ref", ref)
        P.put(v, "xhat", xhat)
        P.put(v, "ell", ell)
        P.put(v, "dt", dt)
        P.put(v, "weights", weights)
        P.put(v, "G", G)
        P.put(v, "g", g)
        P.put(v, "inv_eps_p", _inverse(stagewise(eps_p, N)))
        P.put(v, "inv_eps_theta", _inverse(stagewise(eps_theta, N)))
        P.put(v, "inv_beta", _inverse(np.array([beta if beta is not None else INF]))[0])
        P.put(v, "slotA", slot_A)
        P.put(v, "slotb", slot_b)
        hA = np.zeros((H, 2)) if hold_A is None else np.asarray(hold_A, float).reshape(H, 2)
        hc = -np.ones(H) if hold_c is None else np.asarray(hold_c, float).reshape(H)
        P.put(v, "holdA", hA)
        P.put(v, "holdc", hc)
        # the terminal centre when h is not a variable: the hold point given, else the goal (strict mode), else ref
        P.put(v, "hold", (ref if goal is None else goal) if hold is None else hold)
        P.put(v, "hold_weight", hold_weight)
        P.put(v, "u_prev", u_prev)
        P.put(v, "rate", rate)
        return v

    def nlp(self) -> dict[str, ca.SX]:
        return {"x": self.w, "p": self.p, "f": self.f, "g": self.g}
