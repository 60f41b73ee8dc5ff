import casadi as ca
import numpy as np
import pytest

from drmpc.core import model


def test_numpy_and_casadi_dynamics_agree(rng):
    F = model.casadi_step()
    for _ in range(50):
        xi = rng.uniform([-5, -5, -np.pi], [5, 5, np.pi])
        u = rng.uniform([-1, -2], [1, 2])
        ell, dt = rng.uniform(0.05, 0.5), rng.uniform(0.05, 1.0)
        a = model.euler_np(xi, u, ell, dt)
        b = np.asarray(F(xi, u, ell, dt)).ravel()
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-13)


def test_head_point_kinematics():
    # heading 0: v moves the head point along x, omega moves it along y at speed ell * omega
    xi = np.array([1.0, 2.0, 0.0])
    np.testing.assert_allclose(model.rhs_np(xi, [0.5, 0.0], 0.2), [0.5, 0.0, 0.0])
    np.testing.assert_allclose(model.rhs_np(xi, [0.0, 1.0], 0.2), [0.0, 0.2, 1.0], atol=1e-15)
    # B(theta) is invertible with det = ell: mapping a head velocity back gives the input
    u = model.head_velocity_to_input(0.7, model.input_to_head_velocity(0.7, [0.3, -0.4], 0.25), 0.25)
    np.testing.assert_allclose(u, [0.3, -0.4], atol=1e-14)


def test_axle_midpoint_behind_head_point():
    xi = np.array([1.0, 1.0, np.pi / 2])
    np.testing.assert_allclose(model.axle_midpoint(xi, 0.2), [1.0, 0.8], atol=1e-15)


def test_rk4_matches_closed_form_unicycle(rng):
    # constant (v, w): the axle midpoint moves on a circle of radius v / w
    for _ in range(10):
        th, v, w, ell, dt = rng.uniform(-3, 3), rng.uniform(0.1, 1), rng.uniform(0.2, 1.5), 0.2, 0.6
        c0 = np.array([0.3, -0.2])
        xi = np.array([*(c0 + ell * np.array([np.cos(th), np.sin(th)])), th])
        x1 = model.rk4_np(xi, [v, w], ell, dt, substeps=50)
        th1 = th + w * dt
        c1 = c0 + (v / w) * np.array([np.sin(th1) - np.sin(th), -np.cos(th1) + np.cos(th)])
        np.testing.assert_allclose(model.axle_midpoint(x1, ell), c1, atol=1e-9)
        assert abs(x1[2] - th1) < 1e-12
        # the Euler step stays within the documented mismatch bound
        e = model.euler_np(xi, [v, w], ell, dt)
        assert np.linalg.norm(e[:2] - x1[:2]) <= model.euler_mismatch_bound(1.0, 1.5, ell, dt) + 1e-12


def test_casadi_rhs_symbolic():
    xi, u = ca.SX.sym("x", 3), ca.SX.sym("u", 2)
    expr = model.rhs(ca, xi, u, 0.3)
    assert expr.shape == (3, 1)


def test_exact_step_is_the_unicycle_under_zero_order_hold(rng):
    """Closed form against a fine RK4 of the continuous equations, through omega = 0 and near the switch to
    the Taylor series."""
    for w in [0.0, 1e-9, -1e-6, 0.999e-3 / 0.6, 1.001e-3 / 0.6, *rng.uniform(-2, 2, 20)]:
        xi = np.array([*rng.uniform(-3, 3, 2), rng.uniform(-np.pi, np.pi)])
        u = np.array([rng.uniform(-1, 1), w])
        ell, dt = rng.uniform(0.05, 0.4), rng.uniform(0.05, 1.0)
        np.testing.assert_allclose(model.exact_np(xi, u, ell, dt), model.rk4_np(xi, u, ell, dt, 400), atol=1e-11)


