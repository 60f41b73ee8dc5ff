"""Vectorised batch of :func:`drmpc.core.geometry.signed_distance`: the same algorithm (separating axes, then
vertex-edge distances) on many polygon pairs at once, for the verdicts of :mod:`drmpc.report.metrics` and
:mod:`drmpc.report.intersample`.

Polygons of different vertex counts are stacked by :func:`pad_polygons` (repeating each polygon's last
vertex: zero-length edges, which the kernel ignores). Rows are counter-clockwise convex polygons, as
:class:`~drmpc.core.Polytope` stores them; the results agree with ``signed_distance`` to rounding (about
1e-15 m).
"""

from __future__ import annotations

import numpy as np


def pad_polygons(polys: list[np.ndarray]) -> np.ndarray:
    """Stack vertex arrays of different lengths into ``(n, K, 2)`` by repeating each polygon's last vertex.

    The repeated vertices add zero-length edges only, which the batch kernel ignores, so the padded
    polygon is the same set.
    """
    k = max((len(p) for p in polys), default=0)
    out = np.empty((len(polys), k, 2))
    for i, p in enumerate(polys):
        out[i, : len(p)] = p
        out[i, len(p) :] = p[-1]
    return out


def place_polygons(local: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """World-frame polygons ``p + R(theta) B``: ``local`` ``(..., K, 2)`` (robot frame), ``poses`` ``(..., 3)``.

    The same map as :meth:`drmpc.core.geometry.Polytope.transform`; the leading axes broadcast.
    """
    poses = np.asarray(poses, float)
    c, s = np.cos(poses[..., 2])[..., None], np.sin(poses[..., 2])[..., None]
    lx, ly = local[..., 0], local[..., 1]
    wx = poses[..., 0, None] + c * lx - s * ly
    wy = poses[..., 1, None] + s * lx + c * ly
    return np.stack([wx, wy], axis=-1)


def _sat(P: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Largest separation along an edge normal of either polygon, per row (batch of geometry's SAT)."""
    best = np.full(P.shape[0], -np.inf)
    for X in (P, Q):
        e = np.roll(X, -1, axis=1) - X
        length = np.hypot(e[..., 0], e[..., 1])
        valid = length > 0.0
        nrm = np.stack([e[..., 1], -e[..., 0]], axis=-1) / np.where(valid, length, 1.0)[..., None]
        pp = np.einsum("nvj,nkj->nvk", P, nrm)
        pq = np.einsum("nvj,nkj->nvk", Q, nrm)
        gap = np.maximum(pq.min(axis=1) - pp.max(axis=1), pp.min(axis=1) - pq.max(axis=1))
        gap = np.where(valid, gap, -np.inf)
        best = np.maximum(best, gap.max(axis=1))
    return best


def _vertex_edge(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """min over vertices of X and edges of Y of the point-segment distance, per row."""
    ab = np.roll(Y, -1, axis=1) - Y  # (n, m, 2)
    denom = np.einsum("nmj,nmj->nm", ab, ab)
    d = X[:, :, None, :] - Y[:, None, :, :]  # (n, v, m, 2)
    t = np.einsum("nvmj,nmj->nvm", d, ab) / np.where(denom > 0.0, denom, 1.0)[:, None, :]
    t = np.where(denom[:, None, :] > 0.0, np.clip(t, 0.0, 1.0), 0.0)
    r = d - t[..., None] * ab[:, None, :, :]
    return np.hypot(r[..., 0], r[..., 1]).min(axis=(1, 2))


def batch_signed_distance(P: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Signed distances between the convex polygons ``P[n]`` and ``Q[n]`` (counter-clockwise, padded)."""
    out = _sat(P, Q)
    sep = out > 0.0
    if np.any(sep):
        Ps, Qs = P[sep], Q[sep]
        out[sep] = np.minimum(_vertex_edge(Ps, Qs), _vertex_edge(Qs, Ps))
    return out
