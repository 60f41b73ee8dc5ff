import numpy as np
import pytest

from builders import random_convex
from drmpc.core import geometry as geo


def test_unit_boxes_distance():
    a = geo.box(1.0, 1.0)
    b = geo.box(1.0, 1.0, (2.0, 0.0))
    assert geo.polygon_distance(a, b) == pytest.approx(1.0)
    c = geo.box(1.0, 1.0, (2.0, 2.0))
    assert geo.polygon_distance(a, c) == pytest.approx(np.sqrt(2.0))
    d = geo.box(1.0, 1.0, (0.5, 0.0))
    assert geo.polygon_distance(a, d) == 0.0
    assert geo.signed_distance(a, d) == pytest.approx(-0.5)


def test_halfspaces_normalised_and_consistent(rng):
    for _ in range(20):
        P = random_convex(rng)
        np.testing.assert_allclose(np.linalg.norm(P.A, axis=1), 1.0)
        # every vertex satisfies every face, with equality on its two faces
        slack = P.b[None, :] - P.vertices @ P.A.T
        assert slack.min() > -1e-12
        assert np.all(np.sum(np.abs(slack) < 1e-9, axis=1) >= 2)


def test_orientation_is_normalised():
    ccw = [[0, 0], [1, 0], [1, 1], [0, 1]]
    a, b = geo.from_vertices(ccw), geo.from_vertices(ccw[::-1])
    assert {tuple(np.round(r, 12)) for r in a.A} == {tuple(np.round(r, 12)) for r in b.A}
    assert a.area == pytest.approx(1.0) and b.area == pytest.approx(1.0)


@pytest.mark.parametrize(
    "verts, words",
    [
        ([[0, 0], [2, 0], [1, 0.2], [2, 2], [0, 2]], "convex"),
        ([[0, 0], [1, 1], [2, 2]], "collinear"),
        ([[0, 0], [0, 0], [1, 1]], "coincide"),
        ([[0, 0], [1, 0]], "at least 3"),
        ([[0, 0], [1, 0], [np.nan, 1]], "finite"),
        ([[0, 0], [2, 2], [2, 0], [0, 2]], "degenerate|convex|self-intersecting"),
        ([[0, 0], [3, 0], [3, 3], [0, 3], [2, 1]], "convex|self-intersecting"),
    ],
)
def test_bad_polygons(verts, words):
    with pytest.raises(geo.GeometryError, match=words):
        geo.from_vertices(verts)


def test_distance_matches_brute_force(rng):
    for _ in range(40):
        P = random_convex(rng, center=rng.uniform(-3, 3, 2))
        Q = random_convex(rng, center=rng.uniform(-3, 3, 2))
        d = geo.polygon_distance(P, Q)

        # brute force: dense sampling of both boundaries
        def boundary(V, n=120):
            out = []
            for i in range(len(V)):
                a, b = V[i], V[(i + 1) % len(V)]
                t = np.linspace(0, 1, n)[:, None]
                out.append(a + t * (b - a))
            return np.vstack(out)

        bp, bq = boundary(P.vertices), boundary(Q.vertices)
        brute = np.min(np.linalg.norm(bp[:, None] - bq[None], axis=2))
        if geo.polygons_intersect(P, Q):
            assert d == 0.0
        else:
            assert d <= brute + 1e-12
            assert brute - d < 0.05  # sampling resolution


def test_transform_and_grow():
    b = geo.box(0.4, 0.3, (-0.15, 0.0))
    t = b.transform([1.0, 2.0], np.pi / 2)
    np.testing.assert_allclose(t.vertices.mean(axis=0), [1.0, 2.0 - 0.15], atol=1e-12)
    assert t.contains([1.0, 1.9])
    g = b.grow(0.1)
    assert geo.polygon_distance(b, geo.from_vertices(g.vertices)) == 0.0
    # every point of the grown box is within 0.1 * sqrt(2) of the box; faces moved by exactly 0.1
    np.testing.assert_allclose(g.b - b.b, 0.1)


def test_point_distance():
    b = geo.box(2.0, 2.0)
    assert geo.point_polygon_distance([0.0, 0.0], b) == 0.0
    assert geo.point_polygon_distance([3.0, 0.0], b) == pytest.approx(2.0)
