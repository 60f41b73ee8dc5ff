"""Convex polygons in the plane: normalised H-representation, vertices, rigid transforms, exact distances.

This module is deliberately independent of the optimiser: it never uses the dual (OBCA) formulation, so the
safety verdicts computed with it are an independent check of what the controller promised.

Conventions
-----------
* A :class:`Polytope` stores its vertices counter-clockwise (``(n, 2)``) and the H-representation
  ``A y <= b`` with unit-length rows, one row per edge, in the same order as the edges
  ``(v[i], v[i+1])``.
* Signed distance: positive gap between disjoint polygons, ``0`` when they touch, minus the penetration
  depth (length of the minimum translation that separates them) when they overlap.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import GeometryError

#: relative tolerance used for convexity/degeneracy tests (scaled by the polygon's size)
_REL_TOL = 1e-9


def rot(theta: float) -> np.ndarray:
    """2x2 rotation matrix R(theta)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


@dataclass(frozen=True, eq=False)
class Polytope:
    """A convex polygon ``{y : A y <= b}`` with its counter-clockwise vertices."""

    A: np.ndarray
    b: np.ndarray
    vertices: np.ndarray
    _radius: float = field(default=0.0, repr=False)

    @property
    def n_faces(self) -> int:
        return int(self.A.shape[0])

    @property
    def centroid(self) -> np.ndarray:
        """Area centroid."""
        v = self.vertices
        x, y = v[:, 0], v[:, 1]
        xn, yn = np.roll(x, -1), np.roll(y, -1)
        cr = x * yn - xn * y
        a = cr.sum() / 2.0
        return np.array([((x + xn) * cr).sum() / (6 * a), ((y + yn) * cr).sum() / (6 * a)])

    @property
    def area(self) -> float:
        v = self.vertices
        return float(0.5 * np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1]))

    def radius(self, about: np.ndarray | None = None) -> float:
        """max ||y - about|| over the polygon (default: about the origin)."""
        c = np.zeros(2) if about is None else np.asarray(about, float)
        return float(np.max(np.linalg.norm(self.vertices - c, axis=1)))

    def contains(self, point: np.ndarray, tol: float = 0.0) -> bool:
        return bool(np.all(self.A @ np.asarray(point, float) <= self.b + tol))

    def transform(self, p: np.ndarray, theta: float) -> Polytope:
        """The polygon moved by rotation R(theta) then translation p: ``p + R(theta) P``."""
        R = rot(theta)
        p = np.asarray(p, float)
        A = self.A @ R.T
        return Polytope(A=A, b=self.b + A @ p, vertices=self.vertices @ R.T + p)

    def grow(self, margin: float) -> Polytope:
        """Shift every face outwards by ``margin`` (H-rep growth; contains the Minkowski sum with a disc)."""
        # new vertices: intersection of consecutive shifted edges
        A, b = self.A, self.b + margin
        n = A.shape[0]
        verts = np.empty((n, 2))
        for i in range(n):
            # vertex i lies between edge i-1 and edge i
            M = np.vstack([A[i - 1], A[i]])
            verts[i] = np.linalg.solve(M, np.array([b[i - 1], b[i]]))
        return Polytope(A=A.copy(), b=b, vertices=verts)

    def padded(self, n_faces: int) -> tuple[np.ndarray, np.ndarray]:
        """(A, b) padded with trivially satisfied rows ``0 y <= 1`` to ``n_faces`` rows."""
        if n_faces < self.n_faces:
            raise ValueError(f"cannot pad {self.n_faces} faces down to {n_faces}")
        A = np.zeros((n_faces, 2))
        b = np.ones(n_faces)
        A[: self.n_faces] = self.A
        b[: self.n_faces] = self.b
        return A, b


def _as_points(vertices: object, what: str) -> np.ndarray:
    try:
        v = np.asarray(vertices, dtype=float)
    except (TypeError, ValueError) as exc:
        raise GeometryError(f"{what}: expected a list of [x, y] pairs of numbers ({exc})") from None
    if v.ndim != 2 or v.shape[1] != 2:
        raise GeometryError(f"{what}: expected a list of [x, y] pairs, got an array of shape {v.shape}")
    if v.shape[0] < 3:
        raise GeometryError(f"{what}: a polygon needs at least 3 vertices, got {v.shape[0]}")
    if not np.all(np.isfinite(v)):
        raise GeometryError(f"{what}: vertices must be finite numbers")
    return v


