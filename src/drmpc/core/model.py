"""Head-point unicycle model (docs/formulation.md §1), one definition for numpy and CasADi.

State ``xi = (p_x, p_y, theta)`` (head point and heading), input ``u = (v, omega)``.
The head point sits at distance ``ell`` ahead of the axle midpoint, so

    p' = B(theta) u,   theta' = omega,   B(theta) = [[cos, -ell sin], [sin, ell cos]].

Two discretisations under zero-order hold (the input held over a step of length ``dt``):

* ``exact``: the closed-form solution (the axle midpoint moves on a circular arc of radius v / omega, the
  head point rides ``ell`` ahead of it), written with sinc-type functions that are smooth through
  ``omega = 0``. This is what a robot driven with held inputs does, and the default prediction model.
* ``euler``: ``xi + dt * rhs(xi, u)``, the paper's model, kept for the reproduction.

The functions below take a ``lib`` argument (``numpy`` or ``casadi``) and build the expressions from
``lib.cos``/``lib.sin`` only, so the optimiser and the simulator integrate the very same equations.
"""

from __future__ import annotations

from types import ModuleType
from typing import Any

import casadi as ca
import numpy as np


def _pack(lib: ModuleType, items: list[Any]) -> Any:
    if lib is ca:
        return ca.vertcat(*items)
    return np.array(items, dtype=float)


def rhs(lib: ModuleType, xi: Any, u: Any, ell: Any) -> Any:
    """Continuous-time right-hand side ``(B(theta) u, omega)``."""
    th, v, w = xi[2], u[0], u[1]
    c, s = lib.cos(th), lib.sin(th)
    return _pack(lib, [c * v - ell * s * w, s * v + ell * c * w, w])


def euler_step(lib: ModuleType, xi: Any, u: Any, ell: Any, dt: Any) -> Any:
    """Discrete nominal model ``xi+ = xi + dt * rhs(xi, u)`` (docs/formulation.md §1)."""
    return xi + dt * rhs(lib, xi, u, ell)


def rk4_step(lib: ModuleType, xi: Any, u: Any, ell: Any, dt: Any, substeps: int = 4) -> Any:
    """Exact unicycle under zero-order hold, integrated with ``substeps`` RK4 steps."""
    h = dt / substeps
    x = xi
    for _ in range(substeps):
        k1 = rhs(lib, x, u, ell)
        k2 = rhs(lib, x + h / 2 * k1, u, ell)
        k3 = rhs(lib, x + h / 2 * k2, u, ell)
        k4 = rhs(lib, x + h * k3, u, ell)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


#: below this |omega dt| the sinc-type functions use their Taylor series (error < 1e-16 relative)
_SMALL_TURN = 1e-3


def _sinc_terms(lib: ModuleType, a: Any) -> tuple[Any, Any]:
    """``(sin(a)/a, (1 - cos(a))/a)``, smooth and finite through ``a = 0`` (NumPy arrays or CasADi)."""
    a2 = a * a
    taylor_s = 1.0 - a2 / 6.0 + a2 * a2 / 120.0
    taylor_c = a / 2.0 - a * a2 / 24.0 + a * a2 * a2 / 720.0
    if lib is ca:
        small = ca.fabs(a) < _SMALL_TURN
        safe = ca.if_else(small, _SMALL_TURN, a)
        return ca.if_else(small, taylor_s, ca.sin(safe) / safe), ca.if_else(small, taylor_c, (1 - ca.cos(safe)) / safe)
    a = np.asarray(a, float)
    small = np.abs(a) < _SMALL_TURN
    safe = np.where(small, _SMALL_TURN, a)
    return np.where(small, taylor_s, np.sin(safe) / safe), np.where(small, taylor_c, (1 - np.cos(safe)) / safe)


