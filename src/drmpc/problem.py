"""The agent's local problem (FORMULATION §6, "Problem 2"), described symbolically once.

Decision variables, stage-wise (so solvers that exploit OCP structure can see it)::

    w = [ x_0 | u_0, x_1, duals_1 | u_1, x_2, duals_2 | ... | u_{N-1}, x_N, duals_N ]

``duals_k`` holds, for every obstacle slot and then every neighbour slot, the dual multipliers
``lambda`` (one per face of the other polytope) and ``mu`` (one per face of the own body).

Constraints, stage-wise::

    g = [ x_0 - xi(t) | dyn_1, compat_1, avoid_1 | ... | dyn_N, compat_N, avoid_N | terminal ]

with ``avoid_k`` = for every slot: distance row, two equality rows, norm row (§5).

Everything that changes between steps or agents is a *parameter* (measured state, goal, assumed trajectory,
margins, obstacles, the neighbours' announced polytopes for every k, weights, body, offset, dt) or a *bound*
(input box, tightened workspace, compatibility and terminal radii, d_min and the slot activity mask, which
switches a slot's distance row off with ``lbg = -inf``). The symbolic problem therefore depends only on its
:class:`ProblemShape`, and one compiled solver serves every step (and every agent of the same shape).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from typing import Any

import casadi as ca
import numpy as np

from .model import euler_step

__all__ = ["ProblemShape", "LocalProblem", "dual_avoidance", "Layout"]

INF = np.inf


def dual_avoidance(
    p: Any, theta: Any, G: Any, g_tilde: Any, A: Any, b: Any, lam: Any, mu: Any
) -> tuple[Any, Any, Any]:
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
    """Everything the symbolic structure depends on."""

    N: int
    body_faces: int
    obstacle_faces: tuple[int, ...]
    neighbour_slots: int
    neighbour_faces: int

    @property
    def n_obs(self) -> int:
        return len(self.obstacle_faces)

    @property
    def n_slots(self) -> int:
        return self.n_obs + self.neighbour_slots

    @property
    def slot_faces(self) -> tuple[int, ...]:
        return self.obstacle_faces + (self.neighbour_faces,) * self.neighbour_slots

    @property
    def n_dual(self) -> int:
        """Dual variables per stage."""
        return sum(F + self.body_faces for F in self.slot_faces)

    def fingerprint(self, extra: dict[str, Any] | None = None) -> str:
        doc = {"shape": asdict(self), "extra": extra or {}, "v": 1}
        return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()[:16]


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
        N, nG = sh.N, sh.body_faces
        P = Layout()
        P.add("x0", (3,))
        P.add("goal", (2,))
        P.add("xhat", (N + 1, 3))
        P.add("ell", ())
        P.add("dt", ())
        P.add("weights", (4,))  # q, r_v, r_w, p_f
        P.add("G", (nG, 2))
        P.add("g", (nG,))
        P.add("m", (N + 1,))
        for o, F in enumerate(sh.obstacle_faces):
            P.add(f"obsA{o}", (F, 2))
            P.add(f"obsb{o}", (F,))
        F = sh.neighbour_faces
        for j in range(sh.neighbour_slots):
            P.add(f"nbA{j}", (N, F * 2))  # row k-1: A_hat(k) row-major
            P.add(f"nbb{j}", (N, F))
        self.params = P
        p = ca.SX.sym("p", P.size)
        self.p = p

        x0 = P.get(p, "x0")
        goal = P.get(p, "goal")
        xhat = ca.reshape(P.get(p, "xhat"), 3, N + 1)  # column k = xhat(k)
        ell, dt = P.get(p, "ell"), P.get(p, "dt")
        wts = P.get(p, "weights")
        G = ca.reshape(P.get(p, "G"), 2, nG).T
        gvec = P.get(p, "g")
        mvec = P.get(p, "m")
        obs = [
            (ca.reshape(P.get(p, f"obsA{o}"), 2, Fo).T, P.get(p, f"obsb{o}"))
            for o, Fo in enumerate(sh.obstacle_faces)
        ]
        nbA = [ca.reshape(P.get(p, f"nbA{j}"), F * 2, N) for j in range(sh.neighbour_slots)]
        nbb = [ca.reshape(P.get(p, f"nbb{j}"), F, N) for j in range(sh.neighbour_slots)]

        # decision variables, stage-wise
        w_parts: list[ca.SX] = []
        self.w_index: dict[str, list[int]] = {"x": [], "u": [], "dual": []}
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
        w = ca.vertcat(*w_parts)
        self.w = w
        self.n_w = int(w.numel())
        self.stage_w = 2 + 3 + sh.n_dual

        # constraints
        g_parts: list[ca.SX] = [X0 - x0]
        labels: list[str] = ["init.x", "init.y", "init.theta"]
        for k in range(1, N + 1):
            xk, xprev, uprev = Xs[k], Xs[k - 1], Us[k - 1]
            g_parts.append(xk - euler_step(ca, xprev, uprev, ell, dt))
            labels += [f"dynamics[k={k}].x", f"dynamics[k={k}].y", f"dynamics[k={k}].theta"]
            dp = xk[:2] - xhat[:2, k]
            g_parts.append(ca.sumsqr(dp))
            g_parts.append(xk[2] - xhat[2, k])
            labels += [f"compatibility[k={k}].position", f"compatibility[k={k}].heading"]
            off = 0
            gt = gvec + mvec[k]
            for sl, Fs in enumerate(sh.slot_faces):
                lam = Ds[k - 1][off : off + Fs]
                mu = Ds[k - 1][off + Fs : off + Fs + nG]
                off += Fs + nG
                if sl < sh.n_obs:
                    A, b = obs[sl]
                    name = f"obstacle[{sl}]"
                else:
                    j = sl - sh.n_obs
                    A = ca.reshape(nbA[j][:, k - 1], 2, F).T
                    b = nbb[j][:, k - 1]
                    name = f"neighbour[{j}]"
                dist, eq, nrm = dual_avoidance(xk[:2], xk[2], G, gt, A, b, lam, mu)
                g_parts += [dist, eq, nrm]
                labels += [
                    f"{name}[k={k}].distance",
                    f"{name}[k={k}].dual_eq_x",
                    f"{name}[k={k}].dual_eq_y",
                    f"{name}[k={k}].dual_norm",
                ]
        g_parts.append(ca.sumsqr(Xs[N][:2] - goal))
        labels.append("terminal")
        g = ca.vertcat(*g_parts)
        self.g = g
        self.g_labels = labels
        self.n_g = int(g.numel())
        self.stage_g = 3 + 2 + 4 * sh.n_slots

        # cost
        q, rv, rw, pf = wts[0], wts[1], wts[2], wts[3]
        J = 0
        for k in range(N):
            J += q * ca.sumsqr(Xs[k][:2] - goal) + rv * Us[k][0] ** 2 + rw * Us[k][1] ** 2
        J += pf * ca.sumsqr(Xs[N][:2] - goal)
        self.f = J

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

    def dual_slice(self, k: int) -> slice:
        base = 3 + (k - 1) * self.stage_w + 5
        return slice(base, base + self.shape.n_dual)

    def unpack(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States ``(N+1, 3)`` and inputs ``(N, 2)`` of a primal vector."""
        N = self.shape.N
        X = np.empty((N + 1, 3))
        U = np.empty((N, 2))
        X[0] = w[0:3]
        body = np.asarray(w[3:]).reshape(N, self.stage_w)
        U[:] = body[:, 0:2]
        X[1:] = body[:, 2:5]
        return X, U

    def duals(self, w: np.ndarray) -> np.ndarray:
        """Dual (lambda, mu) blocks ``(N, n_dual)`` of a primal vector."""
        return np.asarray(w[3:]).reshape(self.shape.N, self.stage_w)[:, 5:]

    def pack(self, X: np.ndarray, U: np.ndarray, D: np.ndarray) -> np.ndarray:
        N = self.shape.N
        body = np.empty((N, self.stage_w))
        body[:, 0:2] = U
        body[:, 2:5] = X[1:]
        body[:, 5:] = D
        return np.concatenate([X[0], body.reshape(-1)])

    def shift_constraint_multipliers(self, lam_g: np.ndarray) -> np.ndarray:
        """Stage-shifted constraint multipliers (stage k <- k+1; the last stage is kept)."""
        N = self.shape.N
        out = lam_g.copy()
        body = lam_g[3 : 3 + N * self.stage_g].reshape(N, self.stage_g)
        shifted = np.vstack([body[1:], body[-1:]])
        out[3 : 3 + N * self.stage_g] = shifted.reshape(-1)
        return out

    def shift_variable_multipliers(self, lam_x: np.ndarray) -> np.ndarray:
        N = self.shape.N
        out = lam_x.copy()
        body = lam_x[3:].reshape(N, self.stage_w)
        out[3:] = np.vstack([body[1:], body[-1:]]).reshape(-1)
        return out

    # ----------------------------------------------------------------------------------------- bounds
    def bounds(
        self,
        *,
        v_max: float,
        omega_max: float,
        workspace: tuple[float, float, float, float],
        r_p: np.ndarray,
        eps_p: float,
        eps_theta: float,
        beta: float | None,
        d_min: float,
        neighbour_active: np.ndarray,
        obstacle_active: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(lbx, ubx, lbg, ubg). ``neighbour_active (slots, N)`` switches each slot's distance row per stage.

        ``eps_p = inf`` disables the compatibility constraint, ``beta = None`` the terminal constraint.
        """
        sh = self.shape
        N = sh.N
        x0, x1, y0, y1 = workspace
        lbx = np.full(self.n_w, -INF)
        ubx = np.full(self.n_w, INF)
        for k in range(1, N + 1):
            xs = self.x_slice(k)
            lbx[xs.start] = x0 + r_p[k]
            ubx[xs.start] = x1 - r_p[k]
            lbx[xs.start + 1] = y0 + r_p[k]
            ubx[xs.start + 1] = y1 - r_p[k]
            us = self.u_slice(k - 1)
            lbx[us] = [-v_max, -omega_max]
            ubx[us] = [v_max, omega_max]
            ds = self.dual_slice(k)
            lbx[ds] = 0.0
        lbg = np.zeros(self.n_g)
        ubg = np.zeros(self.n_g)
        obs_on = np.ones(sh.n_obs, bool) if obstacle_active is None else np.asarray(obstacle_active, bool)
        for k in range(1, N + 1):
            base = 3 + (k - 1) * self.stage_g
            # dynamics rows stay == 0
            lbg[base + 3] = -INF
            ubg[base + 3] = eps_p**2 if np.isfinite(eps_p) else INF
            lbg[base + 4] = -eps_theta if np.isfinite(eps_theta) else -INF
            ubg[base + 4] = eps_theta if np.isfinite(eps_theta) else INF
            for sl in range(sh.n_slots):
                r = base + 5 + 4 * sl
                active = obs_on[sl] if sl < sh.n_obs else bool(neighbour_active[sl - sh.n_obs, k - 1])
                lbg[r] = d_min if active else -INF
                ubg[r] = INF
                # r+1, r+2: equality rows (0, 0)
                lbg[r + 3] = -INF
                ubg[r + 3] = 1.0
        lbg[-1] = -INF
        ubg[-1] = beta**2 if beta is not None else INF
        return lbx, ubx, lbg, ubg

    # ------------------------------------------------------------------------------------- parameters
    def param_vector(
        self,
        *,
        x0: np.ndarray,
        goal: np.ndarray,
        xhat: np.ndarray,
        ell: float,
        dt: float,
        weights: tuple[float, float, float, float],
        G: np.ndarray,
        g: np.ndarray,
        m: np.ndarray,
        obstacles: list[tuple[np.ndarray, np.ndarray]],
        nb_A: np.ndarray,
        nb_b: np.ndarray,
    ) -> np.ndarray:
        """Flat parameter vector. ``nb_A (slots, N, F, 2)`` and ``nb_b (slots, N, F)`` are the neighbours'
        announced polytopes for k = 1..N (inactive slots: any finite values)."""
        P = self.params
        v = np.zeros(P.size)
        P.put(v, "x0", x0)
        P.put(v, "goal", goal)
        P.put(v, "xhat", xhat)
        P.put(v, "ell", ell)
        P.put(v, "dt", dt)
        P.put(v, "weights", weights)
        P.put(v, "G", G)
        P.put(v, "g", g)
        P.put(v, "m", m)
        for o, (A, b) in enumerate(obstacles):
            P.put(v, f"obsA{o}", A)
            P.put(v, f"obsb{o}", b)
        for j in range(self.shape.neighbour_slots):
            P.put(v, f"nbA{j}", nb_A[j])
            P.put(v, f"nbb{j}", nb_b[j])
        return v

    def nlp(self) -> dict[str, ca.SX]:
        return {"x": self.w, "p": self.p, "f": self.f, "g": self.g}
