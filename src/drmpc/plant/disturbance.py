"""The disturbance draws from W: uniform, on the bound, and adversarial (toward the nearest threat)."""

from __future__ import annotations

import numpy as np

from ..core import Polytope, closest_points
from ..scenario import DRAWS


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
