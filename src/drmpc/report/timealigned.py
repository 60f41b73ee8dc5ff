"""Safety on states aligned by wall-clock time, not by step index: the distributed runtime's second verdict.

In one process every agent's step t happens at time t dt, so comparing states by step index is comparing them
at the same time. In a distributed run it is not: an agent whose process hung, or that overran, records its
step k late, when the others are at later steps. Each agent's records carry the wall-clock time of their state
(``meta["network"]["times"][id]``: seconds after the run's start, one per state 0..T, ``None`` where no record
came); this module compares every pair of robots where they were *at the same wall-clock time*.

Time law (docs/formulation.md §4.4, "Time-aligned safety"): agent i is at its recorded state x_i(k) at its
recorded time tau_i(k), and between tau_i(k) and tau_i(k+1) it moves along the motion of its step k (the model
of :mod:`drmpc.report.intersample`: the exact arc of its input plus the blend of the disturbance) with the
fraction f = (tau - tau_i(k)) / (tau_i(k+1) - tau_i(k)); before its first time it is at x_i(0), after its last
at x_i(T) (a robot held by the recorder does not move). A missing time is taken one period (or dt) after the
previous one.

The check samples the union of every agent's instants tau_i(k) + j/n (tau_i(k+1) - tau_i(k)), j = 0..n-1 (so
no sampling interval crosses any agent's step boundary) and takes the exact signed distance of every pair of
bodies there that their bounding discs (radius rho about the head point) do not already keep more than
:data:`FAR` apart (the disc bound then stands in for the distance, a lower bound). Between two consecutive
samples a and b every body point of i moves at most L_i(k) dt (f_b - f_a) (:func:`drmpc.report.intersample.
body_speeds`), so a pair's distance stays above (d_a + d_b - M_i - M_j) / 2: ``lower_bound`` is the smallest
of these over the run (a certified bound on the time-aligned distance at every instant), ``bound`` the largest
dip (M_i + M_j) / 2 the sampling may miss. The verdict, like the intersample one, is on the sampled distances:
a collision (distance <= 0) or a distance below d_min at a sample is a real break.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..core import arc_poses
from .batch import batch_signed_distance, pad_polygons, place_polygons
from .intersample import blends, body_speeds

if TYPE_CHECKING:
    from ..log import RunLog

#: sub-samples per agent step (the union over the agents is sampled)
SUBSTEPS = 8
#: pairs whose bounding discs are farther apart than d_min + FAR [m] are not measured exactly
FAR = 0.5


def wall_times(log: RunLog) -> np.ndarray | None:
    """``(A, T+1)`` the recorded wall-clock time of every state (seconds after the run's start), gaps filled one
    period (or dt) after the previous time; None when the log has no times (not a distributed run)."""
    net = log.meta.get("network") if isinstance(log.meta, dict) else None
    times = net.get("times") if isinstance(net, dict) else None
    if not isinstance(times, dict):
        return None
    ids = list(log.scenario.agent_ids)
    T1 = int(np.asarray(log.states).shape[1])
    period = getattr(log.scenario.network, "period", None)
    h = float(period) if period else float(log.dt)
    out = np.empty((len(ids), T1))
    for i, aid in enumerate(ids):
        raw = list(times.get(aid) or [])[:T1]
        raw += [None] * (T1 - len(raw))
        first = next((v for v in raw if v is not None), 0.0)
        prev = float(first) - h
        for k, v in enumerate(raw):
            prev = float(v) if v is not None and float(v) >= prev else prev + h
            out[i, k] = prev
    return out


def _poses(X: np.ndarray, U: np.ndarray, blend: np.ndarray, ell: np.ndarray, dt: float, k: np.ndarray, f: np.ndarray):
    """Poses ``(G, 3)`` of one agent at steps ``k`` and fractions ``f`` (the intersample motion model)."""
    out = arc_poses(X[k].T, U[k].T, ell, dt, f)
    out = out + f[:, None] * blend[k]
    out[f == 0.0] = X[k[f == 0.0]]
    out[f == 1.0] = X[k[f == 1.0] + 1]
    return out


def _exact(local: np.ndarray, P: np.ndarray, i: int, j: int, idx: np.ndarray) -> np.ndarray:
    """Exact signed distances of bodies i and j at the samples ``idx``."""
    return batch_signed_distance(place_polygons(local[i], P[i, idx]), place_polygons(local[j], P[j, idx]))


def time_aligned(log: RunLog, *, substeps: int = SUBSTEPS, distance_tol: float = 1e-9) -> dict[str, Any]:
    """The time-aligned check of a distributed run (module docstring): ``{"checked": False, "reason"}`` without
    recorded times, else ``{"checked": True, "verdict": "safe"|"unsafe", "min_distance", "at": {time, agents,
    steps}, "lower_bound", "bound", "collisions", "d_min_violations", "samples", "first": {...} or None,
    "max_skew_s"}`` (distances in m, times in s after the start; counts are of (sample, pair))."""
    tau = wall_times(log)
    if tau is None:
        return {"checked": False, "reason": "no wall-clock times in the log (not a distributed run)"}
    sc = log.scenario
    ids = list(sc.agent_ids)
    A = len(ids)
    X = np.asarray(log.states, float)
    U = np.nan_to_num(np.asarray(log.inputs, float))
    T = U.shape[1]
    dmin = float(sc.controller.d_min)
    if A < 2 or T == 0:
        return {"checked": True, "verdict": "safe", "min_distance": None, "lower_bound": None, "bound": 0.0,
                "collisions": 0, "d_min_violations": 0, "samples": 0, "first": None, "max_skew_s": 0.0}  # fmt: skip
    dt = float(log.dt)
    blend = np.nan_to_num(blends(log))
    L = np.nan_to_num(body_speeds(log, blend), nan=0.0)
    ell = np.array([a.robot.offset for a in sc.agents], float)
    rho = np.array([a.body.radius() for a in sc.agents], float)
    local = pad_polygons([a.body.vertices for a in sc.agents])
    frac = np.arange(substeps) / substeps
    grid = [tau[i, -1:] for i in range(A)]
    for i in range(A):
        span = np.diff(tau[i])
        grid.append((tau[i, :-1, None] + frac[None, :] * span[:, None]).ravel())
    g = np.unique(np.concatenate(grid))
    G = g.size
    K = np.empty((A, G), int)
    F = np.empty((A, G))
    P = np.empty((A, G, 3))
    for i in range(A):
        k = np.clip(np.searchsorted(tau[i], g, side="right") - 1, 0, T - 1)
        span = tau[i, k + 1] - tau[i, k]
        f = np.clip(np.where(span > 0, (g - tau[i, k]) / np.where(span > 0, span, 1.0), 1.0), 0.0, 1.0)
        f[g >= tau[i, -1]] = 1.0
        K[i], F[i] = k, f
        P[i] = _poses(X[i], U[i], blend[i], np.full(G, ell[i]), dt, k, f)
    # the motion of agent i between consecutive samples, within the step of the earlier one
    M = np.zeros((A, max(G - 1, 0)))
    for i in range(A):
        k = K[i, :-1]
        span = tau[i, k + 1] - tau[i, k]
        fb = np.clip(np.where(span > 0, (g[1:] - tau[i, k]) / np.where(span > 0, span, 1.0), 1.0), 0.0, 1.0)
        fb[g[1:] >= tau[i, -1]] = 1.0
        M[i] = L[i, k] * dt * np.maximum(fb - F[i, :-1], 0.0)
    best = {"d": np.inf, "lb": np.inf, "bound": 0.0, "coll": 0, "viol": 0, "first": None, "at": None}
    for i in range(A):
        for j in range(i + 1, A):
            disc = np.hypot(P[i, :, 0] - P[j, :, 0], P[i, :, 1] - P[j, :, 1]) - rho[i] - rho[j]
            d = disc.copy()
            near = np.flatnonzero(disc <= dmin + FAR)
            done = np.zeros(G, bool)
            if near.size:
                d[near] = _exact(local, P, i, j, near)
                done[near] = True
            # the smallest distance is exact: far samples whose disc bound is below it are measured too
            while True:
                cand = np.flatnonzero(~done & (disc < (d[done].min() if done.any() else np.inf)))
                if not cand.size:
                    break
                cand = cand[np.argsort(disc[cand])[:32]]
                d[cand] = _exact(local, P, i, j, cand)
                done[cand] = True
            if G > 1:
                dip = (M[i] + M[j]) / 2.0
                lb = np.minimum(np.minimum(d[:-1], d[1:]), (d[:-1] + d[1:]) / 2.0 - dip)
                best["lb"] = min(best["lb"], float(lb.min()))
                close = np.minimum(d[:-1], d[1:]) <= dmin + FAR
                if close.any():
                    best["bound"] = max(best["bound"], float(dip[close].max()))
            coll = d[near] <= 0.0
            viol = d[near] < dmin - distance_tol
            best["coll"] += int(coll.sum())
            best["viol"] += int(viol.sum())
            n = int(np.argmin(d))
            if d[n] < best["d"]:
                best["d"] = float(d[n])
                best["at"] = {"time": float(g[n]), "agents": [ids[i], ids[j]], "steps": [int(K[i, n]), int(K[j, n])]}
            if viol.any():
                m = int(near[np.flatnonzero(viol)[0]])
                cand = {
                    "time": float(g[m]),
                    "agents": [ids[i], ids[j]],
                    "steps": [int(K[i, m]), int(K[j, m])],
                    "distance": float(d[m]),
                    "metric": "collision" if d[m] <= 0.0 else "d_min",
                }
                if best["first"] is None or cand["time"] < best["first"]["time"]:
                    best["first"] = cand
    # how far apart in wall-clock time the agents recorded the same step (the step index's blind spot)
    skew = float(np.max(tau.max(axis=0) - tau.min(axis=0)))
    return {
        "checked": True,
        "verdict": "unsafe" if best["coll"] or best["viol"] else "safe",
        "min_distance": best["d"],
        "at": best["at"],
        "lower_bound": best["lb"] if np.isfinite(best["lb"]) else None,
        "bound": best["bound"],
        "collisions": best["coll"],
        "d_min_violations": best["viol"],
        "samples": int(G),
        "first": best["first"],
        "max_skew_s": skew,
    }