def exact_step(lib: ModuleType, xi: Any, u: Any, ell: Any, dt: Any) -> Any:
    """The unicycle's exact motion over ``dt`` with ``u`` held (zero-order hold), in closed form.

    With ``a = omega dt``: the axle midpoint moves by ``v dt R(theta) (sin(a)/a, (1 - cos(a))/a)`` and the
    heading by ``a``; the head point is the new axle midpoint plus ``ell (cos, sin)`` of the new heading.
    """
    th, v, w = xi[2], u[0], u[1]
    a = w * dt
    sa, ca_ = _sinc_terms(lib, a)
    c, s = lib.cos(th), lib.sin(th)
    th1 = th + a
    dx = v * dt * (c * sa - s * ca_) + ell * (lib.cos(th1) - c)
    dy = v * dt * (s * sa + c * ca_) + ell * (lib.sin(th1) - s)
    return _pack(lib, [xi[0] + dx, xi[1] + dy, th1]) if lib is ca else np.array([xi[0] + dx, xi[1] + dy, th1])


#: the prediction / plant models by name (``controller.model``, ``plant.integrator``)
STEPS = {"exact": exact_step, "euler": euler_step}


def model_step(lib: ModuleType, name: str, xi: Any, u: Any, ell: Any, dt: Any) -> Any:
    """One step of the named discretisation (``exact`` or ``euler``)."""
    try:
        fn = STEPS[name]
    except KeyError:
        raise ValueError(f"unknown model {name!r}; expected one of {tuple(STEPS)}") from None
    return fn(lib, xi, u, ell, dt)


def exact_np(xi: np.ndarray, u: np.ndarray, ell: float, dt: float) -> np.ndarray:
    return exact_step(np, np.asarray(xi, float), np.asarray(u, float), ell, dt)


def step_np(name: str, xi: np.ndarray, u: np.ndarray, ell: float, dt: float) -> np.ndarray:
    """One step of the named model in NumPy."""
    return model_step(np, name, np.asarray(xi, float), np.asarray(u, float), ell, dt)


def inputs_from_states(model: str, X: np.ndarray, ell: float, dt: float) -> np.ndarray:
    """The inputs ``(N, 2)`` that move a plan ``X (N+1, 3)`` of the named model (``exact`` or ``euler``).

    ``euler``: ``u = B(theta_k)^-1 (p_k+1 - p_k) / dt`` (det B = ell). ``exact``: omega from the heading change,
    ``omega = (theta_k+1 - theta_k) / dt``; with the input held the head point moves by
    ``dt S(a) R(theta_k) (v, ell omega)``, ``a = omega dt``, ``S(a) = int_0^1 R(a s) ds = sinc(a/2) R(a/2)``, so
    ``v`` is the first component of ``S(a)^-1 R(theta_k)^T (p_k+1 - p_k) / dt`` (``|a| < 2 pi``).
    A plan of the model is reproduced exactly (up to rounding); for other ``X`` the ``v`` of the exact inverse
    is the along-heading part of the displacement and the remaining component is not matched.
    """
    X = np.asarray(X, float)
    if model not in STEPS:
        raise ValueError(f"unknown model {model!r}; expected one of {tuple(STEPS)}")
    th0 = X[:-1, 2]
    dp = (X[1:, :2] - X[:-1, :2]) / dt
    c, s = np.cos(th0), np.sin(th0)
    # body-frame head velocity R(theta_k)^T dp
    bx, by = c * dp[:, 0] + s * dp[:, 1], -s * dp[:, 0] + c * dp[:, 1]
    if model == "euler":
        return np.stack([bx, by / ell], axis=-1)
    w = (X[1:, 2] - th0) / dt
    sa, ca_ = _sinc_terms(np, w * dt)
    # S(a) = [[sa, -ca], [ca, sa]] with det sa^2 + ca^2; first row of S^-1 is (sa, ca) / det
    v = (sa * bx + ca_ * by) / (sa * sa + ca_ * ca_)
    return np.stack([v, w], axis=-1)


