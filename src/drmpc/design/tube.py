"""Disturbance set, error tube, disc margins and announced neighbour sets (docs/formulation.md §3–§4).

Margins are DISC margins: a body is never grown; the true body lies in E(xi(k)) + B(m(k)) (Minkowski sum with
a disc), and every margin goes on the right-hand side of a distance row, because
dist(A + B(r1), C + B(r2)) = max(0, dist(A, C) - r1 - r2). Everything here is plain numpy: the tube and the
margins are computed once, offline, and enter the compiled problem as numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core import Polytope, stagewise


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


def intersample_margin(
    dt: float, s_bar: float, rho: float, omega_max: float, gamma_p: float = 0.0, gamma_theta: float = 0.0
) -> float:
    """sigma = (dt (s_bar + rho omega_max) + gamma_p + rho gamma_theta) / 2 (docs/formulation.md §5).

    Every body point moves at most s_bar + rho omega_max per second along the exact arc, plus the step's
    disturbance spread over the step; a distance that is >= D + L dt / 2 at both ends of a step is >= D in
    between, so sigma added to every margin of a body makes the sampled rows hold along the whole motion.
    """
    return float((dt * (s_bar + rho * omega_max) + gamma_p + rho * gamma_theta) / 2.0)


def body_margins(tube: Tube, rho: float, sigma: float = 0.0) -> np.ndarray:
    """m(k) = r_p(k) + rho r_theta(k) + sigma: the disc around the planned body that holds the true body
    (Assumption 3; ``sigma`` the inter-sample margin, m(0) = sigma)."""
    return tube.r_p + rho * tube.r_theta + float(sigma)


def compatibility_body_bound(eps_p: object, eps_theta: object, rho: float) -> float | np.ndarray:
    """e = eps_p + rho eps_theta: how far a compatible body deviates from the assumed one (stage-wise when
    the bounds are arrays; a float for scalars)."""
    e = np.asarray(eps_p, float) + rho * np.asarray(eps_theta, float)
    return float(e) if e.ndim == 0 else e


def neighbour_margins(m: np.ndarray, e: object) -> np.ndarray:
    """Announced disc margins s(0) = m(0), s(k) = m(1) + sum_{l=1..k} e(l), k = 1..N.

    ``e`` is one value per stage (index 0 unused) or a scalar (the same at every stage k >= 1). With disc
    growth they nest exactly: s(k+1) = s(k) + e(k+1), so Q_j(k|t+1) lies in Q_j(k+1|t) (docs/theory.md).
    """
    m = np.asarray(m, float)
    N = len(m) - 1
    ek = stagewise(e, N)
    s = np.empty(N + 1)
    s[0] = m[0]
    if N >= 1:
        s[1:] = m[1] + np.cumsum(ek[1:])
    return s


def neighbour_halfspaces(
    G: np.ndarray, g: np.ndarray, states: np.ndarray, s: np.ndarray, n_faces: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """World-frame H-representations of the bodies at ``states``, each face shifted by ``s(k)``.

    {y : G R(theta_k)^T (y - p_k) <= g + s(k) 1}; with disc growth the announced polygon is the UN-GROWN body
    (``s = 0``) and the margin goes on the right-hand side of the row. Returns ``A (K, F, 2)`` and ``b (K, F)``;
    rows beyond the body's own faces (up to ``n_faces``) are the trivially satisfied ``0 y <= 1``.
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


def disc_radius(body: Polytope, margin: float) -> float:
    """max ||y|| over the body grown by the disc B(``margin``): rho + margin."""
    return float(body.radius() + max(float(margin), 0.0))


def grown_radius(body: Polytope, margin: float) -> float:
    """max ||y|| over the body grown face-wise by ``margin`` (H-rep growth: corners move by
    margin / sin(angle/2)); the face-wise sets do not nest (docs/theory.md), kept for comparisons."""
    return body.grow(margin).radius() if margin > 0 else body.radius()


def grown_radii(body: Polytope, margins: np.ndarray) -> np.ndarray:
    """max ||y|| over the body grown face-wise by each margin (vertex v moves by m (n1 + n2)/(1 + n1.n2))."""
    V, A = body.vertices, body.A
    n_prev, n_next = np.roll(A, 1, axis=0), A  # vertex i lies between edge i-1 and edge i
    c = (n_prev + n_next) / (1.0 + np.einsum("ij,ij->i", n_prev, n_next))[:, None]
    m = np.asarray(margins, float)
    pts = V[None, :, :] + m[:, None, None] * c[None, :, :]
    return np.max(np.linalg.norm(pts, axis=2), axis=1)