def from_vertices(vertices: object, what: str = "polygon") -> Polytope:
    """Build a :class:`Polytope` from the vertices of a convex polygon, in either orientation.

    Raises :class:`GeometryError` for fewer than three vertices, repeated vertices, collinear (zero-area)
    polygons, collinear consecutive vertices and non-convex or self-intersecting vertex lists.
    """
    v = _as_points(vertices, what)
    n = v.shape[0]
    scale = max(float(np.max(np.abs(v - v.mean(axis=0)))), 1e-300)
    tol = _REL_TOL * scale
    edges = np.roll(v, -1, axis=0) - v
    lengths = np.linalg.norm(edges, axis=1)
    if np.any(lengths <= tol):
        i = int(np.argmin(lengths))
        raise GeometryError(f"{what}: vertices {i} and {(i + 1) % n} coincide (degenerate polygon)")
    area2 = float(np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1]))
    if abs(area2) <= tol * scale * n:
        raise GeometryError(f"{what}: the vertices are collinear; the polygon has no area (degenerate)")
    if area2 < 0:  # clockwise -> counter-clockwise
        v = v[::-1].copy()
        edges = np.roll(v, -1, axis=0) - v
        lengths = np.linalg.norm(edges, axis=1)
    # convexity: every turn is a strict left turn and the polygon winds exactly once
    cross = edges[:, 0] * np.roll(edges[:, 1], -1) - edges[:, 1] * np.roll(edges[:, 0], -1)
    cross_rel = cross / (lengths * np.roll(lengths, -1))
    if np.any(cross_rel <= 1e-9):
        i = int(np.argmin(cross_rel))
        kind = "collinear with its neighbours" if abs(cross_rel[i]) <= 1e-9 else "a reflex (inward) corner"
        raise GeometryError(
            f"{what}: not a convex polygon: vertex {(i + 1) % n} is {kind}; give the vertices of a convex "
            "polygon in order (split a non-convex obstacle into convex pieces)"
        )
    angles = np.arctan2(edges[:, 1], edges[:, 0])
    turning = np.sum(np.mod(np.diff(np.append(angles, angles[0])), 2 * np.pi))
    if abs(turning - 2 * np.pi) > 1e-6:
        raise GeometryError(f"{what}: the vertex list winds more than once (self-intersecting polygon)")
    normals = np.column_stack([edges[:, 1], -edges[:, 0]]) / lengths[:, None]
    b = np.einsum("ij,ij->i", normals, v)
    return Polytope(A=normals, b=b, vertices=v)


def box(length: float, width: float, center: tuple[float, float] = (0.0, 0.0)) -> Polytope:
    """Axis-aligned rectangle ``length`` along x, ``width`` along y, centred at ``center``."""
    cx, cy = center
    hl, hw = length / 2.0, width / 2.0
    return from_vertices([[cx - hl, cy - hw], [cx + hl, cy - hw], [cx + hl, cy + hw], [cx - hl, cy + hw]], what="box")


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull of a point set (Andrew's monotone chain)."""
    pts = sorted({(float(x), float(y)) for x, y in np.asarray(points, float)})
    if len(pts) <= 2:
        return np.array(pts)

    def half(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        out: list[tuple[float, float]] = []
        for p in seq:
            while len(out) >= 2:
                (ax, ay), (bx, by) = out[-2], out[-1]
                if (bx - ax) * (p[1] - ay) - (by - ay) * (p[0] - ax) <= 0:
                    out.pop()
                else:
                    break
            out.append(p)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])


# ---------------------------------------------------------------------------------------------------------
# exact distances (no optimisation involved)


def segment_distance(p1: np.ndarray, p2: np.ndarray, q1: np.ndarray, q2: np.ndarray) -> float:
    """Euclidean distance between segments [p1, p2] and [q1, q2]."""
    if _segments_intersect(p1, p2, q1, q2):
        return 0.0
    return min(
        _point_segment(p1, q1, q2),
        _point_segment(p2, q1, q2),
        _point_segment(q1, p1, p2),
        _point_segment(q2, p1, p2),
    )


def _point_segment(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    denom = float(ab @ ab)
    t = 0.0 if denom == 0.0 else float(np.clip((x - a) @ ab / denom, 0.0, 1.0))
    return float(np.linalg.norm(x - (a + t * ab)))


def _orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
    return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))


