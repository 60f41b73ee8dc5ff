"""Initial guesses for the initial plan: collision-aware paths, so the NLP does not start inside obstacles.

The dual (OBCA) constraints give no gradient that pushes two overlapping bodies apart, so a local solver
started from a straight line through an obstacle can stall. The initial plan therefore starts from guesses
that already avoid the obstacles (shortest paths in the visibility graph of the inflated obstacles) and, in
priority order, the plans of earlier agents (detours to either side and delayed starts, screened with
bounding discs). Guesses only need to be good, not feasible: the NLP does the rest.
"""

from __future__ import annotations

import numpy as np

from ..core import Polytope, closest_points, point_polygon_distance, stagewise, step_np
from ..design import AgentParams
from .roadmap import shortest_path


def visibility_path(
    start: np.ndarray,
    goal: np.ndarray,
    obstacles: list[Polytope],
    inflate: float,
    workspace: tuple[float, float, float, float] | None = None,
) -> np.ndarray:
    """Shortest path from start to goal around the obstacles grown by ``inflate`` (waypoints ``(n, 2)``), on
    the roadmap of :func:`drmpc.agents.roadmap.shortest_path` (face-wise growth here: a guess, not a route).

    Obstacles whose grown polygon contains the start or the goal are grown less for that reason (so a robot
    parked close to an obstacle still gets a path). Falls back to the straight segment when no path exists.
    """
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    polys = []
    for O in obstacles:
        r = inflate
        for _ in range(6):
            G = O.grow(r) if r > 0 else O
            if not (G.contains(start) or G.contains(goal)):
                break
            r *= 0.5
        else:
            G = O
        polys.append(G)
    path, _ = shortest_path(start, goal, polys, workspace, clip=False, nudge=1e-6)
    return np.vstack([start, goal]) if path is None else path


def _resample(path: np.ndarray, n: int) -> np.ndarray:
    """n + 1 points equally spaced along a polyline (first and last are its ends)."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] < 1e-12:
        return np.repeat(path[:1], n + 1, axis=0)
    t = np.linspace(0.0, s[-1], n + 1)
    return np.column_stack([np.interp(t, s, path[:, 0]), np.interp(t, s, path[:, 1])])


def track_path(
    p: AgentParams, path: np.ndarray, N: int, dt: float, delay: int = 0, arrive: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Roll out the agent's prediction model (``p.model``; Euler for params without one) tracking ``path``
    with saturated feedback linearisation of the head point.

    The robot waits ``delay`` steps, then follows equally spaced targets to reach the path's end at step
    ``arrive`` (default N - 1). Returns states ``(N+1, 3)`` and inputs ``(N, 2)`` inside the input box.
    """
    arrive = N - 1 if arrive is None else arrive
    moving = max(arrive - delay, 1)
    targets = _resample(path, moving)
    X = np.empty((N + 1, 3))
    U = np.empty((N, 2))
    X[0] = p.start
    model = p.model
    for k in range(N):
        j = min(max(k + 1 - delay, 0), moving)
        tgt = targets[j]
        c, s = np.cos(X[k, 2]), np.sin(X[k, 2])
        e = (tgt - X[k, :2]) / dt
        u = np.array([c * e[0] + s * e[1], (-s * e[0] + c * e[1]) / p.ell])
        U[k] = np.clip(u, [-p.v_max, -p.omega_max], [p.v_max, p.omega_max])
        X[k + 1] = step_np(model, X[k], U[k], p.ell, dt)
    return X, U


