"""Disturbance set, error tube, constraint tightening and announced neighbour sets (docs/formulation.md §3–§4).

Everything here is plain numpy: the tube and margins are computed once, offline, and enter the compiled
problem as numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core import Polytope


@dataclass(frozen=True)
class Tube:
    """Error tube radii after k = 0..N open-loop steps: position ``r_p`` and heading ``r_theta``.

    ``d_p(k) = r_p(k+1) - r_p(k)`` and ``d_theta(k)`` bound how far the shifted candidate at t+1 deviates from
    the assumed trajectory at step k (the disturbance of one step propagated k steps).
    """

    r_p: np.ndarray
    r_theta: np.ndarray
    kind: str

    @property
    def N(self) -> int:
        return len(self.r_p) - 1

    @property
    def d_p(self) -> np.ndarray:
        return np.diff(self.r_p)

    @property
    def d_theta(self) -> np.ndarray:
        return np.diff(self.r_theta)


def tube_radii(
    N: int, gamma_p: float, gamma_theta: float, dt: float, s_bar: float, kind: str = "componentwise"
) -> Tube:
    """Tube radii for k = 0..N.

    ``componentwise`` (default): r_theta(k) = k g_theta, r_p(k) = k g_p + dt s_bar g_theta k(k-1)/2, from
    e_theta+ <= e_theta + g_theta and e_p+ <= e_p + dt s_bar e_theta + g_p.
    ``lipschitz``: the generic bound on e_p + e_theta with L = 1 + dt s_bar: (g_p + g_theta)(L^k - 1)/(L - 1),
    used for both components (valid, far more conservative).
    """
    k = np.arange(N + 1, dtype=float)
    if kind == "componentwise":
        r_th = k * gamma_theta
        r_p = k * gamma_p + dt * s_bar * gamma_theta * k * (k - 1) / 2.0
    elif kind == "lipschitz":
        L = 1.0 + dt * s_bar
        r = (gamma_p + gamma_theta) * (L**k - 1.0) / (L - 1.0) if L != 1.0 else (gamma_p + gamma_theta) * k
        r_p, r_th = r, r.copy()
    elif kind == "none":
        r_p, r_th = np.zeros(N + 1), np.zeros(N + 1)
    else:
        raise ValueError(f"unknown tube kind {kind!r}; expected 'componentwise' or 'lipschitz'")
    return Tube(r_p=r_p, r_theta=r_th, kind=kind)


def body_margins(tube: Tube, rho: float) -> np.ndarray:
    """m(k) = r_p(k) + rho r_theta(k): every body point moves at most this far (Assumption 3)."""
    return tube.r_p + rho * tube.r_theta


def compatibility_body_bound(eps_p: float, eps_theta: float, rho: float) -> float:
    """e = eps_p + rho eps_theta: how far a compatible body deviates from the assumed one."""
    return float(eps_p + rho * eps_theta)


def neighbour_margins(m: np.ndarray, e: float) -> np.ndarray:
    """Announced margins s(k) = m(k) + k e, k = 0..N (nest from one step to the next: s(k) + e <= s(k+1))."""
    k = np.arange(len(m), dtype=float)
    return np.asarray(m, float) + k * e


def neighbour_halfspaces(
    G: np.ndarray, g: np.ndarray, states: np.ndarray, s: np.ndarray, n_faces: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """World-frame H-representations of the announced sets Q_j(k) for every row of ``states``.

    Q(k) = {y : G R(theta_k)^T (y - p_k) <= g + s(k) 1}. Returns ``A (K, F, 2)`` and ``b (K, F)``; rows beyond
    the body's own faces (up to ``n_faces``) are the trivially satisfied ``0 y <= 1``.
    """
    states = np.asarray(states, float)
    K, nf = states.shape[0], G.shape[0]
    F = nf if n_faces is None else n_faces
    A = np.zeros((K, F, 2))
    b = np.ones((K, F))
    c, sn = np.cos(states[:, 2]), np.sin(states[:, 2])
    # G R^T: R^T = [[c, s], [-s, c]] -> (G R^T)[:, 0] = G0 c - G1 s, (G R^T)[:, 1] = G0 s + G1 c
    A[:, :nf, 0] = G[None, :, 0] * c[:, None] - G[None, :, 1] * sn[:, None]
    A[:, :nf, 1] = G[None, :, 0] * sn[:, None] + G[None, :, 1] * c[:, None]
    b[:, :nf] = g[None, :] + np.asarray(s, float)[:, None] + np.einsum("kfj,kj->kf", A[:, :nf], states[:, :2])
    return A, b


def grown_radius(body: Polytope, margin: float) -> float:
    """max ||y|| over the body grown by ``margin`` (H-rep growth: corners move by margin / sin(angle/2))."""
    return body.grow(margin).radius() if margin > 0 else body.radius()


def grown_radii(body: Polytope, margins: np.ndarray) -> np.ndarray:
    """max ||y|| over the body grown face-wise by each margin (vertex v moves by m (n1 + n2)/(1 + n1.n2))."""
    V, A = body.vertices, body.A
    n_prev, n_next = np.roll(A, 1, axis=0), A  # vertex i lies between edge i-1 and edge i
    c = (n_prev + n_next) / (1.0 + np.einsum("ij,ij->i", n_prev, n_next))[:, None]
    m = np.asarray(margins, float)
    pts = V[None, :, :] + m[:, None, None] * c[None, :, :]
    return np.max(np.linalg.norm(pts, axis=2), axis=1)
