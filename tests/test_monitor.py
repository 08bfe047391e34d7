"""Unit tests of what the online object trusts (trajscale.monitor).

The screen against synthetic readings (exact motion, bounded noise,
offsets, spikes, garbage), the clock, the limit monitor on a path, the
torque residual against known inputs, and the momentum observer against an
independent computation of a payload's gravity torque.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trajscale import Payload, PlantMismatch, load_config, load_robot
from trajscale._resources import configs_dir
from trajscale.monitor import (
    LimitMonitor,
    MeasurementScreen,
    MomentumObserver,
    NoiseScale,
    PeriodClock,
    TorqueResidual,
)

T = 1e-3


@pytest.fixture(scope="module")
def xy():
    return load_robot("prismatic_xy")


def motion(k, v=(0.3, -0.2), q0=(0.1, 0.2)):
    """Exact readings of a constant-velocity motion at period k."""
    v = np.asarray(v)
    return np.asarray(q0) + v * k * T, v.copy()


def screen_of(robot, base=0.05, **kw):
    return MeasurementScreen(robot, T, base, **kw)


def test_noise_scale_is_the_mean_magnitude_and_shrugs_off_outliers():
    rng = np.random.default_rng(0)
    ns = NoiseScale([1e-3, 1e-3], window=200)
    for _ in range(2000):
        ns.update(rng.uniform(-0.3, 0.3, 2))
    assert ns.mean == pytest.approx([0.15, 0.15], rel=0.15)  # E|U(-a, a)| = a / 2
    before = list(ns.mean)
    ns.update([100.0, 100.0])  # one outlier counts at most 6 times the scale
    assert all(
        b2 <= b1 * (1 + 6.0 / 200) for b1, b2 in zip(before, ns.mean, strict=True)
    )


def test_exact_motion_is_used_as_read(xy):
    s = screen_of(xy)
    for k in range(300):
        q, v = motion(k)
        assert s.screen(q, v, k) == (False, False, False)
        np.testing.assert_array_equal(s.q, q)
        np.testing.assert_array_equal(s.q_dot, v)


@pytest.mark.slow
@settings(max_examples=25, deadline=None)
@given(noise=st.floats(0.0, 0.5), seed=st.integers(0, 2**16))
def test_bounded_noise_of_any_level_gives_no_jump(xy, noise, seed):
    """Uniform noise up to 10 times the smallest tolerance (50 times the
    paper's): never a jump once the screen has seen ten readings (the
    tolerance follows the noise)."""
    rng = np.random.default_rng(seed)
    s = screen_of(xy)
    for k in range(600):
        q, v = motion(k)
        q = q + rng.uniform(-noise, noise, 2)
        v = v + rng.uniform(-4 * noise, 4 * noise, 2)
        bad, jump, step = s.screen(q, v, k)
        assert not (bad or jump or step), (k, s.tolerance(T))


def test_a_persistent_step_is_measured_and_subtracted(xy):
    s = screen_of(xy)
    jumps = []
    for k in range(200):
        q, v = motion(k)
        if k >= 100:
            q = q + np.array([0.0, 0.2])
        bad, jump, step = s.screen(q, v, k)
        jumps.append(jump)
        if step:
            k_step = k
    assert sum(jumps) == s.confirm and k_step == 100 + s.confirm - 1
    assert s.offset == pytest.approx([0.0, 0.2], abs=1e-12)
    q, _ = motion(199)
    np.testing.assert_allclose(s.q, q, atol=1e-12)  # the true motion again
    assert s.position_run == 0


def test_a_spike_is_bridged_and_readings_used_again_after_confirm(xy):
    s = screen_of(xy)
    used = []
    for k in range(140):
        q, v = motion(k)
        if k == 100:
            q = q + np.array([0.3, 0.0])
        bad, jump, step = s.screen(q, v, k)
        assert jump == (k == 100) and not step
        used.append(s.position_run == 0)
        np.testing.assert_allclose(s.q, motion(k)[0], atol=1e-12)
    assert not any(used[100 : 101 + s.confirm]) and all(used[101 + s.confirm :])
    assert s.offset == [0.0, 0.0]


def test_garbage_readings_are_never_used(xy):
    """A sensor gone mad agrees with the state now and then; the screen waits
    for ``confirm`` agreeing readings in a row, and its noise scale learns
    only from readings it used, so garbage never raises its tolerance."""
    rng = np.random.default_rng(1)
    s = screen_of(xy)
    for k in range(3000):
        q, v = motion(k)
        if k >= 100:
            q = q + rng.uniform(-0.3, 0.3, 2)
        s.screen(q, v, k)
        if k >= 100:
            # Integrated from the (true) velocity readings: exact.
            np.testing.assert_allclose(s.q, motion(k)[0], atol=1e-9)
    assert s.position_run == 2900
    assert max(s.tolerance(T)) == pytest.approx(0.05)


def test_lost_positions_are_integrated_from_velocities_and_back(xy):
    s = screen_of(xy)
    for k in range(100):
        s.screen(*motion(k), k)
    q_int, v_prev = motion(99)
    for k in range(100, 200):  # positions NaN, velocity a ramp
        v = np.array([0.3 + 0.5 * (k - 100) * T, -0.2])
        bad, jump, _ = s.screen([math.nan, math.nan], v, k)
        assert bad and not jump
        q_int = q_int + 0.5 * T * (v_prev + v)  # exact for a piecewise ramp
        v_prev = v
    assert s.position_run == 100 and s.velocity_run == 0
    # 0.3 m/s for 0.1 s, plus the ramp of 0.5 m/s^2 over its 0.099 s.
    gained = [0.3 * 0.1 + 0.25 * 0.099**2, -0.2 * 0.1]
    np.testing.assert_allclose(q_int - motion(99)[0], gained, rtol=1e-9)
    np.testing.assert_allclose(s.q, q_int, atol=1e-12)


def test_lost_velocities_are_differenced_from_positions(xy):
    s = screen_of(xy)
    for k in range(400):
        q, v = motion(k)
        s.screen(q, v if k < 100 else [math.inf, 0.0], k)
    assert s.velocity_run == 300
    np.testing.assert_allclose(s.q_dot, [0.3, -0.2], atol=1e-9)


@pytest.mark.parametrize(
    "q, q_dot",
    [
        ([0.0, 1e20], [0.0, 0.0]),  # far beyond the position limits
        ([0.0, 0.0], [0.0, 7.0]),  # over ten times the velocity limit
        ([0.0], [0.0, 0.0]),
        ("q", None),
    ],
)
def test_implausible_readings_are_bad(xy, q, q_dot):
    s = screen_of(xy)
    bad, _, _ = s.screen(q, q_dot, 0)
    assert bad


def test_clock_takes_the_first_time_as_origin_and_follows_a_slip():
    c = PeriodClock(T)
    assert c.period_of(1234.5678, 0) == 0
    assert c.period_of(1234.5678 + 7 * T, 1) == 7
    assert c.period_of(1234.5678 + 7.4 * T, 8) is None  # behind: realigned
    assert c.period_of(1234.5678 + 8.4 * T, 9) == 9
    assert c.period_of(math.nan, 9) is None and c.period_of("t", 9) is None
    fixed = PeriodClock(T, t0=100.0)
    assert fixed.period_of(100.0 + 50 * T, 0) == 50


@pytest.mark.slow
def test_limit_monitor_never_trips_along_the_path_but_trips_outside():
    cfg = load_config(configs_dir() / "panda_line.yaml")
    sc = cfg.build()
    robot = sc.robot
    mon = LimitMonitor(robot, sc.path, margin=0.05)
    q, dq, _ = sc.path.sample(np.linspace(0.0, sc.path.x_final, 301))
    for qi, dqi in zip(q, dq, strict=True):
        for sign in (1.0, -1.0):  # either way along the path
            assert mon.tripped(qi, sign * dqi) == -1
    assert np.all(mon.high <= robot.position_upper)
    assert np.all(mon.high >= q.max(axis=0)) and np.all(mon.low <= q.min(axis=0))
    out = q[0].copy()
    out[3] = mon.low[3] - 1e-3
    v = np.zeros(robot.n)
    assert mon.tripped(out, v) == 3
    v[3] = 0.1  # moving back in: no trip
    assert mon.tripped(out, v) == -1


def test_residual_flags_a_persistent_torque_not_noise_nor_a_transient():
    limit = np.array([10.0, 10.0])
    model = np.array([5.0, 5.0])  # the model's torque: 10 % of it is 0.5
    rng = np.random.default_rng(2)
    noise = TorqueResidual(limit, T)
    for _ in range(3000):  # zero-mean noise of 80 % of the limit
        noise.update(rng.uniform(-8.0, 8.0, 2), model)
        assert not noise.persists
    pulse = TorqueResidual(limit, T)
    for k in range(1000):  # 50 ms of 80 % of the limit
        pulse.update(np.array([8.0 if k < 50 else 0.0, 0.0]), model)
        assert not pulse.persists
    small = TorqueResidual(limit, T)
    for _ in range(1000):  # 9 % of what the model asks: within tolerance
        assert not small.update(np.array([0.0, 0.45]), model)
    steady = TorqueResidual(limit, T)
    hits = [steady.update(np.array([0.0, 1.0]), model) for _ in range(1000)]
    assert steady.value[1] == pytest.approx(1.0, rel=1e-3)
    assert hits[-1] and not hits[250] and steady.level == pytest.approx(0.1, rel=1e-3)


def test_observer_finds_the_gravity_torque_of_an_unknown_payload():
    """The Panda held still by the plant's payload-heavier dynamics: the
    residual is the payload's gravity torque, computed independently as
    J_com^T m g of the payload's centre of mass."""
    robot = load_robot("panda")
    payload = Payload(mass=1.5, com=(0.0, 0.0, 0.1))
    true = PlantMismatch(payload=payload).apply(robot)
    q = np.array([0.0, -0.4, 0.0, -2.2, 0.0, 1.8, 0.8])
    zero = np.zeros(robot.n)
    tau_hold = pin.rnea(true.model, true.new_data(), q, zero, zero)  # true gravity
    obs = MomentumObserver(robot, T, bandwidth=200.0)
    for _ in range(200):
        r = obs.update(q, zero, tau_hold)
    model, data = robot.model, robot.new_data()
    frame = robot.frame_id()
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    offset = pin.SE3(np.eye(3), np.array(payload.com))
    placement = data.oMf[frame] * offset
    jac = pin.getFrameJacobian(
        model, data, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    )
    lever = placement.translation - data.oMf[frame].translation
    j_com = jac[:3] - np.cross(lever, jac[3:].T).T  # point Jacobian at the com
    weight = payload.mass * model.gravity.linear  # [N], world frame
    # tau = g_model + g_payload with g_payload = -J^T (m g); the observer sees
    # the torque beyond the model's needs as acting on the arm: -g_payload.
    np.testing.assert_allclose(-r, -j_com.T @ weight, atol=1e-6)