def arc_poses(xi: np.ndarray, u: np.ndarray, ell: float, dt: float, fractions: np.ndarray) -> np.ndarray:
    """Exact poses ``(len(fractions), 3)`` at times ``f dt`` into a step from ``xi`` with ``u`` held."""
    f = np.asarray(fractions, float)
    xi = np.asarray(xi, float)
    u = np.asarray(u, float)
    th, v, w = xi[2], u[0], u[1]
    a = w * dt * f
    sa, ca_ = _sinc_terms(np, a)
    c, s = np.cos(th), np.sin(th)
    th1 = th + a
    x = xi[0] + v * dt * f * (c * sa - s * ca_) + ell * (np.cos(th1) - c)
    y = xi[1] + v * dt * f * (s * sa + c * ca_) + ell * (np.sin(th1) - s)
    return np.stack([x, y, th1], axis=-1)


def body_point_speed(v_max: float, omega_max: float, ell: float, rho: float) -> float:
    """Largest speed of any body point within ``rho`` of the head point: ``s_bar + rho omega_max``."""
    return speed_bound(v_max, omega_max, ell) + rho * omega_max


def rhs_np(xi: np.ndarray, u: np.ndarray, ell: float) -> np.ndarray:
    return rhs(np, np.asarray(xi, float), np.asarray(u, float), ell)


def euler_np(xi: np.ndarray, u: np.ndarray, ell: float, dt: float) -> np.ndarray:
    return euler_step(np, np.asarray(xi, float), np.asarray(u, float), ell, dt)


def rk4_np(xi: np.ndarray, u: np.ndarray, ell: float, dt: float, substeps: int = 8) -> np.ndarray:
    return rk4_step(np, np.asarray(xi, float), np.asarray(u, float), ell, dt, substeps)


def rollout_np(xi0: np.ndarray, U: np.ndarray, ell: float, dt: float) -> np.ndarray:
    """States ``(len(U)+1, 3)`` of the Euler model under inputs ``U`` ``(n, 2)`` from ``xi0``."""
    X = np.empty((len(U) + 1, 3))
    X[0] = xi0
    for k, u in enumerate(U):
        X[k + 1] = euler_np(X[k], u, ell, dt)
    return X


def casadi_step(ell: float | None = None, dt: float | None = None) -> ca.Function:
    """CasADi function ``F(xi, u, ell, dt) -> xi+`` of the Euler model."""
    xi, u = ca.SX.sym("xi", 3), ca.SX.sym("u", 2)
    l_, d_ = ca.SX.sym("ell"), ca.SX.sym("dt")
    return ca.Function("euler", [xi, u, l_, d_], [euler_step(ca, xi, u, l_, d_)], ["xi", "u", "ell", "dt"], ["xi_next"])


def axle_midpoint(xi: np.ndarray, ell: float) -> np.ndarray:
    """Axle midpoint ``c = p - ell (cos, sin)`` of a state or an array of states ``(..., 3)``."""
    xi = np.asarray(xi, float)
    return xi[..., :2] - ell * np.stack([np.cos(xi[..., 2]), np.sin(xi[..., 2])], axis=-1)


def input_to_head_velocity(theta: float, u: np.ndarray, ell: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -ell * s], [s, ell * c]]) @ np.asarray(u, float)


def head_velocity_to_input(theta: float, pdot: np.ndarray, ell: float) -> np.ndarray:
    """``B(theta)^-1 pdot``: the input that moves the head point with velocity ``pdot`` (det B = ell)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, s], [-s / ell, c / ell]]) @ np.asarray(pdot, float)


def speed_bound(v_max: float, omega_max: float, ell: float) -> float:
    """``s_bar = max_{u in U} sqrt(v^2 + ell^2 omega^2)``: the largest head-point speed."""
    return float(np.hypot(v_max, ell * omega_max))


def euler_mismatch_bound(v_max: float, omega_max: float, ell: float, dt: float) -> float:
    """Bound on ``||p_exact(dt) - p_euler(dt)||`` over one step under zero-order hold.

    The heading is integrated exactly by both; the head-point velocity ``R(theta(s)) (v, ell w)`` rotates by
    at most ``|w| s`` within the step, so the position gap is at most ``omega_max * s_bar * dt^2 / 2``.
    """
    return float(omega_max * speed_bound(v_max, omega_max, ell) * dt * dt / 2.0)
