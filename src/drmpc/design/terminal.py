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
    """Every number agent i's controller uses, derived once from the scenario.

    ``alpha`` and ``beta`` are what the derivation arrived at even when they are not a radius (<= 0): then
    :attr:`terminal_empty` is true and the §8 report fails the terminal conditions, saying why.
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

    @property
    def terminal_empty(self) -> bool:
        """No terminal set to steer into: alpha <= 0 or its tightening beta <= 0 (the §8 conditions fail)."""
        return self.alpha <= 0 or self.beta <= 0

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


def plan_cost(p: AgentParams, X: np.ndarray, U: np.ndarray, goal: np.ndarray | None = None) -> float:
    """Agent ``p``'s MPC objective of a plan (docs/formulation.md §6): sum_k q ||p_k - p_r||^2 + r_v v_k^2 +
    r_w w_k^2 over k = 0..N-1, plus p_f ||p_N - p_r||^2; ``goal`` defaults to the agent's goal p_r."""
    e = np.asarray(X, float)[:, :2] - np.asarray(p.goal if goal is None else goal, float)
    U = np.asarray(U, float)
    stage = p.q * np.sum(e[:-1] ** 2) + p.r_v * np.sum(U[:, 0] ** 2) + p.r_w * np.sum(U[:, 1] ** 2)
    return float(stage + p.p_f * np.sum(e[-1] ** 2))