def candidate_guesses(
    p: AgentParams,
    obstacles: list[Polytope],
    N: int,
    dt: float,
    workspace: tuple[float, float, float, float],
) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """(preference, X, U) candidates: the shortest path and side detours, each with a few delays."""
    inflate = p.rho + float(p.m[-1]) + 0.1
    base = visibility_path(p.start[:2], p.goal, obstacles, inflate, workspace)
    diff = p.goal - p.start[:2]
    L = float(np.linalg.norm(diff))
    nrm = np.array([-diff[1], diff[0]]) / max(L, 1e-12)
    paths = [(0.0, base)]
    mid = (p.start[:2] + p.goal) / 2
    for w in (0.6, -0.6, 1.2, -1.2, 1.8, -1.8):
        way = mid + w * nrm
        a = visibility_path(p.start[:2], way, obstacles, inflate, workspace)
        b = visibility_path(way, p.goal, obstacles, inflate, workspace)
        paths.append((abs(w), np.vstack([a, b[1:]])))
    out = []
    for pref, path in paths:
        length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
        for delay in range(0, N // 2 + 1):
            if length > 0.95 * p.v_max * (N - 1 - delay) * dt and delay > 0:
                break
            X, U = track_path(p, path, N, dt, delay)
            out.append((pref + 0.3 * delay + 0.05 * length, X, U))
    out.sort(key=lambda c: c[0])
    return out


def ranked_guesses(
    p: AgentParams,
    others: list[tuple[AgentParams, np.ndarray]],
    obstacles: list[Polytope],
    N: int,
    dt: float,
    workspace: tuple[float, float, float, float],
    d_min: float,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Candidates ranked: those whose bounding discs keep clear of ``others`` (params, planned states) and of
    the obstacles, in order of preference, then the others by decreasing clearance.

    Disc growth: agent i's body at stage k lies in the disc rho_i + m_i(k) about its head point, an announced
    set of q in the disc rho_q + s_q(k)."""
    R_m = p.body.radius() + stagewise(p.m, N)
    other_R = [q.body.radius() + stagewise(q.s, N) for q, _ in others]
    clear_ones, rest = [], []
    for _, X, U in candidate_guesses(p, obstacles, N, dt, workspace):
        clear = np.inf
        for O in obstacles:
            # conservative: disc around the head point vs the polygon
            dO = min(point_polygon_distance(X[k, :2], O) - R_m[k] for k in range(1, N + 1))
            clear = min(clear, dO - d_min)
        for (_, Xq), Rq in zip(others, other_R, strict=True):
            d = np.linalg.norm(X[1:, :2] - Xq[1:, :2], axis=1) - R_m[1:] - Rq[1:]
            clear = min(clear, float(d.min()) - d_min)
        (clear_ones if clear > 0 else rest).append((clear, X, U))
    rest.sort(key=lambda c: -c[0])
    return [(X, U) for _, X, U in clear_ones + rest]


def _cone_coeffs(normals: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Nonnegative c with normals^T c = u, using the two adjacent normals whose cone contains u."""
    F = normals.shape[0]
    c = np.zeros(F)
    best, best_err = None, np.inf
    for f in range(F):
        g = (f + 1) % F
        M = np.column_stack([normals[f], normals[g]])
        if abs(np.linalg.det(M)) < 1e-12:
            continue
        x = np.linalg.solve(M, u)
        err = -min(x.min(), 0.0)
        if err < best_err:
            best, best_err = (f, g, x), err
            if err == 0.0:
                break
    if best is not None:
        f, g, x = best
        x = np.maximum(x, 0.0)
        c[f] += x[0]
        c[g] += x[1]
    return c


def dual_guess(body: Polytope, pose: np.ndarray, margin: float, other: Polytope, n_faces: int) -> np.ndarray:
    """(lambda, mu) of the dual avoidance rows for a body at ``pose`` (grown by ``margin``; 0 under disc growth,
    where the rows use the un-grown body) and ``other``.

    Built from the separating direction z between the closest points: A^T lambda = z (unit),
    G^T mu = -R^T z. This satisfies the equality and norm rows exactly and, for disjoint polygons, makes the
    distance row equal to the exact distance. ``lambda`` is padded with zeros to ``n_faces``.
    """
    world = (body.grow(margin) if margin > 0 else body).transform(pose[:2], pose[2])
    _, pb, po = closest_points(world, other)
    z = pb - po
    nz = float(np.linalg.norm(z))
    if nz < 1e-12:
        z = world.vertices.mean(axis=0) - other.vertices.mean(axis=0)
        nz = float(np.linalg.norm(z))
        if nz < 1e-12:
            z, nz = np.array([1.0, 0.0]), 1.0
    z = z / nz
    lam = np.zeros(n_faces)
    lam[: other.n_faces] = _cone_coeffs(other.A, z)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    RTz = np.array([c * z[0] + s * z[1], -s * z[0] + c * z[1]])
    mu = _cone_coeffs(body.A, -RTz)
    return np.concatenate([lam, mu])
