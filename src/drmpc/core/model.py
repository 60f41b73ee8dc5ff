"""Head-point unicycle model (docs/formulation.md §1), one definition for numpy and CasADi.

State ``xi = (p_x, p_y, theta)`` (head point and heading), input ``u = (v, omega)``.
The head point sits at distance ``ell`` ahead of the axle midpoint, so

    p' = B(theta) u,   theta' = omega,   B(theta) = [[cos, -ell sin], [sin, ell cos]].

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
