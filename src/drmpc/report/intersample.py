"""Distances over the continuous motion between the sampling instants: the verdict's check of THEORY §5.

The log holds the states at the sampling instants only. Between x(t) and x(t+1) agent i moves, in this
module's model, along the exact arc of the input it applied, plus a linear blend of whatever the arc does
not explain (the disturbance, or the model mismatch of an euler/rk4/ir-sim plant):

    pose_i(t + f) = arc_i(x(t), u(t), f) + f (x(t+1) - arc_i(x(t), u(t), 1)),   f in [0, 1]

(:func:`drmpc.core.arc_poses`; ``f = 0`` and ``f = 1`` are the recorded states). Each step is sub-sampled at
``f = k / n`` (k = 0..n) and the exact signed distances of :mod:`drmpc.core.geometry` (through the batch
kernel of :mod:`drmpc.report.batch`) are taken there.

What sub-sampling can miss: every body point of i moves at most
``L_i = |(v, ell omega)| + rho_i |omega| + (|blend_p| + rho_i |blend_theta|) / dt`` metres per second during
the step (rho_i the body's radius about the head point, the blend ``x(t+1) - arc(1)`` of that step), and a
signed distance moves at most as fast as the two bodies' points (support functions), so between two
sub-samples ``dt / n`` apart a pair's distance dips at most ``(L_i + L_j) dt / (2 n)`` below the smaller of
them; an agent-obstacle distance at most ``L_i dt / (2 n)``. The default ``n`` of each (step, pair) makes
that bound at most ``max(d_min / 10, 1 mm)`` (capped at :data:`MAX_SUBSTEPS`).

Steps that cannot matter are not sub-sampled: from the sampled distances ``d0, d1`` at the ends of a step
the distance stays above ``(d0 + d1 - L dt) / 2`` throughout; when that is above both the sampled minimum
of its kind (agent pairs, obstacles) and ``d_min + bound``, the step holds neither the minimum nor a
violation (``cull=False`` sub-samples everything).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core import arc_poses, signed_distance
from .batch import batch_signed_distance, pad_polygons, place_polygons

if TYPE_CHECKING:
    from ..log import RunLog

#: the default sub-sampling makes the bound at most max(TARGET_FRACTION * d_min, TARGET_FLOOR) [m]
TARGET_FRACTION = 0.1
TARGET_FLOOR = 1e-3
#: largest number of sub-intervals per step (a larger bound is then stated, not hidden)
MAX_SUBSTEPS = 1000
#: a step's sub-sampled minimum below d_min + bound + EXACT_MARGIN (where the counts look), and the overall
#: minimum, are recomputed with geometry.signed_distance itself (the batch kernel agrees to about 1e-15 m)
EXACT_MARGIN = 1e-9
#: distance evaluations per vectorised batch
_CHUNK = 16384

#: what summary.json says about the check
INTERSAMPLE_MOTION = "exact arc of the applied input plus the linear blend f (x(t+1) - arc(1)), f in [0, 1]"
INTERSAMPLE_BOUND = (
    "between sub-samples a pair's distance can dip at most (L_i + L_j) dt / (2 n) below the sub-sampled "
    "values, an obstacle distance at most L_i dt / (2 n); L_i = |(v, ell omega)| + rho_i |omega| + "
    "(|blend_p| + rho_i |blend_theta|) / dt with the step's input and blend"
)


@dataclass(frozen=True, eq=False)
class ContinuousDistances:
    """Sub-sampled minima over each step's continuous motion, ``T`` steps (motion t -> t+1).

    ``pairs`` ``(T, A, A)``: the smallest sub-sampled signed distance of agents i, j during step t (symmetric;
    ``inf`` on the diagonal and where the step was not sub-sampled); ``pair_fraction``: the ``f`` where it
    occurs (NaN where not sub-sampled); ``pair_substeps``: ``n``; ``pair_bound``: ``(L_i + L_j) dt / (2 n)``,
    what sub-sampling can miss. ``obstacles`` ``(T, A, M)`` and the ``obstacle_*`` arrays likewise, with the
    bound ``L_i dt / (2 n)``. ``speeds`` ``(A, T)``: L_i of each step; ``target``: the bound aimed at.
    """

    pairs: np.ndarray
    pair_fraction: np.ndarray
    pair_substeps: np.ndarray
    pair_bound: np.ndarray
    obstacles: np.ndarray
    obstacle_fraction: np.ndarray
    obstacle_substeps: np.ndarray
    obstacle_bound: np.ndarray
    speeds: np.ndarray
    target: float


def _arcs(X0: np.ndarray, U: np.ndarray, ell: np.ndarray, dt: float, f: np.ndarray) -> np.ndarray:
    """``arc_poses`` row by row: poses ``(m, 3)`` from states ``X0`` ``(m, 3)``, inputs ``(m, 2)``, offsets
    ``(m,)`` at fractions ``(m,)`` (arc_poses is elementwise in its arguments, so the rows pass as arrays)."""
    if len(f) == 0:
        return np.zeros((0, 3))
    return arc_poses(X0.T, U.T, ell, dt, f)


def blends(log: RunLog) -> np.ndarray:
    """``(A, T, 3)``: ``x(t+1) - arc(1)``, what the exact arc of the applied input does not explain."""
    X = np.asarray(log.states, float)
    U = np.asarray(log.inputs, float)
    A, T = U.shape[0], U.shape[1]
    ell = np.array([a.robot.offset for a in log.scenario.agents], float)
    X0 = X[:, :T].reshape(-1, 3)
    ends = _arcs(X0, U.reshape(-1, 2), np.repeat(ell, T), log.dt, np.ones(A * T))
    return X[:, 1 : T + 1] - ends.reshape(A, T, 3)


def body_speeds(log: RunLog, blend: np.ndarray | None = None) -> np.ndarray:
    """``(A, T)``: L_i(t), the largest speed of a body point of agent i during step t (module docstring)."""
    U = np.asarray(log.inputs, float)
    b = blends(log) if blend is None else blend
    ell = np.array([a.robot.offset for a in log.scenario.agents], float)[:, None]
    rho = np.array([a.body.radius() for a in log.scenario.agents], float)[:, None]
    v, w = U[..., 0], U[..., 1]
    arc = np.hypot(v, ell * w) + rho * np.abs(w)
    return arc + (np.hypot(b[..., 0], b[..., 1]) + rho * np.abs(b[..., 2])) / log.dt


def default_target(d_min: float) -> float:
    """The bound the default sub-sampling aims at: ``max(d_min / 10, 1 mm)``."""
    return max(TARGET_FRACTION * float(d_min), TARGET_FLOOR)


def _substeps(speed_sum: np.ndarray, dt: float, target: float, substeps: int | None) -> np.ndarray:
    if substeps is not None:
        return np.full(speed_sum.shape, int(substeps))
    n = np.ceil(speed_sum * dt / (2.0 * target))
    return np.clip(np.nan_to_num(n, nan=MAX_SUBSTEPS, posinf=MAX_SUBSTEPS), 1, MAX_SUBSTEPS).astype(int)


class _Motion:
    """Poses of the agents at any (step, fraction) of the run, and their bodies."""

    def __init__(self, log: RunLog) -> None:
        self.X = np.asarray(log.states, float)
        self.U = np.asarray(log.inputs, float)
        self.dt = log.dt
        self.ell = np.array([a.robot.offset for a in log.scenario.agents], float)
        self.blend = blends(log)
        self.bodies = [a.body for a in log.scenario.agents]
        self.local = pad_polygons([b.vertices for b in self.bodies])

    def poses(self, agent: np.ndarray, step: np.ndarray, f: np.ndarray) -> np.ndarray:
        """``(m, 3)``: pose of ``agent[k]`` at ``(step[k] + f[k]) dt``; exactly the recorded state at f = 0, 1."""
        out = _arcs(self.X[agent, step], self.U[agent, step], self.ell[agent], self.dt, f)
        out += f[:, None] * self.blend[agent, step]
        end = f == 1.0
        out[end] = self.X[agent[end], step[end] + 1]
        start = f == 0.0
        out[start] = self.X[agent[start], step[start]]
        return out

    def body(self, agent: int, pose: np.ndarray) -> np.ndarray:
        return self.bodies[agent].transform(pose[:2], float(pose[2])).vertices


def _minima(
    motion: _Motion,
    steps: np.ndarray,
    agents: np.ndarray,
    others: np.ndarray,
    n: np.ndarray,
    bound: np.ndarray,
    d_min: float,
    obstacles: list[np.ndarray] | None,
) -> tuple[np.ndarray, np.ndarray]:
    """Smallest sub-sampled distance of each candidate (step, agent, other) and its fraction.

    ``others`` are agents (``obstacles`` None) or obstacle indices. The candidates are taken in blocks of
    about :data:`_CHUNK` evaluations; the minima the counts look at, and the overall minimum, are recomputed
    with geometry.signed_distance (see :data:`EXACT_MARGIN`).
    """
    C = len(steps)
    vals = np.full(C, np.inf)
    frac = np.full(C, np.nan)
    if C == 0:
        return vals, frac
    O = None if obstacles is None else pad_polygons(obstacles)  # noqa: E741
    ends = np.cumsum(n + 1)
    lo = 0
    best: tuple[float, int, float, np.ndarray, np.ndarray | None] | None = None  # value, candidate, f, poses
    while lo < C:
        base = ends[lo - 1] if lo else 0
        hi = max(lo + 1, int(np.searchsorted(ends, base + _CHUNK, side="right")))
        cand = np.arange(lo, hi)
        counts = n[cand] + 1
        group = np.repeat(cand, counts)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        k = np.arange(int(counts.sum())) - np.repeat(starts, counts)
        f = k / n[group]
        t, a = steps[group], agents[group]
        P = motion.poses(a, t, f)
        Wp = place_polygons(motion.local[a], P)
        if O is not None:
            Q = None
            v = batch_signed_distance(Wp, O[others[group]])
        else:
            Q = motion.poses(others[group], t, f)
            v = batch_signed_distance(Wp, place_polygons(motion.local[others[group]], Q))
        order = np.lexsort((k, v, group))  # per candidate: smallest value first, earliest fraction on ties
        first = order[np.concatenate([[0], np.flatnonzero(np.diff(group[order])) + 1])]
        near = first[v[first] < d_min + bound[group[first]] + EXACT_MARGIN]  # minima that a count can see
        for e in near:
            v[e] = _exact(motion, int(a[e]), P[e], obstacles, int(others[group[e]]), None if Q is None else Q[e])
        vals[group[first]] = v[first]
        frac[group[first]] = f[first]
        e = int(np.argmin(v))
        if best is None or v[e] < best[0]:
            best = (float(v[e]), int(group[e]), float(f[e]), P[e], None if Q is None else Q[e])
        lo = hi
    # the overall minimum as the geometry module computes it (the batch kernel agrees to ~1e-15 m)
    assert best is not None
    _, c, f_best, p, q = best
    exact = _exact(motion, int(agents[c]), p, obstacles, int(others[c]), q)
    if exact <= vals[c]:
        vals[c], frac[c] = exact, f_best
    return vals, frac


def _exact(
    motion: _Motion,
    agent: int,
    pose: np.ndarray,
    obstacles: list[np.ndarray] | None,
    other: int,
    other_pose: np.ndarray | None,
) -> float:
    """geometry.signed_distance of agent's body at ``pose`` and the other agent's (at ``other_pose``) or the
    obstacle ``other``."""
    theirs = obstacles[other] if obstacles is not None else motion.body(other, other_pose)  # type: ignore[arg-type]
    return float(signed_distance(motion.body(agent, pose), theirs))


def continuous_distances(
    log: RunLog,
    sampled_pairs: np.ndarray,
    sampled_obstacles: np.ndarray,
    *,
    d_min: float,
    substeps: int | None = None,
    target: float | None = None,
    cull: bool = True,
) -> ContinuousDistances:
    """The sub-sampled minima of every step's continuous motion (module docstring).

    ``sampled_pairs`` ``(T+1, A, A)`` and ``sampled_obstacles`` ``(T+1, A, M)`` are the sampled distances of
    :func:`drmpc.report.metrics.pairwise_distances` / :func:`~drmpc.report.metrics.obstacle_distances`
    (they decide which steps need sub-sampling). ``substeps`` fixes ``n`` for every step; by default each
    (step, pair) gets the smallest ``n`` whose bound is at most ``target`` (default :func:`default_target`).
    """
    sc = log.scenario
    A, T, M, dt = sc.n_agents, log.n_steps, len(sc.obstacles), log.dt
    if substeps is not None and (int(substeps) != substeps or substeps < 1):
        raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
    target = default_target(d_min) if target is None else float(target)
    motion = _Motion(log)
    L = body_speeds(log, motion.blend)  # (A, T)
    D = np.asarray(sampled_pairs, float)
    O = np.asarray(sampled_obstacles, float)  # noqa: E741

    pairs = np.full((T, A, A), np.inf)
    pair_f = np.full((T, A, A), np.nan)
    pair_n = np.zeros((T, A, A), dtype=int)
    pair_b = np.zeros((T, A, A))
    if A >= 2 and T > 0:
        ii, jj = np.triu_indices(A, k=1)
        tt = np.repeat(np.arange(T), len(ii))
        ii, jj = np.tile(ii, T), np.tile(jj, T)
        Ls = L[ii, tt] + L[jj, tt]
        n = _substeps(Ls, dt, target, substeps)
        b = Ls * dt / (2.0 * n)
        keep = np.ones(len(tt), dtype=bool)
        if cull:
            lower = (D[tt, ii, jj] + D[tt + 1, ii, jj] - Ls * dt) / 2.0
            keep = lower <= np.maximum(D.min(), d_min + b) + EXACT_MARGIN
        vals, fr = _minima(motion, tt[keep], ii[keep], jj[keep], n[keep], b[keep], d_min, None)
        pairs[tt[keep], ii[keep], jj[keep]] = vals
        pairs[tt[keep], jj[keep], ii[keep]] = vals
        pair_f[tt[keep], ii[keep], jj[keep]] = fr
        pair_f[tt[keep], jj[keep], ii[keep]] = fr
        pair_n[tt, ii, jj] = pair_n[tt, jj, ii] = n
        pair_b[tt, ii, jj] = pair_b[tt, jj, ii] = b

    obst = np.full((T, A, M), np.inf)
    obst_f = np.full((T, A, M), np.nan)
    obst_n = np.zeros((T, A, M), dtype=int)
    obst_b = np.zeros((T, A, M))
    if A and M and T > 0:
        tt, aa, mm = (g.ravel() for g in np.meshgrid(np.arange(T), np.arange(A), np.arange(M), indexing="ij"))
        Li = L[aa, tt]
        n = _substeps(Li, dt, target, substeps)
        b = Li * dt / (2.0 * n)
        keep = np.ones(len(tt), dtype=bool)
        if cull:
            lower = (O[tt, aa, mm] + O[tt + 1, aa, mm] - Li * dt) / 2.0
            keep = lower <= np.maximum(O.min(), d_min + b) + EXACT_MARGIN
        polys = [o.polytope.vertices for o in sc.obstacles]
        vals, fr = _minima(motion, tt[keep], aa[keep], mm[keep], n[keep], b[keep], d_min, polys)
        obst[tt[keep], aa[keep], mm[keep]] = vals
        obst_f[tt[keep], aa[keep], mm[keep]] = fr
        obst_n[tt, aa, mm] = n
        obst_b[tt, aa, mm] = b
    return ContinuousDistances(
        pairs=pairs,
        pair_fraction=pair_f,
        pair_substeps=pair_n,
        pair_bound=pair_b,
        obstacles=obst,
        obstacle_fraction=obst_f,
        obstacle_substeps=obst_n,
        obstacle_bound=obst_b,
        speeds=L,
        target=target,
    )


# ---------------------------------------------------------------------------------------------------------
# the summary's part


def _count(values: np.ndarray, d_min: float, distance_tol: float) -> tuple[int, int]:
    """(collisions, d_min violations) among (step, pair) distances."""
    return int(np.sum(values <= 0.0)), int(np.sum(values < d_min - distance_tol))


def event_counts(
    sampled_pairs: np.ndarray,
    sampled_obstacles: np.ndarray,
    cont: ContinuousDistances,
    *,
    d_min: float,
    distance_tol: float = 1e-9,
) -> dict[str, dict[str, int]]:
    """Collisions and d_min violations counted as (step, pair) events -- a pair is two agents or an agent and
    an obstacle -- at the sampling instants and over the continuous motion, where also the events sub-sampling
    cannot exclude are counted (``possible_*``: the sub-sampled minimum is clear of the threshold by less
    than the step's bound)."""
    A = sampled_pairs.shape[1] if sampled_pairs.ndim == 3 else 0
    iu = np.triu_indices(A, k=1)
    s_vals = np.concatenate([sampled_pairs[:, iu[0], iu[1]].ravel(), sampled_obstacles.ravel()])
    c_vals = np.concatenate([cont.pairs[:, iu[0], iu[1]].ravel(), cont.obstacles.ravel()])
    c_bound = np.concatenate([cont.pair_bound[:, iu[0], iu[1]].ravel(), cont.obstacle_bound.ravel()])
    s_col, s_viol = _count(s_vals, d_min, distance_tol)
    c_col, c_viol = _count(c_vals, d_min, distance_tol)
    finite = np.isfinite(c_vals)
    v, b = c_vals[finite], c_bound[finite]
    possible_col = int(np.sum((v > 0.0) & (v - b <= 0.0)))
    possible_viol = int(np.sum((v >= d_min - distance_tol) & (v - b < d_min - distance_tol)))
    return {
        "sampled": {"collisions": s_col, "d_min_violations": s_viol},
        "continuous": {
            "collisions": c_col,
            "d_min_violations": c_viol,
            "possible_collisions": possible_col,
            "possible_d_min_violations": possible_viol,
        },
    }


def continuous_minima(
    log: RunLog, cont: ContinuousDistances, sampled_pairs: np.ndarray, sampled_obstacles: np.ndarray
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The smallest agent-agent and agent-obstacle distances over the continuous motion, as plain dicts
    (``value``, ``step`` (the motion step -> step + 1), ``fraction``, ``time``, the names, ``bound``); never
    above the sampled minima."""
    sc = log.scenario
    ids, dt, T = sc.agent_ids, log.dt, log.n_steps
    agent: dict[str, Any] = dict.fromkeys(("value", "step", "fraction", "time", "agents", "bound"))
    if cont.pairs.size and np.isfinite(cont.pairs).any():
        t, i, j = (int(x) for x in np.unravel_index(int(np.argmin(cont.pairs)), cont.pairs.shape))
        i, j = sorted((i, j))
        value, f = float(cont.pairs[t, i, j]), float(cont.pair_fraction[t, i, j])
        ts, si, sj = np.unravel_index(int(np.argmin(sampled_pairs)), sampled_pairs.shape)
        if float(sampled_pairs[ts, si, sj]) < value:  # rounding of the batch kernel: keep continuous <= sampled
            value, (i, j) = float(sampled_pairs[ts, si, sj]), sorted((int(si), int(sj)))
            t, f = (int(ts), 0.0) if ts < T else (T - 1, 1.0)
        agent = {
            "value": value,
            "step": t,
            "fraction": f,
            "time": (t + f) * dt,
            "agents": [ids[i], ids[j]],
            "bound": float(cont.pair_bound[t, i, j]),
        }
    obstacle: dict[str, Any] = dict.fromkeys(("value", "step", "fraction", "time", "agent", "obstacle", "bound"))
    if cont.obstacles.size and np.isfinite(cont.obstacles).any():
        t, a, m = (int(x) for x in np.unravel_index(int(np.argmin(cont.obstacles)), cont.obstacles.shape))
        value, f = float(cont.obstacles[t, a, m]), float(cont.obstacle_fraction[t, a, m])
        ts, sa, sm = (int(x) for x in np.unravel_index(int(np.argmin(sampled_obstacles)), sampled_obstacles.shape))
        if float(sampled_obstacles[ts, sa, sm]) < value:
            value, a, m = float(sampled_obstacles[ts, sa, sm]), sa, sm
            t, f = (ts, 0.0) if ts < T else (T - 1, 1.0)
        obstacle = {
            "value": value,
            "step": t,
            "fraction": f,
            "time": (t + f) * dt,
            "agent": ids[a],
            "obstacle": sc.obstacles[m].id,
            "bound": float(cont.obstacle_bound[t, a, m]),
        }
    return agent, obstacle


def intersample_info(cont: ContinuousDistances, substeps: int | None = None) -> dict[str, Any]:
    """What summary.json states about the continuous check: the motion, the bound and the sub-sampling."""
    iu = np.triu_indices(cont.pairs.shape[1], k=1)
    pb = cont.pair_bound[:, iu[0], iu[1]]
    n = np.concatenate([cont.pair_substeps[:, iu[0], iu[1]].ravel(), cont.obstacle_substeps.ravel()])
    bounds = np.concatenate([pb.ravel(), cont.obstacle_bound.ravel()])
    return {
        "motion": INTERSAMPLE_MOTION,
        "bound": INTERSAMPLE_BOUND,
        "target_m": cont.target,
        "substeps_max": int(n.max()) if n.size else 0,
        "capped": bool(substeps is None and bounds.size and bounds.max() > cont.target * (1.0 + 1e-12)),
        "bound_agents_m": float(pb.max()) if pb.size else None,
        "bound_obstacles_m": float(cont.obstacle_bound.max()) if cont.obstacle_bound.size else None,
        "sub_sampled": {
            "agent_pairs": int(np.isfinite(cont.pairs[:, iu[0], iu[1]]).sum()),
            "obstacles": int(np.isfinite(cont.obstacles).sum()),
        },
    }
