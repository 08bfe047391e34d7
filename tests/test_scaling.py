"""Integration tests: the paper's Section IV, and the online object.

``configs/paper_xy.yaml`` run in closed loop must reproduce the published
figures (READING-NOTES): ``e_max`` = 0.1619 m without the filter (within 1 %)
and 1.824e-4 m with it (within 2 %), with the commanded path acceleration
inside ``[U-, U+]`` at every step and the commanded torques within 15 N.
"""

from __future__ import annotations

import numpy as np
import pytest

from trajscale import (
    FilterStatus,
    OnlineScaler,
    load_config,
    scale_trajectory,
    simulate,
)
from trajscale._resources import configs_dir

pytestmark = pytest.mark.integration

PAPER = configs_dir() / "paper_xy.yaml"


@pytest.fixture(scope="module")
def with_filter():
    return scale_trajectory(PAPER)


@pytest.fixture(scope="module")
def without_filter():
    return scale_trajectory(PAPER, use_filter=False)


def test_paper_without_filter(without_filter):
    m = without_filter.metrics
    assert m["e_max"] == pytest.approx(0.1619, rel=0.01)
    # Fig. 5: the unscaled reference asks for more than the robot has.
    assert m["torque_excess"] > 5.0
    assert m["velocity_excess"] > 0.1
    np.testing.assert_allclose(without_filter.x, without_filter.r)


def test_paper_with_filter(with_filter):
    res = with_filter
    m = res.metrics
    assert m["e_max"] == pytest.approx(1.824e-4, rel=0.02)
    # The commanded xddot is inside [U-, U+] at every step, exactly.
    assert np.all(res.x_ddot >= res.acc_min)
    assert np.all(res.x_ddot <= res.acc_max)
    assert np.all(res.x_dot >= 0.0)
    # Commanded torques within 15 N before saturation (to rounding).
    assert np.abs(res.tau_cmd).max() <= 15.0 * (1 + 1e-9)
    assert m["torque_excess"] == 0.0 and m["saturated_steps"] == 0
    assert m["infeasible_steps"] == 0


def test_paper_tracking_is_lost_and_regained_as_in_fig7(with_filter):
    m = with_filter.metrics
    # Lost when the velocity bound of joint 2 becomes active, about 3.35 s.
    assert m["tracking_lost_at"][0] == pytest.approx(3.35, abs=0.02)
    # Caught up, overtook r when rdot dropped at 6 s, hooked before 8 s.
    regained = m["tracking_regained_at"][0]
    assert 6.0 < regained < 8.0
    t, x, r = with_filter.t, with_filter.x, with_filter.r
    between = (t > 6.2) & (t < regained - 0.05)
    assert np.any(x[between] > r[between])  # x waited ahead of r
    assert np.all(
        np.abs(x[(t > regained) & (t < 7.99)] - r[(t > regained) & (t < 7.99)]) < 1e-6
    )
    # Before the loss the filter is a pass-through: x = r, up to the sampling
    # of r's velocity by forward differences (a few 1e-7 rad on the parabola).
    early = t < 3.3
    np.testing.assert_allclose(x[early], r[early], atol=1e-6)


def test_paper_velocity_bound_is_touched_not_crossed(with_filter):
    """While joint 2 rides its velocity limit (3.35 s to about 4.1 s) the
    bound xdot+ falls along the path, and the filter, which sees the bound of
    the current sample only, follows it one period late: xdot exceeds xdot+
    by a fraction of a percent, only while r_dot is saturated to the bound.
    (The look-ahead guard removes this lag.)"""
    res = with_filter
    excess = res.x_dot - res.vel_max
    above = excess > 1e-12
    assert np.all(excess <= 2e-3 * res.vel_max)
    assert np.all(res.status[above] & int(FilterStatus.RDOT_SATURATED))
    assert np.all((res.t[above] > 3.3) & (res.t[above] < 4.2))
    assert res.metrics["velocity_excess"] < 2e-3  # [m/s], of 0.65 m/s


def test_paper_with_noise_stays_within_the_published_bound():
    res = scale_trajectory(PAPER, noise=True)
    m = res.metrics
    assert np.isfinite(m["e_max"])
    assert m["e_max"] < 1.079e-2  # the paper's figure, an upper bound here
    assert m["infeasible_steps"] == 0


def test_online_object_is_the_simulation_code_path():
    """Driving OnlineScaler by hand gives the simulation's numbers exactly."""
    cfg = load_config(PAPER)
    sc = cfg.build()
    kp, kv = cfg.gains(sc.robot.n)
    res = simulate(sc.robot, sc.path, sc.time_law, kp=kp, kv=kv, duration=0.5)
    from trajscale import Plant

    scaler = OnlineScaler(sc.robot, sc.path, sc.time_law, kp, kv, 1e-3)
    plant = Plant(sc.robot, sc.path.evaluate(0.0)[0])
    for k in range(res.t.size):
        q, q_dot = plant.measure()
        cmd = scaler.update(q, q_dot)
        assert cmd.x == res.x[k] and cmd.x_ddot == res.x_ddot[k]
        np.testing.assert_array_equal(cmd.tau, res.tau[k])
        plant.advance(cmd.tau, 1e-3)
    # The command's derived fields are consistent with (3)-(4) and (8).
    np.testing.assert_allclose(
        cmd.q_ddot_d, cmd.ddq_path * cmd.x_dot**2 + cmd.dq_path * cmd.x_ddot
    )
    feedback = np.array(kp) * (cmd.q_d - q) + np.array(kv) * (cmd.q_dot_d - q_dot)
    np.testing.assert_allclose(cmd.tau_cmd - cmd.tau_ff, feedback, atol=1e-9)
