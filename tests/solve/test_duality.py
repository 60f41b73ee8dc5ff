"""The smooth dual (OBCA) avoidance constraint against exact polygon distances."""

import casadi as ca
import numpy as np
import pytest

from builders import random_convex
from drmpc.core import geometry as geo
from drmpc.solve import dual_avoidance


def max_dual_distance(body, p, theta, other):
    """max over (lam, mu) >= 0 of the distance row subject to the equality and norm rows."""
    G, g = body.A, body.b
    A, b = other.A, other.b
    lam = ca.SX.sym("lam", A.shape[0])
    mu = ca.SX.sym("mu", G.shape[0])
    dist, eq, nrm = dual_avoidance(ca.DM(p), theta, ca.DM(G), ca.DM(g), ca.DM(A), ca.DM(b), lam, mu)
    nlp = {"x": ca.vertcat(lam, mu), "f": -dist, "g": ca.vertcat(eq, nrm)}
    S = ca.nlpsol(
        "s",
        "ipopt",
        nlp,
        {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-10},
    )
    n = A.shape[0] + G.shape[0]
    r = S(x0=np.full(n, 0.1), lbx=0, ubx=np.inf, lbg=[0, 0, -np.inf], ubg=[0, 0, 1])
    return -float(r["f"])


def test_dual_distance_equals_exact_distance(rng):
    checked = 0
    while checked < 12:
        body = random_convex(rng, n=6, scale=0.4)
        other = random_convex(rng, n=7, scale=0.6, center=rng.uniform(-2, 2, 2))
        p, theta = rng.uniform(-2, 2, 2), rng.uniform(-np.pi, np.pi)
        world = body.transform(p, theta)
        exact = geo.polygon_distance(world, other)
        if exact == 0.0:
            continue
        assert max_dual_distance(body, p, theta, other) == pytest.approx(exact, abs=1e-6)
        checked += 1


def test_overlapping_pair_cannot_meet_d_min(rng):
    checked = 0
    while checked < 6:
        body = random_convex(rng, n=6, scale=0.5)
        other = random_convex(rng, n=6, scale=0.5, center=rng.uniform(-0.3, 0.3, 2))
        p, theta = rng.uniform(-0.2, 0.2, 2), rng.uniform(-np.pi, np.pi)
        if geo.polygon_distance(body.transform(p, theta), other) > 0:
            continue
        # the best dual bound is 0: any d_min > 0 is infeasible
        assert max_dual_distance(body, p, theta, other) <= 1e-7
        checked += 1


def test_grown_body_is_the_tightened_constraint():
    # g -> g + m in the dual rows is the body grown face-wise by m
    body = geo.box(0.4, 0.3, (-0.15, 0.0))
    other = geo.box(1.0, 1.0, (3.0, 0.5))
    m = 0.2
    grown = body.grow(m)
    exact = geo.polygon_distance(grown.transform([0.5, 0.3], 0.4), other)
    lam = ca.SX.sym("lam", 4)
    mu = ca.SX.sym("mu", 4)
    dist, eq, nrm = dual_avoidance(
        ca.DM([0.5, 0.3]), 0.4, ca.DM(body.A), ca.DM(body.b + m), ca.DM(other.A), ca.DM(other.b), lam, mu
    )
    S = ca.nlpsol(
        "s",
        "ipopt",
        {"x": ca.vertcat(lam, mu), "f": -dist, "g": ca.vertcat(eq, nrm)},
        {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-10},
    )
    r = S(x0=np.full(8, 0.1), lbx=0, ubx=np.inf, lbg=[0, 0, -np.inf], ubg=[0, 0, 1])
    assert -float(r["f"]) == pytest.approx(exact, abs=1e-6)
