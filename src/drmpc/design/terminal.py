"""Terminal ingredients and the MPC cost (docs/formulation.md §6–§7).

The terminal controller kappa (feedback linearisation of the head point), :class:`AgentParams` (every number
an agent's controller uses, derived once by :func:`~drmpc.design.derive_params`) and the objective of a plan.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np

from ..core import Polytope
from .tube import Tube


def kappa(lib: ModuleType, xi: Any, goal: Any, k_f: Any, ell: Any) -> Any:
    """Terminal controller kappa(xi) = B(theta)^-1 (-k_f (p - c)) (feedback linearisation of the head point)
    about the centre ``goal`` = c: the goal p_r in the strict mode, the plan's hold point h in the hold mode."""
    c, s = lib.cos(xi[2]), lib.sin(xi[2])
    ex, ey = xi[0] - goal[0], xi[1] - goal[1]
    v = -k_f * (c * ex + s * ey)
    w = -k_f * (-s * ex + c * ey) / ell
    if lib is np:
        return np.array([v, w], dtype=float)
    return lib.vertcat(v, w)


def kappa_np(xi: np.ndarray, goal: np.ndarray, k_f: float, ell: float) -> np.ndarray:
    return kappa(np, np.asarray(xi, float), np.asarray(goal, float), k_f, ell)


#: grid points over the half turn phi when maximising the exact model's contraction factor
CONTRACTION_GRID = 257


def terminal_contraction(model: str, dt: float, k_f: float, ell: float, omega_max: float, r: float) -> float:
    """rho_kappa(r): the factor by which one kappa step shrinks ||p - p_r|| for ||p - p_r|| <= r.

    Euler: |1 - dt k_f|. Exact (held input, e+ = (I - dt k_f S(a)) e, a = omega dt with
    |omega| <= min(omega_max, k_f r / ell), S(a) = sinc(a/2) R(a/2)): the largest
    ||I - c R(phi)|| = sqrt(1 - 2 c cos(phi) + c^2), c = dt k_f sinc(phi), over |phi| <= dt min(...) / 2,
    evaluated on a grid that includes the end point (the norm grows with |phi| there).
    """
    a = dt * k_f
    if model == "euler":
        return float(abs(1.0 - a))
    if model != "exact":
        raise ValueError(f"unknown model {model!r}; expected 'exact' or 'euler'")
    phi_max = dt * min(omega_max, k_f * max(r, 0.0) / ell) / 2.0
    phi = np.linspace(0.0, phi_max, CONTRACTION_GRID)
    c = a * np.sinc(phi / np.pi)  # numpy's sinc is sin(pi x) / (pi x)
    return float(np.sqrt(np.max(1.0 - 2.0 * c * np.cos(phi) + c * c)))


