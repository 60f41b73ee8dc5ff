"""The ISS region Upsilon_i of each agent (docs/theory.md): what the theory promises near the goal."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..scenario import Scenario
from .rate import rate_b
from .terminal import AgentParams
from .tube import tube_radii


@dataclass(frozen=True)
class ISSRegion:
    """The ISS bound of one agent (see the module docstring and ``docs/theory.md``)."""

    agent: str
    q: float
    p_f: float
    gamma_p: float
    d_p: tuple[float, ...]
    b: float
    lam: float
    V_inf: float
    upsilon: float

    @property
    def level(self) -> float:
        """V_inf^2: the invariant level of J."""
        return self.V_inf**2

    def level_with(self, m: int) -> float:
        """The invariant level of J when runs of at most ``m`` consecutive fallbacks occur: ((m+1) V_inf)^2."""
        return ((m + 1) * self.V_inf) ** 2

    def upsilon_with(self, m: int) -> float:
        """Upsilon when the contraction is missing on runs of at most ``m`` consecutive steps (``m = 0``:
        :attr:`upsilon`).

        A fallback step applies the shifted candidate, not an optimum, so A2 is not claimed there (nor on a
        solved step where it fails) and the argument only has V(t+1) <= V(t) + sqrt(b); the level
        (m+1) V_inf is then invariant from the first contracting step inside it, and
        ||e|| <= (m+1) V_inf / sqrt(q) (docs/theory.md, "Fallback steps").
        """
        return self.upsilon if m <= 0 else (m + 1) * self.V_inf / math.sqrt(self.q)

    def as_dict(self) -> dict[str, Any]:
        return {
            "agent": self.agent,
            "upsilon": self.upsilon,
            "b": self.b,
            "lambda": self.lam,
            "V_inf": self.V_inf,
            "level": self.level,
            "q": self.q,
            "P": self.p_f,
            "gamma_p": self.gamma_p,
            "d_p_max": max(self.d_p) if self.d_p else 0.0,
        }


def iss_region(scenario: Scenario, p: AgentParams) -> ISSRegion:
    """Upsilon_i for agent ``p`` of ``scenario`` (for the disturbance set W the scenario declares)."""
    N, dt = int(scenario.horizon), float(scenario.dt)
    gp, gt = float(scenario.disturbance.position), float(scenario.disturbance.heading)
    # the candidate's deviation is a property of the dynamics: the componentwise bound is always valid
    d_p = tube_radii(N, gp, gt, dt, p.s_bar, "componentwise").d_p
    q, pf = float(p.q), float(p.p_f)
    # the candidate's last step (kappa held over dt) needs no term of its own, for either model: condition 4,
    # p_f (1 - rho_kappa^2) >= q + k_f^2 max(r_v, r_w / ell^2), covers it on ||e|| <= beta + d (exact model:
    # rho_kappa(beta + d) of design.terminal_contraction), where the terminal constraint puts it
    b = q * float(np.sum(d_p[: N - 1] ** 2)) + pf * float(d_p[N - 1] ** 2)
    if p.strict:  # the candidate's junction rate term (docs/theory.md §13): kappa moved by the deviation
        d = float(d_p[N - 1])
        b += rate_b(p.r_dv, p.r_dw, p.k_f, p.ell, d, gt, max(p.beta, 0.0) + d)
    lam = math.sqrt(max(0.0, 1.0 - q / pf)) if pf > q else 0.0
    V_inf = math.sqrt(b) / (1.0 - lam)
    upsilon = lam * V_inf / math.sqrt(q) + gp
    return ISSRegion(
        agent=p.id,
        q=q,
        p_f=pf,
        gamma_p=gp,
        d_p=tuple(float(x) for x in d_p),
        b=b,
        lam=lam,
        V_inf=V_inf,
        upsilon=upsilon,
    )


def iss_regions(scenario: Scenario, params: list[AgentParams]) -> list[ISSRegion]:
    return [iss_region(scenario, p) for p in params]