def test_exact_step_numpy_and_casadi_agree_and_are_smooth(rng):
    x, u = ca.SX.sym("x", 3), ca.SX.sym("u", 2)
    F = ca.Function("f", [x, u], [model.exact_step(ca, x, u, 0.2, 0.6)])
    J = ca.Function("j", [x, u], [ca.jacobian(model.exact_step(ca, x, u, 0.2, 0.6), u)])
    for _ in range(30):
        xi, uu = rng.uniform([-3, -3, -3], [3, 3, 3]), rng.uniform([-1, -2], [1, 2])
        np.testing.assert_allclose(np.asarray(F(xi, uu)).ravel(), model.exact_np(xi, uu, 0.2, 0.6), atol=1e-13)
    # the Jacobian is continuous across omega = 0 and the series switch (no jump, no NaN)
    Js = [np.asarray(J([0.1, 0.2, 0.4], [0.8, w])) for w in (-2e-3, -1e-3 / 0.6, -1e-9, 0.0, 1e-9, 1e-3 / 0.6, 2e-3)]
    assert all(np.all(np.isfinite(j)) for j in Js)
    for a, b in zip(Js, Js[1:], strict=False):
        assert np.max(np.abs(a - b)) < 1e-3


def test_arc_poses_follow_the_exact_step(rng):
    xi, u = np.array([0.5, -0.5, 1.0]), np.array([0.7, -1.3])
    f = np.linspace(0.0, 1.0, 11)
    P = model.arc_poses(xi, u, 0.2, 0.6, f)
    for k, fk in enumerate(f):
        np.testing.assert_allclose(P[k], model.exact_np(xi, u, 0.2, 0.6 * fk), atol=1e-14)
    # consecutive sub-samples are no farther apart than the head-point speed bound allows
    assert np.max(np.linalg.norm(np.diff(P[:, :2], axis=0), axis=1)) <= model.speed_bound(1, 1.5, 0.2) * 0.06 + 1e-12


def test_euler_is_the_exact_step_only_to_first_order():
    xi, u = np.array([0.0, 0.0, 0.0]), np.array([1.0, 1.5])
    gap = np.linalg.norm(model.euler_np(xi, u, 0.2, 0.6)[:2] - model.exact_np(xi, u, 0.2, 0.6)[:2])
    assert 0.2 < gap <= model.euler_mismatch_bound(1.0, 1.5, 0.2, 0.6)  # 0.27 m of 0.28 m: the number


def test_inputs_from_states_inverts_both_models(rng):
    for name in ("exact", "euler"):
        for _ in range(20):
            N = 8
            ell, dt = rng.uniform(0.05, 0.5), rng.uniform(0.05, 1.0)
            U = np.column_stack([rng.uniform(-1, 1, N), rng.uniform(-2, 2, N)])
            U[0, 1] = 0.0  # a straight step (the small-turn series)
            U[1, 1] = 1e-5  # an almost straight one
            X = np.empty((N + 1, 3))
            X[0] = rng.uniform([-5, -5, -np.pi], [5, 5, np.pi])
            for k in range(N):
                X[k + 1] = model.step_np(name, X[k], U[k], ell, dt)
            np.testing.assert_allclose(model.inputs_from_states(name, X, ell, dt), U, rtol=0, atol=1e-10)


def test_inputs_from_states_needs_the_right_model(rng):
    # an exact plan read with the Euler inverse gives different inputs (the turning steps differ)
    ell, dt = 0.2, 0.6
    U = np.array([[0.5, 1.0], [0.3, -1.5]])
    X = np.zeros((3, 3))
    for k in range(2):
        X[k + 1] = model.exact_np(X[k], U[k], ell, dt)
    assert np.max(np.abs(model.inputs_from_states("euler", X, ell, dt) - U)) > 1e-2
    with pytest.raises(ValueError, match="unknown model 'rk9'"):
        model.inputs_from_states("rk9", X, ell, dt)
