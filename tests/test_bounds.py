"""Unit tests of the kinematic bounds estimator (paper eqs. 9-15).

Checked against a hand-written model of the Cartesian robot
(``H = diag(m1 + m2, m2)``, no gravity, no Coriolis) and, on the 7-joint
Panda, against the Euler-Lagrange equations evaluated by finite differences
of Pinocchio's kinetic and potential energies (no RNEA, no CRBA).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from trajscale import BoundsEstimator, ComputedTorque, load_robot
from trajscale.control import path_torque
from trajscale.path import Ellipse, Path, Segment, Spline

M1, M2 = 23.90, 3.88
B = np.array([1.5e-3, 2.8e-3])
KP, KV = np.array([200.0, 200.0]), np.array([60.0, 60.0])


@pytest.fixture(scope="module")
def xy():
    return load_robot("prismatic_xy")


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def paper_path():
    return Ellipse([0.4, 0.0], [-0.4, 0.0], [0.0, 0.8])


@pytest.mark.slow
def test_xy_matches_the_hand_written_model(xy):
    rng = np.random.default_rng(0)
    path = paper_path()
    kbe = BoundsEstimator(xy, path, KP, KV)
    H = np.diag([M1 + M2, M2])
    for _ in range(200):
        x = rng.uniform(0, 2 * math.pi)
        xd = rng.uniform(0, 1.5)
        q = rng.normal(0.3, 0.2, 2)
        qd = rng.normal(0.0, 0.5, 2)
        b = kbe.update(x, xd, q, qd)
        g, dg, ddg = path.evaluate(x)
        b1 = H @ dg
        b2 = H @ ddg * xd**2 + B * dg * xd + KP * (g - q) + KV * (dg * xd - qd)
        np.testing.assert_allclose(kbe.b1, b1, rtol=1e-12)
        np.testing.assert_allclose(kbe.b2, b2, rtol=1e-12, atol=1e-12)
        # (12)-(13) by hand, joint by joint.
        phi, psi = [], []
        for i in range(2):
            if b1[i] > 0:
                phi.append((15 - b2[i]) / b1[i])
                psi.append((-15 - b2[i]) / b1[i])
            elif b1[i] < 0:
                phi.append((-15 - b2[i]) / b1[i])
                psi.append((15 - b2[i]) / b1[i])
        assert b.acc_max == pytest.approx(min(phi), rel=1e-12)
        assert b.acc_min == pytest.approx(max(psi), rel=1e-12)
        rho = [0.65 / abs(d) for d in dg if d != 0]
        assert b.vel_max == pytest.approx(min(rho), rel=1e-12)
        assert b.vel_min == 0.0


def test_zero_b1_gives_no_bound_from_that_joint(xy):
    """At x = 0 the paper path has Gamma'_1 = 0: only joint 2 bounds."""
    path = paper_path()
    kbe = BoundsEstimator(xy, path, KP, KV)
    q = path.evaluate(0.0)[0]
    b = kbe.update(0.0, 0.0, q, np.zeros(2))
    # Joint 2 alone: b1_2 = m2 * 0.8, b2 = 0.
    assert b.acc_max == pytest.approx(15 / (M2 * 0.8))
    assert b.acc_min == pytest.approx(-15 / (M2 * 0.8))
    assert b.vel_max == pytest.approx(0.65 / 0.8)
    assert kbe.torque_joint == 1 and kbe.velocity_joint == 1


class _Still(Path):
    """A path standing still at the origin: Gamma' = Gamma'' = 0."""

    n, x_final = 2, 1.0

    def evaluate(self, x):
        return np.zeros(2), np.zeros(2), np.zeros(2)


def test_stationary_path_point_gives_infinite_bounds(xy):
    """Gamma' = 0 everywhere: nothing bounds the path parameter."""
    kbe = BoundsEstimator(xy, _Still(), KP, KV)
    b = kbe.update(0.0, 0.0, np.zeros(2), np.zeros(2))
    assert (b.acc_min, b.acc_max, b.vel_max) == (-math.inf, math.inf, math.inf)