def _segments_intersect(p1: np.ndarray, p2: np.ndarray, q1: np.ndarray, q2: np.ndarray) -> bool:
    d1, d2 = _orient(q1, q2, p1), _orient(q1, q2, p2)
    d3, d4 = _orient(p1, p2, q1), _orient(p1, p2, q2)
    return (d1 * d2 < 0) and (d3 * d4 < 0)


def _point_in_convex(x: np.ndarray, verts: np.ndarray) -> bool:
    nxt = np.roll(verts, -1, axis=0)
    cr = (nxt[:, 0] - verts[:, 0]) * (x[1] - verts[:, 1]) - (nxt[:, 1] - verts[:, 1]) * (x[0] - verts[:, 0])
    return bool(np.all(cr >= 0.0))


def _vertices(P: Polytope | np.ndarray) -> np.ndarray:
    return P.vertices if isinstance(P, Polytope) else np.asarray(P, float)


def sat_penetration(V: np.ndarray, W: np.ndarray) -> float:
    """Separating-axis test over the edge normals of both polygons.

    Returns the largest separation along any edge normal (> 0 separated) or, when every axis overlaps, minus
    the smallest overlap (the penetration depth: for convex polygons the minimum translation is along one of
    the edge normals).
    """
    best = -np.inf
    for P in (V, W):
        e = np.roll(P, -1, axis=0) - P
        nrm = np.column_stack([e[:, 1], -e[:, 0]])
        nrm /= np.linalg.norm(nrm, axis=1)[:, None]
        pv, pw = V @ nrm.T, W @ nrm.T  # (nV, k), (nW, k)
        gap = np.maximum(pw.min(axis=0) - pv.max(axis=0), pv.min(axis=0) - pw.max(axis=0))
        best = max(best, float(gap.max()))
    return best


def polygons_intersect(P: Polytope | np.ndarray, Q: Polytope | np.ndarray) -> bool:
    """True when the two closed convex polygons share a point."""
    return sat_penetration(_vertices(P), _vertices(Q)) <= 0.0


def polygon_distance(P: Polytope | np.ndarray, Q: Polytope | np.ndarray) -> float:
    """Exact Euclidean distance between two convex polygons (0 when they intersect)."""
    V, W = _vertices(P), _vertices(Q)
    if sat_penetration(V, W) <= 0.0:
        return 0.0
    return _edge_distance(V, W)


def _edge_distance(V: np.ndarray, W: np.ndarray) -> float:
    """min over vertex-edge pairs in both directions (valid for disjoint convex polygons), vectorised."""

    def vert_to_edges(X: np.ndarray, Y: np.ndarray) -> float:
        a = Y
        ab = np.roll(Y, -1, axis=0) - Y  # (m, 2)
        denom = np.einsum("ij,ij->i", ab, ab)
        d = X[:, None, :] - a[None, :, :]  # (n, m, 2)
        t = np.clip(np.einsum("nmj,mj->nm", d, ab) / denom[None, :], 0.0, 1.0)
        proj = a[None, :, :] + t[..., None] * ab[None, :, :]
        return float(np.min(np.linalg.norm(X[:, None, :] - proj, axis=2)))

    return min(vert_to_edges(V, W), vert_to_edges(W, V))


def signed_distance(P: Polytope | np.ndarray, Q: Polytope | np.ndarray) -> float:
    """Distance when disjoint, minus the penetration depth when overlapping."""
    V, W = _vertices(P), _vertices(Q)
    sep = sat_penetration(V, W)
    if sep <= 0.0:
        return sep
    return _edge_distance(V, W)


def point_polygon_distance(x: np.ndarray, P: Polytope | np.ndarray) -> float:
    """Distance from a point to a convex polygon (0 inside)."""
    V = _vertices(P)
    x = np.asarray(x, float)
    if _point_in_convex(x, V):
        return 0.0
    return min(_point_segment(x, V[i], V[(i + 1) % len(V)]) for i in range(len(V)))


def points_polygon_distances(points: np.ndarray, P: Polytope | np.ndarray) -> np.ndarray:
    """Distances (0 inside) of many points ``(M, 2)`` to a convex polygon (vertices in either orientation):
    :func:`point_polygon_distance` for all of them in one array pass."""
    V = _vertices(P)
    pts = np.asarray(points, float).reshape(-1, 2)
    a, b = V, np.roll(V, -1, axis=0)
    ab = b - a
    d = pts[:, None, :] - a[None, :, :]
    t = np.clip(np.einsum("mej,ej->me", d, ab) / np.maximum(np.einsum("ej,ej->e", ab, ab), 1e-300), 0.0, 1.0)
    dist = np.linalg.norm(d - t[..., None] * ab[None, :, :], axis=2).min(axis=1)
    cross = ab[None, :, 0] * d[..., 1] - ab[None, :, 1] * d[..., 0]
    inside = np.all(cross >= 0, axis=1) | np.all(cross <= 0, axis=1)
    return np.where(inside, 0.0, dist)


