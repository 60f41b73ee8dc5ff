"""Disturbance set, error tube, constraint tightening and announced neighbour sets (FORMULATION §3–§4).

Everything here is plain numpy: the tube and margins are computed once, offline, and enter the compiled
problem as numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import Polytope, closest_points

__all__ = [
    "Tube",
    "tube_radii",
    "body_margins",
    "neighbour_margins",
    "compatibility_body_bound",
    "neighbour_halfspaces",
    "grown_radius",
    "grown_radii",
    "sample_disturbance",
    "adversarial_disturbance",
    "DRAWS",
]

DRAWS = ("uniform", "bound", "adversarial")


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


def sample_disturbance(
    rng: np.random.Generator, gamma_p: float, gamma_theta: float, draw: str = "uniform"
) -> np.ndarray:
    """One draw w = (w_px, w_py, w_theta) from W = {||w_p|| <= g_p, |w_theta| <= g_theta}.

    ``uniform``: uniform in the disc and in the interval. ``bound``: ||w_p|| = g_p (uniform direction) and
    |w_theta| = g_theta (random sign): always on the boundary of W.
    """
    u = rng.random(3)
    ang = 2.0 * np.pi * u[0]
    if draw == "uniform":
        r = gamma_p * np.sqrt(u[1])
        wt = gamma_theta * (2.0 * u[2] - 1.0)
    elif draw == "bound":
        r = gamma_p
        wt = gamma_theta * (1.0 if u[2] < 0.5 else -1.0)
    elif draw == "adversarial":
        raise ValueError(
            "the adversarial draw depends on every robot's state; use Plant.step_all or adversarial_disturbance"
        )
    else:
        raise ValueError(f"unknown disturbance draw {draw!r}; expected one of {DRAWS}")
    return np.array([r * np.cos(ang), r * np.sin(ang), wt])


def grown_radii(body: Polytope, margins: np.ndarray) -> np.ndarray:
    """max ||y|| over the body grown face-wise by each margin (vertex v moves by m (n1 + n2)/(1 + n1.n2))."""
    V, A = body.vertices, body.A
    n_prev, n_next = np.roll(A, 1, axis=0), A  # vertex i lies between edge i-1 and edge i
    c = (n_prev + n_next) / (1.0 + np.einsum("ij,ij->i", n_prev, n_next))[:, None]
    m = np.asarray(margins, float)
    pts = V[None, :, :] + m[:, None, None] * c[None, :, :]
    return np.max(np.linalg.norm(pts, axis=2), axis=1)


def adversarial_disturbance(
    i: int,
    poses: np.ndarray,
    bodies: list[Polytope],
    obstacles: list[Polytope],
    workspace: tuple[float, float, float, float],
    d_min: float,
    gamma_p: float,
    gamma_theta: float,
    rng: np.random.Generator,
    jitter: float = 0.0,
) -> tuple[np.ndarray, dict[str, object]]:
    """The worst-direction draw on the boundary of W for robot ``i`` (``plant.draw: adversarial``).

    ``poses (A, 3)`` are the poses the robots would reach without disturbance (the nominal step), ``bodies``
    the robot-frame body polygons. The *threat* is whichever constraint has the least slack at those poses:
    an obstacle or another robot's body (slack: exact distance between the polygons minus ``d_min``) or a
    workspace wall (slack: distance of the head point to it, the state constraint). Then

    * ``w_p = gamma_p R(psi) n`` with ``n`` the unit vector from the robot's closest point to the threat's
      closest point (for a wall: its outward normal), turned by ``psi`` uniform in ``[-jitter, jitter]``
      [rad] from the robot's own stream (``jitter = 0``: exactly toward the threat, deterministic);
    * ``w_theta = +-gamma_theta`` with the sign that turns the robot's closest point toward the threat
      (rotation about the head point: sign of ``(c - p) x n``); when that point does not move under rotation
      (a wall, or a closest point on the head point) the sign is drawn from the stream.

    The stream advances by the same three uniforms per call as :func:`sample_disturbance`. Returns ``w`` and
    a small record ``{"threat", "slack"}`` for diagnostics.
    """
    u = rng.random(3)
    poses = np.asarray(poses, float)
    p = poses[i, :2]
    me = bodies[i].transform(p, poses[i, 2])
    best: tuple[float, np.ndarray, np.ndarray | None, str] = (np.inf, np.array([1.0, 0.0]), None, "none")
    for m, O in enumerate(obstacles):
        dist, cb, co = closest_points(me, O)
        if dist - d_min < best[0]:
            best = (dist - d_min, co - cb, cb, f"obstacle {m}")
    for j, Bj in enumerate(bodies):
        if j == i:
            continue
        dist, cb, co = closest_points(me, Bj.transform(poses[j, :2], poses[j, 2]))
        if dist - d_min < best[0]:
            best = (dist - d_min, co - cb, cb, f"agent {j}")
    x0, x1, y0, y1 = workspace
    for slack, normal, name in (
        (p[0] - x0, (-1.0, 0.0), "wall x-"),
        (x1 - p[0], (1.0, 0.0), "wall x+"),
        (p[1] - y0, (0.0, -1.0), "wall y-"),
        (y1 - p[1], (0.0, 1.0), "wall y+"),
    ):
        if slack < best[0]:
            best = (float(slack), np.array(normal), None, name)
    slack, direction, cb, name = best
    norm = float(np.hypot(direction[0], direction[1]))
    n = direction / norm if norm > 1e-15 else np.array([1.0, 0.0])
    psi = jitter * (2.0 * u[0] - 1.0)
    c, s = np.cos(psi), np.sin(psi)
    wp = gamma_p * np.array([c * n[0] - s * n[1], s * n[0] + c * n[1]])
    torque = 0.0 if cb is None else float((cb[0] - p[0]) * n[1] - (cb[1] - p[1]) * n[0])
    if abs(torque) > 1e-12:
        sign = 1.0 if torque > 0 else -1.0
    else:
        sign = 1.0 if u[2] < 0.5 else -1.0
    return np.array([wp[0], wp[1], sign * gamma_theta]), {"threat": name, "slack": float(slack)}