def _lagrange_torque(robot, path, x0, xd0, xdd, h=1e-5):
    """tau = d/dt dT/dqdot - dT/dq + dV/dq + F qdot along x(t), by finite
    differences of the energies alone."""
    model = robot.model
    data = model.createData()
    n = model.nv

    def state(t):
        x = x0 + xd0 * t + 0.5 * xdd * t * t
        xd = xd0 + xdd * t
        g, dg, _ = path.evaluate(x)
        return g, dg * xd

    def kinetic(q, v):
        return pin.computeKineticEnergy(model, data, q, v)

    def potential(q):
        return pin.computePotentialEnergy(model, data, q)

    def d_dqdot(q, v):  # T is quadratic in v: central differences are exact
        e = np.eye(n)
        return np.array(
            [
                (kinetic(q, v + h * e[i]) - kinetic(q, v - h * e[i])) / (2 * h)
                for i in range(n)
            ]
        )

    dt = 1e-4
    p_plus = d_dqdot(*state(dt))
    p_minus = d_dqdot(*state(-dt))
    q, v = state(0.0)
    e = np.eye(n)
    dT_dq = np.array(
        [
            (kinetic(q + h * e[i], v) - kinetic(q - h * e[i], v)) / (2 * h)
            for i in range(n)
        ]
    )
    dV_dq = np.array(
        [
            (potential(q + h * e[i]) - potential(q - h * e[i])) / (2 * h)
            for i in range(n)
        ]
    )
    return (p_plus - p_minus) / (2 * dt) - dT_dq + dV_dq + robot.damping * v


def test_panda_b1_b2_match_euler_lagrange_by_finite_differences(panda):
    rng = np.random.default_rng(1)
    q_a = np.array([0.0, -0.4, 0.0, -2.0, 0.0, 1.6, 0.8])
    q_b = np.array([0.8, 0.3, -0.5, -1.4, 0.6, 2.2, -0.3])
    path = Spline([q_a, 0.5 * (q_a + q_b) + 0.2, q_b])
    kbe = BoundsEstimator(panda, path, 0.0, 0.0)  # no feedback: pure dynamics
    for _ in range(5):
        x = rng.uniform(0.1, 0.9)
        xd = rng.uniform(0.2, 1.5)
        xdd = rng.uniform(-3, 3)
        g, dg, _ = path.evaluate(x)
        kbe.update(x, xd, g, dg * xd)
        tau = path_torque(kbe.b1, kbe.b2, xdd)
        expected = _lagrange_torque(panda, path, x, xd, xdd)
        np.testing.assert_allclose(
            tau, expected, rtol=1e-5, atol=1e-5 * np.abs(expected).max()
        )


def test_panda_bounds_are_where_a_torque_limit_is_hit(panda):
    """At xddot = U+ one joint is at its limit and none beyond; a little more
    acceleration breaks a limit. Likewise at U-. Feedback terms included."""
    rng = np.random.default_rng(2)
    path = Segment(
        [0.0, -0.4, 0.0, -2.0, 0.0, 1.6, 0.8], [0.8, 0.3, -0.5, -1.4, 0.6, 2.2, -0.3]
    )
    kbe = BoundsEstimator(panda, path, 400.0, 40.0)
    lim = panda.torque_limit
    for _ in range(50):
        x = rng.uniform(0, 1)
        xd = rng.uniform(0, 2.0)
        g = path.evaluate(x)[0]
        q = g + rng.normal(0, 1e-3, 7)
        qd = rng.normal(0, 1e-2, 7)
        b = kbe.update(x, xd, q, qd)
        if not b.acc_min <= b.acc_max:
            continue  # infeasible state; covered elsewhere
        for u, step in ((b.acc_max, 1e-6), (b.acc_min, -1e-6)):
            tau = kbe.b1 * u + kbe.b2
            assert np.all(np.abs(tau) <= lim * (1 + 1e-9))
            assert np.isclose(np.abs(tau) / lim, 1.0, rtol=1e-9).any()
            tau_out = kbe.b1 * (u + step * max(1.0, abs(u))) + kbe.b2
            assert np.any(np.abs(tau_out) > lim)
        # Velocity: at xdot+ one joint is exactly at its velocity limit.
        v = path.evaluate(x)[1] * b.vel_max
        assert np.max(np.abs(v) / panda.velocity_limit) == pytest.approx(1.0)


