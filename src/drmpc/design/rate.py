"""Acceleration limits and the input-rate cost: the bounds the plan's rate rows need (docs/theory.md §13).

A robot may declare ``a_max`` [m/s^2] and ``alpha_max`` [rad/s^2]; held over a step they allow the input to
change by at most Delta = (a_max dt, alpha_max dt) component-wise from one step to the next (the input
applied before t = 0 is zero: robots start at rest). The plan's rows are

    |u(0) - u_prev| <= Delta,   |u(k) - u(k-1)| <= Delta  (k = 1..N-1),
    |kappa(xi(N)) - u(N-1)| <= Delta - L dev                 (the junction row, strict terminal mode),

and condition 8 asks that two successive terminal-controller inputs differ by at most Delta - L dev. The
numbers here: Delta (:func:`rate_limits`), kappa's change when its state moves by (d_p, d_theta) at a goal
error <= r (:func:`kappa_change`), the chain bound of one kappa step (:func:`kappa_chain`), the junction's
right-hand side (:func:`junction_bound`), and the rate terms of condition 4 and of the ISS constant b
(:func:`rate_stage_bound`, :func:`rate_b`). Inputs are applied open loop, so the tube does not change.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

#: the count of applied-input rate violations allows this much (IPOPT's acceptance tolerance on the rows)
RATE_TOL = 1e-6


@dataclass(frozen=True)
class RateNumbers:
    """Condition 8's numbers for one agent: Delta, L dev, the kappa chain bound and the junction bound, each
    as (v, omega); ``inf`` where there is no limit."""

    delta: np.ndarray  # (a_max dt, alpha_max dt)
    dev: np.ndarray  # L_kappa dev: how far kappa moves when its state moves by the candidate's deviation
    chain: np.ndarray  # successive kappa inputs on ||e|| <= r, disturbed by w in W
    junction: np.ndarray  # Delta - L dev: the junction row's bound
    r: float  # the goal error the bounds hold on: beta + d

    @property
    def limited(self) -> bool:
        return bool(np.any(np.isfinite(self.delta)))

    def miss(self) -> float:
        """max over the limited components of (chain + L dev - Delta) / Delta: <= 0 passes condition 8
        (-inf without a limit)."""
        lim = np.isfinite(self.delta)
        if not np.any(lim):
            return -np.inf
        return float(np.max((self.chain[lim] + self.dev[lim] - self.delta[lim]) / self.delta[lim]))

    def slack(self) -> np.ndarray:
        """Delta - (chain + L dev) per component (condition 8 passes when both are >= 0; inf: no limit)."""
        with np.errstate(invalid="ignore"):
            return np.where(np.isfinite(self.delta), self.delta - self.chain - self.dev, np.inf)


def rate_limits(a_max: float | None, alpha_max: float | None, dt: float) -> np.ndarray:
    """Delta = (a_max dt, alpha_max dt); ``inf`` for a limit that is not given."""
    return np.array([np.inf if a_max is None else a_max * dt, np.inf if alpha_max is None else alpha_max * dt])


def kappa_change(k_f: float, ell: float, d_p: float, d_theta: float, r: float) -> np.ndarray:
    """Bound on |kappa(xi_1) - kappa(xi_2)| as (v, omega) when the states differ by d_p in position and
    d_theta in heading and ||p_2 - p_r|| <= r.

    (v, ell omega) = -k_f R(theta)^T e, so the difference is -k_f [R(theta_1)^T (e_1 - e_2) + (R(theta_1) -
    R(theta_2))^T e_2], of norm <= k_f (d_p + d_theta r); |dv| and ell |d omega| are each at most that norm.
    """
    x = k_f * (d_p + d_theta * r)
    return np.array([x, x / ell])


def kappa_chain(
    k_f: float, ell: float, dt: float, omega_max: float, r: float, gamma_p: float = 0.0, gamma_theta: float = 0.0
) -> np.ndarray:
    """Bound on |kappa(xi+) - kappa(xi)| as (v, omega), xi+ = f(xi, kappa(xi)) + w, ||p - p_r|| <= r, w in W.

    With kappa held over dt the head point moves by -dt k_f S(a) e (||S(a)|| <= 1, both models), at most
    dt k_f r, plus gamma_p; the heading by dt omega, |omega| <= min(omega_max, k_f r / ell), plus
    gamma_theta. :func:`kappa_change` with these displacements at the error e of the first state (<= r).
    """
    dp = dt * k_f * r + gamma_p
    dth = dt * min(omega_max, k_f * r / ell) + gamma_theta
    return kappa_change(k_f, ell, dp, dth, r)


def rate_numbers(
    *,
    a_max: float | None,
    alpha_max: float | None,
    dt: float,
    k_f: float,
    ell: float,
    omega_max: float,
    beta: float,
    d: float,
    d_theta: float,
    gamma_p: float,
    gamma_theta: float,
) -> RateNumbers:
    """Condition 8's numbers on r = beta + d (the candidate's stage N-1 lies within it of the goal)."""
    r = max(beta, 0.0) + d
    delta = rate_limits(a_max, alpha_max, dt)
    dev = kappa_change(k_f, ell, d, d_theta, r)
    chain = kappa_chain(k_f, ell, dt, omega_max, r, gamma_p, gamma_theta)
    with np.errstate(invalid="ignore"):
        junction = np.where(np.isfinite(delta), delta - dev, np.inf)
    return RateNumbers(delta=delta, dev=dev, chain=chain, junction=junction, r=r)


def rate_stage_bound(r_dv: float, r_dw: float, k_f: float, ell: float, dt: float, r: float) -> float:
    """The rate cost of one nominal kappa step per unit ||e||^2, on ||e|| <= r (a term of condition 4):
    ||kappa(xi+) - kappa(xi)||^2_Rd <= max(r_dv, r_dw / ell^2) (dt k_f^2 (1 + r / ell))^2 ||e||^2."""
    if r_dv == 0 and r_dw == 0:
        return 0.0
    return max(r_dv, r_dw / ell**2) * (dt * k_f**2 * (1.0 + r / ell)) ** 2


def rate_b(r_dv: float, r_dw: float, k_f: float, ell: float, d: float, d_theta: float, r: float) -> float:
    """The rate term of the ISS constant b: the candidate's junction rate term differs from the plan's
    terminal rate term by at most ||kappa change||_Rd <= sqrt(max(r_dv, r_dw / ell^2)) k_f (d + d_theta r)."""
    if r_dv == 0 and r_dw == 0:
        return 0.0
    return max(r_dv, r_dw / ell**2) * (k_f * (d + d_theta * r)) ** 2


def rate_violations(inputs: np.ndarray, delta: np.ndarray, tol: float = RATE_TOL) -> int:
    """How many steps of an applied input sequence ``(T, 2)`` change by more than Delta (+ ``tol``) in either
    component; the input before the first one is zero (robots start at rest)."""
    U = np.asarray(inputs, float)
    if U.size == 0 or not np.any(np.isfinite(delta)):
        return 0
    du = np.abs(np.diff(np.vstack([np.zeros((1, 2)), U]), axis=0))
    return int(np.sum(np.any(du > np.asarray(delta, float) + tol, axis=1)))


def plan_rate_excess(
    U: np.ndarray,
    x_N: np.ndarray | None,
    goal: np.ndarray,
    k_f: float,
    ell: float,
    delta: np.ndarray,
    junction: np.ndarray,
    u_prev: np.ndarray | None = None,
) -> float:
    """How far a plan's inputs ``U (N, 2)`` exceed its rate rows (<= 0: every row holds): the changes from
    ``u_prev`` (zero: at rest) against Delta and, when ``x_N`` is given (strict mode), the junction
    kappa(x_N) - u(N-1) against ``junction``; ``-inf`` when nothing is limited."""
    from .terminal import kappa_np  # local: terminal does not depend on this module

    delta, junction = np.asarray(delta, float), np.asarray(junction, float)
    U = np.asarray(U, float)
    prev = np.zeros(2) if u_prev is None else np.asarray(u_prev, float)
    du = np.abs(np.diff(np.vstack([prev[None], U]), axis=0))
    worst = -np.inf
    lim = np.isfinite(delta)
    if np.any(lim):
        worst = float(np.max(du[:, lim] - delta[lim]))
    jl = np.isfinite(junction)
    if x_N is not None and np.any(jl):
        dj = np.abs(kappa_np(x_N, goal, k_f, ell) - U[-1])
        worst = max(worst, float(np.max(dj[jl] - junction[jl])))
    return worst


def rate_radius(
    *,
    a_max: float | None,
    alpha_max: float | None,
    dt: float,
    k_f: float,
    ell: float,
    omega_max: float,
    d: float,
    d_theta: float,
    gamma_p: float,
    gamma_theta: float,
) -> float:
    """The largest beta condition 8 admits for the gain ``k_f`` (chain + L dev grow with r = beta + d):
    ``inf`` without limits, negative when even beta = 0 fails (bisection, 60 halvings). Memoised: the gain scan
    asks the same question for every agent of a kind and every derivation of a scenario."""
    return _rate_radius(a_max, alpha_max, dt, k_f, ell, omega_max, d, d_theta, gamma_p, gamma_theta)


@functools.lru_cache(maxsize=65536)
def _rate_radius(
    a_max: float | None,
    alpha_max: float | None,
    dt: float,
    k_f: float,
    ell: float,
    omega_max: float,
    d: float,
    d_theta: float,
    gamma_p: float,
    gamma_theta: float,
) -> float:
    kw = dict(a_max=a_max, alpha_max=alpha_max, dt=dt, k_f=k_f, ell=ell, omega_max=omega_max, d=d,
              d_theta=d_theta, gamma_p=gamma_p, gamma_theta=gamma_theta)  # fmt: skip

    def miss(beta: float) -> float:
        return rate_numbers(beta=beta, **kw).miss()  # type: ignore[arg-type]

    if not np.any(np.isfinite(rate_limits(a_max, alpha_max, dt))):
        return float("inf")
    if miss(0.0) > 0:
        return -1.0
    lo, hi = 0.0, 1.0
    while miss(hi) <= 0:
        lo, hi = hi, 2.0 * hi
        if hi > 1e6:
            return float("inf")
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if miss(mid) <= 0 else (lo, mid)
    return lo