@dataclass(frozen=True)
class AgentParams:
    """Every number agent i's controller uses, derived once from the scenario.

    ``alpha`` and ``beta`` are what the derivation arrived at even when they are not a radius (<= 0): then
    :attr:`terminal_empty` is true and the §8 report fails the terminal conditions, saying why.

    Stage-indexed numbers are float arrays of length N + 1 (index k = stage): the disc margins ``m`` (with
    the inter-sample margin, m[0] = sigma), the compatibility radii ``eps_p``, ``eps_theta`` (index 0 unused,
    ``inf`` = no row at that stage), ``e = eps_p + rho eps_theta`` (e[0] = 0) and the announced disc margins
    ``s`` (s[0] = m[0], s[k] = m[1] + sum_{l<=k} e[l]). ``model`` names the prediction model
    (:func:`drmpc.core.model_step`). Bodies are never grown: every margin is a disc radius (§3–§4).
    """

    id: str
    index: int
    body: Polytope
    ell: float
    v_max: float
    omega_max: float
    rho: float
    s_bar: float
    tube: Tube
    m: np.ndarray  # disc margins m(k), k = 0..N, including sigma (tube zero for the nominal method)
    eps_p: np.ndarray  # compatibility radii eps_p(k), index 0 unused
    eps_theta: np.ndarray
    e: np.ndarray  # eps_p(k) + rho eps_theta(k), e[0] = 0
    s: np.ndarray  # announced disc margins s(k) = m(1) + sum_{l=1..k} e(l), s(0) = m(0)
    k_f: float
    alpha: float
    beta: float  # alpha - r_p(N): radius of the tightened terminal constraint
    strict: bool  # the terminal set is centred on the goal (strict mode); False: on the plan's hold point
    q: float
    r_v: float
    r_w: float
    p_f: float
    goal: np.ndarray
    start: np.ndarray
    sigma: float = 0.0  # the inter-sample margin (0 when controller.intersample is false)
    model: str = "exact"  # the prediction model, "exact" or "euler"
    mode: str = "strict"  # the terminal mode: "strict" (h fixed to the goal) or "hold" (h a decision variable)
    # input rates (docs/formulation.md §6, design.rate): Delta = (a_max dt, alpha_max dt) per step (inf: no
    # limit), the junction row's bound Delta - L dev, and the rate weights (r_dv, r_dw)
    delta: tuple[float, float] = (float("inf"), float("inf"))
    junction: tuple[float, float] = (float("inf"), float("inf"))
    r_dv: float = 0.0
    r_dw: float = 0.0

    @property
    def N(self) -> int:
        return self.tube.N

    @property
    def terminal_empty(self) -> bool:
        """No terminal set to steer into: alpha <= 0 or its tightening beta <= 0 (the §8 conditions fail)."""
        return self.alpha <= 0 or self.beta <= 0

    def as_dict(self) -> dict[str, Any]:
        return {
            "alpha": self.alpha,
            "beta": self.beta,
            "k_f": self.k_f,
            "model": self.model,
            "sigma": self.sigma,
            "eps_p": [float(x) for x in self.eps_p],
            "eps_theta": [float(x) for x in self.eps_theta],
            "e": [float(x) for x in self.e],
            "rho": self.rho,
            "s_bar": self.s_bar,
            "P": self.p_f,
            "terminal": self.mode,
            "r_p": [float(x) for x in self.tube.r_p],
            "r_theta": [float(x) for x in self.tube.r_theta],
            "m": [float(x) for x in self.m],
            "s": [float(x) for x in self.s],
            "rate_limit": [float(x) for x in self.delta],
            "rate_junction": [float(x) for x in self.junction],
            "rate_weights": [self.r_dv, self.r_dw],
        }


def plan_cost(p: AgentParams, X: np.ndarray, U: np.ndarray, goal: np.ndarray | None = None) -> float:
    """Agent ``p``'s MPC objective of a plan (docs/formulation.md §6): sum_k q ||p_k - p_r||^2 + r_v v_k^2 +
    r_w w_k^2 over k = 0..N-1, plus p_f ||p_N - p_r||^2; ``goal`` defaults to the agent's goal p_r. With rate
    weights: + sum_{k=1..N-1} ||u_k - u_{k-1}||^2_Rd and, in the strict terminal mode, the terminal rate
    term ||kappa(x_N) - u_{N-1}||^2_Rd (the change from the previously applied input is limited, not
    costed, so the cost is a function of the plan alone)."""
    g = np.asarray(p.goal if goal is None else goal, float)
    e = np.asarray(X, float)[:, :2] - g
    U = np.asarray(U, float)
    stage = p.q * np.sum(e[:-1] ** 2) + p.r_v * np.sum(U[:, 0] ** 2) + p.r_w * np.sum(U[:, 1] ** 2)
    J = float(stage + p.p_f * np.sum(e[-1] ** 2))
    if p.r_dv or p.r_dw:
        du = np.diff(U, axis=0)
        if p.strict:
            du = np.vstack([du, kappa_np(np.asarray(X, float)[-1], g, p.k_f, p.ell) - U[-1]])
        J += float(p.r_dv * np.sum(du[:, 0] ** 2) + p.r_dw * np.sum(du[:, 1] ** 2))
    return J
