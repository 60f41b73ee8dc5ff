"""Hold sets: the numbers and the linear rows of the hold-mode terminal ingredient (docs/theory.md, "Hold sets").

In the hold mode every plan carries a hold point h_i; its terminal row keeps the last planned head point within
beta_i of h_i and the terminal controller kappa holds it there. Condition 5 (terminal regions clear of each
other, of obstacles and walls) is replaced by a per-step constraint on h, written linearly from the ANNOUNCED
hold points h_hat so that the candidate (h = h_hat) satisfies it and all agents may update simultaneously:

* :func:`hold_distance` D_ij (pairs), :func:`obstacle_clearance` R_obs_i (obstacles), :func:`hold_box` (walls);
* :func:`pair_row`: the half-gap (buffered Voronoi) row n_ij . (h_i - h_hat_i) >= -gap_ij / 2;
* :func:`spread_row`: the row against a neighbour known only to hold within a disc (late or lost);
* :func:`obstacle_row`: the supporting half-plane at the closest point of the obstacle;
* :func:`hold_rows`: all of them for one agent, culled exactly (a row whose slack at h_hat exceeds
  :func:`hold_step` cannot bind) and padded to a fixed count with inert rows 0 . h >= -1;
* :func:`tail_radius`: the stage-N compatibility radius that lets a hold plan's tail advance at
  ``HOLD_TAIL`` x v_max instead of kappa's admissible speed (docs/theory.md §8, "The tail's speed");
  :func:`tail_radii`: the same at every stage, for robots with an acceleration limit.

Pure numpy; nothing here solves anything.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core import Polytope
from .terminal import AgentParams

#: the rows ask for D_ij + HOLD_PAD and R_obs + HOLD_PAD (metres): the solver may violate a linear row by its
#: feasibility tolerance (1e-6), so two hold points that each miss their half by that much still keep D_ij
HOLD_PAD = 1e-4
#: added to Delta_i = 2 beta_i + eps_p(N): the terminal row's and compatibility row's accepted excesses
STEP_TOL = 1e-6
#: hold-row counts a shape is built for (the smallest that fits is used)
HOLD_SIZES = (4, 8, 16, 32, 64, 128)
#: the hold mode's auto eps_p(N) lets the plan's tail advance at this fraction of v_max per second
#: (:func:`tail_radius`); kappa alone moves it at k_f (beta + d) <= c_adm = min(v_max, ell omega_max)
HOLD_TAIL = 0.8


def hold_radius(p: AgentParams) -> float:
    """beta_i + rho_i: the radius about h_i that holds the body while it holds (orientation free)."""
    return float(p.beta) + float(p.rho)


def hold_distance(p_i: AgentParams, p_j: AgentParams, d_min: float) -> float:
    """D_ij = beta_i + rho_i + beta_j + rho_j + d_min + max(m_i(N) + s_j(N), m_j(N) + s_i(N)) (symmetric)."""
    cross = max(float(p_i.m[-1]) + float(p_j.s[-1]), float(p_j.m[-1]) + float(p_i.s[-1]))
    return hold_radius(p_i) + hold_radius(p_j) + float(d_min) + cross


def obstacle_clearance(p: AgentParams, d_min: float) -> float:
    """R_obs_i = beta_i + rho_i + m_i(N) + d_min: how far h_i keeps from every obstacle."""
    return hold_radius(p) + float(p.m[-1]) + float(d_min)


def hold_box(p: AgentParams, workspace: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    """(x_lo, x_hi, y_lo, y_hi) of h_i: the workspace shrunk by r_p(N) + beta_i (the head point's workspace row
    at stage N holds for every point within beta_i of h_i)."""
    x0, x1, y0, y1 = (float(v) for v in workspace)
    r = float(p.tube.r_p[-1]) + float(p.beta)
    return (x0 + r, x1 - r, y0 + r, y1 - r)


def hold_step(p: AgentParams) -> float:
    """Delta_i: how far h_i can move from h_hat_i in one step. The new plan's last head point is within beta_i of
    h_i (terminal row) and within eps_p(N) of the announced one (compatibility), which is within beta_i of
    h_hat_i (condition 2, nominal kappa step), so ||h_i - h_hat_i|| <= 2 beta_i + eps_p(N)."""
    return 2.0 * float(p.beta) + float(p.eps_p[-1]) + STEP_TOL


def tail_radius(v_max: float, k_f: float, beta: float, d: float, dt: float, tail: float = HOLD_TAIL) -> float:
    """The stage-N compatibility radius eps_p(N) the hold mode asks for (at least; condition 1's need may be
    larger): dt (tail v_max - k_f (beta + d)), 0 when kappa alone is that fast. The new plan's last head point
    may then lie eps_p(N) beyond the candidate's kappa step, which moves at most dt k_f (beta + d): the tail
    advances up to dt tail v_max per step. Condition 1 asks only eps_p(N) >= its need, so any larger radius
    keeps every guarantee; what it costs is s(N) (one e(N) more, so D_ij and Delta_i grow by the same)."""
    return float(max(0.0, float(dt) * (float(tail) * float(v_max) - float(k_f) * (float(beta) + float(d)))))


def tail_radii(
    v_max: float,
    k_f: float,
    beta: float,
    d: float,
    dt: float,
    horizon: int,
    dv: float | None = None,
    ldev: float = 0.0,
    tail: float = HOLD_TAIL,
) -> np.ndarray:
    """The stage-wise compatibility radii eps_p(k), k = 0..N (index 0 is 0), the hold mode asks for at least
    (docs/theory.md §8, "The tail's speed"): stage N's :func:`tail_radius`, and with an acceleration limit
    (``dv`` = a_max dt, the largest change of v per step; ``ldev`` the junction row's L dev in v) also the
    stages whose input cannot reach tail v_max.

    A plan that translates by a = dt tail v_max per step has its stage k a ahead of the old plan's stage k; the
    candidate's stage k is the old plan's stage k + 1, v_old(k) dt ahead of the old stage k. So the new stage k
    lies a - v_old(k) dt from the candidate's, and eps_p(k) must be at least that. The junction row
    (formulation §6) keeps the last input within dv - ldev of kappa's at the plan's end, which is within beta of
    the hold point: |v(N-1)| <= k_f beta + dv - ldev, and input k is at most (N - 1 - k) dv more:
    v_cap(k) = k_f beta - ldev + (N - k) dv, so eps_p(k) >= dt (tail v_max - v_cap(k)) where that is positive.
    Without a limit every input may reach v_max and only stage N needs more than condition 1 asks. Larger
    radii keep every guarantee (condition 1 is a lower bound); what they cost is s(k) from stage k on, and s(N)
    by their sum."""
    N = int(horizon)
    out = np.zeros(N + 1)
    out[N] = tail_radius(v_max, k_f, beta, d, dt, tail)
    if dv is not None and np.isfinite(dv) and N > 1:
        k = np.arange(1, N)
        v_cap = float(k_f) * float(beta) - float(ldev) + (N - k) * float(dv)
        out[1:N] = np.maximum(0.0, float(dt) * (float(tail) * float(v_max) - v_cap))
    return out


def closest_point(x: np.ndarray, V: np.ndarray) -> tuple[float, np.ndarray]:
    """(distance, closest point) of the convex polygon with vertices ``V`` (counter-clockwise) to the point ``x``
    (distance 0 and the point itself when it is inside)."""
    x = np.asarray(x, float)
    V = np.asarray(V, float)
    a, b = V, np.roll(V, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", x - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0.0, 1.0)
    proj = a + t[:, None] * ab
    d = np.linalg.norm(proj - x, axis=1)
    k = int(np.argmin(d))
    cross = ab[:, 0] * (x[1] - a[:, 1]) - ab[:, 1] * (x[0] - a[:, 0])
    if np.all(cross >= 0) or np.all(cross <= 0):
        return 0.0, x.copy()
    return float(d[k]), proj[k]


@dataclass(frozen=True)
class HoldRow:
    """One row a . h >= c, its slack at the announced hold point and what it keeps h from."""

    a: np.ndarray
    c: float
    slack: float  # a . h_hat - c
    what: str


def pair_row(h_hat_i: np.ndarray, h_hat_j: np.ndarray, D: float, what: str, pad: float = HOLD_PAD) -> HoldRow:
    """The half-gap row of agent i against neighbour j: n . (h - h_hat_i) >= -gap / 2 with n the unit vector from
    h_hat_j to h_hat_i and gap = ||h_hat_i - h_hat_j|| - D - pad. If j writes the mirrored row, any two points
    satisfying both are D + pad apart along n. Coincident announced points give an infeasible row."""
    hi, hj = np.asarray(h_hat_i, float), np.asarray(h_hat_j, float)
    dist = float(np.linalg.norm(hi - hj))
    if dist <= 0.0:
        return HoldRow(np.zeros(2), 1.0, -1.0, what)
    n = (hi - hj) / dist
    gap = dist - D - pad
    c = float(n @ hi) - gap / 2.0
    return HoldRow(n, c, gap / 2.0, what)


def spread_row(
    h_hat_i: np.ndarray, centre: np.ndarray, D: float, spread: float, what: str, pad: float = HOLD_PAD
) -> HoldRow:
    """The row of agent i against a neighbour whose next hold point is only known to lie within ``spread`` of
    ``centre`` (late by n steps: spread = (n + 1) Delta_j; lost: its reachable disc): n . (h - centre) >=
    D + spread + pad, n the unit vector from ``centre`` to h_hat_i. Sound whatever the neighbour does; the
    candidate satisfies it only when h_hat_i is that far already."""
    hi, cj = np.asarray(h_hat_i, float), np.asarray(centre, float)
    dist = float(np.linalg.norm(hi - cj))
    need = float(D) + float(spread) + pad
    if dist <= 0.0:
        return HoldRow(np.zeros(2), 1.0, -1.0, what)
    n = (hi - cj) / dist
    return HoldRow(n, float(n @ cj) + need, dist - need, what)


def obstacle_row(h_hat: np.ndarray, O: Polytope, R: float, what: str, pad: float = HOLD_PAD) -> HoldRow:
    """The supporting half-plane row n . (h - c) >= R + pad, c the closest point of ``O`` to h_hat and n the unit
    vector from c to h_hat (O lies in {n . (y - c) <= 0}, so the row gives dist(h, O) >= R + pad). A point
    inside O gives an infeasible row."""
    d, c = closest_point(h_hat, O.vertices)
    if d <= 0.0:
        return HoldRow(np.zeros(2), 1.0, -1.0, what)
    n = (np.asarray(h_hat, float) - c) / d
    need = float(R) + pad
    return HoldRow(n, float(n @ c) + need, d - need, what)


def hold_rows(
    h_hat: np.ndarray,
    step: float,
    pairs: list[tuple[np.ndarray, float, float, str]],
    obstacles: list[tuple[Polytope, str]],
    R_obs: float,
) -> list[HoldRow]:
    """Agent i's hold rows at its announced hold point ``h_hat``, culled: ``pairs`` are (centre, D_ij, spread,
    name) per neighbour (spread 0: its announced hold point, the half-gap row; > 0: :func:`spread_row`),
    ``obstacles`` (polytope, name). A row whose slack at h_hat exceeds ``step`` (Delta_i) cannot bind, since h
    moves at most that far, and is left out. The binding-first order (smallest slack first) is kept."""
    rows: list[HoldRow] = []
    for centre, D, spread, name in pairs:
        r = pair_row(h_hat, centre, D, name) if spread <= 0 else spread_row(h_hat, centre, D, spread, name)
        if r.slack <= step:
            rows.append(r)
    hh = np.asarray(h_hat, float)
    for O, name in obstacles:
        # bounding disc first: an obstacle whose every point is farther than R_obs + step + pad needs no row
        ctr = O.vertices.mean(axis=0)
        far = float(np.linalg.norm(hh - ctr)) - float(np.max(np.linalg.norm(O.vertices - ctr, axis=1)))
        if far - R_obs - HOLD_PAD > step:
            continue
        r = obstacle_row(hh, O, R_obs, name)
        if r.slack <= step:
            rows.append(r)
    rows.sort(key=lambda r: r.slack)
    return rows


def hold_size(n: int) -> int:
    """The number of hold rows a shape is built for when ``n`` rows are needed (the smallest of HOLD_SIZES that
    fits, else n rounded up to a multiple of the largest)."""
    for s in HOLD_SIZES:
        if n <= s:
            return s
    big = HOLD_SIZES[-1]
    return -(-n // big) * big


def pack_rows(rows: list[HoldRow], H: int) -> tuple[np.ndarray, np.ndarray]:
    """``(A (H, 2), c (H,))`` of the rows, padded with inert rows 0 . h >= -1."""
    if len(rows) > H:
        raise ValueError(f"{len(rows)} hold rows do not fit a shape with {H}")
    A = np.zeros((H, 2))
    c = -np.ones(H)
    for r, row in enumerate(rows):
        A[r], c[r] = row.a, row.c
    return A, c


def start_clearance(
    params: list[AgentParams],
    heads: np.ndarray,
    obstacles: list[tuple[Polytope, str]],
    workspace: tuple[float, float, float, float],
    neighbours: list[list[int]],
    d_min: float,
) -> list[tuple[str, float, str]]:
    """The hold rows' properties at the hold points ``heads (A, 2)`` (the stationary initial plan): per agent
    (id, slack, tightest) with slack = min over its neighbours of ||h_i - h_j|| - D_ij, over the obstacles of
    dist(h_i, O) - R_obs_i, and over the walls of the distance into the hold box; >= 0 passes. ``tightest``
    names the binding one with the distance now and the distance needed."""
    out = []
    for i, p in enumerate(params):
        best, what = np.inf, "nothing to keep from"
        h = np.asarray(heads[i], float)
        for j in neighbours[i]:
            D = hold_distance(p, params[j], d_min)
            now = float(np.linalg.norm(h - heads[j]))
            if now - D < best:
                best, what = now - D, f"agent {params[j].id}: hold points {now:.4g} m apart, D_ij = {D:.4g} m needed"
        R = obstacle_clearance(p, d_min)
        for O, name in obstacles:
            now, _ = closest_point(h, O.vertices)
            if now - R < best:
                best, what = now - R, f"obstacle {name}: {now:.4g} m from the hold point, R_obs = {R:.4g} m needed"
        x0, x1, y0, y1 = hold_box(p, workspace)
        wall = min(h[0] - x0, x1 - h[0], h[1] - y0, y1 - h[1])
        if wall < best:
            best, what = (
                wall,
                (
                    f"the workspace walls: hold point {wall:+.4g} m inside the hold box "
                    f"[{x0:.4g}, {x1:.4g}] x [{y0:.4g}, {y1:.4g}] (walls shrunk by r_p(N) + beta)"
                ),
            )
        out.append((p.id, float(best), what))
    return out
