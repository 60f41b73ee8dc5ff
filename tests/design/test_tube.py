"""The error tube bounds the worst case of a brute-force disturbance simulation."""

import numpy as np
import pytest

from drmpc.core import box, model
from drmpc.design import body_margins, neighbour_margins, tube_radii
from drmpc.plant import sample_disturbance


def rollouts(rng, U, xi0, ell, dt, gp, gt, n, mode, name="euler"):
    X = np.repeat(xi0[None], n, axis=0)
    out = [X.copy()]
    for k in range(len(U)):
        X = np.array([model.step_np(name, x, U[k], ell, dt) for x in X])
        if mode == "random":
            W = np.array([sample_disturbance(rng, gp, gt, "bound") for _ in range(n)])
        else:  # heading pushed one way every step, position pushed sideways: the growth the tube models
            sgn = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
            th = X[:, 2] + np.pi / 2 * sgn
            W = np.column_stack([gp * np.cos(th), gp * np.sin(th), gt * sgn])
        X = X + W
        out.append(X.copy())
    return np.stack(out, axis=1)  # (n, K+1, 3)


def rollout(name, xi0, U, ell, dt):
    X = [np.asarray(xi0, float)]
    for u in U:
        X.append(model.step_np(name, X[-1], u, ell, dt))
    return np.array(X)


@pytest.mark.parametrize("name", ["euler", "exact"])
def test_componentwise_tube_bounds_brute_force(rng, name):
    """The same tube holds for both prediction models (docs/theory.md: the exact step's position part is
    R(theta) dt S(omega dt) (v, ell omega) with |S| <= 1)."""
    ell, dt, vmax, wmax = 0.2, 0.6, 1.0, 1.5
    gp, gt, N = 0.01, 0.01, 12
    sbar = model.speed_bound(vmax, wmax, ell)
    tube = tube_radii(N, gp, gt, dt, sbar)
    body = box(0.4, 0.3, (-0.15, 0.0))
    m = body_margins(tube, body.radius())
    worst_p = np.zeros(N + 1)
    worst_body = np.zeros(N + 1)
    for trial in range(30):
        U = rng.uniform([-vmax, -wmax], [vmax, wmax], size=(N, 2))
        if trial % 3 == 0:  # extreme inputs: full speed and turn
            U = np.column_stack([np.full(N, vmax), np.full(N, wmax * rng.choice([-1, 1]))])
        xi0 = rng.uniform([-1, -1, -np.pi], [1, 1, np.pi])
        nominal = rollout(name, xi0, U, ell, dt)
        for mode in ("random", "adversarial"):
            R = rollouts(rng, U, xi0, ell, dt, gp, gt, 40, mode, name)
            ep = np.linalg.norm(R[:, :, :2] - nominal[None, :, :2], axis=2)
            et = np.abs(R[:, :, 2] - nominal[None, :, 2])
            assert np.all(et <= tube.r_theta[None] + 1e-12)
            assert np.all(ep <= tube.r_p[None] + 1e-12)
            worst_p = np.maximum(worst_p, ep.max(axis=0))
            # body points move at most m(k)
            for k in range(N + 1):
                nb = body.transform(nominal[k, :2], nominal[k, 2]).vertices
                for r in R[:5, k]:
                    tb = body.transform(r[:2], r[2]).vertices
                    worst_body[k] = max(worst_body[k], np.max(np.linalg.norm(tb - nb, axis=1)))
    assert np.all(worst_body <= m + 1e-12)
    # the tube is not loose: driving straight at full speed, consistent pushes reach nearly all of it
    U = np.column_stack([np.full(N, vmax), np.zeros(N)])
    xi0 = np.zeros(3)
    R = rollouts(rng, U, xi0, ell, dt, gp, gt, 2, "adversarial", name)
    ep = np.linalg.norm(R[:, :, :2] - rollout(name, xi0, U, ell, dt)[None, :, :2], axis=2)
    assert ep[:, N].max() > 0.9 * tube.r_p[N]


def test_lipschitz_tube_is_valid_but_more_conservative():
    a = tube_radii(12, 0.01, 0.01, 0.6, 1.04, "componentwise")
    b = tube_radii(12, 0.01, 0.01, 0.6, 1.04, "lipschitz")
    assert np.all(b.r_p >= a.r_p - 1e-15) and b.r_p[-1] > 3 * a.r_p[-1]


def test_announced_margins_nest():
    t = tube_radii(12, 0.005, 0.002, 0.6, 1.04)
    m = body_margins(t, 0.38)
    e = 0.03
    s = neighbour_margins(m, e)
    # s(0) = m(0), s(k) = m(1) + k e: Q_j(k|t+1) inside Q_j(k+1|t) needs s(k) + e(k+1) <= s(k+1)
    assert s[0] == m[0] and np.all(s[:-1] + e <= s[1:] + 1e-15)
    np.testing.assert_allclose(s[1:], m[1] + 0.03 * np.arange(1, 13))
    # stage-wise e: s(k+1) = s(k) + e(k+1) exactly
    ek = np.linspace(0.0, 0.05, 13)
    s = neighbour_margins(m + 0.2, ek)
    assert s[0] == m[0] + 0.2
    np.testing.assert_allclose(np.diff(s)[1:], ek[2:], rtol=0, atol=1e-15)
    assert s[1] == m[1] + 0.2 + ek[1]
    # the tube increments are exactly the candidate's deviation bound (docs/formulation.md §8)
    np.testing.assert_allclose(np.diff(m), t.d_p + 0.38 * t.d_theta)
    np.testing.assert_allclose(t.d_p, 0.005 + np.arange(12) * 0.6 * 1.04 * 0.002)


def test_disturbance_draws_stay_in_W(rng):
    for draw in ("uniform", "bound"):
        W = np.array([sample_disturbance(rng, 0.01, 0.002, draw) for _ in range(2000)])
        assert np.all(np.linalg.norm(W[:, :2], axis=1) <= 0.01 + 1e-15)
        assert np.all(np.abs(W[:, 2]) <= 0.002 + 1e-15)
        if draw == "bound":
            np.testing.assert_allclose(np.linalg.norm(W[:, :2], axis=1), 0.01)
            np.testing.assert_allclose(np.abs(W[:, 2]), 0.002)
        else:
            assert np.mean(np.linalg.norm(W[:, :2], axis=1)) < 0.0075  # uniform in the disc: mean 2/3 r