def free_width(
    x: np.ndarray,
    polygons: list[Polytope | np.ndarray],
    workspace: tuple[float, float, float, float],
    reach: float,
    n: int = 61,
) -> float:
    """How wide the free stretch is that the point ``x`` stands in: the diameter of the largest disc that holds
    x and meets no polygon and no wall of the box ``workspace`` = (xmin, xmax, ymin, ymax), its centre searched
    on an n x n grid within ``reach`` of x and refined once on a grid of the cells about the best one (0 when x
    itself is not free). In a corridor of width w that is w, also near its dead end (a point in a corner lies in
    no disc that wide); in a room, about the room's smaller side (when a centre that far from the walls lies
    within reach)."""
    x = np.asarray(x, float)[:2]
    x0, x1, y0, y1 = (float(v) for v in workspace)

    def best(centre: np.ndarray, half: float) -> tuple[float, np.ndarray]:
        g = np.linspace(-half, half, int(n))
        C = (centre[None, None, :] + np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1)).reshape(-1, 2)
        r = np.minimum.reduce([C[:, 0] - x0, x1 - C[:, 0], C[:, 1] - y0, y1 - C[:, 1]])
        for P in polygons:
            r = np.minimum(r, points_polygon_distances(C, P))
        r = np.where((r > 0) & (np.linalg.norm(C - x, axis=1) <= r), r, 0.0)
        k = int(np.argmax(r))
        return float(r[k]), C[k]

    r, c = best(x, float(reach))
    if r <= 0:
        return 0.0
    r2, _ = best(c, 2.0 * float(reach) / (int(n) - 1))
    return 2.0 * max(r, r2)


def closest_points(P: Polytope | np.ndarray, Q: Polytope | np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """(distance, point on P, point on Q) of two convex polygons; for overlapping ones the distance is 0 and
    the points are the two centroids of the vertex sets."""
    V, W = _vertices(P), _vertices(Q)
    if sat_penetration(V, W) <= 0.0:
        return 0.0, V.mean(axis=0), W.mean(axis=0)
    best = (np.inf, V[0], W[0])
    for X, Y, flip in ((V, W, False), (W, V, True)):
        ab = np.roll(Y, -1, axis=0) - Y
        denom = np.einsum("ij,ij->i", ab, ab)
        d = X[:, None, :] - Y[None, :, :]
        t = np.clip(np.einsum("nmj,mj->nm", d, ab) / denom[None, :], 0.0, 1.0)
        proj = Y[None, :, :] + t[..., None] * ab[None, :, :]
        dist = np.linalg.norm(X[:, None, :] - proj, axis=2)
        n, m = np.unravel_index(int(np.argmin(dist)), dist.shape)
        if dist[n, m] < best[0]:
            a, b = X[n], proj[n, m]
            best = (float(dist[n, m]), b, a) if flip else (float(dist[n, m]), a, b)
    return best


def disc_grown_outline(vertices: np.ndarray, r: float, arc_points: int = 6) -> np.ndarray:
    """The outline of the convex polygon ``vertices`` (counter-clockwise) grown by the disc B(r): every edge
    pushed out by r along its outward normal, joined by circular arcs of radius r about each vertex (the
    Minkowski sum P + B(r), docs/formulation.md §2). ``arc_points`` points per corner arc."""
    V = np.asarray(vertices, float)
    if r <= 0:
        return V.copy()
    n = len(V)
    out: list[np.ndarray] = []
    for j in range(n):
        prev_e = V[j] - V[j - 1]
        next_e = V[(j + 1) % n] - V[j]
        a0 = np.arctan2(-prev_e[0], prev_e[1])  # outward normal of the incoming edge (ccw polygon)
        a1 = np.arctan2(-next_e[0], next_e[1])
        a1 = a0 + (a1 - a0) % (2 * np.pi)
        ang = np.linspace(a0, a1, max(int(arc_points), 2))
        out.append(V[j] + r * np.column_stack([np.cos(ang), np.sin(ang)]))
    return np.vstack(out)