def test_shared_torque_equals_eq8(panda, xy):
    """tau = b1 xddot + b2 (9) equals the computed-torque law (8) evaluated
    directly with RNEA at the desired trajectory."""
    rng = np.random.default_rng(3)
    cases = [
        (xy, paper_path(), KP, KV),
        (
            panda,
            Spline(
                [
                    [0.0, -0.4, 0.0, -2.0, 0.0, 1.6, 0.8],
                    [0.4, -0.1, -0.2, -1.7, 0.3, 1.9, 0.2],
                    [0.8, 0.3, -0.5, -1.4, 0.6, 2.2, -0.3],
                ]
            ),
            300.0,
            30.0,
        ),
    ]
    for robot, path, kp, kv in cases:
        kbe = BoundsEstimator(robot, path, kp, kv)
        ctl = ComputedTorque(robot, kp, kv)
        for _ in range(20):
            x = rng.uniform(0, path.x_final)
            xd, xdd = rng.uniform(0, 1), rng.uniform(-2, 2)
            g, dg, ddg = path.evaluate(x)
            q = g + rng.normal(0, 0.01, robot.n)
            qd = rng.normal(0, 0.1, robot.n)
            kbe.update(x, xd, q, qd)
            direct = ctl.torque(g, dg * xd, ddg * xd**2 + dg * xdd, q, qd)
            np.testing.assert_allclose(
                path_torque(kbe.b1, kbe.b2, xdd), direct, rtol=1e-10, atol=1e-9
            )


@pytest.mark.parametrize("python", [False, True], ids=["kernel", "python"])
def test_the_start_from_rest_adds_the_path_directions_friction(python):
    """Unit. With Coulomb friction, the period that starts from rest
    (``x_dot = 0``, ``x_ddot > 0``) commands ``b1 xddot + b2`` plus
    ``f_i sign(Gamma'_i)``, the friction the bounds count at rest (a joint
    the path does not move: none); a period at rest that does not start, or
    one already moving, adds nothing."""
    robot = load_robot("panda")
    robot.friction = np.linspace(0.2, 1.5, robot.n)
    a = np.array([0.0, -0.4, 0.0, -2.0, 0.0, 1.6, 0.8])
    b = np.array([0.4, -0.6, 0.0, -1.7, -0.3, 1.9, 0.2])
    path = Spline([a, 0.5 * (a + b), b])
    kbe = BoundsEstimator(robot, path, 300.0, 30.0)
    if python:
        kbe._use_py()
    rng = np.random.default_rng(5)
    q = path.evaluate(0.0)[0] + rng.normal(0.0, 0.01, robot.n)
    qd = rng.normal(0.0, 0.1, robot.n)
    dg = path.evaluate(0.0)[1]
    sign = np.sign(dg) * (np.abs(dg) > 1e-9)
    assert sign[2] == 0.0 and np.count_nonzero(sign) == robot.n - 1
    for xd, u, adds in ((0.0, 2.0, True), (0.0, 0.0, False), (0.3, 2.0, False)):
        kbe.update(0.0, xd, q, qd)
        tau_cmd, _, _, correction, model = kbe.command(u)
        want = kbe.b1 * u + kbe.b2 + (robot.friction * sign if adds else 0.0)
        np.testing.assert_allclose(tau_cmd, want, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(correction, kbe.b2 - kbe.b2_ff, atol=1e-12)
        np.testing.assert_allclose(model, tau_cmd - correction, atol=1e-12)
        start = kbe.start_friction(u)
        assert (start is not None) == adds
        if adds:
            np.testing.assert_array_equal(start, robot.friction * sign)
